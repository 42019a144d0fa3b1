// Fracture throughput: seeds, Voronoi, BSP and clipping with caps (the fracture stages proper), and the
// whole shatter call with validation, on CGAL's bunny; and the scaling over 1k to 1.3M triangles
// (icospheres) and 10 to 10,000 pieces.
// Run: build/bin/bench_shatter --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/shatterer.hpp>
#include <cleave/volume/shatter.hpp>

#include <benchmark/benchmark.h>

#include <chrono>
#include <map>
#include <memory>

using namespace cleave;

namespace {

struct Object {
  mesh::TriangleMesh mesh;
  std::unique_ptr<volume::LevelSet> solid;
};

Object prepare(mesh::TriangleMesh m) {
  Object o;
  o.mesh = std::move(m);
  volume::LevelSetOptions ls;
  ls.resolution = 128;
  o.solid = std::make_unique<volume::LevelSet>(std::move(volume::LevelSet::fromMesh(o.mesh, ls).value()));
  return o;
}

const Object& bunny() {
  static const Object o = prepare(mesh::loadMesh(std::string(CLEAVE_CGAL_MESHES) + "/bunny00.off").value().mesh);
  return o;
}

const Object& sphere(int subdivisions) {
  static std::map<int, Object> cache;
  auto it = cache.find(subdivisions);
  if (it == cache.end()) it = cache.emplace(subdivisions, prepare(mesh::makeIcosphere(1.0, subdivisions))).first;
  return it->second;
}

std::vector<mesh::Vec3> seeds(const Object& o, std::size_t n) {
  volume::SeedOptions so;
  so.count = n;
  so.seed = 1;
  return volume::scatterSeeds(*o.solid, mesh::referencedBounds(o.mesh), so).value();
}

// Seeds, Voronoi, BSP and clipping: the stages the 0.25 s / 1.5 s targets cover. The shatter
// call also validates; its own timers separate the stages, reported as counters.
void runFracture(benchmark::State& state, const Object& o, std::size_t pieces) {
  double fracture = 0, validate = 0;
  std::size_t fragments = 0;
  for (auto _ : state) {
    const auto s = seeds(o, pieces);
    auto r = volume::shatter(o.mesh, *o.solid, s);
    benchmark::DoNotOptimize(r);
    const auto& rep = r->report;
    fracture += rep.seconds_voronoi + rep.seconds_bsp + rep.seconds_clip;
    validate += rep.seconds_validate;
    fragments = r->fragments.size();
  }
  const double n = double(state.iterations());
  state.counters["voronoi_bsp_clip_s"] = fracture / n;
  state.counters["validate_s"] = validate / n;
  state.counters["fragments"] = double(fragments);
  state.counters["triangles"] = double(o.mesh.triangleCount());
}

void BM_ShatterBunny(benchmark::State& state) { runFracture(state, bunny(), std::size_t(state.range(0))); }

void BM_SeedsBunny(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(seeds(bunny(), std::size_t(state.range(0))));
}

void BM_ShatterScaling(benchmark::State& state) {
  const Object& o = sphere(int(state.range(0)));
  runFracture(state, o, std::size_t(state.range(1)));
  // Cost per unit of input size (triangles + pieces): flat across rows means linear scaling.
  state.counters["us_per_item"] = benchmark::Counter(1e6 * state.counters["voronoi_bsp_clip_s"] /
                                                     double(o.mesh.triangleCount() + std::size_t(state.range(1))));
}

// The Shatterer (issue 26) against the stages called by hand on the same object: BM_ShatterBunny/100
// is seeds + volume::shatter on a ready level set, building its BSP each call; BM_ShattererBunny
// shatters a Shatterer made once (its BSP too). BM_ShattererFirstCall makes the object and shatters it
// (what a first call costs: repair, solid check, level set, BSP, shatter); the ratio of the two is
// what shattering an object again with new seeds costs against the first time.
const Shatterer& bunnyShatterer() {
  static const Shatterer s =
      Shatterer::create(mesh::loadMesh(std::string(CLEAVE_CGAL_MESHES) + "/bunny00.off").value().mesh).value();
  return s;
}

void BM_ShattererBunny(benchmark::State& state) {
  const Shatterer& s = bunnyShatterer();
  SeedSettings seeds;
  seeds.count = std::size_t(state.range(0));
  std::uint64_t k = 0;
  for (auto _ : state) {
    seeds.seed = 1 + (k++ % 3); // new seeds each time, as a user would shatter again
    auto r = s.shatter(seeds);
    benchmark::DoNotOptimize(r);
  }
}

void BM_ShattererFirstCall(benchmark::State& state) {
  const mesh::TriangleMesh m = mesh::loadMesh(std::string(CLEAVE_CGAL_MESHES) + "/bunny00.off").value().mesh;
  SeedSettings seeds;
  seeds.count = std::size_t(state.range(0));
  for (auto _ : state) {
    auto s = Shatterer::create(m);
    auto r = s->shatter(seeds);
    benchmark::DoNotOptimize(r);
  }
}

} // namespace

// The cost of carrying the asset's attributes: sampling every fragment corner's UVs, normals and
// material (mesh::AttributeSampler) after a shatter, against that shatter's clip stage. The duck
// (assimp's Collada duck: one UV set, normals, a textured material) and the bunny with a normals-only
// table (per-vertex normals of its faces), 100 pieces each. Counter `of_clip` is the ratio.
void sampleAfterShatter(benchmark::State& state, const Object& o, const mesh::SurfaceAttributes& table) {
  const auto r = volume::shatter(o.mesh, *o.solid, seeds(o, 100)).value();
  std::size_t corners = 0;
  double sampling = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    mesh::AttributeSampler sampler(table);
    corners = 0;
    for (const auto& f : r.fragments) {
      auto c = sampler.sample(f.fragment.mesh, f.fragment.cap);
      corners += 3 * c.material.size();
      benchmark::DoNotOptimize(c);
    }
    sampling += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  state.counters["clip_s"] = r.report.seconds_clip;
  state.counters["corners"] = double(corners);
  state.counters["of_clip"] = sampling / double(state.iterations()) / r.report.seconds_clip;
}

void BM_AttributesDuck(benchmark::State& state) {
  static auto loaded = mesh::loadMesh(std::string(CLEAVE_ASSIMP_MODELS) + "/Collada/duck.dae").value();
  static const Object duck = prepare(loaded.mesh);
  sampleAfterShatter(state, duck, loaded.attributes);
}

void BM_AttributesBunnyNormals(benchmark::State& state) {
  const Object& o = bunny();
  static const mesh::SurfaceAttributes table = [&] {
    mesh::SurfaceAttributes a;
    std::vector<mesh::Vec3> vn(o.mesh.vertexCount(), mesh::Vec3::Zero());
    for (std::size_t t = 0; t < o.mesh.triangleCount(); ++t)
      for (std::uint32_t v : o.mesh.triangles[t]) vn[v] += mesh::doubleAreaVector(o.mesh, t);
    a.corners.resize(o.mesh.triangleCount());
    a.normal.resize(o.mesh.triangleCount());
    for (std::size_t t = 0; t < o.mesh.triangleCount(); ++t)
      for (int c = 0; c < 3; ++c) {
        const std::uint32_t v = o.mesh.triangles[t][c];
        a.corners[t][c] = o.mesh.vertices[v];
        const mesh::Vec3 n = vn[v].normalized();
        for (int k = 0; k < 3; ++k) a.normal[t][3 * c + k] = float(n[k]);
      }
    return a;
  }();
  sampleAfterShatter(state, o, table);
}

BENCHMARK(BM_AttributesDuck)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_AttributesBunnyNormals)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SeedsBunny)->Arg(100)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ShatterBunny)->Arg(100)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ShattererBunny)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ShattererFirstCall)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ShatterScaling)
    ->ArgsProduct({{3, 5, 7, 8}, {10, 100, 1000, 10000}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_MAIN();

// Rendering cost of one 1280x720 frame of the bunny shattered into 100 fragments (paper Table 2
// reports 0.007 to 0.043 s per frame with its noise on), with and without the fracture normal map.
//   build/bin/bench_render --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// Each iteration is a whole render() call: context, shaders, upload, draw, read-back, downsampling.
#include <cleave/render.hpp>
#include <cleave/shatter_job.hpp>

#include <benchmark/benchmark.h>

#include <filesystem>

using namespace cleave;

namespace {

const volume::ShatterResult& bunny100() {
  static const volume::ShatterResult result = [] {
    ShatterRequest rq;
    rq.mesh = std::filesystem::path(CLEAVE_CGAL_MESHES) / "bunny00.off";
    rq.pieces = 100;
    rq.up = mesh::Vec3::UnitY();
    return runShatter(rq).value().shatter;
  }();
  return result;
}

void BM_RenderBunny100(benchmark::State& state) {
  RenderOptions o;
  o.up = mesh::Vec3::UnitY();
  o.normal_map = state.range(0) != 0;
  o.supersample = int(state.range(1));
  std::size_t triangles = 0;
  for (const auto& f : bunny100().fragments) triangles += f.fragment.mesh.triangleCount();
  for (auto _ : state) {
    auto img = renderFragments(bunny100(), 0.3, o);
    if (!img) state.SkipWithError(img.status().message().c_str());
    benchmark::DoNotOptimize(img->rgb.data());
  }
  state.counters["triangles"] = double(triangles);
}
// normal map on/off × 2×2 or no supersampling, for both benchmarks.
void mapAndSamples(benchmark::internal::Benchmark* b) {
  b->ArgNames({"normal_map", "supersample"})->Args({1, 2})->Args({0, 2})->Args({1, 1})->Args({0, 1});
  b->Unit(benchmark::kMillisecond)->UseRealTime();
}
BENCHMARK(BM_RenderBunny100)->Apply(mapAndSamples);

// Frames from one Renderer kept between them: upload, draw, read-back and downsampling only (the cost
// an animation pays per frame).
void keptFrames(benchmark::State& state, const RenderOptions& o) {
  auto renderer = Renderer::create(o);
  if (!renderer) {
    state.SkipWithError(renderer.status().message().c_str());
    return;
  }
  const std::vector<RenderItem> items = fragmentItems(bunny100(), 0.3);
  for (auto _ : state) {
    auto img = renderer->frame(items);
    if (!img) state.SkipWithError(img.status().message().c_str());
    benchmark::DoNotOptimize(img->rgb.data());
  }
}

void BM_RenderBunny100Frame(benchmark::State& state) {
  RenderOptions o;
  o.up = mesh::Vec3::UnitY();
  o.normal_map = state.range(0) != 0;
  o.supersample = int(state.range(1));
  keptFrames(state, o);
}
BENCHMARK(BM_RenderBunny100Frame)->Apply(mapAndSamples);

// 1280x720 without supersampling, shadows off and on (the depth pass's cost).
void BM_RenderBunny100FrameShadows(benchmark::State& state) {
  RenderOptions o;
  o.up = mesh::Vec3::UnitY();
  o.supersample = 1;
  o.shadows = state.range(0) != 0;
  keptFrames(state, o);
}
BENCHMARK(BM_RenderBunny100FrameShadows)
    ->ArgName("shadows")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

} // namespace

BENCHMARK_MAIN();

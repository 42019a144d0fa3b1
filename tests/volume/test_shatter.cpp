// The shatter stage on its own: seeds, then Voronoi + BSP clipping + validation + re-extraction.
// Closed meshes conserve their divergence volume to 1e-9; the level set validates every fragment;
// a self-intersecting input takes the re-extraction path and still yields closed fragments; moving the
// input moves the fragments; seeds are reproducible and inside.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/volume/shatter.hpp>

#include "test_support.hpp"

#include <Eigen/Geometry>

using namespace cleave;
using namespace cleave::mesh;
using volume::LevelSet;

namespace {

LevelSet levelSet(const TriangleMesh& m, int resolution = 128) {
  volume::LevelSetOptions o;
  o.resolution = resolution;
  auto r = LevelSet::fromMesh(m, o);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return std::move(r).value();
}

std::vector<Vec3> seedsIn(const LevelSet& ls, const TriangleMesh& m, std::size_t n, std::uint64_t seed) {
  volume::SeedOptions o;
  o.count = n;
  o.seed = seed;
  auto s = volume::scatterSeeds(ls, referencedBounds(m), o);
  EXPECT_TRUE(s.isOk());
  return *s;
}

} // namespace

TEST(Shatter, ClosedMeshesConserveTheirDivergenceVolume) {
  for (const char* name : {"bunny00.off", "armadillo.off", "elephant.off", "fandisk.off"}) {
    const TriangleMesh m = test::loadOrFail(test::cgalMesh(name));
    const double reference = signedVolume(m);
    const LevelSet ls = levelSet(m);
    for (std::size_t pieces : {10u, 100u, 1000u}) {
      auto r = volume::shatter(m, ls, seedsIn(ls, m, pieces, 7));
      ASSERT_TRUE(r.isOk()) << r.status().message();
      EXPECT_EQ(r->report.fallbacks, 0u) << name << " " << pieces;
      EXPECT_EQ(r->report.lost_cells, 0u);
      EXPECT_EQ(r->report.cells_with_material + r->report.empty_cells, r->report.cells);
      EXPECT_NEAR(r->report.volume_sum / reference, 1.0, 1e-9) << name << " " << pieces;
      EXPECT_LT(r->report.worst_validation, 1.0) << name;
      double mass = 0;
      for (const auto& f : r->fragments) {
        EXPECT_TRUE(f.closed);
        EXPECT_EQ(f.method, volume::FragmentMethod::Bsp);
        EXPECT_GT(f.volume, 0);
        EXPECT_NEAR(f.mass.mass, 2500 * f.volume, 1e-9 * 2500 * f.volume);
        mass += f.mass.mass;
      }
      EXPECT_NEAR(mass / (2500 * reference), 1.0, 1e-9);
      std::cout << name << " " << pieces << " pieces: " << r->fragments.size() << " fragments, volume error "
                << r->report.volume_sum / reference - 1 << "\n";
    }
  }
}

TEST(Shatter, SelfIntersectingInputIsReExtractedAndStaysClosed) {
  // Two overlapping spheres as one mesh: the divergence volume counts the lens twice, the level set
  // (winding number > 1/2) once. Cells through the lens fail validation and are re-extracted.
  TriangleMesh both = makeIcosphere(1.0, 4);
  TriangleMesh second = makeIcosphere(1.0, 4);
  const std::uint32_t offset = std::uint32_t(both.vertexCount());
  for (const Vec3& v : second.vertices) both.vertices.push_back(v + Vec3(1.0, 0, 0));
  for (std::size_t t = 0; t < second.triangleCount(); ++t) {
    const Triangle& tri = second.triangles[t];
    both.triangles.push_back({tri[0] + offset, tri[1] + offset, tri[2] + offset});
    both.source.push_back(second.source[t]);
  }
  const LevelSet ls = levelSet(both, 256);
  auto r = volume::shatter(both, ls, seedsIn(ls, both, 30, 3));
  ASSERT_TRUE(r.isOk());
  EXPECT_GT(r->report.fallbacks, 0u);
  for (const auto& f : r->fragments) {
    EXPECT_TRUE(f.closed) << f.cell;
    EXPECT_EQ(f.nonmanifold_edges, 0u);
    if (f.method == volume::FragmentMethod::LevelSet) {
      EXPECT_FALSE(f.why.empty());
    }
  }
  // The union of two unit spheres at distance 1: 2·(4π/3) − lens, lens = 5π/12.
  const double exact = 2 * 4 * std::numbers::pi / 3 - 5 * std::numbers::pi / 12;
  std::cout << "union: volume sum / exact " << r->report.volume_sum / exact << ", " << r->report.fallbacks
            << " re-extracted\n";
  EXPECT_NEAR(r->report.volume_sum / exact, 1.0, 0.02);
}

TEST(Shatter, MovingTheInputMovesTheFragments) {
  const TriangleMesh m = test::loadOrFail(test::cgalMesh("elephant.off"));
  const LevelSet ls = levelSet(m);
  const std::vector<Vec3> seeds = seedsIn(ls, m, 40, 5);
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  const Vec3 shift(3.5, -2.25, 10);
  TriangleMesh moved = m;
  for (Vec3& v : moved.vertices) v = rot * v + shift;
  std::vector<Vec3> moved_seeds;
  for (const Vec3& s : seeds) moved_seeds.push_back(rot * s + shift);
  auto a = volume::shatter(m, ls, seeds);
  auto b = volume::shatter(moved, levelSet(moved), moved_seeds);
  ASSERT_TRUE(a.isOk() && b.isOk());
  ASSERT_EQ(a->fragments.size(), b->fragments.size());
  const double diag = referencedBounds(m).diagonal();
  for (std::size_t i = 0; i < a->fragments.size(); ++i) {
    const auto& fa = a->fragments[i];
    const auto& fb = b->fragments[i];
    EXPECT_EQ(fa.cell, fb.cell);
    EXPECT_NEAR(fb.volume / fa.volume, 1.0, 1e-9);
    EXPECT_LT((fb.mass.centroid - (rot * fa.mass.centroid + shift)).norm(), 1e-9 * diag);
    // Inertia about the centroid turns with the body: I' = R I Rᵀ.
    const Mat3 expected = rot * fa.mass.inertia * rot.transpose();
    EXPECT_LT((fb.mass.inertia - expected).norm(), 1e-7 * fa.mass.inertia.norm());
  }
}

TEST(Shatter, SeedsAreReproducibleInsideAndClusterAroundTheImpact) {
  const TriangleMesh m = test::loadOrFail(test::cgalMesh("bunny00.off"));
  const LevelSet ls = levelSet(m);
  const Aabb box = referencedBounds(m);
  volume::SeedOptions o;
  o.count = 200;
  o.seed = 42;
  auto a = volume::scatterSeeds(ls, box, o);
  auto b = volume::scatterSeeds(ls, box, o);
  ASSERT_TRUE(a.isOk() && b.isOk());
  EXPECT_EQ(*a, *b);
  for (const Vec3& p : *a) EXPECT_GT(windingNumber(m, p), 0.5);
  o.seed = 43;
  EXPECT_NE(*volume::scatterSeeds(ls, box, o), *a);
  // Normal around a point on the surface: seeds nearer it than uniform ones.
  const Vec3 impact = m.vertices[m.triangles[0][0]];
  o.normal = true;
  o.center = impact;
  o.sigma_relative = 0.1;
  auto n = volume::scatterSeeds(ls, box, o);
  ASSERT_TRUE(n.isOk());
  double near = 0, far = 0;
  for (const Vec3& p : *n) near += (p - impact).norm();
  for (const Vec3& p : *a) far += (p - impact).norm();
  EXPECT_LT(near / n->size(), 0.6 * far / a->size());
  // Given seeds pass through as they are.
  volume::SeedOptions given;
  given.count = 0;
  given.given = {Vec3(0, 0, 0), Vec3(0.1, 0, 0)};
  EXPECT_EQ(volume::scatterSeeds(ls, box, given)->size(), 2u);
}

// A solid that fills a tiny share of its box (two 4 cm cubes at opposite corners of a 1 m box: 1.3e-4
// of it, as a bush's leaves or a net fill theirs): the 4,000 draws in the box land about half a seed,
// and the rest are drawn among the level set's inside voxels. Every seed is inside, and the draw is
// reproducible. (Before, such a shatter failed with "no seed landed inside the solid after 4000 draws".)
TEST(Shatter, SeedsForASolidThatFillsATinyShareOfItsBoxComeFromItsInsideVoxels) {
  TriangleMesh m;
  for (int corner = 0; corner < 2; ++corner) {
    TriangleMesh cube = makeBox(Vec3(0.04, 0.04, 0.04));
    const Aabb b = referencedBounds(cube);
    const std::uint32_t base = std::uint32_t(m.vertices.size());
    for (const Vec3& v : cube.vertices) m.vertices.push_back(v - b.min + Vec3::Constant(0.96 * corner));
    for (const auto& t : cube.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  }
  m.source.resize(m.triangles.size());
  for (std::size_t t = 0; t < m.source.size(); ++t) m.source[t] = std::uint32_t(t);
  const LevelSet ls = levelSet(m, 256);
  volume::SeedOptions o;
  o.count = 20;
  o.seed = 1;
  volume::SeedReport report;
  auto a = volume::scatterSeeds(ls, referencedBounds(m), o, &report);
  ASSERT_TRUE(a.isOk()) << a.status().message();
  EXPECT_EQ(a->size(), 20u);
  EXPECT_FALSE(report.exhausted);
  EXPECT_GE(report.from_voxels, 15u) << "the box's draws alone should have found almost none";
  for (const Vec3& p : *a) EXPECT_GT(windingNumber(m, p), 0.5) << p.transpose();
  EXPECT_EQ(*volume::scatterSeeds(ls, referencedBounds(m), o), *a);
}

// LevelSetOptions::threads and ShatterOptions::threads run the call in an arena of that many workers:
// the grid and the fragments are bit-identical with 1 and 2, and a negative count is refused by name.
TEST(Shatter, ThreadCountsInTheOptionsChangeNothingInTheResult) {
  const TriangleMesh m = test::loadOrFail(test::cgalMesh("bunny00.off"));
  volume::LevelSetOptions one, two, bad;
  one.threads = 1, two.threads = 2, bad.threads = -1;
  one.resolution = two.resolution = 96;
  auto a = LevelSet::fromMesh(m, one), b = LevelSet::fromMesh(m, two);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->volume(), b->volume());
  EXPECT_EQ(a->activeVoxelCount(), b->activeVoxelCount());
  auto refused = LevelSet::fromMesh(m, bad);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.status().message().find("negative thread count"), std::string::npos);

  const std::vector<Vec3> seeds = seedsIn(*a, m, 40, 5);
  volume::ShatterOptions s1, s2, sbad;
  s1.threads = 1, s2.threads = 2, sbad.threads = -2;
  auto f1 = volume::shatter(m, *a, seeds, s1), f2 = volume::shatter(m, *a, seeds, s2);
  ASSERT_TRUE(f1 && f2);
  ASSERT_EQ(f1->fragments.size(), f2->fragments.size());
  for (std::size_t i = 0; i < f1->fragments.size(); ++i) {
    EXPECT_EQ(f1->fragments[i].fragment.mesh.vertices, f2->fragments[i].fragment.mesh.vertices) << i;
    EXPECT_EQ(f1->fragments[i].fragment.mesh.triangles, f2->fragments[i].fragment.mesh.triangles) << i;
  }
  EXPECT_EQ(volume::shatter(m, *a, seeds, sbad).status().code(), ErrorCode::InvalidArgument);
}

namespace {

// `m` with `part` appended, moved by `offset`.
void append(TriangleMesh& m, const TriangleMesh& part, const Vec3& offset) {
  const std::uint32_t base = std::uint32_t(m.vertexCount());
  for (const Vec3& v : part.vertices) m.vertices.push_back(v + offset);
  for (std::size_t t = 0; t < part.triangleCount(); ++t) {
    const Triangle& tri = part.triangles[t];
    m.triangles.push_back({tri[0] + base, tri[1] + base, tri[2] + base});
    m.source.push_back(std::uint32_t(m.source.size()));
  }
}

} // namespace

TEST(Shatter, ACellWhoseClipFailsForOneSolidKeepsItsOtherSolidsExact) {
  // Two unit cubes and a sphere apart; the second cube misses one triangle (an open solid, as a
  // resolved assembly leaves where two sheets nearly meet). Two cells cut all three: the first cell's
  // clip is open, and it was re-extracted whole from the level set, the two solids that the clip
  // gave closed with it.
  TriangleMesh m;
  const TriangleMesh cube = makeBox(Vec3(1, 1, 1));
  append(m, cube, Vec3(0, 0, 0));
  // The missing triangle lies in the face y = -1/2, wholly in the first cell.
  TriangleMesh holed = cube;
  std::size_t gone = holed.triangleCount();
  for (std::size_t t = 0; t < holed.triangleCount() && gone == holed.triangleCount(); ++t) {
    bool on = true;
    for (std::uint32_t v : holed.triangles[t]) on = on && holed.vertices[v].y() == -0.5;
    if (on) gone = t;
  }
  ASSERT_LT(gone, holed.triangleCount());
  holed.triangles.erase(holed.triangles.begin() + std::ptrdiff_t(gone));
  holed.source.erase(holed.source.begin() + std::ptrdiff_t(gone));
  append(m, holed, Vec3(2, 0, 0));
  append(m, makeIcosphere(0.5, 3), Vec3(4, 0, 0));
  const LevelSet ls = levelSet(m, 256);
  // Two cells cut through all three solids along y.
  const std::vector<Vec3> seeds = {Vec3(2, -0.3, 0.1), Vec3(2, 0.3, -0.1)};
  volume::ShatterOptions mixed, whole;
  mixed.exact_volume = whole.exact_volume = false;
  whole.mix_exact_parts = false;
  auto r = volume::shatter(m, ls, seeds, mixed);
  auto w = volume::shatter(m, ls, seeds, whole);
  ASSERT_TRUE(r && w);
  std::size_t exact = 0, whole_exact = 0;
  double volume = 0, exact_volume = 0;
  for (const auto& f : r->fragments) {
    const MeshDiagnostics d = diagnose(f.fragment.mesh, {false});
    EXPECT_TRUE(d.closed && d.oriented) << f.cell;
    EXPECT_EQ(d.nonmanifold_edges, 0u) << f.cell;
    EXPECT_EQ(d.degenerate_triangles, 0u) << f.cell;
    volume += f.volume;
    if (f.method == volume::FragmentMethod::Bsp) {
      ++exact;
      exact_volume += f.volume;
    } else {
      EXPECT_FALSE(f.why.empty());
    }
  }
  for (const auto& f : w->fragments) whole_exact += f.method == volume::FragmentMethod::Bsp;
  std::cout << "mixed: " << exact << " of " << r->fragments.size() << " fragments exact (" << whole_exact << " of "
            << w->fragments.size() << " without), " << r->report.mixed_filled << " solids closed by fans; volume "
            << volume << "\n";
  // Re-extracted whole, the first cell's 3 fragments are not exact; now every one is: the holed
  // cube's piece is closed by the fan across its hole (the missing triangle itself), and nothing of
  // the cell is re-extracted, so it is not a mixed cell.
  EXPECT_EQ(whole_exact, 3u);
  EXPECT_EQ(w->report.fallbacks, 1u);
  EXPECT_EQ(w->report.mixed_filled, 0u);
  EXPECT_EQ(r->report.fallbacks, 0u);
  EXPECT_EQ(r->report.mixed_cells, 0u);
  EXPECT_EQ(r->report.mixed_filled, 1u);
  EXPECT_EQ(r->fragments.size(), 6u);
  EXPECT_EQ(exact, 6u);
  // Exact: the cubes' 2 plus the icosphere's divergence volume, to rounding.
  const double sphere = signedVolume(makeIcosphere(0.5, 3));
  EXPECT_NEAR(exact_volume, 2 + sphere, 1e-9 * (2 + sphere));
}

// The winding-number-signed OpenVDB level set: volumes against analytic solids and the divergence
// theorem, messy versions of a closed mesh against the closed original, cells, re-extraction, files.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/volume/level_set.hpp>

#include "test_support.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <random>

using namespace cleave;
using namespace cleave::mesh;
using volume::LevelSet;

namespace {

LevelSet build(const TriangleMesh& m, const volume::LevelSetOptions& o = {}) {
  auto r = LevelSet::fromMesh(m, o);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return std::move(r).value();
}

TriangleMesh withoutTriangles(const TriangleMesh& m, const std::vector<char>& drop) {
  TriangleMesh out;
  out.vertices = m.vertices;
  for (std::size_t t = 0; t < m.triangleCount(); ++t)
    if (!drop[t]) out.triangles.push_back(m.triangles[t]), out.source.push_back(m.source[t]);
  return out;
}

// Removes about `fraction` of the triangles in `patches` edge-connected patches from random seeds.
TriangleMesh punchHoles(const TriangleMesh& m, double fraction, int patches, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<char> drop(m.triangleCount(), 0);
  for (int p = 0; p < patches; ++p) {
    const auto patch = test::growPatch(m, rng() % m.triangleCount(), fraction / patches);
    for (std::uint32_t t : patch) drop[t] = 1;
  }
  return withoutTriangles(m, drop);
}

const TriangleMesh& bunny() {
  static const TriangleMesh m = test::loadOrFail(test::cgalMesh("bunny00.off"));
  return m;
}

} // namespace

TEST(LevelSet, SphereVolumeInsideAndDistance) {
  const TriangleMesh sphere = makeIcosphere(1.0, 6);
  const LevelSet ls = build(sphere);
  const double exact = signedVolume(sphere);
  EXPECT_NEAR(ls.volume() / exact, 1.0, 0.005);
  EXPECT_TRUE(ls.inside(Vec3(0, 0, 0)));
  EXPECT_TRUE(ls.inside(Vec3(0.9, 0, 0)));
  EXPECT_FALSE(ls.inside(Vec3(1.1, 0, 0)));
  EXPECT_FALSE(ls.inside(Vec3(5, 5, 5)));
  const double h = ls.voxelSize();
  EXPECT_NEAR(ls.distance(Vec3(1.0 + h, 0, 0)), h, 0.3 * h);
  EXPECT_NEAR(ls.distance(Vec3(0, 1.0 - h, 0)), -h, 0.3 * h);
  EXPECT_NEAR(h, referencedBounds(sphere).diagonal() / 256, 1e-12);
}

// The band holds, at every voxel centre, the distance to the nearest triangle (against CGAL's
// point-triangle distance, over all triangles), and the background beyond it. Small triangles against
// the voxel (bunny00 at 128 per diagonal) and large ones (fandisk at 48, which reach across many leaves,
// most of them skipped by the plane test).
TEST(LevelSet, BandHoldsTheExactDistanceAtVoxelCentres) {
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  struct Case {
    const char* file;
    int resolution;
    int samples;
  };
  for (const Case c : {Case{"bunny00.off", 128, 200}, Case{"fandisk.off", 48, 800}}) {
    TriangleMesh m = test::loadOrFail(test::cgalMesh(c.file));
    m = repair(m).value().mesh;
    volume::LevelSetOptions o;
    o.resolution = c.resolution;
    const LevelSet ls = build(m, o);
    const double h = ls.voxelSize(), band = 2 * h;
    std::vector<K::Triangle_3> triangles;
    auto point = [](const Vec3& p) { return K::Point_3(p.x(), p.y(), p.z()); };
    for (const Triangle& t : m.triangles)
      triangles.emplace_back(point(m.vertices[t[0]]), point(m.vertices[t[1]]), point(m.vertices[t[2]]));
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> offset(-3.0, 3.0);
    int inside_band = 0, beyond = 0;
    for (int s = 0; s < c.samples; ++s) {
      // A voxel centre within about three voxels of a vertex.
      const Vec3& v = m.vertices[rng() % m.vertices.size()];
      Vec3 q;
      for (int a = 0; a < 3; ++a) q[a] = h * std::round(v[a] / h + offset(rng));
      double best = std::numeric_limits<double>::infinity();
      for (const auto& t : triangles) best = std::min(best, CGAL::squared_distance(point(q), t));
      const double expected = std::sqrt(best), got = std::abs(ls.distance(q));
      if (expected < band * (1 - 1e-6)) {
        ++inside_band;
        EXPECT_NEAR(got, expected, 1e-6 * h) << c.file << " at " << q.transpose();
      } else if (expected > band * (1 + 1e-6)) {
        ++beyond;
        EXPECT_NEAR(got, band, 1e-6 * h) << c.file << " at " << q.transpose();
      }
    }
    EXPECT_GT(inside_band, c.samples / 3) << c.file;
    EXPECT_GT(beyond, 0) << c.file;
  }
}

TEST(LevelSet, ClosedCorpusMeshesMatchTheirDivergenceVolume) {
  for (const char* name : {"bunny00.off", "cow.off", "elephant.off", "armadillo.off"}) {
    const TriangleMesh m = test::loadOrFail(test::cgalMesh(name));
    const LevelSet ls = build(m);
    EXPECT_NEAR(ls.volume() / signedVolume(m), 1.0, 0.005) << name;
  }
}

TEST(LevelSet, EveryClosedCorpusMeshWithinHalfAPercent) {
  // Every CGAL corpus mesh that is closed after repair, at the default resolution.
  std::size_t compared = 0;
  double worst = 0;
  std::string worst_name;
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(CLEAVE_CGAL_MESHES))
    if (e.path().extension() == ".off") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    auto loaded = loadMesh(file);
    if (!loaded) continue;
    auto fixed = repair(loaded->mesh);
    ASSERT_TRUE(fixed.isOk());
    const MeshDiagnostics d = diagnose(fixed->mesh, {false});
    if (!d.closed || !d.oriented || !(d.signed_volume > 0)) continue;
    auto ls = LevelSet::fromMesh(fixed->mesh);
    ASSERT_TRUE(ls.isOk()) << file << ": " << ls.status().message();
    const double error = std::abs(ls->volume() / d.signed_volume - 1.0);
    EXPECT_LT(error, 0.005) << file;
    if (error > worst) worst = error, worst_name = file.filename().string();
    ++compared;
  }
  std::cout << compared << " closed meshes; worst " << worst_name << " at " << 100 * worst << "%\n";
  EXPECT_GE(compared, 60u);
}

TEST(LevelSet, HolesKeepTheVolumeOfTheClosedOriginal) {
  const double reference = signedVolume(bunny());
  for (double fraction : {0.01, 0.05, 0.10}) {
    const TriangleMesh holed = punchHoles(bunny(), fraction, 12, 5);
    ASSERT_GT(diagnose(holed, {false}).boundary_edges, 0u);
    const LevelSet ls = build(holed);
    std::cout << "holes " << fraction << ": volume ratio " << ls.volume() / reference << "\n";
    EXPECT_NEAR(ls.volume() / reference, 1.0, 0.02) << fraction;
  }
}

TEST(LevelSet, FlippedPatchesDuplicatedVerticesAndShuffles) {
  const double reference = signedVolume(bunny());
  // 10% of the triangles flipped, in patches.
  TriangleMesh flipped = bunny();
  std::mt19937 rng(9);
  for (int p = 0; p < 12; ++p)
    for (std::uint32_t t : test::growPatch(bunny(), rng() % bunny().triangleCount(), 0.10 / 12))
      std::swap(flipped.triangles[t][1], flipped.triangles[t][2]);
  // The winding number trusts orientation, so the pipeline repairs first: repair turns the patches back.
  auto repaired = repair(flipped);
  ASSERT_TRUE(repaired.isOk());
  const double flipped_ratio = build(repaired->mesh).volume() / reference;
  std::cout << "flipped: volume ratio " << flipped_ratio << "\n";
  EXPECT_NEAR(flipped_ratio, 1.0, 0.02);
  // Every triangle with its own corners (a soup), in shuffled triangle order.
  TriangleMesh soup;
  std::vector<std::uint32_t> order(bunny().triangleCount());
  std::iota(order.begin(), order.end(), 0u);
  std::shuffle(order.begin(), order.end(), rng);
  for (std::uint32_t t : order) {
    Triangle tri;
    for (int k = 0; k < 3; ++k) {
      tri[k] = static_cast<std::uint32_t>(soup.vertices.size());
      soup.vertices.push_back(bunny().vertices[bunny().triangles[t][k]]);
    }
    soup.triangles.push_back(tri);
    soup.source.push_back(t);
  }
  EXPECT_NEAR(build(soup).volume() / reference, 1.0, 0.005);
}

TEST(LevelSet, OverlappingCopiesGiveTheirUnion) {
  // Two unit spheres 1 apart: union = 2 V − lens, lens = π (4r + d)(2r − d)² / 12.
  const TriangleMesh a = makeIcosphere(1.0, 6);
  TriangleMesh both = a;
  const auto base = static_cast<std::uint32_t>(both.vertices.size());
  for (const Vec3& p : a.vertices) both.vertices.push_back(p + Vec3(1.0, 0, 0));
  for (const Triangle& t : a.triangles) both.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  both.source.resize(both.triangles.size(), 0);
  const double r = 1.0, d = 1.0;
  const double sphere = 4.0 / 3.0 * std::numbers::pi,
               lens = std::numbers::pi * (4 * r + d) * (2 * r - d) * (2 * r - d) / 12;
  EXPECT_NEAR(build(both).volume() / (2 * sphere - lens), 1.0, 0.01);
}

// A single-sided sheet (w below 1/2 on both sides) beside a unit cube, and a wall inside a second
// cube (w above 1/2 on both sides): a voxel within one voxel of either surface has no face neighbour
// across the solid's surface, so it counts wholly out or in. The sheet's band had counted about a
// quarter of a voxel per voxel of its area: 0.034 m³ here, 3.4% of the first cube.
TEST(LevelSet, SheetsBesideAndInsideTheSolidAddAndRemoveNothing) {
  TriangleMesh m = makeBox(Vec3(1, 1, 1));
  auto append = [&m](const TriangleMesh& part, const Vec3& at) {
    const auto base = static_cast<std::uint32_t>(m.vertices.size());
    for (const Vec3& p : part.vertices) m.vertices.push_back(p + at);
    for (const Triangle& t : part.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    m.source.resize(m.triangles.size(), 0);
  };
  append(makeBox(Vec3(1, 1, 1)), Vec3(0, 3, 0));
  TriangleMesh sheet; // 3 x 2 m, upright, 1.3 m beside the first cube
  sheet.vertices = {{1.8, -1.5, -1}, {1.8, 1.5, -1}, {1.8, 1.5, 1}, {1.8, -1.5, 1}};
  sheet.triangles = {{0, 1, 2}, {0, 2, 3}};
  append(sheet, Vec3::Zero());
  TriangleMesh wall; // across the middle of the second cube
  wall.vertices = {{0.1, -0.4, -0.4}, {0.1, 0.4, -0.4}, {0.1, 0.4, 0.4}, {0.1, -0.4, 0.4}};
  wall.triangles = {{0, 1, 2}, {0, 2, 3}};
  append(wall, Vec3(0, 3, 0));
  volume::LevelSetOptions o;
  o.resolution = 256;
  auto ls = LevelSet::fromMesh(m, o);
  ASSERT_TRUE(ls.isOk()) << ls.status().message();
  std::cout << "volume " << ls->volume() << " (cubes 2), voxel " << ls->voxelSize() << "\n";
  EXPECT_NEAR(ls->volume(), 2.0, 0.01 * 2.0);
  // Each cube by itself, through a cell around it.
  const mesh::ConvexCell first = mesh::ConvexCell::box(Vec3(-1, -1.5, -1), Vec3(2.5, 1.5, 1));
  EXPECT_NEAR(ls->volumeInside(first), 1.0, 0.01);
}

TEST(LevelSet, VolumeInsideCellsAndReExtraction) {
  const TriangleMesh sphere = makeIcosphere(1.0, 6);
  const LevelSet ls = build(sphere);
  const double whole = ls.volume();
  EXPECT_NEAR(ls.volumeInside(ConvexCell{}) / whole, 1.0, 0.005);
  ConvexCell half;
  half.planes.push_back({Vec3(1, 0, 0), 0.0}); // x <= 0
  EXPECT_NEAR(ls.volumeInside(half) / (0.5 * whole), 1.0, 0.01);
  auto piece = ls.extract(half);
  ASSERT_TRUE(piece.isOk()) << piece.status().message();
  const MeshDiagnostics d = diagnose(piece.value(), {false});
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.oriented);
  EXPECT_NEAR(d.signed_volume / (0.5 * whole), 1.0, 0.02);
  EXPECT_LT(referencedBounds(piece.value()).max.x(), ls.voxelSize());
  ConvexCell away = ConvexCell::box(Vec3(5, 5, 5), Vec3(6, 6, 6));
  EXPECT_NEAR(ls.volumeInside(away), 0.0, 1e-12);
  EXPECT_EQ(ls.extract(away).status().code(), ErrorCode::Degenerate);
}

TEST(LevelSet, WrittenGridReadsBackWithOpenVdb) {
  volume::LevelSetOptions coarse;
  coarse.resolution = 64;
  const LevelSet ls = build(makeIcosphere(1.0, 4), coarse);
  const auto dir = test::scratch("vdb");
  ASSERT_TRUE(ls.write(dir / "sphere.vdb").isOk());
  openvdb::initialize();
  openvdb::io::File file((dir / "sphere.vdb").string());
  file.open();
  openvdb::GridBase::Ptr grid = file.readGrid("cleave_level_set");
  file.close();
  ASSERT_TRUE(grid);
  EXPECT_EQ(grid->activeVoxelCount(), ls.activeVoxelCount());
  EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
}

TEST(LevelSet, BitIdenticalAcrossThreadCounts) {
  std::uint64_t one = 0, two = 0;
  double v1 = 0, v2 = 0;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    const LevelSet ls = build(bunny());
    one = ls.stateHash();
    v1 = ls.volumeInside(ConvexCell{});
  }
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    const LevelSet ls = build(bunny());
    two = ls.stateHash();
    v2 = ls.volumeInside(ConvexCell{});
  }
  EXPECT_EQ(one, two);
  EXPECT_EQ(v1, v2);
}

TEST(LevelSet, RefusesEmptyMeshAndBadVoxel) {
  EXPECT_EQ(LevelSet::fromMesh(TriangleMesh{}).status().code(), ErrorCode::EmptyMesh);
  volume::LevelSetOptions tiny;
  tiny.voxel_size = 1e-9;
  EXPECT_EQ(LevelSet::fromMesh(makeBox(Vec3(1, 1, 1)), tiny).status().code(), ErrorCode::InvalidArgument);
  TriangleMesh nan = makeBox(Vec3(1, 1, 1));
  nan.vertices[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(LevelSet::fromMesh(nan).status().code(), ErrorCode::NonFiniteInput);
}

// Issue 28's U1 and U6: a unit box 1e12 from the origin (its voxel indices would not fit 32 bits) and
// a box 0.2 mm wide (a voxel under OpenVDB's smallest at 128 per diagonal) were refused; each is now
// gridded in its own frame, and every answer comes back in the world's.
TEST(LevelSet, FarAndTinyMeshesAreGriddedInTheirOwnFrame) {
  for (const double size : {1.0, 2e-4}) {
    TriangleMesh box = makeBox(Vec3::Constant(size));
    const Vec3 at = size == 1.0 ? Vec3(1e12, 0, 0) : Vec3(0, 0, 0);
    for (Vec3& v : box.vertices) v += at;
    volume::LevelSetOptions o;
    o.resolution = 128;
    auto ls = LevelSet::fromMesh(box, o);
    ASSERT_TRUE(ls.isOk()) << ls.status().message();
    const double v = size * size * size;
    EXPECT_NEAR(ls->volume(), v, 0.01 * v) << size;
    EXPECT_NEAR(ls->voxelSize(), std::sqrt(3.0) * size / 128, 1e-12 * size) << size;
    EXPECT_LT(ls->distance(at), 0) << size;
    EXPECT_GT(ls->distance(at + Vec3(2 * size, 0, 0)), 0) << size;
    // A point half a voxel outside a face: in the band, at its distance (world units).
    const Vec3 near = at + Vec3(0.5 * size + 0.5 * ls->voxelSize(), 0, 0);
    EXPECT_NEAR(ls->distance(near), 0.5 * ls->voxelSize(), 0.25 * ls->voxelSize()) << size;
    // To the tree's accuracy (WindingNumberOptions::beta = 2: 0.005 at worst): the box's faces are
    // built into it as pieces of a few voxels, whose far ones are expanded.
    EXPECT_NEAR(ls->winding(at), 1.0, 5e-3) << size;
    EXPECT_NEAR(ls->winding(at + Vec3(2 * size, 0, 0)), 0.0, 5e-3) << size;
    // The solid in half the box, as a mesh, lies in the world's coordinates.
    const mesh::ConvexCell half = mesh::ConvexCell::box(at - Vec3::Constant(size), at + Vec3(0, size, size));
    EXPECT_NEAR(ls->volumeInside(half), 0.5 * v, 0.01 * v) << size;
    auto piece = ls->extract(half);
    ASSERT_TRUE(piece.isOk()) << piece.status().message();
    const mesh::Aabb b = mesh::referencedBounds(*piece);
    EXPECT_NEAR(b.min.x(), at.x() - 0.5 * size, 0.02 * size) << size;
    EXPECT_NEAR(b.max.x(), at.x(), 0.02 * size) << size;
    EXPECT_NEAR(mesh::signedVolume(*piece), 0.5 * v, 0.02 * v) << size;
    EXPECT_TRUE(ls->write(test::scratch("far_tiny") / "grid.vdb").isOk());
  }
}

TEST(LevelSet, RefusesAVoxelOverTheMemoryBudgetWithTheEstimate) {
  volume::LevelSetOptions fine;
  fine.resolution = 20000;
  const auto r = LevelSet::fromMesh(bunny(), fine);
  ASSERT_EQ(r.status().code(), ErrorCode::InvalidArgument);
  EXPECT_NE(r.status().message().find("GiB"), std::string::npos) << r.status().message();
  // The estimate tracks the real band: at the default resolution it is within 2x of active voxels × 48 B.
  const LevelSet ls = build(bunny());
  const double per_voxel = ls.report().estimated_bytes / double(ls.activeVoxelCount());
  EXPECT_GT(per_voxel, 24.0);
  EXPECT_LT(per_voxel, 96.0);
  volume::LevelSetOptions small_budget;
  small_budget.memory_budget_bytes = 0.5 * ls.report().estimated_bytes;
  EXPECT_EQ(LevelSet::fromMesh(bunny(), small_budget).status().code(), ErrorCode::InvalidArgument);
}

TEST(LevelSet, OpenSurfacesWithoutInteriorAreReportedNotPassedOn) {
  TriangleMesh one;
  one.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  one.triangles = {{0, 1, 2}};
  one.source = {0};
  for (const TriangleMesh& m : {one, test::loadOrFail(test::cgalMesh("plane.off"))}) {
    const auto r = LevelSet::fromMesh(m);
    ASSERT_EQ(r.status().code(), ErrorCode::Degenerate);
    EXPECT_NE(r.status().message().find("no interior"), std::string::npos) << r.status().message();
  }
  // A cube missing one face still encloses its inside by winding number (5/6 at the centre): a solid
  // close to the cube, reported as open, with leaves near the opening where w changes fastest.
  const LevelSet open_cube = build(test::loadOrFail(test::cgalMesh("cube-ouvert.off")));
  EXPECT_EQ(open_cube.report().boundary_edges, 4u);
  EXPECT_GT(open_cube.report().boundary_leaves, 0u);
  EXPECT_NEAR(open_cube.volume() / 8.0, 1.0, 0.03);
  EXPECT_TRUE(open_cube.inside(Vec3(0, 0, 0)));
  EXPECT_FALSE(open_cube.inside(Vec3(0, 0, 1.2)));
}

// Every voxel centre's sign against the winding number evaluated there at full accuracy: carried
// signs (exact crossings plus the gradient bound) must never differ from it. Voxels within 0.05 of
// 1/2 are left out (the evaluation's own error). Returns the voxels compared.
namespace {
// `carried_at_least`: the voxels whose sign must have been carried (0: more than were evaluated).
std::size_t expectSignsMatchTheWindingNumber(const TriangleMesh& m, int resolution, std::size_t carried_at_least = 0) {
  volume::LevelSetOptions o;
  o.resolution = resolution;
  const LevelSet ls = build(m, o);
  const double h = ls.voxelSize();
  const Aabb box = referencedBounds(m);
  std::size_t compared = 0, wrong = 0;
  for (int i = int(std::floor(box.min.x() / h)) - 1; i <= int(std::ceil(box.max.x() / h)) + 1; ++i)
    for (int j = int(std::floor(box.min.y() / h)) - 1; j <= int(std::ceil(box.max.y() / h)) + 1; ++j)
      for (int k = int(std::floor(box.min.z() / h)) - 1; k <= int(std::ceil(box.max.z() / h)) + 1; ++k) {
        const Vec3 p = h * Vec3(i, j, k);
        const double w = ls.winding(p);
        if (std::abs(w - 0.5) < 0.05 || std::abs(ls.distance(p)) > 2 * h) continue;
        ++compared;
        if ((w > 0.5) != ls.inside(p)) ++wrong;
      }
  EXPECT_EQ(wrong, 0u) << "of " << compared << " band voxels";
  std::cout << ls.report().band_voxels_signed << " voxels evaluated, " << ls.report().voxels_carried << " carried\n";
  // The carrying does the work: few evaluations against the voxels signed.
  EXPECT_GT(ls.report().voxels_carried, 0u);
  if (carried_at_least > 0)
    EXPECT_GE(ls.report().voxels_carried, carried_at_least);
  else
    EXPECT_LT(ls.report().band_voxels_signed, ls.report().voxels_carried);
  return compared;
}
} // namespace

TEST(LevelSet, CarriedSignsAgreeWithTheWindingNumberAtEveryVoxel) {
  // Closed: no boundary chain, every sign carried exactly.
  EXPECT_GT(expectSignsMatchTheWindingNumber(bunny(), 96), 10000u);
  // Open: a cube missing a face, pierced by a sphere (overlap, a boundary, w from 0 to 2).
  TriangleMesh open = test::loadOrFail(test::cgalMesh("cube-ouvert.off"));
  const TriangleMesh ball = makeIcosphere(0.8, 4);
  const auto base = static_cast<std::uint32_t>(open.vertices.size());
  for (const Vec3& p : ball.vertices) open.vertices.push_back(p + Vec3(1, 0.3, 0.2));
  for (const Triangle& t : ball.triangles) open.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  open.source.resize(open.triangles.size(), 0);
  EXPECT_GT(expectSignsMatchTheWindingNumber(open, 128), 10000u);
  // Holed: the bunny with patches cut out.
  std::vector<char> drop(bunny().triangleCount(), 0);
  std::mt19937 rng(4);
  for (int p = 0; p < 6; ++p)
    for (std::uint32_t t : test::growPatch(bunny(), rng() % bunny().triangleCount(), 0.01)) drop[t] = 1;
  EXPECT_GT(expectSignsMatchTheWindingNumber(withoutTriangles(bunny(), drop), 128), 10000u);
  // A plant: a ball among 60 open leaves (cards), some through it. The leaves' rims are the chain;
  // far from a leaf, its whole rim is bounded as a loop (the rim's vector sum cancels) rather than edge
  // by edge: 55,669 voxels carried and 99,467 evaluated, against 47,146 and 107,990 edge by edge. Near
  // the leaves w is close to 1/2 and most voxels are evaluated either way.
  TriangleMesh plant = makeIcosphere(1.0, 3);
  std::mt19937_64 leaves(9);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int l = 0; l < 60; ++l) {
    const Vec3 c(u(leaves), u(leaves), u(leaves));
    Vec3 e1 = Vec3(u(leaves), u(leaves), u(leaves)).normalized(), e2 = Vec3(u(leaves), u(leaves), u(leaves));
    e2 = (e2 - e2.dot(e1) * e1).normalized();
    const auto b = static_cast<std::uint32_t>(plant.vertices.size());
    for (const auto& [s1, s2] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}})
      plant.vertices.push_back(c + 0.25 * (s1 * e1 + 0.5 * s2 * e2));
    plant.triangles.push_back({b, b + 1, b + 2});
    plant.triangles.push_back({b, b + 2, b + 3});
  }
  plant.source.resize(plant.triangles.size(), 0);
  EXPECT_GT(expectSignsMatchTheWindingNumber(plant, 128, 52000), 10000u);
}

TEST(LevelSet, ClosedMeshesHaveNoBoundaryAndCarrySigns) {
  const LevelSet ls = build(bunny());
  EXPECT_EQ(ls.report().boundary_edges, 0u);
  EXPECT_EQ(ls.report().boundary_leaves, 0u);
  // Without a boundary, carrying is exact: about one evaluation per leaf (8³ voxels), far fewer than
  // the active voxels.
  EXPECT_LT(ls.report().band_voxels_signed, ls.activeVoxelCount() / 100);
}

// The distance field of an open soup (a square sheet and a second one crossing it at right angles:
// no inside anywhere) against the exact distance to the two squares: within half a voxel (trilinear
// between exact voxel-centre values) everywhere in the band, its gradient the unit normal away from
// the nearest sheet, the reach beyond the band and outside the bounds, and refused when the band
// would be over its budget or the voxel is not positive.
TEST(DistanceField, AnOpenSoupsDistanceIsExactToHalfAVoxelWithItsNormalAsGradient) {
  mesh::TriangleMesh m;
  m.vertices = {mesh::Vec3(-1, -1, 0), mesh::Vec3(1, -1, 0), mesh::Vec3(1, 1, 0), mesh::Vec3(-1, 1, 0),
                mesh::Vec3(0, -1, -1), mesh::Vec3(0, 1, -1), mesh::Vec3(0, 1, 1), mesh::Vec3(0, -1, 1)};
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {4, 5, 6}, {4, 6, 7}};
  m.source = {0, 1, 2, 3};
  const double voxel = 0.02, reach = 0.1;
  auto field = volume::DistanceField::fromMesh(m, voxel, reach);
  ASSERT_TRUE(field.isOk()) << field.status().message();
  // The exact distance to the two squares (each |x| or |z| ≤ 1 across, both |y| ≤ 1).
  auto exact = [](const mesh::Vec3& p) {
    auto toSquare = [](double across, double along1, double along2) {
      const double a = std::max(0.0, std::abs(along1) - 1), b = std::max(0.0, std::abs(along2) - 1);
      return std::sqrt(across * across + a * a + b * b);
    };
    return std::min(toSquare(p.z(), p.x(), p.y()), toSquare(p.x(), p.z(), p.y()));
  };
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  int in_band = 0;
  for (int k = 0; k < 4000; ++k) {
    const mesh::Vec3 p(u(rng), u(rng), u(rng));
    const double want = exact(p);
    mesh::Vec3 g;
    const double got = field->distance(p, g);
    if (want < reach - voxel) {
      ++in_band;
      EXPECT_NEAR(got, want, 0.5 * voxel) << p.transpose();
      // Away from the squares' crossing and rims, the gradient is the normal of the nearer one.
      if (want > 2 * voxel && std::abs(std::abs(p.x()) - std::abs(p.z())) > 4 * voxel && std::abs(p.y()) < 0.9 &&
          std::max(std::abs(p.x()), std::abs(p.z())) < 0.9) {
        const mesh::Vec3 n = std::abs(p.z()) < std::abs(p.x()) ? mesh::Vec3(0, 0, p.z() > 0 ? 1 : -1)
                                                               : mesh::Vec3(p.x() > 0 ? 1 : -1, 0, 0);
        EXPECT_GT(g.dot(n), 0.99) << p.transpose() << " " << g.transpose();
      }
    } else if (want > reach + voxel) {
      EXPECT_NEAR(got, reach, 1e-6) << p.transpose();
    }
  }
  EXPECT_GT(in_band, 300);
  EXPECT_EQ(field->distance(mesh::Vec3(5, 0, 0)), reach);
  mesh::Vec3 g;
  EXPECT_EQ(field->distance(mesh::Vec3(5, 0, 0), g), reach);
  EXPECT_EQ(g, mesh::Vec3::Zero());
  EXPECT_FALSE(volume::DistanceField::fromMesh(m, 0.0, reach).isOk());
  EXPECT_FALSE(volume::DistanceField::fromMesh(m, voxel, voxel).isOk()); // a reach under 2 voxels
  auto over = volume::DistanceField::fromMesh(m, 1e-4, 1e-3, 1e6);
  ASSERT_FALSE(over.isOk());
  EXPECT_NE(over.status().message().find("budget"), std::string::npos);
}

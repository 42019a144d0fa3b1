// Clipping a mesh to convex cells: fragments are closed, oriented 2-manifolds whose volumes add up to the
// input's exactly, including the degenerate cases (cell planes through mesh vertices, seeds on vertices,
// faces of the mesh lying on cell planes, a mesh smaller than one cell, many more cells than triangles).
#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/tolerances.hpp>

#include "test_support.hpp"

#include <random>

using namespace cleave;
using namespace cleave::mesh;

namespace {

struct Shattered {
  std::vector<Fragment> fragments;
  std::vector<ClipReport> reports;
  double volume_sum = 0;
};

// Clips `m` (closed) by the Voronoi cells of `seeds` in its box grown by 1%, with the exact winding number.
Shattered clipAll(const TriangleMesh& m, const std::vector<Vec3>& seeds) {
  const Aabb object = referencedBounds(m);
  Aabb box = object;
  box.min -= 0.01 * object.diagonal() * Vec3::Ones();
  box.max += 0.01 * object.diagonal() * Vec3::Ones();
  auto d = voronoiCells(seeds, box);
  EXPECT_TRUE(d.isOk());
  const TriangleBsp bsp(m);
  const WindingFunction w = [&m](const Vec3& p) { return windingNumber(m, p); };
  Shattered s;
  for (const VoronoiCell& c : d->cells) {
    ClipReport r;
    Fragment f = clipToCell(bsp, c.polytope, w, ClipTolerances::forBounds(object), 0.1, r);
    if (f.mesh.triangles.empty()) continue;
    s.volume_sum += r.volume;
    s.fragments.push_back(std::move(f));
    s.reports.push_back(r);
  }
  return s;
}

void expectSound(const Shattered& s, double reference, double rel, const char* what) {
  ASSERT_FALSE(s.fragments.empty()) << what;
  for (std::size_t i = 0; i < s.fragments.size(); ++i) {
    const ClipReport& r = s.reports[i];
    EXPECT_TRUE(r.closed) << what << " fragment " << i << ": " << r.open_edges << " open, " << r.nonmanifold_edges
                          << " non-manifold";
    EXPECT_GT(r.volume, 0) << what;
    EXPECT_EQ(r.degenerate_triangles, 0u) << what;
    // An independent check of the same properties.
    const MeshDiagnostics d = diagnose(s.fragments[i].mesh, {false});
    EXPECT_TRUE(d.closed && d.oriented) << what;
    EXPECT_EQ(d.nonmanifold_edges, 0u) << what;
    EXPECT_NEAR(signedVolume(s.fragments[i].mesh), r.volume, 1e-12 * std::abs(reference)) << what;
    for (const Vec3& p : s.fragments[i].mesh.vertices) EXPECT_TRUE(p.allFinite());
  }
  EXPECT_NEAR(s.volume_sum / reference, 1.0, rel) << what;
}

} // namespace

TEST(Clip, BunnyFragmentsAreClosedAndConserveVolume) {
  const TriangleMesh bunny = test::loadOrFail(test::cgalMesh("bunny00.off"));
  const Aabb box = referencedBounds(bunny);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> seeds;
  for (int i = 0; i < 60; ++i) seeds.push_back(box.min + Vec3(u(rng), u(rng), u(rng)).cwiseProduct(box.extent()));
  const Shattered s = clipAll(bunny, seeds);
  expectSound(s, signedVolume(bunny), 1e-9, "bunny");
  std::size_t caps = 0;
  for (const Fragment& f : s.fragments)
    for (std::size_t t = 0; t < f.cap.size(); ++t) {
      caps += f.cap[t];
      if (f.cap[t]) {
        EXPECT_EQ(f.mesh.source[t], Fragment::kCapSource);
      }
    }
  EXPECT_GT(caps, 0u);
}

TEST(Clip, PlanesThroughVerticesAndSeedsOnVertices) {
  // A box of 8 vertices cut by grid seeds whose bisectors run exactly through its faces' diagonals and
  // corners: seeds at the box's own corners and centre.
  const TriangleMesh box = makeBox(Vec3(2, 2, 2));
  std::vector<Vec3> seeds;
  for (const Vec3& v : box.vertices) seeds.push_back(v);
  seeds.push_back(Vec3::Zero());
  expectSound(clipAll(box, seeds), 8.0, 1e-12, "seeds on vertices");
  // The icosphere has vertices exactly on x = 0 and y = 0: seeds mirrored across those planes.
  const TriangleMesh sphere = makeIcosphere(1.0, 2);
  std::vector<Vec3> mirrored = {Vec3(0.5, 0.3, 0.1), Vec3(-0.5, 0.3, 0.1), Vec3(0.5, -0.3, 0.1), Vec3(-0.5, -0.3, 0.1)};
  expectSound(clipAll(sphere, mirrored), signedVolume(sphere), 1e-12, "planes through vertices");
  // A regular 3x3x3 grid on a box: cell planes coincide with each other at Voronoi vertices.
  std::vector<Vec3> grid;
  for (int i = -1; i <= 1; ++i)
    for (int j = -1; j <= 1; ++j)
      for (int k = -1; k <= 1; ++k) grid.emplace_back(0.6 * i, 0.6 * j, 0.6 * k);
  expectSound(clipAll(box, grid), 8.0, 1e-12, "grid seeds");
  expectSound(clipAll(sphere, grid), signedVolume(sphere), 1e-12, "grid seeds on a sphere");
}

TEST(Clip, MeshSmallerThanOneCellAndManyMoreCellsThanTriangles) {
  const TriangleMesh sphere = makeIcosphere(1.0, 3);
  // Seeds far outside: one cell holds the whole sphere, untouched.
  const Shattered one = clipAll(sphere, {Vec3(0, 0, 0.1), Vec3(50, 0, 0)});
  ASSERT_EQ(one.fragments.size(), 1u);
  EXPECT_EQ(one.fragments[0].mesh.triangleCount(), sphere.triangleCount());
  EXPECT_NEAR(one.volume_sum, signedVolume(sphere), 1e-12);
  // 10,000 cells on a 1,280-triangle sphere.
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3> seeds;
  while (seeds.size() < 10000) {
    const Vec3 p(u(rng), u(rng), u(rng));
    if (p.norm() < 1) seeds.push_back(p);
  }
  expectSound(clipAll(sphere, seeds), signedVolume(sphere), 1e-9, "10,000 pieces");
}

TEST(Clip, FacesAndEdgesOfTheMeshOnCellPlanes) {
  // A box whose top face lies exactly on the bisector z = 0 of two seeds: the face is the cell's own
  // face there, so the cap (probed from inside the cell) stands in for it, and the cell above is empty.
  TriangleMesh below = makeBox(Vec3(2, 2, 2));
  for (Vec3& v : below.vertices) v.z() -= 1;
  const Shattered face = clipAll(below, {Vec3(0, 0, -0.5), Vec3(0, 0, 0.5)});
  ASSERT_EQ(face.fragments.size(), 1u);
  expectSound(face, 8.0, 1e-12, "face on a cell plane");
  // A wedge with an edge on the bisector z = 0 (the +x top corners moved down to z = 0).
  TriangleMesh wedge = makeBox(Vec3(2, 2, 2));
  for (Vec3& v : wedge.vertices)
    if (v.x() > 0 && v.z() > 0) v.z() = 0;
  expectSound(clipAll(wedge, {Vec3(0.5, 0, -0.5), Vec3(0.5, 0, 0.5)}), signedVolume(wedge), 1e-12, "edge on a plane");
}

TEST(Impact, SphereHitsTheNearestFaceEdgeOrCorner) {
  const TriangleMesh box = makeBox(Vec3(2, 2, 2));
  // Head-on on the +x face: contact at x = 1 after travelling 5 - 1 - 0.5.
  auto face = predictSphereImpact(box, Vec3(5, 0.2, 0.1), 0.5, Vec3(-10, 0, 0));
  ASSERT_TRUE(face.isOk());
  EXPECT_NEAR(face->point.x(), 1.0, 1e-12);
  EXPECT_NEAR(face->travel, 3.5, 1e-12);
  EXPECT_NEAR(face->time, 0.35, 1e-12);
  EXPECT_NEAR(face->normal.x(), 1.0, 1e-12);
  EXPECT_NEAR(face->normal_speed, 10.0, 1e-12);
  // Grazing an edge: the sphere's path passes beside the x = 1, y = 1 edge.
  auto edge = predictSphereImpact(box, Vec3(1.3, 1.3, 5), 0.5, Vec3(0, 0, -2));
  ASSERT_TRUE(edge.isOk());
  EXPECT_NEAR(edge->point.x(), 1.0, 1e-12);
  EXPECT_NEAR(edge->point.y(), 1.0, 1e-12);
  // Toward a corner along the diagonal: contact at the corner.
  auto corner = predictSphereImpact(box, Vec3(4, 4, 4), 0.25, Vec3(-1, -1, -1));
  ASSERT_TRUE(corner.isOk());
  EXPECT_NEAR((corner->point - Vec3(1, 1, 1)).norm(), 0.0, 1e-9);
  EXPECT_NEAR(corner->travel, std::sqrt(27.0) - 0.25, 1e-9);
  // A miss and an overlap.
  EXPECT_EQ(predictSphereImpact(box, Vec3(5, 5, 0), 0.5, Vec3(0, 0, 1)).status().code(), ErrorCode::Degenerate);
  auto inside = predictSphereImpact(box, Vec3(0, 0, 0), 0.5, Vec3(1, 0, 0));
  ASSERT_TRUE(inside.isOk());
  EXPECT_TRUE(inside->overlapping);
}

TEST(Impact, DropHitsTheLowestPoint) {
  TriangleMesh box = makeBox(Vec3(2, 2, 2));
  box.vertices[0].z() -= 0.5; // one corner hangs lower
  auto drop = predictDrop(box, Vec3(0, 0, 1), 10.0, 9.81);
  ASSERT_TRUE(drop.isOk());
  EXPECT_EQ(drop->point, box.vertices[0]);
  EXPECT_NEAR(drop->normal_speed, std::sqrt(2 * 9.81 * 10), 1e-12);
  EXPECT_NEAR(drop->normal.z(), -1.0, 1e-15);
  EXPECT_EQ(predictDrop(box, Vec3::Zero(), 1).status().code(), ErrorCode::InvalidArgument);
}

namespace {

// A unit cube whose top face (z = 1) is the given triangles over its four corners 4..7 plus `extra`
// points; the other faces are two triangles each. Every triangle is tagged as a cap of its own face
// (source 0..5), with UVs from the top face's plane.
Fragment cubeWithTop(const std::vector<Vec3>& extra, const std::vector<Triangle>& top) {
  Fragment f;
  TriangleMesh& m = f.mesh;
  for (int z = 0; z < 2; ++z)
    for (Vec3 p : {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 1, 0), Vec3(0, 1, 0)}) m.vertices.push_back(p + Vec3(0, 0, z));
  for (const Vec3& p : extra) m.vertices.push_back(p);
  const std::vector<std::pair<Triangle, std::uint32_t>> sides = {
      {{0, 2, 1}, 0}, {{0, 3, 2}, 0}, {{0, 1, 5}, 1}, {{0, 5, 4}, 1}, {{1, 2, 6}, 2},
      {{1, 6, 5}, 2}, {{2, 3, 7}, 3}, {{2, 7, 6}, 3}, {{3, 0, 4}, 4}, {{3, 4, 7}, 4}};
  for (const auto& [t, s] : sides) m.triangles.push_back(t), m.source.push_back(s);
  for (const Triangle& t : top) m.triangles.push_back(t), m.source.push_back(5);
  f.cap.assign(m.triangleCount(), 1);
  f.uv.assign(m.triangleCount(), {});
  for (std::size_t t = 0; t < m.triangleCount(); ++t)
    if (m.source[t] == 5)
      for (int c = 0; c < 3; ++c)
        f.uv[t][2 * c] = float(m.vertices[m.triangles[t][c]].x()),
                    f.uv[t][2 * c + 1] = float(m.vertices[m.triangles[t][c]].y());
  return f;
}

double height(const Fragment& f) { return Tolerances::forBounds(referencedBounds(f.mesh)).degenerate_height; }

void expectClosedWithoutSlivers(const Fragment& f) {
  const MeshDiagnostics d = diagnose(f.mesh, {false});
  EXPECT_TRUE(d.closed && d.oriented);
  EXPECT_EQ(d.nonmanifold_edges, 0u);
  EXPECT_EQ(d.degenerate_triangles, 0u);
  EXPECT_EQ(f.cap.size(), f.mesh.triangleCount());
  EXPECT_EQ(f.uv.size(), f.mesh.triangleCount());
  EXPECT_NEAR(signedVolume(f.mesh), 1.0, 1e-14);
  // The top face's UVs still follow its plane's map (u, v) = (x, y).
  for (std::size_t t = 0; t < f.mesh.triangleCount(); ++t)
    if (f.mesh.source[t] == 5)
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(f.uv[t][2 * c], f.mesh.vertices[f.mesh.triangles[t][c]].x(), 1e-6);
        EXPECT_NEAR(f.uv[t][2 * c + 1], f.mesh.vertices[f.mesh.triangles[t][c]].y(), 1e-6);
      }
}

} // namespace

TEST(Slivers, ACapAgainstACreaseIsMovedOntoItAndFlippedAway) {
  // Point 8 lies 1e-9 inside the top face from its front edge 4-5: (4, 5, 8) is a cap sliver whose
  // long edge is the cube's edge, so flipping it alone would bend the front face; the point goes onto
  // the edge first, within the top plane, and the volume stays 1.
  Fragment f = cubeWithTop({Vec3(0.5, 1e-9, 1)}, {{4, 5, 8}, {4, 8, 7}, {8, 5, 6}, {8, 6, 7}});
  ASSERT_GT(diagnose(f.mesh, {false}).degenerate_triangles, 0u);
  const SliverReport r = removeSlivers(f, height(f), 1e-12);
  EXPECT_EQ(r.found, 1u);
  EXPECT_EQ(r.left, 0u);
  EXPECT_EQ(r.flipped, 1u);
  expectClosedWithoutSlivers(f);
}

TEST(Slivers, ANeedleIsCollapsedIntoTheEndThatKeepsTheShape) {
  // Point 8 sits 2e-9 from the top corner 6, fanning the top face: two needles. Moving 8 onto 6 keeps
  // the cube; moving 6 onto 8 would not, so 6 stays where it is.
  Fragment f = cubeWithTop({Vec3(1 - 1e-9, 1 - 2e-9, 1)}, {{8, 4, 5}, {8, 5, 6}, {8, 6, 7}, {8, 7, 4}});
  const SliverReport r = removeSlivers(f, height(f), 1e-12);
  EXPECT_EQ(r.found, 2u);
  EXPECT_EQ(r.left, 0u);
  EXPECT_EQ(r.collapsed, 1u);
  EXPECT_EQ(f.mesh.vertexCount(), 8u);
  EXPECT_EQ(f.mesh.triangleCount(), 12u);
  for (const Vec3& p : f.mesh.vertices) EXPECT_TRUE(p == p.array().round().matrix()) << p.transpose();
  expectClosedWithoutSlivers(f);
}

TEST(Slivers, NothingChangesWhereEveryFixWouldMoveTheVolume) {
  Fragment f = cubeWithTop({Vec3(0.5, 1e-9, 1)}, {{4, 5, 8}, {4, 8, 7}, {8, 5, 6}, {8, 6, 7}});
  const TriangleMesh before = f.mesh;
  // A volume budget below zero allows nothing: the sliver is reported and left.
  const SliverReport r = removeSlivers(f, height(f), -1);
  EXPECT_EQ(r.found, 1u);
  EXPECT_EQ(r.left, 1u);
  EXPECT_EQ(r.flipped + r.collapsed, 0u);
  EXPECT_EQ(f.mesh.triangles, before.triangles);
  EXPECT_EQ(f.mesh.vertices, before.vertices);
  // Mismatched tags: refused as a whole, nothing touched.
  f.cap.pop_back();
  EXPECT_EQ(removeSlivers(f, height(f), 1e-12).found, 0u);
  EXPECT_EQ(f.mesh.triangles, before.triangles);
}

TEST(Slivers, AClosedPieceOfSliversAloneIsDropped) {
  // A crumb beside the cube: two nearly collinear triangles back to back, enclosing nothing.
  Fragment f = cubeWithTop({Vec3(2, 0, 0), Vec3(2.5, 1e-9, 0), Vec3(3, 0, 0)}, {{4, 5, 6}, {4, 6, 7}});
  f.mesh.triangles.push_back({8, 9, 10}), f.mesh.triangles.push_back({8, 10, 9});
  f.mesh.source.insert(f.mesh.source.end(), {7, 7});
  f.cap.insert(f.cap.end(), {0, 0});
  f.uv.resize(f.mesh.triangleCount());
  const SliverReport r = removeSlivers(f, height(f), 1e-12);
  EXPECT_EQ(r.found, 2u);
  EXPECT_EQ(r.left, 0u);
  EXPECT_EQ(f.mesh.triangleCount(), 12u);
  EXPECT_EQ(f.mesh.vertexCount(), 8u);
  expectClosedWithoutSlivers(f);
}

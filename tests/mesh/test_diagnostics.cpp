// Diagnostics on constructed defects with known counts, and on real corpus meshes.
#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>

#include "test_support.hpp"

using namespace cleave;
using namespace cleave::mesh;

namespace {

TriangleMesh concat(const TriangleMesh& a, const TriangleMesh& b, const Vec3& shift) {
  TriangleMesh m = a;
  const auto base = static_cast<std::uint32_t>(m.vertices.size());
  for (const Vec3& p : b.vertices) m.vertices.push_back(p + shift);
  for (const Triangle& t : b.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  m.source.resize(m.triangles.size(), 0);
  return m;
}

} // namespace

TEST(Diagnostics, ClosedBox) {
  const MeshDiagnostics d = diagnose(makeBox(Vec3(1, 2, 3)));
  EXPECT_EQ(d.vertices, 8u);
  EXPECT_EQ(d.triangles, 12u);
  EXPECT_EQ(d.components, 1u);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.oriented);
  EXPECT_EQ(d.boundary_edges + d.nonmanifold_edges + d.nonmanifold_vertices + d.degenerate_triangles, 0u);
  EXPECT_FALSE(d.self_intersecting);
  EXPECT_NEAR(d.signed_volume, 6.0, 1e-12);
  EXPECT_NEAR(d.surface_area, 22.0, 1e-12);
}

TEST(Diagnostics, HoleFlipAndDuplicates) {
  TriangleMesh open = makeBox(Vec3(1, 1, 1));
  open.triangles.pop_back();
  open.source.pop_back();
  MeshDiagnostics d = diagnose(open);
  EXPECT_EQ(d.boundary_edges, 3u);
  EXPECT_FALSE(d.closed);

  TriangleMesh flipped = makeBox(Vec3(1, 1, 1));
  std::swap(flipped.triangles[0][1], flipped.triangles[0][2]);
  d = diagnose(flipped);
  EXPECT_EQ(d.inconsistent_edges, 3u);
  EXPECT_TRUE(d.closed);
  EXPECT_FALSE(d.oriented);

  TriangleMesh dup = makeBox(Vec3(1, 1, 1));
  dup.vertices.push_back(dup.vertices[0] + Vec3(1e-9, 0, 0));
  dup.triangles.push_back(dup.triangles[3]);
  dup.source.push_back(3);
  d = diagnose(dup);
  EXPECT_EQ(d.duplicate_vertices, 1u);
  EXPECT_EQ(d.unreferenced_vertices, 1u);
  EXPECT_EQ(d.duplicate_triangles, 1u);
  EXPECT_EQ(d.nonmanifold_edges, 3u); // the doubled triangle's edges now have three triangles
}

TEST(Diagnostics, NonManifoldEdgeAndVertex) {
  const TriangleMesh box = makeBox(Vec3(1, 1, 1));
  // Two cubes sharing one edge: that edge has four triangles; its two end vertices are pinched too.
  TriangleMesh edge = concat(box, box, Vec3(1, 1, 0));
  auto welded = mesh::detail::weldMap(edge.vertices, 1e-9);
  for (Triangle& t : edge.triangles)
    for (std::uint32_t& v : t) v = welded[v];
  MeshDiagnostics d = diagnose(edge);
  EXPECT_EQ(d.nonmanifold_edges, 1u);
  EXPECT_EQ(d.components, 1u);
  EXPECT_FALSE(d.closed);
  // Two cubes sharing one corner: a non-manifold vertex, every edge manifold.
  TriangleMesh corner = concat(box, box, Vec3(1, 1, 1));
  welded = mesh::detail::weldMap(corner.vertices, 1e-9);
  for (Triangle& t : corner.triangles)
    for (std::uint32_t& v : t) v = welded[v];
  d = diagnose(corner);
  EXPECT_EQ(d.nonmanifold_vertices, 1u);
  EXPECT_EQ(d.nonmanifold_edges, 0u);
  EXPECT_TRUE(d.closed);
  EXPECT_FALSE(d.self_intersecting) << "touching at a shared corner is not an intersection";
}

TEST(Diagnostics, SelfIntersectionOfOverlappingComponents) {
  const TriangleMesh sphere = makeIcosphere(1.0, 2);
  MeshDiagnostics d = diagnose(concat(sphere, sphere, Vec3(0.5, 0, 0)));
  EXPECT_TRUE(d.self_intersecting);
  EXPECT_GT(d.self_intersecting_pairs, 10u);
  EXPECT_EQ(d.components, 2u);
  d = diagnose(concat(sphere, sphere, Vec3(2.5, 0, 0)));
  EXPECT_FALSE(d.self_intersecting);
  // A triangle folded back onto its neighbour (coplanar overlap across a shared edge).
  TriangleMesh fold;
  fold.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.6, 0.6, 0}};
  fold.triangles = {{0, 1, 2}, {0, 1, 3}};
  fold.source = {0, 1};
  EXPECT_TRUE(diagnose(fold).self_intersecting);
}

// Issue 28's H2: copies of one triangle (an STL of 30k identical facets took 4.2 GB) are searched once,
// and every copy still gets the pairs of the first: 3,000 copies of a facet pierced by one triangle
// give 3,000 pairs, in either winding, the same as a search of each copy alone.
TEST(Diagnostics, CopiesOfATriangleAreSearchedOnceAndKeepTheirPairs) {
  TriangleMesh pile;
  pile.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.2, 0.2, -1}, {0.3, 0.2, 1}, {0.2, 0.3, 1}};
  constexpr std::uint32_t kCopies = 3000;
  for (std::uint32_t k = 0; k < kCopies; ++k) {
    pile.triangles.push_back(k % 2 ? Triangle{0, 2, 1} : Triangle{0, 1, 2});
    pile.source.push_back(k);
  }
  pile.triangles.push_back({3, 4, 5}); // pierces the facet
  pile.source.push_back(kCopies);
  const auto pairs = selfIntersections(pile, 0.0);
  ASSERT_EQ(pairs.size(), kCopies);
  for (std::uint32_t k = 0; k < kCopies; ++k) EXPECT_EQ(pairs[k], std::make_pair(k, kCopies));
  TriangleMesh one = pile;
  one.triangles = {pile.triangles[1], pile.triangles.back()};
  one.source = {0, 1};
  EXPECT_EQ(selfIntersections(one, 0.0).size(), 1u);
  EXPECT_EQ(diagnose(pile).self_intersecting_pairs, kCopies);
}

TEST(Diagnostics, DegenerateNeedle) {
  TriangleMesh m = makeBox(Vec3(1, 1, 1));
  m.vertices.push_back(0.5 * (m.vertices[0] + m.vertices[1]));
  m.triangles.push_back({0, 1, 8});
  m.source.push_back(12);
  EXPECT_EQ(diagnose(m).degenerate_triangles, 1u);
}

TEST(Diagnostics, SegmentCrossingsHaveTheWindingNumbersDirection) {
  // The triangle lies in z = 0 with its normal along +z: front is z > 0.
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  EXPECT_EQ(segmentCrossing(Vec3(0.2, 0.2, 1), Vec3(0.2, 0.2, -1), a, b, c), Crossing::kFrontToBack);
  EXPECT_EQ(segmentCrossing(Vec3(0.2, 0.2, -1), Vec3(0.2, 0.2, 1), a, b, c), Crossing::kBackToFront);
  // The winding number rises by one front to back, as kFrontToBack says.
  TriangleMesh one;
  one.vertices = {a, b, c};
  one.triangles = {{0, 1, 2}};
  one.source = {0};
  EXPECT_NEAR(windingNumber(one, Vec3(0.2, 0.2, -1e-9)) - windingNumber(one, Vec3(0.2, 0.2, 1e-9)), 1.0, 1e-6);
  EXPECT_EQ(segmentCrossing(Vec3(2, 2, 1), Vec3(2, 2, -1), a, b, c), Crossing::kMisses);          // beside it
  EXPECT_EQ(segmentCrossing(Vec3(0.2, 0.2, 1), Vec3(0.2, 0.2, 0.5), a, b, c), Crossing::kMisses); // short of it
  EXPECT_EQ(segmentCrossing(Vec3(0.5, 0, 1), Vec3(0.5, 0, -1), a, b, c), Crossing::kTouches);     // an edge
  EXPECT_EQ(segmentCrossing(Vec3(0, 0, 1), Vec3(0, 0, -1), a, b, c), Crossing::kTouches);         // a corner
  EXPECT_EQ(segmentCrossing(Vec3(0.2, 0.2, 0), Vec3(0.2, 0.2, 1), a, b, c), Crossing::kTouches);  // an end on it
  EXPECT_EQ(segmentCrossing(Vec3(2, 2, 0), Vec3(2, 2, 1), a, b, c), Crossing::kMisses);           // an end beside it
  EXPECT_EQ(segmentCrossing(Vec3(-1, 0.2, 0), Vec3(1, 0.2, 0), a, b, c), Crossing::kTouches);     // in its plane
}

TEST(Diagnostics, RealMeshes) {
  const MeshDiagnostics bunny = diagnose(test::loadOrFail(test::cgalMesh("bunny00.off")));
  EXPECT_EQ(bunny.triangles, 75408u);
  EXPECT_TRUE(bunny.closed);
  EXPECT_TRUE(bunny.oriented);
  EXPECT_FALSE(bunny.self_intersecting);
  EXPECT_GT(bunny.signed_volume, 0);

  const MeshDiagnostics holes = diagnose(test::loadOrFail(test::cgalMesh("elephant-with-holes.off")));
  EXPECT_FALSE(holes.closed);
  EXPECT_GT(holes.boundary_edges, 0u);

  const MeshDiagnostics head = diagnose(test::loadOrFail(test::cgalMesh("head.off")));
  EXPECT_LT(head.signed_volume, 0) << "head.off is inside out";

  const MeshDiagnostics cubes = diagnose(test::loadOrFail(test::cgalMesh("blobby_3cc.off")));
  EXPECT_EQ(cubes.components, 3u);
}

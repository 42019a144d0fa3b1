// Repair: inverted meshes, flipped patches, split and jittered vertices, needles, cavities.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/mesh/tolerances.hpp>

#include "test_support.hpp"

#include <cmath>

using namespace cleave;
using namespace cleave::mesh;

namespace {

RepairedMesh repairOrFail(const TriangleMesh& m) {
  auto r = repair(m);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return r.isOk() ? std::move(r.value()) : RepairedMesh{};
}

// Every output vertex must lie within the weld distance of some input vertex: the shape is kept.
void expectShapeKept(const TriangleMesh& in, const RepairedMesh& out) {
  const std::vector<Vec3>& a = in.vertices;
  std::size_t far = 0;
  for (const Vec3& p : out.mesh.vertices) {
    double best = std::numeric_limits<double>::infinity();
    for (const Vec3& q : a) best = std::min(best, (p - q).squaredNorm());
    if (std::sqrt(best) > out.report.weld_tolerance) ++far;
  }
  EXPECT_EQ(far, 0u);
  EXPECT_LE(out.report.max_vertex_shift, out.report.weld_tolerance);
}

} // namespace

TEST(Repair, CleanMeshIsUntouched) {
  const TriangleMesh bunny = test::loadOrFail(test::cgalMesh("bunny00.off"));
  const RepairedMesh r = repairOrFail(bunny);
  EXPECT_FALSE(r.report.changed());
  EXPECT_EQ(r.mesh.triangles, bunny.triangles);
  EXPECT_EQ(r.mesh.vertices, bunny.vertices);
}

TEST(Repair, InvertedHeadComesOutWithPositiveVolume) {
  const TriangleMesh head = test::loadOrFail(test::cgalMesh("head.off"));
  const double before = signedVolume(head);
  ASSERT_LT(before, 0);
  const RepairedMesh r = repairOrFail(head);
  EXPECT_EQ(r.report.components_inverted, 1u);
  EXPECT_EQ(r.report.triangles_flipped, head.triangleCount());
  EXPECT_NEAR(signedVolume(r.mesh), -before, 1e-9 * std::abs(before));
  EXPECT_TRUE(diagnose(r.mesh).oriented);
  EXPECT_FALSE(r.report.actions.empty());
}

TEST(Repair, FlippedPatchIsTurnedBack) {
  const TriangleMesh bunny = test::loadOrFail(test::cgalMesh("bunny00.off"));
  TriangleMesh damaged = bunny;
  const auto patch = test::growPatch(bunny, 1234, 0.10);
  for (std::uint32_t t : patch) std::swap(damaged.triangles[t][1], damaged.triangles[t][2]);
  ASSERT_GT(diagnose(damaged).inconsistent_edges, 0u);
  const RepairedMesh r = repairOrFail(damaged);
  EXPECT_EQ(r.report.triangles_flipped, patch.size());
  const MeshDiagnostics d = diagnose(r.mesh);
  EXPECT_TRUE(d.closed);
  EXPECT_TRUE(d.oriented);
  EXPECT_NEAR(d.signed_volume, signedVolume(bunny), 1e-12);
}

TEST(Repair, SoupWithJitteredDuplicatesIsWeldedClosed) {
  // Every triangle gets its own three corners, moved by up to a tenth of the weld distance.
  const TriangleMesh sphere = makeIcosphere(1.0, 3);
  const double jitter = 0.1 * RelativeTolerance::kWeld * referencedBounds(sphere).diagonal();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-jitter / std::sqrt(3.0), jitter / std::sqrt(3.0));
  TriangleMesh soup;
  for (std::size_t t = 0; t < sphere.triangleCount(); ++t) {
    Triangle tri;
    for (int k = 0; k < 3; ++k) {
      tri[k] = static_cast<std::uint32_t>(soup.vertices.size());
      soup.vertices.push_back(sphere.vertices[sphere.triangles[t][k]] + Vec3(u(rng), u(rng), u(rng)));
    }
    soup.triangles.push_back(tri);
    soup.source.push_back(static_cast<std::uint32_t>(t));
  }
  const MeshDiagnostics before = diagnose(soup);
  EXPECT_EQ(before.boundary_edges, 3 * sphere.triangleCount());
  EXPECT_EQ(before.duplicate_vertices, soup.vertexCount() - sphere.vertexCount());
  const RepairedMesh r = repairOrFail(soup);
  EXPECT_EQ(r.report.vertices_welded, soup.vertexCount() - sphere.vertexCount());
  EXPECT_EQ(r.mesh.vertexCount(), sphere.vertexCount());
  EXPECT_TRUE(diagnose(r.mesh).closed);
  EXPECT_NEAR(signedVolume(r.mesh), signedVolume(sphere), 1e-5);
  EXPECT_EQ(r.mesh.source, sphere.source) << "source ids travel with their triangles";
  expectShapeKept(soup, r);
}

TEST(Repair, NeedleIsRemovedAndItsTJunctionSplit) {
  // Split edge (a, b) of the sphere at its midpoint m on one side only and close the gap with the
  // zero-area needle (a, b, m): closed, but with a degenerate triangle and a T-junction.
  const TriangleMesh sphere = makeIcosphere(1.0, 2);
  TriangleMesh m = sphere;
  const Triangle t0 = m.triangles[0];
  const std::uint32_t a = t0[0], b = t0[1], c = t0[2];
  const auto mid = static_cast<std::uint32_t>(m.vertices.size());
  m.vertices.push_back(0.5 * (m.vertices[a] + m.vertices[b]));
  m.triangles[0] = {a, mid, c};
  m.triangles.push_back({mid, b, c});
  m.triangles.push_back({a, b, mid});
  m.source.push_back(0);
  m.source.push_back(999);
  const MeshDiagnostics before = diagnose(m);
  ASSERT_EQ(before.degenerate_triangles, 1u);
  ASSERT_TRUE(before.closed);
  const RepairedMesh r = repairOrFail(m);
  EXPECT_EQ(r.report.degenerate_triangles_dropped, 1u);
  EXPECT_EQ(r.report.tjunction_splits, 1u);
  const MeshDiagnostics after = diagnose(r.mesh);
  EXPECT_TRUE(after.closed);
  EXPECT_TRUE(after.oriented);
  EXPECT_EQ(after.degenerate_triangles, 0u);
  EXPECT_EQ(r.mesh.triangleCount(), sphere.triangleCount() + 2);
  EXPECT_NEAR(signedVolume(r.mesh), signedVolume(sphere), 1e-12);
}

// Two needles along one edge (p, q), each the other's neighbour across it, between the two faces
// that meet there, each split on its own side (at c and at d): a closed tetrahedron with a slit of
// zero area. Dropping both needles opens the slit; its corners lie on its opposite edges, and
// splitting them there closes it again.
TEST(Repair, TwoNeedlesAlongOneEdgeLeaveNoSlit) {
  const double eps = 1e-9;
  TriangleMesh m;
  const std::uint32_t p = 0, q = 1, c = 2, d = 3, r = 4, s = 5;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {1.0 / 3, eps, 0}, {2.0 / 3, -eps, 0}, {0.5, 1, 0.5}, {0.5, -1, 0.5}};
  m.triangles = {{q, p, c}, {p, q, d},                       // the needles, sharing (p, q)
                 {c, p, r}, {q, c, r}, {d, q, s}, {p, d, s}, // the faces along the slit
                 {r, p, s}, {s, q, r}};                      // the rest of the tetrahedron
  m.source = {0, 1, 2, 3, 4, 5, 6, 7};
  const MeshDiagnostics before = diagnose(m);
  ASSERT_TRUE(before.closed);
  ASSERT_EQ(before.degenerate_triangles, 2u);
  RepairOptions o;
  o.weld = false;
  o.orient = false;
  auto r2 = repair(m, o);
  ASSERT_TRUE(r2.isOk()) << r2.status().message();
  EXPECT_EQ(r2->report.degenerate_triangles_dropped, 2u);
  const MeshDiagnostics after = diagnose(r2->mesh);
  EXPECT_TRUE(after.closed) << after.boundary_edges << " boundary edges";
  EXPECT_EQ(after.degenerate_triangles, 0u);
  EXPECT_EQ(r2->mesh.triangleCount(), 8u); // 6 kept, 2 of them split in two
  // The slit's corners move onto the faces across it, at most eps away: the volume moves by no more
  // than eps times the faces' area (about 1).
  EXPECT_NEAR(signedVolume(r2->mesh), signedVolume(m), eps);
}

TEST(Repair, CollapsedAndDuplicateTriangles) {
  TriangleMesh m = makeBox(Vec3(1, 1, 1));
  m.triangles.push_back({0, 0, 1});
  m.triangles.push_back(m.triangles[4]);
  m.triangles.push_back({m.triangles[5][0], m.triangles[5][2], m.triangles[5][1]}); // opposite winding
  m.source.resize(m.triangles.size(), 77);
  const RepairedMesh r = repairOrFail(m);
  EXPECT_EQ(r.report.collapsed_triangles_dropped, 1u);
  EXPECT_EQ(r.report.duplicate_triangles_dropped, 2u);
  const MeshDiagnostics d = diagnose(r.mesh);
  EXPECT_TRUE(d.closed);
  EXPECT_NEAR(d.signed_volume, 1.0, 1e-12);
}

TEST(Repair, CavityStaysInward) {
  // A hollow ball: an outer sphere and an inner one; both written outward, as careless exporters do.
  const TriangleMesh outer = makeIcosphere(2.0, 3), inner = makeIcosphere(1.0, 3);
  TriangleMesh m = outer;
  const auto base = static_cast<std::uint32_t>(m.vertices.size());
  for (const Vec3& p : inner.vertices) m.vertices.push_back(p);
  for (const Triangle& t : inner.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  m.source.resize(m.triangles.size(), 0);
  const RepairedMesh r = repairOrFail(m);
  EXPECT_EQ(r.report.components_nested, 1u);
  EXPECT_NEAR(signedVolume(r.mesh), signedVolume(outer) - signedVolume(inner), 1e-9);
}

TEST(Repair, DegenerateCorpusMeshStaysClosed) {
  const TriangleMesh m = test::loadOrFail(test::cgalMesh("degtri_sliding.off"));
  const MeshDiagnostics before = diagnose(m);
  ASSERT_GT(before.degenerate_triangles, 0u);
  const RepairedMesh r = repairOrFail(m);
  const MeshDiagnostics after = diagnose(r.mesh);
  EXPECT_EQ(after.degenerate_triangles, 0u);
  EXPECT_EQ(after.closed, before.closed);
  EXPECT_NEAR(after.signed_volume, before.signed_volume, 1e-9 * std::max(1.0, std::abs(before.signed_volume)));
}

TEST(Repair, RefusesInvalidInput) {
  TriangleMesh m = makeBox(Vec3(1, 1, 1));
  m.triangles.push_back({0, 1, 99});
  m.source.push_back(0);
  EXPECT_EQ(repair(m).status().code(), ErrorCode::InvalidArgument);
}

TEST(Repair, ShuffledOrientationCorpusMeshes) {
  // CGAL's *-shuffled meshes have randomly flipped triangles. cube-shuffled is an axis-aligned cube, so
  // its repaired volume must equal its bounding box's.
  const TriangleMesh cube = test::loadOrFail(test::cgalMesh("cube-shuffled.off"));
  const RepairedMesh r = repairOrFail(cube);
  const Vec3 extent = referencedBounds(cube).extent();
  EXPECT_TRUE(diagnose(r.mesh).oriented);
  EXPECT_NEAR(signedVolume(r.mesh), extent.prod(), 1e-12 * extent.prod());
  for (const char* name : {"tet-shuffled.off", "blobby-shuffled.off", "oblong-shuffled.off"}) {
    const RepairedMesh s = repairOrFail(test::loadOrFail(test::cgalMesh(name)));
    const MeshDiagnostics d = diagnose(s.mesh);
    EXPECT_TRUE(d.closed && d.oriented) << name;
    EXPECT_GT(d.signed_volume, 0) << name;
    EXPECT_GT(s.report.triangles_flipped, 0u) << name;
  }
  // The corpus also holds the unshuffled originals: the repaired volume must be theirs.
  for (const auto& [shuffled, original, tolerance] : {std::tuple{"blobby-shuffled.off", "blobby.off", 1e-12},
                                                      std::tuple{"oblong-shuffled.off", "oblong.off", 1e-6}}) {
    const double reference = signedVolume(test::loadOrFail(test::cgalMesh(original)));
    const RepairedMesh s = repairOrFail(test::loadOrFail(test::cgalMesh(shuffled)));
    EXPECT_NEAR(signedVolume(s.mesh) / reference, 1.0, tolerance) << shuffled;
  }
}

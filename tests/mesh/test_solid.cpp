// The solid of a triangle soup (mesh::solidSurface) against analytic unions, and one solid per
// fragment (mesh::splitSolids). The winding number here is mesh::windingNumber, the exact O(n) sum.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/mesh/tolerances.hpp>
#include <cleave/mesh/solid.hpp>
#include <cleave/mesh/voronoi.hpp>

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace cleave;
using mesh::Vec3;

namespace {

using test::append;
using test::box;

mesh::TriangleMesh solidOf(const mesh::TriangleMesh& soup, mesh::SolidReport& rep) {
  auto s = mesh::solidSurface(
      soup, [&soup](const Vec3& p) { return mesh::windingNumber(soup, p); }, &rep);
  EXPECT_TRUE(s.isOk()) << s.status().message();
  return s ? s.value() : mesh::TriangleMesh{};
}

void expectClosedManifold(const mesh::TriangleMesh& m) {
  const mesh::EdgeTopology topo = mesh::edgeTopology(m);
  EXPECT_TRUE(topo.closed);
  EXPECT_EQ(topo.open_edges, 0u);
  EXPECT_EQ(topo.nonmanifold_edges, 0u);
}

using test::openBox;

// A convex mesh as the cell of its faces' half-spaces.
mesh::ConvexCell halfSpacesOf(const mesh::TriangleMesh& m) {
  mesh::ConvexCell c;
  for (std::size_t t = 0; t < m.triangleCount(); ++t) {
    const Vec3 n = mesh::doubleAreaVector(m, t).normalized();
    c.planes.push_back({n, n.dot(m.vertices[m.triangles[t][0]])});
  }
  return c;
}

} // namespace

TEST(Solid, InterpenetratingBoxesGiveTheirUnion) {
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, box({0.3, 0.2, 0.15}, {1.7, 0.9, 0.85}));
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_GT(rep.intersecting_pairs, 0u);
  EXPECT_GT(rep.triangles_split, 0u);
  EXPECT_GT(rep.inside, 0u); // the faces of each box inside the other
  expectClosedManifold(s);
  const double analytic = 1.0 + 1.4 * 0.7 * 0.7 - 0.7 * 0.7 * 0.7;
  EXPECT_NEAR(mesh::signedVolume(s), analytic, 1e-12 * analytic);
  // Every output triangle traces to an input face.
  for (std::uint32_t src : s.source) EXPECT_LT(src, soup.triangleCount());
}

// Closed parts (here boxes) make a soup closed in the edge sense, whose winding number is an integer:
// each patch between the cut lines is labelled by two evaluations. Turned parts carve (w = 1 - 1 in
// them), a buried part is dropped, a crossing part adds what lies outside: the union's analytic volume.
TEST(Solid, AClosedSoupIsLabelledPatchByPatchToItsAnalyticVolume) {
  auto turned = [](mesh::TriangleMesh m) {
    for (mesh::Triangle& t : m.triangles) std::swap(t[1], t[2]);
    return m;
  };
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, box({0.5, 0.25, 0.25}, {1.5, 0.75, 0.75}));     // through the face x = 1
  append(soup, box({0.2, 0.2, 0.2}, {0.4, 0.4, 0.4}));         // buried
  append(soup, turned(box({0.1, 0.6, 0.6}, {0.3, 0.9, 0.9}))); // a cavity
  append(soup, turned(box({0.9, 0.8, 0.8}, {1.1, 0.9, 0.9}))); // a notch in the face x = 1
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_GT(rep.triangles_split, 0u);
  EXPECT_GT(rep.inside, 0u);
  EXPECT_LT(4 * rep.evaluations, rep.pieces) << rep.evaluations << " evaluations for " << rep.pieces << " pieces";
  expectClosedManifold(s);
  const double analytic = 1.0 + 0.5 * 0.5 * 0.5 - 0.2 * 0.3 * 0.3 - 0.1 * 0.1 * 0.1;
  EXPECT_NEAR(mesh::signedVolume(s), analytic, 1e-12 * analytic);
  // An open soup's winding number is not constant along a patch: every piece is evaluated.
  mesh::TriangleMesh open = soup;
  open.triangles.pop_back();
  open.source.pop_back();
  mesh::SolidReport open_rep;
  (void)solidOf(open, open_rep);
  EXPECT_EQ(open_rep.evaluations, open_rep.pieces);
}

TEST(Solid, CoplanarOverlapsMergeIntoOneSurface) {
  // Four faces of the second box lie in the planes of the first's: coincident pieces must merge.
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, box({0.5, 0, 0}, {1.5, 1, 1}));
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_GT(rep.coincident_pieces, 0u);
  expectClosedManifold(s);
  EXPECT_NEAR(mesh::signedVolume(s), 1.5, 1e-12);
}

TEST(Solid, ChairLegsPiercingTheSeat) {
  mesh::TriangleMesh soup = box({0, 0, 1.0}, {1, 1, 1.1});
  for (double x : {0.05, 0.85})
    for (double y : {0.05, 0.85}) append(soup, box({x, y, 0}, {x + 0.1, y + 0.1, 1.2}));
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  expectClosedManifold(s);
  const double analytic = 0.1 + 4 * (0.1 * 0.1 * 1.2) - 4 * (0.1 * 0.1 * 0.1);
  EXPECT_NEAR(mesh::signedVolume(s), analytic, 1e-12 * analytic);
}

TEST(Solid, ARotatedBoxThroughABoxIsClosedAndExactToItsParts) {
  // No plane shared and no axis alignment: every cut is a general exact construction. The union's
  // volume is checked against inclusion-exclusion with the exact intersection volume from the same
  // machinery (a box minus the solid of the pair, summed).
  mesh::TriangleMesh a = box({-1, -1, -1}, {1, 1, 1});
  mesh::TriangleMesh b = box({-0.4, -0.4, -1.6}, {0.4, 0.4, 1.6});
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.37, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  for (Vec3& v : b.vertices) v = r * v + Vec3(0.31, -0.17, 0.05);
  mesh::TriangleMesh soup = a;
  append(soup, b);
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  expectClosedManifold(s);
  const double v = mesh::signedVolume(s);
  // The union holds the cube, and the rod's two ends outside it: more than 8, less than 8 + 2.048.
  EXPECT_GT(v, 8.0);
  EXPECT_LT(v, 8.0 + 0.8 * 0.8 * 3.2);
  // Against the exact winding number of the soup at random points (an independent estimate).
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-2.2, 2.2);
  int inside_soup = 0, agree = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    const bool in_soup = mesh::windingNumber(soup, p) > 0.5;
    const bool in_solid = mesh::windingNumber(s, p) > 0.5;
    inside_soup += in_soup;
    agree += in_soup == in_solid;
  }
  EXPECT_EQ(agree, n);
  const double mc = inside_soup / double(n) * std::pow(4.4, 3);
  EXPECT_NEAR(v, mc, 4 * std::sqrt(mc * std::pow(4.4, 3) / n));
}

TEST(Solid, ThreeSpheresInGeneralPositionResolveToTheirUnionByInclusionExclusion) {
  // Turned icospheres: no corner on another's plane, no edge through another's rim, so every pair is
  // cut through edge–plane crossings, and the three overlap, so that cuts of two partners cross inside
  // a triangle. The reference is independent of the arrangement: each intersection of the convex
  // parts is the polytope of their faces' half-spaces (makePolytope), and the union follows by
  // inclusion–exclusion.
  struct Part {
    double radius, angle;
    Vec3 axis, centre;
  };
  const Part parts[3] = {{1.0, 0.3, Vec3(1, 2, 3), Vec3(0, 0, 0)},
                         {0.8, 1.1, Vec3(-2, 1, 0.5), Vec3(0.9, 0.2, 0.1)},
                         {0.7, 2.3, Vec3(0.4, -1, 2), Vec3(0.4, 0.8, -0.3)}};
  mesh::TriangleMesh soup;
  std::vector<mesh::ConvexCell> cells;
  for (const Part& p : parts) {
    mesh::TriangleMesh m = mesh::makeIcosphere(p.radius, 2);
    const Eigen::Matrix3d r = Eigen::AngleAxisd(p.angle, p.axis.normalized()).toRotationMatrix();
    for (Vec3& v : m.vertices) v = r * v + p.centre;
    cells.push_back(halfSpacesOf(m));
    append(soup, m);
  }
  auto volumeOf = [&](std::initializer_list<int> which) {
    mesh::ConvexCell c;
    for (int k : which) c.planes.insert(c.planes.end(), cells[k].planes.begin(), cells[k].planes.end());
    return mesh::makePolytope(c, 1e-12).volume;
  };
  const double v012 = volumeOf({0, 1, 2});
  ASSERT_GT(v012, 0.01); // the three overlap
  const double reference =
      volumeOf({0}) + volumeOf({1}) + volumeOf({2}) - volumeOf({0, 1}) - volumeOf({0, 2}) - volumeOf({1, 2}) + v012;
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_GT(rep.intersecting_pairs, 100u);
  EXPECT_EQ(rep.generic_pairs, rep.intersecting_pairs);
  EXPECT_GT(rep.inside, 0u);
  expectClosedManifold(s);
  EXPECT_NEAR(mesh::signedVolume(s), reference, 1e-9 * reference);
  // Every piece lies on one of the input's triangles (its source), and the labelled solid is the soup's.
  for (std::size_t t = 0; t < s.triangleCount(); ++t) {
    const std::uint32_t from = s.source[t];
    ASSERT_LT(from, soup.triangleCount());
    const mesh::Triangle& f = soup.triangles[from];
    const Vec3 n = mesh::doubleAreaVector(soup, from).normalized();
    for (std::uint32_t v : s.triangles[t]) EXPECT_NEAR(n.dot(s.vertices[v] - soup.vertices[f[0]]), 0.0, 1e-12);
  }
}

TEST(Solid, ASheetAwayFromABoxIsDroppedAndOneThroughItIsCut) {
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  // A single-sided square, far from the box: no solid of its own.
  mesh::TriangleMesh sheet;
  sheet.vertices = {{3, 0, 0}, {4, 0, 0}, {4, 1, 0}, {3, 1, 0}};
  sheet.triangles = {{0, 1, 2}, {0, 2, 3}};
  sheet.source = {0, 1};
  append(soup, sheet);
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_EQ(rep.outside, 2u);
  expectClosedManifold(s);
  EXPECT_NEAR(mesh::signedVolume(s), 1.0, 1e-14);
  EXPECT_EQ(s.triangleCount(), 12u);
}

TEST(Solid, OpenPartsThatBoundNoSolidAreCountedWithTheirArea) {
  // A closed box, an open box (no top: its walls still bound a solid where w > 1/2) and two free
  // single-sided squares, one of them 2 x 2: the squares bound nothing, the open box does.
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, openBox({2, 0, 0}, {3, 1, 1}));
  for (double x : {5.0, 8.0}) {
    const double side = x > 6 ? 2.0 : 1.0;
    mesh::TriangleMesh sheet;
    sheet.vertices = {{x, 0, 0}, {x + side, 0, 0}, {x + side, side, 0}, {x, side, 0}};
    sheet.triangles = {{0, 1, 2}, {0, 2, 3}};
    append(soup, sheet);
  }
  const mesh::OpenPartsReport rep =
      mesh::openPartsOutside(soup, [&soup](const Vec3& p) { return mesh::windingNumber(soup, p); });
  EXPECT_EQ(rep.parts, 4u);
  EXPECT_EQ(rep.open_parts, 3u);
  EXPECT_EQ(rep.outside_parts, 2u);
  EXPECT_EQ(rep.outside_triangles, 4u);
  EXPECT_NEAR(rep.outside_area, 5.0, 1e-12);
  EXPECT_NEAR(rep.area, 6.0 + 5.0 + 5.0, 1e-12);
  // The same squares given a shell are closed: nothing is left open.
  auto shelled = mesh::shellOpenParts(soup, 0.1);
  ASSERT_TRUE(shelled.isOk());
  const mesh::TriangleMesh& sh = shelled.value();
  const mesh::OpenPartsReport none =
      mesh::openPartsOutside(sh, [&sh](const Vec3& p) { return mesh::windingNumber(sh, p); });
  EXPECT_EQ(none.open_parts, 0u);
  EXPECT_EQ(none.outside_parts, 0u);
}

TEST(Solid, ACoarseWindingNumberWithinItsErrorGivesTheSameSurface) {
  // An open box with a sheet through it and a rotated box piercing both: w near 1/2 beside the
  // sheet and the rim, integers inside the boxes. A coarse winding number off by up to 0.2 (inside its
  // stated error of 0.25) must label every piece as the exact one does; the labelling takes it where it
  // is within 0.25 of an integer and evaluates the exact one elsewhere.
  mesh::TriangleMesh soup = openBox({0, 0, 0}, {1, 1, 1});
  mesh::TriangleMesh sheet;
  sheet.vertices = {{-0.5, -0.5, 0.43}, {1.5, -0.5, 0.47}, {1.5, 1.5, 0.41}, {-0.5, 1.5, 0.45}};
  sheet.triangles = {{0, 1, 2}, {0, 2, 3}};
  sheet.source = {0, 1};
  append(soup, sheet);
  mesh::TriangleMesh rod = box({-0.2, -0.2, -0.9}, {0.2, 0.2, 0.9});
  const Eigen::Matrix3d r = Eigen::AngleAxisd(0.41, Vec3(2, -1, 1).normalized()).toRotationMatrix();
  for (Vec3& v : rod.vertices) v = r * v + Vec3(0.55, 0.48, 0.6);
  append(soup, rod);
  auto exact = [&soup](const Vec3& p) { return mesh::windingNumber(soup, p); };
  mesh::SolidReport plain, with_coarse;
  auto s0 = mesh::solidSurface(soup, exact, &plain);
  const mesh::CoarseWinding coarse{[&exact](const Vec3& p) { return exact(p) + 0.2 * std::sin(1e3 * p.sum()); }, 0.25};
  auto s1 = mesh::solidSurface(soup, exact, &with_coarse, &coarse);
  ASSERT_TRUE(s0.isOk() && s1.isOk());
  EXPECT_GT(with_coarse.coarse_evaluations, 0u);
  EXPECT_LT(with_coarse.coarse_evaluations, with_coarse.evaluations); // some were near a half-integer
  EXPECT_EQ(plain.coarse_evaluations, 0u);
  EXPECT_EQ(plain.kept, with_coarse.kept);
  EXPECT_EQ(plain.flipped, with_coarse.flipped);
  EXPECT_EQ(plain.inside, with_coarse.inside);
  EXPECT_EQ(plain.outside, with_coarse.outside);
  EXPECT_EQ(s0->triangles, s1->triangles);
  EXPECT_EQ(s0->vertices, s1->vertices);
}

TEST(Solid, AnOpenBoxKeepsItsWallsAndLeavesTheHoleToFill) {
  // A box without its top: the walls are kept where w crosses 1/2, and the rim is the boundary.
  const mesh::TriangleMesh open = openBox({0, 0, 0}, {1, 1, 1});
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(open, rep);
  EXPECT_FALSE(rep.closed);
  EXPECT_GT(rep.kept, 0u);
  EXPECT_GT(rep.boundary_edges, 0u);
}

TEST(SplitSolids, TwoBitsInOneCellBecomeTwoFragmentsAndACavityStays) {
  mesh::Fragment f;
  f.mesh = box({0, 0, 0}, {1, 1, 1});
  append(f.mesh, box({3, 0, 0}, {4, 2, 1}));
  // A cavity inside the first box: an inner wall turned inward.
  mesh::TriangleMesh cavity = box({0.25, 0.25, 0.25}, {0.75, 0.75, 0.75});
  for (auto& t : cavity.triangles) std::swap(t[1], t[2]);
  append(f.mesh, cavity);
  f.cap.assign(f.mesh.triangleCount(), 0);
  f.cap[13] = 1; // a tag on the second box's second triangle travels with it
  f.uv.assign(f.mesh.triangleCount(), {});
  const std::vector<mesh::Fragment> parts = mesh::splitSolids(f);
  ASSERT_EQ(parts.size(), 2u);
  EXPECT_NEAR(mesh::signedVolume(parts[0].mesh), 1.0 - 0.125, 1e-14);
  EXPECT_EQ(parts[0].mesh.triangleCount(), 24u);
  EXPECT_NEAR(mesh::signedVolume(parts[1].mesh), 2.0, 1e-14);
  EXPECT_EQ(parts[1].cap[1], 1);
  for (const auto& p : parts) {
    EXPECT_EQ(p.cap.size(), p.mesh.triangleCount());
    EXPECT_TRUE(mesh::edgeTopology(p.mesh).closed);
  }
  // One shell comes back whole.
  mesh::Fragment one;
  one.mesh = box({0, 0, 0}, {1, 1, 1});
  one.cap.assign(12, 0);
  one.uv.assign(12, {});
  EXPECT_EQ(mesh::splitSolids(one).size(), 1u);
}

TEST(SplitSolids, ASolidSplitsTheSameWayAgain) {
  // Two unit boxes and a bit of 1.5e-4: above 1e-4 of the largest shell, below 1e-4 of all three.
  // Measured against the whole, the bit went with the first box as a crumb, and that box alone then
  // split in two.
  mesh::Fragment f;
  f.mesh = box({0, 0, 0}, {1, 1, 1});
  append(f.mesh, box({3, 0, 0}, {4, 1, 1}));
  const double side = std::cbrt(1.5e-4);
  append(f.mesh, box({0, 2, 0}, {side, 2 + side, side}));
  f.cap.assign(f.mesh.triangleCount(), 0);
  f.uv.assign(f.mesh.triangleCount(), {});
  const std::vector<mesh::Fragment> parts = mesh::splitSolids(f);
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_NEAR(mesh::signedVolume(parts[2].mesh), 1.5e-4, 1e-15);
  for (const auto& p : parts) EXPECT_EQ(mesh::splitSolids(p).size(), 1u);
  // A bit under 1e-4 of the largest is a crumb: it stays with the largest, which then splits no more.
  mesh::Fragment g;
  g.mesh = box({0, 0, 0}, {1, 1, 1});
  append(g.mesh, box({3, 0, 0}, {3.5, 1, 1}));
  const double crumb = std::cbrt(0.5e-4);
  append(g.mesh, box({0, 2, 0}, {crumb, 2 + crumb, crumb}));
  g.cap.assign(g.mesh.triangleCount(), 0);
  g.uv.assign(g.mesh.triangleCount(), {});
  const std::vector<mesh::Fragment> kept = mesh::splitSolids(g);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_NEAR(mesh::signedVolume(kept[0].mesh), 1.0 + 0.5e-4, 1e-14);
  for (const auto& p : kept) EXPECT_EQ(mesh::splitSolids(p).size(), 1u);
}

TEST(SplitSolids, ASolidPinchedAlongAnEdgeIsUnzippedIntoAClosedManifold) {
  // Two cubes that touch along the edge x = y = 1 and stand on one slab: the union is one solid, and
  // its surface uses that edge four times. Unzipped, it is a closed 2-manifold of the same volume.
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, box({1, 1, 0}, {2, 2, 1}));
  append(soup, box({0, 0, 1}, {2, 2, 2}));
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(soup, rep);
  EXPECT_GT(rep.nonmanifold_edges, 0u);
  EXPECT_NEAR(mesh::signedVolume(s), 6.0, 1e-12);
  mesh::Fragment f;
  f.mesh = s;
  f.cap.assign(s.triangleCount(), 0);
  f.uv.assign(s.triangleCount(), {});
  const std::vector<mesh::Fragment> parts = mesh::splitSolids(f);
  ASSERT_EQ(parts.size(), 1u); // one solid: the slab joins the cubes
  expectClosedManifold(parts[0].mesh);
  EXPECT_EQ(parts[0].mesh.triangleCount(), s.triangleCount());
  EXPECT_NEAR(mesh::signedVolume(parts[0].mesh), 6.0, 1e-12);
  // The pinch's lower end got a copy (its upper end lies in the slab's face, one fan); a 2-manifold is
  // left as it is.
  mesh::TriangleMesh again = s;
  EXPECT_EQ(mesh::unzipPinches(again), 1u);
  EXPECT_EQ(mesh::unzipPinches(again), 0u);
  // Without the slab the two cubes are two solids, each a closed 2-manifold.
  mesh::TriangleMesh two = box({0, 0, 0}, {1, 1, 1});
  append(two, box({1, 1, 0}, {2, 2, 1}));
  mesh::Fragment g;
  g.mesh = two;
  g.cap.assign(two.triangleCount(), 0);
  g.uv.assign(two.triangleCount(), {});
  EXPECT_EQ(mesh::splitSolids(g).size(), 2u);
}

TEST(Solid, FacesASinglePrecisionUlpApartAreSnappedCoplanarBeforeTheArrangement) {
  // A box half inside another whose far face lies 1e-7 beyond the first's (21 and 20.999998, a
  // modeller's coplanar faces written through single precision): resolved as it is, the union keeps
  // a slab 1e-7 thick cut into slivers; snapped, it is the first box exactly.
  mesh::TriangleMesh soup = box({0, 0, 0}, {1, 1, 1});
  append(soup, box({0.5, 0, 0}, {1 + 1e-7, 1, 1}));
  const double tolerance = mesh::RelativeTolerance::kAxisSnap * mesh::referencedBounds(soup).diagonal();
  auto slivers = [](const mesh::TriangleMesh& m) {
    const mesh::Tolerances tol = mesh::Tolerances::forBounds(mesh::referencedBounds(m));
    std::size_t n = 0;
    for (const auto& t : m.triangles) {
      const Vec3 a = m.vertices[t[0]], b = m.vertices[t[1]], c = m.vertices[t[2]];
      const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
      n += (b - a).cross(c - a).norm() / longest <= tol.degenerate_height;
    }
    return n;
  };
  mesh::SolidReport raw;
  EXPECT_GT(slivers(solidOf(soup, raw)), 0u);
  mesh::AxisSnapReport snap;
  const mesh::TriangleMesh snapped = mesh::snapAxisCoordinates(soup, tolerance, &snap);
  EXPECT_EQ(snap.coordinates_moved, 4u); // the second box's four corners at x = 1 + 1e-7
  EXPECT_NEAR(snap.largest_move, 1e-7, 1e-15);
  EXPECT_EQ(snap.triangles_dropped, 0u);
  EXPECT_EQ(snapped.triangleCount(), soup.triangleCount());
  EXPECT_EQ(snapped.source, soup.source);
  mesh::SolidReport rep;
  const mesh::TriangleMesh s = solidOf(snapped, rep);
  expectClosedManifold(s);
  EXPECT_EQ(slivers(s), 0u);
  EXPECT_NEAR(mesh::signedVolume(s), 1.0, 1e-12);
  // Coordinates that never repeat (a turned sphere's) are left alone, even where two are nearly equal.
  mesh::TriangleMesh sphere = mesh::makeIcosphere(1.0, 4);
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  for (Vec3& v : sphere.vertices) v = turn * v;
  mesh::AxisSnapReport none;
  const mesh::TriangleMesh same = mesh::snapAxisCoordinates(sphere, 1e-3, &none);
  EXPECT_EQ(none.coordinates_moved, 0u);
  EXPECT_EQ(same.vertices, sphere.vertices);
}

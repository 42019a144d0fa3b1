// Self-intersection search: CGAL's box intersection for candidate pairs, exact predicates to decide.
// Kept in its own translation unit because CGAL headers compile slowly.
#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>

#include "edges.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/intersections.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <map>

namespace cleave::mesh {

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, std::uint32_t>;

// Triangles t1 = (s0, s1, s2) and t2 = (u0, u1, u2), given by welded vertex ids and positions.
bool trianglesIntersect(const std::array<std::uint32_t, 3>& i1, const std::array<Point, 3>& p1,
                        const std::array<std::uint32_t, 3>& i2, const std::array<Point, 3>& p2) {
  int shared = 0, a1 = -1, a2 = -1;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      if (i1[a] == i2[b]) {
        ++shared;
        a1 = a;
        a2 = b;
      }
  if (shared == 3) return false; // the same triangle twice: a duplicate, reported as such
  if (shared == 2) {
    // Sharing an edge: they overlap only when coplanar with both far corners on the same side.
    int r1 = 0, r2 = 0;
    for (int a = 0; a < 3; ++a) {
      if (i1[a] != i2[0] && i1[a] != i2[1] && i1[a] != i2[2]) r1 = a;
      if (i2[a] != i1[0] && i2[a] != i1[1] && i2[a] != i1[2]) r2 = a;
    }
    const Point &p = p1[(r1 + 1) % 3], &q = p1[(r1 + 2) % 3], &r = p1[r1], &s = p2[r2];
    return CGAL::coplanar(p, q, r, s) && CGAL::coplanar_orientation(p, q, r, s) == CGAL::POSITIVE;
  }
  if (shared == 1) {
    // Sharing a corner: they intersect beyond it exactly when the edge opposite the shared corner of
    // one triangle meets the other triangle.
    const K::Segment_3 e1(p1[(a1 + 1) % 3], p1[(a1 + 2) % 3]), e2(p2[(a2 + 1) % 3], p2[(a2 + 2) % 3]);
    return CGAL::do_intersect(e1, K::Triangle_3(p2[0], p2[1], p2[2])) ||
           CGAL::do_intersect(e2, K::Triangle_3(p1[0], p1[1], p1[2]));
  }
  return CGAL::do_intersect(K::Triangle_3(p1[0], p1[1], p1[2]), K::Triangle_3(p2[0], p2[1], p2[2]));
}

} // namespace

std::vector<std::pair<std::uint32_t, std::uint32_t>> selfIntersections(const TriangleMesh& mesh, double weld) {
  return detail::selfIntersectionPairs(mesh, detail::weldMap(mesh.vertices, weld));
}

std::vector<std::pair<std::uint32_t, std::uint32_t>>
detail::selfIntersectionPairs(const TriangleMesh& mesh, const std::vector<std::uint32_t>& rep) {
  std::vector<std::array<std::uint32_t, 3>> ids(mesh.triangleCount());
  std::vector<std::array<Point, 3>> pts(mesh.triangleCount());
  // Triangles on the same three (welded) corners are one for the search: they never cross each other,
  // and a pile of them (30k copies of one facet) made every pair of boxes overlap, in memory quadratic
  // in the pile. Each copy gets the pairs of the first afterwards.
  std::vector<std::uint32_t> first_of(mesh.triangleCount());
  std::map<std::array<std::uint32_t, 3>, std::uint32_t> seen;
  std::vector<Box> boxes;
  boxes.reserve(mesh.triangleCount());
  for (std::uint32_t t = 0; t < mesh.triangleCount(); ++t) {
    first_of[t] = t;
    for (int k = 0; k < 3; ++k) {
      ids[t][k] = rep[mesh.triangles[t][k]];
      const Vec3& v = mesh.vertices[ids[t][k]];
      pts[t][k] = Point(v.x(), v.y(), v.z());
    }
    if (ids[t][0] == ids[t][1] || ids[t][1] == ids[t][2] || ids[t][0] == ids[t][2]) continue;
    if (CGAL::collinear(pts[t][0], pts[t][1], pts[t][2])) continue; // degenerate: no interior to cross
    std::array<std::uint32_t, 3> key = ids[t];
    std::sort(key.begin(), key.end());
    const auto [it, added] = seen.emplace(key, t);
    if (!added) {
      first_of[t] = it->second;
      continue;
    }
    boxes.emplace_back(pts[t][0].bbox() + pts[t][1].bbox() + pts[t][2].bbox(), t);
  }
  // Candidates are tested in chunks as the box search finds them, so memory holds one chunk and the hits.
  constexpr std::size_t kChunk = std::size_t(1) << 20;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> candidates, out;
  candidates.reserve(std::min(kChunk, 4 * boxes.size() + 16));
  std::vector<char> hit;
  auto test = [&] {
    hit.assign(candidates.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, candidates.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t i = r.begin(); i != r.end(); ++i) {
                          const auto [s, t] = candidates[i];
                          hit[i] = trianglesIntersect(ids[s], pts[s], ids[t], pts[t]) ? 1 : 0;
                        }
                      });
    for (std::size_t i = 0; i < candidates.size(); ++i)
      if (hit[i]) out.push_back(candidates[i]);
    candidates.clear();
  };
  CGAL::box_self_intersection_d(boxes.begin(), boxes.end(), [&](const Box& a, const Box& b) {
    candidates.emplace_back(std::min(a.info(), b.info()), std::max(a.info(), b.info()));
    if (candidates.size() == kChunk) test();
  });
  test();
  {
    // The copies' pairs: every triangle whose first is in a pair pairs with the other's copies too.
    std::map<std::uint32_t, std::vector<std::uint32_t>> copies;
    for (std::uint32_t t = 0; t < mesh.triangleCount(); ++t)
      if (first_of[t] != t) copies[first_of[t]].push_back(t);
    if (!copies.empty() && !out.empty()) {
      auto family = [&](std::uint32_t t) {
        std::vector<std::uint32_t> f{t};
        if (auto it = copies.find(t); it != copies.end()) f.insert(f.end(), it->second.begin(), it->second.end());
        return f;
      };
      const std::size_t found = out.size();
      for (std::size_t i = 0; i < found; ++i) {
        const auto [s, t] = out[i];
        const std::vector<std::uint32_t> fs = family(s), ft = family(t);
        for (std::uint32_t a : fs)
          for (std::uint32_t b : ft)
            if (a != s || b != t) out.emplace_back(std::min(a, b), std::max(a, b));
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

Crossing segmentCrossing(const Vec3& p, const Vec3& q, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Point P(p.x(), p.y(), p.z()), Q(q.x(), q.y(), q.z());
  const Point A(a.x(), a.y(), a.z()), B(b.x(), b.y(), b.z()), C(c.x(), c.y(), c.z());
  // CGAL's orientation(u, v, w, x) is the sign of det[v − u, w − u, x − u]: positive where x lies on
  // the side of the plane u, v, w that (v − u) × (w − u) points to.
  const int sp = CGAL::orientation(A, B, C, P), sq = CGAL::orientation(A, B, C, Q);
  if (sp != 0 && sp == sq) return Crossing::kMisses;
  if (sp == 0 && sq == 0) {
    // In the triangle's plane (or a degenerate triangle): touching unless the segment's line misses
    // the triangle's box, which the caller's candidate search has mostly ruled out; stay on the safe side.
    return Crossing::kTouches;
  }
  // The line through p and q passes the triangle's edges on one side each when it goes through it.
  const int e0 = CGAL::orientation(P, Q, A, B), e1 = CGAL::orientation(P, Q, B, C), e2 = CGAL::orientation(P, Q, C, A);
  const bool plus = e0 > 0 || e1 > 0 || e2 > 0, minus = e0 < 0 || e1 < 0 || e2 < 0;
  if (plus && minus) return Crossing::kMisses;
  if (!plus && !minus) return Crossing::kTouches; // a degenerate triangle on the line
  if (e0 == 0 || e1 == 0 || e2 == 0 || sp == 0 || sq == 0) return Crossing::kTouches;
  return sp > 0 ? Crossing::kFrontToBack : Crossing::kBackToFront;
}

} // namespace cleave::mesh

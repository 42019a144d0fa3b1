// Internal: the undirected edges of a triangle mesh, grouped, with the triangles that use them.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <numeric>
#include <vector>

namespace cleave::mesh::detail {

/// One use of an undirected edge {lo, hi} by a triangle; `forward` when the triangle runs lo -> hi.
struct EdgeUse {
  std::uint32_t lo, hi, triangle;
  bool forward;
};

inline bool isCollapsed(const Triangle& t) { return t[0] == t[1] || t[1] == t[2] || t[0] == t[2]; }

/// All edge uses sorted by (lo, hi, triangle), so the uses of one edge are adjacent. Collapsed
/// triangles (two equal indices) have no edges. Deterministic.
inline std::vector<EdgeUse> sortedEdgeUses(const std::vector<Triangle>& triangles) {
  // A counting sort by lo (stable, so each bucket keeps triangle order), then each bucket, a handful of
  // uses, sorted by hi with an insertion sort (stable too): the order a full (lo, hi, triangle) sort
  // gives, in linear time.
  std::uint32_t vertices = 0;
  for (const Triangle& t : triangles) vertices = std::max({vertices, t[0] + 1, t[1] + 1, t[2] + 1});
  std::vector<std::uint32_t> start(std::size_t(vertices) + 1, 0);
  for (const Triangle& t : triangles) {
    if (isCollapsed(t)) continue;
    for (int k = 0; k < 3; ++k) ++start[std::min(t[k], t[(k + 1) % 3]) + 1];
  }
  for (std::uint32_t v = 0; v < vertices; ++v) start[v + 1] += start[v];
  std::vector<EdgeUse> uses(start[vertices]);
  std::vector<std::uint32_t> next(start.begin(), start.end() - 1);
  for (std::uint32_t t = 0; t < triangles.size(); ++t) {
    if (isCollapsed(triangles[t])) continue;
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = triangles[t][k], b = triangles[t][(k + 1) % 3];
      uses[next[std::min(a, b)]++] = {std::min(a, b), std::max(a, b), t, a < b};
    }
  }
  constexpr std::uint32_t kInsertionSortLimit = 32; // a bigger fan (a hole's fill) takes a merge sort
  for (std::uint32_t v = 0; v < vertices; ++v) {
    if (start[v + 1] - start[v] > kInsertionSortLimit) {
      std::stable_sort(uses.begin() + start[v], uses.begin() + start[v + 1],
                       [](const EdgeUse& x, const EdgeUse& y) { return x.hi < y.hi; });
      continue;
    }
    for (std::uint32_t i = start[v] + 1; i < start[v + 1]; ++i) {
      const EdgeUse u = uses[i];
      std::uint32_t j = i;
      for (; j > start[v] && uses[j - 1].hi > u.hi; --j) uses[j] = uses[j - 1];
      uses[j] = u;
    }
  }
  return uses;
}

/// Calls f(first, last) for each run of uses of the same edge.
template <class F> void forEachEdge(const std::vector<EdgeUse>& uses, F&& f) {
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i + 1;
    while (j < uses.size() && uses[j].lo == uses[i].lo && uses[j].hi == uses[i].hi) ++j;
    f(i, j);
    i = j;
  }
}

/// Union-find with path halving; deterministic (the smaller root wins).
class DisjointSets {
public:
  explicit DisjointSets(std::size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent_[a] = b;
  }

private:
  std::vector<std::uint32_t> parent_;
};

/// The edge-connected parts of a mesh: `of[t]` numbers triangle t's part (0, 1, ... in the order of each
/// part's first triangle) and `open[p]` says whether part p has boundary edges, directed edge uses that
/// do not cancel. `boundary`, when given, receives each such surplus use as (from, to, triangle), once
/// per unit of surplus, in the direction of the surplus. Collapsed triangles are parts of their own.
/// Deterministic.
struct Parts {
  std::vector<std::uint32_t> of;
  std::vector<char> open;
};
inline Parts edgeConnectedParts(const TriangleMesh& mesh, const std::vector<EdgeUse>& uses,
                                std::vector<std::array<std::uint32_t, 3>>* boundary = nullptr) {
  const std::size_t nt = mesh.triangles.size();
  DisjointSets sets(nt);
  std::vector<char> open_root(nt, 0);
  forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    int surplus = 0;
    for (std::size_t k = first; k < last; ++k) {
      surplus += uses[k].forward ? 1 : -1;
      if (k > first) sets.unite(uses[first].triangle, uses[k].triangle);
    }
    if (surplus == 0) return;
    open_root[uses[first].triangle] = 1; // moved to the root below
    if (!boundary) return;
    const EdgeUse& u = uses[first];
    for (int s = 0; s < std::abs(surplus); ++s)
      boundary->push_back(surplus > 0 ? std::array<std::uint32_t, 3>{u.lo, u.hi, u.triangle}
                                      : std::array<std::uint32_t, 3>{u.hi, u.lo, u.triangle});
  });
  Parts parts;
  parts.of.assign(nt, 0);
  std::vector<std::uint32_t> number(nt, UINT32_MAX);
  for (std::uint32_t t = 0; t < nt; ++t) {
    const std::uint32_t r = sets.find(t);
    if (number[r] == UINT32_MAX) {
      number[r] = std::uint32_t(parts.open.size());
      parts.open.push_back(0);
    }
    parts.of[t] = number[r];
  }
  for (std::uint32_t t = 0; t < nt; ++t)
    if (open_root[t]) parts.open[parts.of[t]] = 1;
  return parts;
}

/// Height of triangle t over its longest edge (length units); 0 for a collapsed triangle.
inline double triangleHeight(const std::vector<Vec3>& v, const Triangle& t) {
  if (isCollapsed(t)) return 0;
  const Vec3 &a = v[t[0]], &b = v[t[1]], &c = v[t[2]];
  const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
  if (!(longest > 0)) return 0;
  return (b - a).cross(c - a).norm() / longest;
}

/// selfIntersections() with the weld map already computed (`rep[v]`: the vertex v merges into).
std::vector<std::pair<std::uint32_t, std::uint32_t>> selfIntersectionPairs(const TriangleMesh& mesh,
                                                                           const std::vector<std::uint32_t>& rep);

/// Flags every triangle that has the same three vertices (in either winding) as an earlier one, so the
/// first occurrence in file order is the one kept. Deterministic.
inline std::vector<char> laterDuplicateTriangles(const std::vector<Triangle>& triangles) {
  std::vector<std::pair<std::array<std::uint32_t, 3>, std::uint32_t>> keys(triangles.size());
  for (std::uint32_t t = 0; t < triangles.size(); ++t) {
    keys[t] = {triangles[t], t};
    std::sort(keys[t].first.begin(), keys[t].first.end());
  }
  std::sort(keys.begin(), keys.end());
  std::vector<char> later(triangles.size(), 0);
  for (std::size_t i = 1; i < keys.size(); ++i)
    if (keys[i].first == keys[i - 1].first) later[keys[i].second] = 1;
  return later;
}

/// Six times the signed volume of the tetrahedron (o, a, b, c): positive when (a, b, c) winds
/// counter-clockwise seen from outside, o behind it.
inline double tetraVolume6(const Vec3& o, const Vec3& a, const Vec3& b, const Vec3& c) {
  return (a - o).dot((b - o).cross(c - o));
}

} // namespace cleave::mesh::detail

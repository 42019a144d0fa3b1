#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/tolerances.hpp>

#include "edges.hpp"

#include <cmath>
#include <limits>
#include <numeric>

namespace cleave::mesh {

std::vector<std::uint32_t> detail::weldMap(const std::vector<Vec3>& vertices, double weld) {
  std::vector<std::uint32_t> rep(vertices.size());
  std::iota(rep.begin(), rep.end(), 0u);
  if (vertices.empty()) return rep;
  Aabb box;
  for (const Vec3& p : vertices) box.extend(p);
  // Cells three weld distances wide: a point's weld ball then reaches, along each axis, only its own
  // cell and the neighbour on the side of the cell's centre it lies on, so 8 cells hold every candidate
  // (with a margin of a tenth of a cell against rounding). With a zero weld distance only bit-identical
  // points merge; they share a cell of any size.
  constexpr double kCellWelds = 3;
  const double fallback = box.diagonal() > 0 ? RelativeTolerance::kWeld * box.diagonal() : 1.0;
  const double cell = weld > 0 ? kCellWelds * weld : fallback;
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return static_cast<std::uint64_t>(x) * 0x9E3779B97F4A7C15ull ^
           static_cast<std::uint64_t>(y) * 0xC2B2AE3D27D4EB4Full ^
           static_cast<std::uint64_t>(z) * 0x165667B19E3779F9ull;
  };
  // The representatives so far, by cell key, in an open-addressing table (linear probing, at most half
  // full). The result does not depend on the table's layout: each vertex takes the lowest-numbered
  // representative within the weld distance.
  std::size_t size = 16;
  while (size < 2 * vertices.size()) size *= 2;
  const std::size_t mask = size - 1;
  constexpr std::uint32_t kEmpty = std::numeric_limits<std::uint32_t>::max();
  struct Slot {
    std::uint64_t key;
    std::uint32_t vertex;
  };
  std::vector<Slot> table(size, Slot{0, kEmpty});
  auto home = [mask](std::uint64_t k) {
    return static_cast<std::size_t>((k ^ (k >> 29)) * 0xBF58476D1CE4E5B9ull >> 20) & mask;
  };
  const double weld2 = weld * weld;
  for (std::uint32_t i = 0; i < vertices.size(); ++i) {
    const Eigen::Array3d u = (vertices[i] - box.min).array() / cell;
    const Eigen::Array3d f = u.floor();
    const Eigen::Array<std::int64_t, 3, 1> c = f.cast<std::int64_t>();
    int side[3];
    for (int a = 0; a < 3; ++a) side[a] = u[a] - f[a] < 0.5 ? -1 : 1;
    std::uint32_t best = i;
    for (int n = 0; n < 8; ++n) {
      const std::uint64_t k =
          key(c[0] + (n & 1 ? side[0] : 0), c[1] + (n & 2 ? side[1] : 0), c[2] + (n & 4 ? side[2] : 0));
      for (std::size_t h = home(k); table[h].vertex != kEmpty; h = (h + 1) & mask)
        if (table[h].key == k && table[h].vertex < best &&
            (vertices[table[h].vertex] - vertices[i]).squaredNorm() <= weld2)
          best = table[h].vertex;
    }
    rep[i] = best;
    if (best == i) {
      const std::uint64_t k = key(c[0], c[1], c[2]);
      std::size_t h = home(k);
      while (table[h].vertex != kEmpty) h = (h + 1) & mask;
      table[h] = {k, i};
    }
  }
  return rep;
}

MeshDiagnostics diagnose(const TriangleMesh& mesh, const DiagnoseOptions& options) {
  MeshDiagnostics d;
  d.vertices = mesh.vertexCount();
  d.triangles = mesh.triangleCount();
  d.bounds = referencedBounds(mesh);
  if (mesh.triangles.empty()) {
    d.unreferenced_vertices = d.vertices;
    return d;
  }
  const Tolerances tol = Tolerances::forBounds(d.bounds);
  d.weld_tolerance = tol.weld;

  std::vector<char> referenced(mesh.vertexCount(), 0);
  detail::DisjointSets vertex_sets(mesh.vertexCount());
  for (const Triangle& t : mesh.triangles) {
    for (std::uint32_t v : t) referenced[v] = 1;
    vertex_sets.unite(t[0], t[1]);
    vertex_sets.unite(t[1], t[2]);
  }
  for (std::uint32_t v = 0; v < mesh.vertexCount(); ++v) {
    if (!referenced[v])
      ++d.unreferenced_vertices;
    else if (vertex_sets.find(v) == v)
      ++d.components;
  }

  // Edges: boundary, non-manifold, inconsistent; and corner fans for non-manifold vertices.
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(mesh.triangles);
  detail::DisjointSets corners(mesh.triangleCount() * 3);
  auto cornerOf = [&](std::uint32_t t, std::uint32_t v) {
    const Triangle& tri = mesh.triangles[t];
    return 3 * t + (tri[0] == v ? 0 : tri[1] == v ? 1 : 2);
  };
  detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    const std::size_t n = last - first;
    if (n == 1)
      ++d.boundary_edges;
    else if (n >= 3)
      ++d.nonmanifold_edges;
    else if (uses[first].forward == uses[first + 1].forward)
      ++d.inconsistent_edges;
    for (std::size_t k = first + 1; k < last; ++k) {
      corners.unite(cornerOf(uses[first].triangle, uses[first].lo), cornerOf(uses[k].triangle, uses[k].lo));
      corners.unite(cornerOf(uses[first].triangle, uses[first].hi), cornerOf(uses[k].triangle, uses[k].hi));
    }
  });
  std::vector<std::uint32_t> fan(mesh.vertexCount(), std::numeric_limits<std::uint32_t>::max());
  std::vector<char> pinched(mesh.vertexCount(), 0);
  for (std::uint32_t t = 0; t < mesh.triangleCount(); ++t)
    for (int k = 0; k < 3 && !detail::isCollapsed(mesh.triangles[t]); ++k) {
      const std::uint32_t v = mesh.triangles[t][k];
      const std::uint32_t root = corners.find(3 * t + k);
      if (fan[v] == std::numeric_limits<std::uint32_t>::max())
        fan[v] = root;
      else if (fan[v] != root)
        pinched[v] = 1;
    }
  for (char p : pinched) d.nonmanifold_vertices += p;

  // Degenerate and duplicate triangles.
  for (const Triangle& t : mesh.triangles)
    if (detail::triangleHeight(mesh.vertices, t) <= tol.degenerate_height) ++d.degenerate_triangles;
  for (char later : detail::laterDuplicateTriangles(mesh.triangles)) d.duplicate_triangles += later;

  const std::vector<std::uint32_t> rep = detail::weldMap(mesh.vertices, tol.weld);
  for (std::uint32_t v = 0; v < rep.size(); ++v)
    if (rep[v] != v) ++d.duplicate_vertices;

  if (options.check_self_intersections) {
    d.self_intersection_checked = true;
    d.self_intersecting_pairs = detail::selfIntersectionPairs(mesh, rep).size();
    d.self_intersecting = d.self_intersecting_pairs > 0;
  }
  d.closed = d.boundary_edges == 0 && d.nonmanifold_edges == 0;
  d.oriented = d.inconsistent_edges == 0;
  d.signed_volume = signedVolume(mesh);
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) d.surface_area += 0.5 * doubleAreaVector(mesh, t).norm();
  return d;
}

EdgeTopology edgeTopology(const TriangleMesh& mesh) {
  // Directed edges a -> b grouped by a (a counting sort), each group sorted by b: a repeated edge is
  // two equal neighbours in its group, and the reverse b -> a is a binary search in b's group.
  std::uint32_t n = 0;
  for (const Triangle& t : mesh.triangles) n = std::max({n, t[0] + 1, t[1] + 1, t[2] + 1});
  std::vector<std::uint32_t> start(std::size_t(n) + 1, 0);
  for (const Triangle& t : mesh.triangles)
    for (std::uint32_t v : t) ++start[v + 1];
  for (std::uint32_t v = 0; v < n; ++v) start[v + 1] += start[v];
  std::vector<std::uint32_t> to(start[n]), next(start.begin(), start.end() - 1);
  for (const Triangle& t : mesh.triangles)
    for (int c = 0; c < 3; ++c) to[next[t[c]]++] = t[(c + 1) % 3];
  for (std::uint32_t v = 0; v < n; ++v) std::sort(to.begin() + start[v], to.begin() + start[v + 1]);
  EdgeTopology e;
  for (std::uint32_t a = 0; a < n; ++a)
    for (std::uint32_t i = start[a]; i < start[a + 1]; ++i) {
      const std::uint32_t b = to[i];
      if (i + 1 < start[a + 1] && to[i + 1] == b) ++e.nonmanifold_edges;
      if (!std::binary_search(to.begin() + start[b], to.begin() + start[b + 1], a)) ++e.open_edges;
    }
  e.closed = !mesh.triangles.empty() && e.open_edges == 0 && e.nonmanifold_edges == 0;
  return e;
}

std::vector<detail::ChainEdge> detail::boundaryChain(const TriangleMesh& mesh) {
  // Net directed uses per undirected edge: +1 for a→b with a < b, -1 for b→a.
  std::vector<std::pair<std::uint64_t, int>> uses;
  uses.reserve(3 * mesh.triangleCount());
  for (const Triangle& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = t[k], b = t[(k + 1) % 3];
      if (a != b) uses.emplace_back((std::uint64_t(std::min(a, b)) << 32) | std::max(a, b), a < b ? 1 : -1);
    }
  std::sort(uses.begin(), uses.end());
  std::vector<ChainEdge> chain;
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i;
    int net = 0;
    for (; j < uses.size() && uses[j].first == uses[i].first; ++j) net += uses[j].second;
    const std::uint32_t lo = std::uint32_t(uses[i].first >> 32), hi = std::uint32_t(uses[i].first & 0xffffffffu);
    if (net != 0) chain.push_back({net > 0 ? lo : hi, net > 0 ? hi : lo, std::uint32_t(std::abs(net))});
    i = j;
  }
  return chain;
}

} // namespace cleave::mesh

#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/mesh/tolerances.hpp>

#include <cleave/mesh/solid_angle.hpp>

#include "edges.hpp"

#include <cmath>
#include <array>
#include <span>
#include <unordered_map>
#include <functional>
#include <numbers>

namespace cleave::mesh {

namespace {

std::string count(std::size_t n, const char* what) { return std::to_string(n) + " " + what; }

// Drops triangles whose flag is set, keeping the order (and source ids) of the rest.
void dropTriangles(TriangleMesh& m, const std::vector<char>& drop) {
  std::size_t w = 0;
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    if (!drop[t]) {
      m.triangles[w] = m.triangles[t];
      m.source[w++] = m.source[t];
    }
  m.triangles.resize(w);
  m.source.resize(w);
}

// The undirected edges used once, each with its one triangle and direction, sorted by (lo, hi).
std::vector<detail::EdgeUse> singleUses(const TriangleMesh& m) {
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m.triangles);
  std::vector<detail::EdgeUse> single;
  for (std::size_t i = 0; i < uses.size();) {
    std::size_t j = i;
    while (j < uses.size() && uses[j].lo == uses[i].lo && uses[j].hi == uses[i].hi) ++j;
    if (j == i + 1) single.push_back(uses[i]);
    i = j;
  }
  return single;
}

// Zips the slits that dropping needles left: the triangle of every edge used once that was not so
// before (`before`: sorted (lo, hi) pairs) is split at the corner of such an edge that lies on it
// within `reach` (length units) nearest its start, pass after pass, until the slit's two sides meet
// edge for edge. A split that would make a triangle no higher than `degenerate` is not made. Returns
// the splits made.
std::size_t zipSlits(TriangleMesh& m, const std::vector<std::pair<std::uint32_t, std::uint32_t>>& before, double reach,
                     double degenerate) {
  constexpr int kMaxPasses = 32; // a pass splits each open edge once: a slit zips in as many as its corners
  // Each pass compares every new open edge with every corner: past this many edges (a mesh that is
  // mostly needles, not a few slits) the zip is not tried, so hostile input stays linear.
  constexpr std::size_t kMaxSlitEdges = 4096;
  std::size_t splits = 0;
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    std::vector<detail::EdgeUse> open;
    for (const detail::EdgeUse& u : singleUses(m))
      if (!std::binary_search(before.begin(), before.end(), std::make_pair(u.lo, u.hi))) open.push_back(u);
    if (open.empty() || open.size() > kMaxSlitEdges) break;
    std::vector<std::uint32_t> corners;
    for (const detail::EdgeUse& u : open) corners.push_back(u.lo), corners.push_back(u.hi);
    std::sort(corners.begin(), corners.end());
    corners.erase(std::unique(corners.begin(), corners.end()), corners.end());
    std::vector<char> touched(m.triangles.size(), 0);
    std::size_t pass_splits = 0;
    for (const detail::EdgeUse& u : open) {
      if (touched[u.triangle]) continue;
      const std::uint32_t a = u.forward ? u.lo : u.hi, b = u.forward ? u.hi : u.lo;
      const Vec3 pa = m.vertices[a], ab = m.vertices[b] - pa;
      const double len2 = ab.squaredNorm();
      if (!(len2 > 0)) continue;
      const Triangle t = m.triangles[u.triangle];
      int i = 0;
      while (!(t[i] == a && t[(i + 1) % 3] == b)) ++i;
      const std::uint32_t x = t[(i + 2) % 3];
      std::uint32_t best = a;
      double best_s = 2;
      for (std::uint32_t w : corners) {
        if (w == a || w == b || w == x) continue;
        const Vec3 aw = m.vertices[w] - pa;
        const double s = aw.dot(ab) / len2;
        if (!(s > 0 && s < 1) || s >= best_s || (aw - s * ab).norm() > reach) continue;
        if (detail::triangleHeight(m.vertices, {a, w, x}) <= degenerate ||
            detail::triangleHeight(m.vertices, {w, b, x}) <= degenerate)
          continue;
        best = w, best_s = s;
      }
      if (best == a) continue;
      // (a, b, x), with a → b its open edge, becomes (a, w, x) and (w, b, x): the same winding.
      m.triangles[u.triangle] = {a, best, x};
      m.triangles.push_back({best, b, x});
      m.source.push_back(m.source[u.triangle]);
      touched[u.triangle] = 1;
      ++pass_splits;
    }
    splits += pass_splits;
    if (pass_splits == 0) break;
  }
  return splits;
}

// Removes degenerate triangles (height over the longest edge at most `tol`). A needle whose middle
// corner c lies on the long edge (a, b) leaves a T-junction; the neighbours across (a, b) are split at c
// so the surface stays closed. Returns {dropped, splits}.
std::pair<std::size_t, std::size_t> removeDegenerate(TriangleMesh& m, double tol, double slit_reach) {
  std::size_t dropped = 0, splits = 0;
  if (std::none_of(m.triangles.begin(), m.triangles.end(),
                   [&](const Triangle& t) { return detail::triangleHeight(m.vertices, t) <= tol; }))
    return {0, 0};
  // The edges open before: only the slits the drops open are zipped afterwards.
  std::vector<std::pair<std::uint32_t, std::uint32_t>> open_before;
  for (const detail::EdgeUse& u : singleUses(m)) open_before.emplace_back(u.lo, u.hi);
  constexpr int kMaxPasses = 16; // each pass resolves every needle whose neighbours it did not touch
  for (int pass = 0; pass < kMaxPasses; ++pass) {
    std::vector<char> degenerate(m.triangles.size(), 0);
    bool any = false;
    for (std::size_t t = 0; t < m.triangles.size(); ++t)
      if (detail::triangleHeight(m.vertices, m.triangles[t]) <= tol) degenerate[t] = any = 1;
    if (!any) break;
    const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m.triangles);
    auto usesOf = [&](std::uint32_t a, std::uint32_t b) {
      const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);
      auto it = std::lower_bound(uses.begin(), uses.end(), std::make_pair(lo, hi),
                                 [](const detail::EdgeUse& u, const std::pair<std::uint32_t, std::uint32_t>& k) {
                                   return u.lo != k.first ? u.lo < k.first : u.hi < k.second;
                                 });
      auto end = it;
      while (end != uses.end() && end->lo == lo && end->hi == hi) ++end;
      return std::make_pair(it, end);
    };
    std::vector<char> touched(m.triangles.size(), 0), drop(m.triangles.size(), 0);
    const std::size_t original = m.triangles.size();
    bool deferred = false;
    for (std::size_t t = 0; t < original; ++t) {
      if (!degenerate[t]) continue;
      const Triangle tri = m.triangles[t];
      if (detail::isCollapsed(tri)) {
        drop[t] = 1;
        continue;
      }
      // The longest edge (a, b) and the corner c opposite it.
      int k = 0;
      double longest = -1;
      for (int e = 0; e < 3; ++e) {
        const double len = (m.vertices[tri[(e + 1) % 3]] - m.vertices[tri[e]]).squaredNorm();
        if (len > longest) longest = len, k = e;
      }
      const std::uint32_t a = tri[k], b = tri[(k + 1) % 3], c = tri[(k + 2) % 3];
      auto [first, last] = usesOf(a, b);
      bool blocked = false;
      for (auto u = first; u != last; ++u)
        if (u->triangle != t && (touched[u->triangle] || drop[u->triangle])) blocked = true;
      if (blocked || touched[t]) {
        deferred = true; // a neighbour changed in this pass: resolve this needle in the next one
        continue;
      }
      for (auto u = first; u != last; ++u) {
        const std::uint32_t n = u->triangle;
        if (n == t || degenerate[n]) continue;
        // Split neighbour n = (x, y, d), which contains the edge {a, b}, at c, keeping its winding.
        Triangle nt = m.triangles[n];
        int i = 0;
        while (!((nt[i] == a && nt[(i + 1) % 3] == b) || (nt[i] == b && nt[(i + 1) % 3] == a))) ++i;
        const std::uint32_t x = nt[i], y = nt[(i + 1) % 3], d = nt[(i + 2) % 3];
        m.triangles[n] = {x, c, d};
        m.triangles.push_back({c, y, d});
        m.source.push_back(m.source[n]);
        touched[n] = 1;
        touched.push_back(1);
        drop.push_back(0);
        ++splits;
      }
      drop[t] = 1;
      touched[t] = 1;
    }
    for (char x : drop) dropped += x;
    dropTriangles(m, drop);
    if (!deferred) break;
  }
  // Whatever is still degenerate after the passes (cycles of needles) is dropped without a split.
  std::vector<char> drop(m.triangles.size(), 0);
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    if (detail::triangleHeight(m.vertices, m.triangles[t]) <= tol) drop[t] = 1, ++dropped;
  dropTriangles(m, drop);
  splits += zipSlits(m, open_before, slit_reach, tol);
  return {dropped, splits};
}

std::size_t removeDuplicateTriangles(TriangleMesh& m) {
  const std::vector<char> drop = detail::laterDuplicateTriangles(m.triangles);
  dropTriangles(m, drop);
  return static_cast<std::size_t>(std::count(drop.begin(), drop.end(), 1));
}

struct Orientation {
  std::size_t patches = 0, flipped = 0, inverted = 0, nested = 0, conflicts = 0;
};

// Orients each patch (triangles connected through edges with exactly two triangles) consistently, then
// turns each patch outward: closed patches by their enclosed volume and nesting depth, open ones by
// their signed volume about their own box centre.
Orientation orient(TriangleMesh& m) {
  Orientation out;
  const std::size_t nt = m.triangles.size();
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m.triangles);
  // Adjacency through manifold edges: neighbour and whether both run the edge the same way. A triangle
  // has three edges, so at most three such neighbours.
  struct Neighbour {
    std::uint32_t triangle;
    bool same;
  };
  std::vector<std::array<Neighbour, 3>> adj(nt);
  std::vector<std::uint8_t> degree(nt, 0);
  std::vector<char> closed_edge_ok(nt, 1); // false once a triangle has a boundary or non-manifold edge
  detail::forEachEdge(uses, [&](std::size_t f, std::size_t l) {
    if (l - f == 2) {
      const bool same = uses[f].forward == uses[f + 1].forward;
      const std::uint32_t a = uses[f].triangle, b = uses[f + 1].triangle;
      adj[a][degree[a]++] = {b, same};
      adj[b][degree[b]++] = {a, same};
    } else {
      for (std::size_t k = f; k < l; ++k) closed_edge_ok[uses[k].triangle] = 0;
    }
  });
  constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::vector<std::uint32_t> patch(nt, kNone);
  std::vector<char> flip(nt, 0);
  // Breadth-first over each patch in turn; `order` is the queue, and afterwards holds each patch's
  // triangles contiguously, patch p's from first[p] to first[p + 1].
  std::vector<std::uint32_t> order;
  order.reserve(nt);
  std::vector<std::size_t> first;
  std::vector<char> patch_closed;
  for (std::uint32_t seed = 0; seed < nt; ++seed) {
    if (patch[seed] != kNone || detail::isCollapsed(m.triangles[seed])) continue;
    const std::uint32_t id = static_cast<std::uint32_t>(first.size());
    first.push_back(order.size());
    patch_closed.push_back(1);
    patch[seed] = id;
    order.push_back(seed);
    for (std::size_t head = first.back(); head < order.size(); ++head) {
      const std::uint32_t t = order[head];
      if (!closed_edge_ok[t]) patch_closed[id] = 0;
      for (std::uint8_t k = 0; k < degree[t]; ++k) {
        const auto [n, same] = adj[t][k];
        const char want = flip[t] ^ (same ? 1 : 0);
        if (patch[n] == kNone) {
          patch[n] = id;
          flip[n] = want;
          order.push_back(n);
        } else if (patch[n] == id && flip[n] != want && t < n) {
          ++out.conflicts; // non-orientable (a Möbius-like patch): this edge stays inconsistent
        }
      }
    }
  }
  first.push_back(order.size());
  const std::span<const std::uint32_t> all(order);
  std::vector<std::span<const std::uint32_t>> members;
  for (std::size_t p = 0; p + 1 < first.size(); ++p) members.push_back(all.subspan(first[p], first[p + 1] - first[p]));
  out.patches = members.size();
  // Apply the relative orientation, then measure each patch.
  for (std::uint32_t t = 0; t < nt; ++t)
    if (flip[t]) std::swap(m.triangles[t][1], m.triangles[t][2]);
  std::vector<double> volume(members.size(), 0);
  std::vector<Aabb> box(members.size());
  for (std::size_t p = 0; p < members.size(); ++p) {
    for (std::uint32_t t : members[p])
      for (std::uint32_t v : m.triangles[t]) box[p].extend(m.vertices[v]);
    const Vec3 o = box[p].center();
    for (std::uint32_t t : members[p]) {
      const Triangle& tri = m.triangles[t];
      volume[p] += detail::tetraVolume6(o, m.vertices[tri[0]], m.vertices[tri[1]], m.vertices[tri[2]]) / 6.0;
    }
  }
  // Nesting depth of closed patches: how many other closed patches contain this one. Containment needs
  // a box inside the other's box, no shared vertex, and sample corners with |winding number| > 1/2.
  detail::DisjointSets linked(m.vertices.size());
  for (const Triangle& t : m.triangles) linked.unite(t[0], t[1]), linked.unite(t[1], t[2]);
  std::vector<int> depth(members.size(), 0);
  constexpr std::size_t kNestingSamples = 5; // corners tested per patch pair
  for (std::size_t a = 0; a < members.size(); ++a) {
    if (!patch_closed[a]) continue;
    for (std::size_t b = 0; b < members.size(); ++b) {
      if (a == b || !patch_closed[b]) continue;
      if ((box[a].min.array() < box[b].min.array()).any() || (box[a].max.array() > box[b].max.array()).any()) continue;
      if (linked.find(m.triangles[members[a][0]][0]) == linked.find(m.triangles[members[b][0]][0])) continue;
      bool inside = true;
      for (std::size_t s = 0; s < kNestingSamples && inside; ++s) {
        const Vec3& q = m.vertices[m.triangles[members[a][s * members[a].size() / kNestingSamples]][0]];
        double omega = 0;
        for (std::uint32_t t : members[b]) {
          const Triangle& tri = m.triangles[t];
          omega += solidAngle(m.vertices[tri[0]] - q, m.vertices[tri[1]] - q, m.vertices[tri[2]] - q);
        }
        inside = std::abs(omega) > 2.0 * std::numbers::pi; // |winding number| > 1/2
      }
      if (inside) ++depth[a];
    }
  }
  for (std::size_t p = 0; p < members.size(); ++p) {
    const bool want_positive = depth[p] % 2 == 0;
    if (depth[p] > 0) ++out.nested;
    if ((volume[p] > 0) == want_positive || volume[p] == 0) continue;
    ++out.inverted;
    for (std::uint32_t t : members[p]) {
      std::swap(m.triangles[t][1], m.triangles[t][2]);
      flip[t] ^= 1;
    }
  }
  for (char f : flip) out.flipped += f;
  return out;
}

} // namespace

Result<RepairedMesh> repair(const TriangleMesh& input, const RepairOptions& options) {
  if (!isStructurallyValid(input))
    return {ErrorCode::InvalidArgument,
            "repair: the mesh has out-of-range indices, non-finite coordinates or missing source ids"};
  RepairedMesh out;
  TriangleMesh& m = out.mesh;
  m = input;
  RepairReport& r = out.report;
  const Aabb bounds = referencedBounds(m);
  Tolerances tol = Tolerances::forBounds(bounds);
  if (options.weld_relative >= 0) tol.weld = tol.degenerate_height = options.weld_relative * bounds.diagonal();
  r.weld_tolerance = tol.weld;

  if (options.weld) {
    const std::vector<std::uint32_t> rep = detail::weldMap(m.vertices, tol.weld);
    for (std::uint32_t v = 0; v < rep.size(); ++v)
      if (rep[v] != v) {
        ++r.vertices_welded;
        r.max_vertex_shift = std::max(r.max_vertex_shift, (m.vertices[v] - m.vertices[rep[v]]).norm());
      }
    for (Triangle& t : m.triangles)
      for (std::uint32_t& v : t) v = rep[v];
    std::vector<char> drop(m.triangles.size(), 0);
    for (std::size_t t = 0; t < m.triangles.size(); ++t)
      if (detail::isCollapsed(m.triangles[t])) drop[t] = 1, ++r.collapsed_triangles_dropped;
    dropTriangles(m, drop);
    if (r.vertices_welded)
      r.actions.push_back("welded " + count(r.vertices_welded, "vertices") + " within " + std::to_string(tol.weld) +
                          " (largest move " + std::to_string(r.max_vertex_shift) + ")");
    if (r.collapsed_triangles_dropped)
      r.actions.push_back("dropped " + count(r.collapsed_triangles_dropped, "triangles") + " collapsed by the weld");
  }
  if (options.drop_degenerate) {
    const double slit_reach =
        RelativeTolerance::kSlitReach / RelativeTolerance::kDegenerateHeight * tol.degenerate_height;
    auto [dropped, splits] = removeDegenerate(m, tol.degenerate_height, slit_reach);
    r.degenerate_triangles_dropped = dropped;
    r.tjunction_splits = splits;
    if (dropped)
      r.actions.push_back(
          "dropped " + count(dropped, "degenerate triangles") +
          (splits ? ", splitting " + count(splits, "neighbours") + " at the T-junctions they left" : std::string()));
  }
  if (options.drop_duplicates) {
    r.duplicate_triangles_dropped = removeDuplicateTriangles(m);
    if (r.duplicate_triangles_dropped)
      r.actions.push_back("dropped " + count(r.duplicate_triangles_dropped, "duplicate triangles"));
  }
  if (options.orient) {
    const Orientation o = orient(m);
    r.components = o.patches;
    r.triangles_flipped = o.flipped;
    r.components_inverted = o.inverted;
    r.components_nested = o.nested;
    r.orientation_conflicts = o.conflicts;
    if (o.flipped)
      r.actions.push_back("flipped " + count(o.flipped, "triangles") + " to orient " + count(o.patches, "patches") +
                          " consistently and outward (" + count(o.inverted, "patches") + " were inside out)");
    if (o.nested)
      r.actions.push_back("kept " + count(o.nested, "closed patches") + " facing inward: they bound cavities");
    if (o.conflicts)
      r.actions.push_back("left " + count(o.conflicts, "edges") + " inconsistent: their patch is not orientable");
  }
  if (options.drop_unreferenced) {
    // Compact the vertex array, keeping the surviving vertices in their original order.
    std::vector<char> used(m.vertices.size(), 0);
    for (const Triangle& t : m.triangles)
      for (std::uint32_t v : t) used[v] = 1;
    std::size_t kept = 0;
    for (char u : used) kept += u;
    if (kept < m.vertices.size()) {
      std::vector<std::uint32_t> remap(m.vertices.size(), 0);
      std::vector<Vec3> vertices;
      vertices.reserve(kept);
      for (std::uint32_t v = 0; v < m.vertices.size(); ++v)
        if (used[v]) remap[v] = static_cast<std::uint32_t>(vertices.size()), vertices.push_back(m.vertices[v]);
      for (Triangle& t : m.triangles)
        for (std::uint32_t& v : t) v = remap[v];
      // Welded-away vertices were already reported as welded.
      r.unreferenced_vertices_dropped = m.vertices.size() - kept - r.vertices_welded;
      m.vertices = std::move(vertices);
    }
    if (r.unreferenced_vertices_dropped)
      r.actions.push_back("dropped " + count(r.unreferenced_vertices_dropped, "unreferenced vertices"));
  }
  return out;
}

} // namespace cleave::mesh

namespace cleave::mesh {

TriangleMesh fillHoles(const TriangleMesh& mesh, HoleFillReport* report) {
  HoleFillReport r;
  TriangleMesh out = mesh;
  // The hole runs against the boundary: for a surplus of a→b, the filling needs b→a.
  std::vector<std::pair<std::uint32_t, std::uint32_t>> hole_edges;
  for (const detail::ChainEdge& e : detail::boundaryChain(mesh))
    for (std::uint32_t n = 0; n < e.surplus; ++n) hole_edges.emplace_back(e.to, e.from);
  std::sort(hole_edges.begin(), hole_edges.end());
  std::vector<char> used(hole_edges.size(), 0);
  auto next_from = [&](std::uint32_t v) -> std::ptrdiff_t {
    auto it = std::lower_bound(hole_edges.begin(), hole_edges.end(), std::make_pair(v, std::uint32_t(0)));
    for (; it != hole_edges.end() && it->first == v; ++it)
      if (!used[std::size_t(it - hole_edges.begin())]) return it - hole_edges.begin();
    return -1;
  };
  for (std::size_t s = 0; s < hole_edges.size(); ++s) {
    if (used[s]) continue;
    std::vector<std::uint32_t> loop;
    std::ptrdiff_t e = std::ptrdiff_t(s);
    const std::uint32_t start = hole_edges[s].first;
    while (e >= 0) {
      used[std::size_t(e)] = 1;
      loop.push_back(hole_edges[std::size_t(e)].first);
      const std::uint32_t to = hole_edges[std::size_t(e)].second;
      if (to == start) break;
      e = next_from(to);
    }
    if (e < 0 || loop.size() < 3) continue; // an open chain (cannot happen for a net boundary) or a sliver
    ++r.holes;
    auto add = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
      out.triangles.push_back({a, b, c});
      out.source.push_back(kHoleFillSource);
      ++r.triangles_added;
      r.area_added += 0.5 * (out.vertices[b] - out.vertices[a]).cross(out.vertices[c] - out.vertices[a]).norm();
    };
    if (loop.size() == 3) {
      add(loop[0], loop[1], loop[2]);
      continue;
    }
    Vec3 c = Vec3::Zero();
    for (std::uint32_t v : loop) c += mesh.vertices[v];
    c /= double(loop.size());
    const std::uint32_t centre = std::uint32_t(out.vertices.size());
    out.vertices.push_back(c);
    ++r.vertices_added;
    for (std::size_t i = 0; i < loop.size(); ++i) add(loop[i], loop[(i + 1) % loop.size()], centre);
  }
  if (report) *report = r;
  return out;
}

} // namespace cleave::mesh

namespace cleave::mesh {

// A run of nearly equal coordinates is snapped only where at least this many vertices hold its most
// common value: an axis-aligned face (a triangle's three corners at least). Scanned and organic
// surfaces, whose coordinates rarely repeat, stay as they are.
constexpr std::size_t kMinPlaneVertices = 3;

TriangleMesh snapAxisCoordinates(const TriangleMesh& mesh, double tolerance, AxisSnapReport* report) {
  AxisSnapReport r;
  const std::size_t nv = mesh.vertexCount();
  std::vector<Vec3> snapped = mesh.vertices;
  std::vector<std::uint32_t> order(nv);
  for (int axis = 0; axis < 3; ++axis) {
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(),
                     [&](std::uint32_t a, std::uint32_t b) { return mesh.vertices[a][axis] < mesh.vertices[b][axis]; });
    for (std::size_t first = 0; first < nv;) {
      const double start = mesh.vertices[order[first]][axis];
      std::size_t last = first + 1;
      while (last < nv && mesh.vertices[order[last]][axis] - start <= tolerance) ++last;
      if (mesh.vertices[order[last - 1]][axis] != start) {
        // The value most of the run's vertices hold (runs of equal values are adjacent), the first
        // such on a tie.
        double mode = start;
        std::size_t best = 0;
        for (std::size_t i = first; i < last;) {
          std::size_t j = i + 1;
          while (j < last && mesh.vertices[order[j]][axis] == mesh.vertices[order[i]][axis]) ++j;
          if (j - i > best) best = j - i, mode = mesh.vertices[order[i]][axis];
          i = j;
        }
        for (std::size_t i = first; i < last && best >= kMinPlaneVertices; ++i) {
          double& c = snapped[order[i]][axis];
          if (c == mode) continue;
          r.largest_move = std::max(r.largest_move, std::abs(c - mode));
          c = mode;
          ++r.coordinates_moved;
        }
      }
      first = last;
    }
  }
  if (r.coordinates_moved == 0) {
    if (report) *report = r;
    return mesh;
  }
  // Vertices that now coincide become one, numbered in order of first use.
  struct PointHash {
    std::size_t operator()(const Vec3& p) const {
      std::size_t h = 0;
      for (int k = 0; k < 3; ++k) h = h * 1000003u ^ std::hash<double>()(p[k] + 0.0);
      return h;
    }
  };
  struct PointEq {
    bool operator()(const Vec3& a, const Vec3& b) const { return a == b; }
  };
  std::unordered_map<Vec3, std::uint32_t, PointHash, PointEq> id;
  std::vector<std::uint32_t> local(nv, UINT32_MAX);
  TriangleMesh out;
  std::size_t used = 0;
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    Triangle tri;
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t v = mesh.triangles[t][c];
      if (local[v] == UINT32_MAX) {
        ++used;
        auto [it, fresh] = id.emplace(snapped[v], std::uint32_t(out.vertices.size()));
        if (fresh) out.vertices.push_back(snapped[v]);
        local[v] = it->second;
      }
      tri[c] = local[v];
    }
    if (detail::isCollapsed(tri)) {
      ++r.triangles_dropped;
      continue;
    }
    out.triangles.push_back(tri);
    out.source.push_back(mesh.source[t]);
  }
  r.vertices_merged = used - out.vertices.size();
  if (report) *report = r;
  return out;
}

} // namespace cleave::mesh

// A fragment split into its connected solids, cavities kept with the solid that encloses them.
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/solid.hpp>

#include "edges.hpp"

#include <cmath>

namespace cleave::mesh {

namespace {

// A shell of positive volume under this fraction of the fragment's largest shell is a crumb (a sliver of the surface
// caught in a cell's corner): it stays with the largest solid instead of becoming a body of nearly no
// mass (the camel dropped from 20 m threw one at 48 m/s).
constexpr double kCrumbFraction = 1e-4;

// An edge with more than two triangles (two solids touching along it): sorts the triangles by their
// angle about the edge and calls join(s, t) for each triangle s and its neighbour t across the solid
// sector between them, the pairs a 2-manifold would join there. A triangle running lo -> hi has its
// outside towards increasing angle (its normal is e × d), one running hi -> lo towards decreasing
// angle. False, with no call made, when the triangles do not alternate that way.
template <class Join>
bool pairAroundEdge(const TriangleMesh& m, const std::vector<detail::EdgeUse>& uses, std::size_t first,
                    std::size_t last, Join&& join) {
  const Vec3 a = m.vertices[uses[first].lo], b = m.vertices[uses[first].hi];
  const Vec3 e = (b - a).normalized();
  struct Around {
    double angle;
    std::uint32_t triangle;
    bool forward;
  };
  std::vector<Around> around;
  Vec3 u = Vec3::Zero();
  for (std::size_t k = first; k < last; ++k) {
    const Triangle& t = m.triangles[uses[k].triangle];
    std::uint32_t c = t[0];
    for (std::uint32_t v : t)
      if (v != uses[k].lo && v != uses[k].hi) c = v;
    Vec3 d = m.vertices[c] - a;
    d -= d.dot(e) * e;
    if (!(d.norm() > 0)) return false;
    if (u.isZero()) u = d.normalized();
    around.push_back({std::atan2(d.dot(e.cross(u)), d.dot(u)), uses[k].triangle, uses[k].forward});
  }
  std::sort(around.begin(), around.end(), [](const Around& x, const Around& y) {
    return x.angle != y.angle ? x.angle < y.angle : x.triangle < y.triangle;
  });
  const std::size_t n = around.size();
  for (std::size_t k = 0; k < n; ++k)
    if (around[k].forward == around[(k + 1) % n].forward) return false;
  // The solid sector lies after a hi -> lo triangle (towards increasing angle) and before the next one.
  for (std::size_t k = 0; k < n; ++k)
    if (!around[k].forward) join(around[k].triangle, around[(k + 1) % n].triangle);
  return true;
}

// The corner of triangle t at vertex v (t must use v).
std::uint32_t cornerAt(const TriangleMesh& m, std::uint32_t t, std::uint32_t v) {
  const Triangle& tri = m.triangles[t];
  return 3 * t + (tri[0] == v ? 0 : tri[1] == v ? 1 : 2);
}

} // namespace

std::size_t unzipPinches(TriangleMesh& m) {
  const std::size_t nt = m.triangleCount();
  if (nt == 0) return 0;
  // Corners that must share a vertex: those of two triangles joined across an edge, at the edge's ends.
  detail::DisjointSets corners(3 * nt);
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m.triangles);
  auto join = [&](std::uint32_t s, std::uint32_t t, std::uint32_t lo, std::uint32_t hi) {
    corners.unite(cornerAt(m, s, lo), cornerAt(m, t, lo));
    corners.unite(cornerAt(m, s, hi), cornerAt(m, t, hi));
  };
  detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    const std::uint32_t lo = uses[first].lo, hi = uses[first].hi;
    if (last - first == 2 && uses[first].forward != uses[first + 1].forward) {
      join(uses[first].triangle, uses[first + 1].triangle, lo, hi);
      return;
    }
    if (last - first > 2 &&
        pairAroundEdge(m, uses, first, last, [&](std::uint32_t s, std::uint32_t t) { join(s, t, lo, hi); }))
      return;
    // An open or misoriented edge, or a fan that does not alternate: its triangles stay joined at
    // both ends, as they are.
    for (std::size_t k = first + 1; k < last; ++k) join(uses[first].triangle, uses[k].triangle, lo, hi);
  });
  // One vertex per class of corners: the first class met (in triangle order) keeps the vertex's index,
  // every further one gets a copy at the same position.
  std::vector<std::uint32_t> copy_of_class(3 * nt, UINT32_MAX);
  std::vector<char> taken(m.vertexCount(), 0);
  std::size_t copies = 0;
  for (std::uint32_t t = 0; t < nt; ++t) {
    if (detail::isCollapsed(m.triangles[t])) continue;
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t v = m.triangles[t][c];
      std::uint32_t& id = copy_of_class[corners.find(3 * t + c)];
      if (id == UINT32_MAX) {
        if (!taken[v]) {
          taken[v] = 1;
          id = v;
        } else {
          id = std::uint32_t(m.vertices.size());
          m.vertices.push_back(m.vertices[v]);
          ++copies;
        }
      }
      m.triangles[t][c] = id;
    }
  }
  return copies;
}

std::vector<Fragment> splitSolids(const Fragment& fragment) {
  const TriangleMesh& m = fragment.mesh;
  const std::size_t nt = m.triangleCount();
  if (nt == 0 || fragment.cap.size() != nt || fragment.uv.size() != nt || m.source.size() != nt) return {fragment};
  detail::DisjointSets sets(nt);
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m.triangles);
  detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    if (last - first <= 2 ||
        !pairAroundEdge(m, uses, first, last, [&sets](std::uint32_t s, std::uint32_t t) { sets.unite(s, t); }))
      for (std::size_t k = first + 1; k < last; ++k) sets.unite(uses[first].triangle, uses[k].triangle);
  });
  // Shells numbered by their first triangle.
  std::vector<std::uint32_t> shell(nt), root_shell(nt, UINT32_MAX);
  std::uint32_t shells = 0;
  for (std::uint32_t t = 0; t < nt; ++t) {
    std::uint32_t& s = root_shell[sets.find(t)];
    if (s == UINT32_MAX) s = shells++;
    shell[t] = s;
  }
  auto whole = [&fragment] {
    Fragment f = fragment;
    unzipPinches(f.mesh);
    return std::vector<Fragment>{std::move(f)};
  };
  if (shells == 1) return whole();
  // Signed volume of each shell, about the fragment's box centre (small numbers, little cancellation).
  const Vec3 o = referencedBounds(m).center();
  std::vector<double> volume(shells, 0.0);
  for (std::uint32_t t = 0; t < nt; ++t) {
    const Triangle& tri = m.triangles[t];
    volume[shell[t]] += (m.vertices[tri[0]] - o).dot((m.vertices[tri[1]] - o).cross(m.vertices[tri[2]] - o)) / 6.0;
  }
  auto subMesh = [&](std::uint32_t s) {
    TriangleMesh sub;
    std::vector<std::uint32_t> map(m.vertexCount(), UINT32_MAX);
    for (std::uint32_t t = 0; t < nt; ++t) {
      if (shell[t] != s) continue;
      Triangle c = m.triangles[t];
      for (std::uint32_t& v : c) {
        if (map[v] == UINT32_MAX) {
          map[v] = std::uint32_t(sub.vertices.size());
          sub.vertices.push_back(m.vertices[v]);
        }
        v = map[v];
      }
      sub.triangles.push_back(c);
      sub.source.push_back(m.source[t]);
    }
    return sub;
  };
  // Each shell's solid: itself when it holds volume, else the smallest solid around it.
  std::vector<std::uint32_t> solid_of(shells, UINT32_MAX);
  std::vector<std::uint32_t> solids;
  // Crumbs are measured against the largest shell, not the whole: a solid that kept its crumbs then
  // splits the same way again (against the whole, a crumb kept with the largest of five solids came out
  // as a solid of its own when that solid alone was split).
  double biggest = 0;
  for (std::uint32_t s = 0; s < shells; ++s) biggest = std::max(biggest, volume[s]);
  for (std::uint32_t s = 0; s < shells; ++s)
    if (volume[s] > kCrumbFraction * biggest) {
      solid_of[s] = s;
      solids.push_back(s);
    }
  if (solids.size() <= 1) return whole();
  std::vector<TriangleMesh> solid_mesh;
  for (std::uint32_t s : solids) solid_mesh.push_back(subMesh(s));
  std::uint32_t largest = solids[0];
  for (std::uint32_t s : solids)
    if (volume[s] > volume[largest]) largest = s;
  for (std::uint32_t s = 0; s < shells; ++s) {
    if (solid_of[s] != UINT32_MAX) continue;
    if (volume[s] > 0) { // a crumb: with the largest solid
      solid_of[s] = largest;
      continue;
    }
    Vec3 corner = Vec3::Zero();
    for (std::uint32_t t = 0; t < nt; ++t)
      if (shell[t] == s) {
        corner = m.vertices[m.triangles[t][0]];
        break;
      }
    std::uint32_t best = UINT32_MAX;
    for (std::size_t k = 0; k < solids.size(); ++k)
      if (windingNumber(solid_mesh[k], corner) > 0.5 && (best == UINT32_MAX || volume[solids[k]] < volume[best]))
        best = solids[k];
    solid_of[s] = best == UINT32_MAX ? largest : best;
  }
  std::vector<Fragment> out(solids.size());
  std::vector<std::uint32_t> slot(shells, UINT32_MAX);
  for (std::size_t k = 0; k < solids.size(); ++k) slot[solids[k]] = std::uint32_t(k);
  std::vector<std::vector<std::uint32_t>> map(solids.size());
  for (auto& mp : map) mp.assign(m.vertexCount(), UINT32_MAX);
  for (std::uint32_t t = 0; t < nt; ++t) {
    const std::uint32_t k = slot[solid_of[shell[t]]];
    Fragment& f = out[k];
    Triangle c = m.triangles[t];
    for (std::uint32_t& v : c) {
      if (map[k][v] == UINT32_MAX) {
        map[k][v] = std::uint32_t(f.mesh.vertices.size());
        f.mesh.vertices.push_back(m.vertices[v]);
      }
      v = map[k][v];
    }
    f.mesh.triangles.push_back(c);
    f.mesh.source.push_back(m.source[t]);
    f.cap.push_back(fragment.cap[t]);
    f.uv.push_back(fragment.uv[t]);
  }
  for (Fragment& f : out) unzipPinches(f.mesh);
  return out;
}

} // namespace cleave::mesh

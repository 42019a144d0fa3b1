#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/diagnostics.hpp>

#include "edges.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <unordered_map>

namespace cleave::mesh {

namespace {

// How many sweeps over the triangles: a fix can expose a sliver next to it.
constexpr int kSweeps = 8;
// A flip is made only when it raises the pair's smallest height by at least this factor.
constexpr double kImprovement = 2.0;

std::uint64_t edgeKey(std::uint32_t a, std::uint32_t b) { return (std::uint64_t(a) << 32) | b; }

class SliverRemover {
public:
  SliverRemover(Fragment& f, double height, double volume) : f_(f), m_(f.mesh), height_(height), volume_(volume) {
    alive_.assign(m_.triangleCount(), 1);
    around_.resize(m_.vertexCount());
    for (std::uint32_t t = 0; t < m_.triangleCount(); ++t) {
      addEdges(t);
      for (std::uint32_t v : m_.triangles[t]) around_[v].push_back(t);
    }
    alive_count_ = m_.triangleCount();
    // Every vertex of an edge that is not used once in each direction (a rim, a fin, an edge where
    // two solids touch) is locked: the edge map cannot tell such an edge's triangles apart, so no
    // change may touch a triangle there, move the vertex, or take it away.
    locked_.assign(m_.vertexCount(), 0);
    const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(m_.triangles);
    detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
      std::size_t forward = 0;
      for (std::size_t k = first; k < last; ++k) forward += uses[k].forward;
      if (last - first != 2 || forward != 1) locked_[uses[first].lo] = locked_[uses[first].hi] = 1;
    });
    for (std::uint32_t t = 0; t < m_.triangleCount(); ++t)
      if (detail::isCollapsed(m_.triangles[t]))
        for (std::uint32_t v : m_.triangles[t]) locked_[v] = 1;
  }

  SliverReport run() {
    SliverReport r;
    for (std::uint32_t t = 0; t < m_.triangleCount(); ++t) r.found += isSliver(m_.triangles[t]);
    for (int sweep = 0; sweep < kSweeps && r.found; ++sweep) {
      bool changed = false;
      for (std::uint32_t t = 0; t < m_.triangleCount(); ++t) {
        if (!alive_[t] || !isSliver(m_.triangles[t])) continue;
        const int how = fix(t);
        r.flipped += how == 1, r.collapsed += how == 2;
        changed = changed || how;
      }
      if (!changed) break;
    }
    r.collapsed += dropFlatComponents();
    for (std::uint32_t t = 0; t < m_.triangleCount(); ++t) r.left += alive_[t] && isSliver(m_.triangles[t]);
    if (r.flipped || r.collapsed) compact();
    return r;
  }

private:
  const Vec3& at(std::uint32_t v) const { return m_.vertices[v]; }
  bool touchesLocked(const Triangle& t) const { return locked_[t[0]] || locked_[t[1]] || locked_[t[2]]; }
  bool isSliver(const Triangle& t) const { return detail::triangleHeight(m_.vertices, t) <= height_; }
  Vec3 normal(const Triangle& t) const { return (at(t[1]) - at(t[0])).cross(at(t[2]) - at(t[0])); }
  // The triangle's signed volume against origin o (length³).
  double volumeFrom(const Triangle& t, const Vec3& o) const {
    return (at(t[0]) - o).dot((at(t[1]) - o).cross(at(t[2]) - o)) / 6.0;
  }

  void addEdges(std::uint32_t t) {
    const Triangle& tri = m_.triangles[t];
    for (int c = 0; c < 3; ++c) edges_[edgeKey(tri[c], tri[(c + 1) % 3])] = t;
  }
  void eraseEdges(std::uint32_t t) {
    const Triangle& tri = m_.triangles[t];
    for (int c = 0; c < 3; ++c) edges_.erase(edgeKey(tri[c], tri[(c + 1) % 3]));
  }
  // The live triangle across directed edge a -> b (the one running b -> a), or -1.
  long across(std::uint32_t a, std::uint32_t b, std::uint32_t self) const {
    const auto it = edges_.find(edgeKey(b, a));
    if (it == edges_.end() || !alive_[it->second] || it->second == self) return -1;
    return long(it->second);
  }
  static std::uint32_t third(const Triangle& t, std::uint32_t a, std::uint32_t b) {
    for (std::uint32_t v : t)
      if (v != a && v != b) return v;
    return t[0];
  }
  void forget(std::uint32_t v, std::uint32_t t) {
    auto& list = around_[v];
    list.erase(std::remove(list.begin(), list.end(), t), list.end());
  }

  // Triangle s's texture coordinates carried to point p: its corners' UVs interpolated at p's
  // projection (exact for a planar cap's linear map). Zero off the caps.
  std::array<float, 2> uvAt(std::uint32_t s, const Vec3& p) const {
    if (!f_.cap[s]) return {0.0f, 0.0f};
    const Triangle& t = m_.triangles[s];
    const auto& uv = f_.uv[s];
    for (int c = 0; c < 3; ++c)
      if (at(t[c]) == p) return {uv[2 * c], uv[2 * c + 1]};
    const Vec3 e0 = at(t[1]) - at(t[0]), e1 = at(t[2]) - at(t[0]), q = p - at(t[0]);
    const double d00 = e0.dot(e0), d01 = e0.dot(e1), d11 = e1.dot(e1), d20 = q.dot(e0), d21 = q.dot(e1);
    const double den = d00 * d11 - d01 * d01;
    if (!(den > 0)) return {uv[0], uv[1]};
    const double b = (d11 * d20 - d01 * d21) / den, g = (d00 * d21 - d01 * d20) / den, a = 1 - b - g;
    return {float(a * uv[0] + b * uv[2] + g * uv[4]), float(a * uv[1] + b * uv[3] + g * uv[5])};
  }
  void setUv(std::uint32_t t, const std::array<std::array<float, 2>, 3>& uv) {
    for (int c = 0; c < 3; ++c) f_.uv[t][2 * c] = uv[c][0], f_.uv[t][2 * c + 1] = uv[c][1];
  }

  // 0: left as it is; 1: flipped; 2: collapsed.
  int fix(std::uint32_t t) {
    const Triangle tri = m_.triangles[t];
    int shortest = 0, longest = 0;
    double len[3];
    for (int c = 0; c < 3; ++c) {
      len[c] = (at(tri[(c + 1) % 3]) - at(tri[c])).norm();
      if (len[c] < len[shortest]) shortest = c;
      if (len[c] > len[longest]) longest = c;
    }
    if (len[shortest] <= height_ && collapse(t, shortest)) return 2;
    if (flip(t, longest)) return 1;
    // A cap in a strip thinner than the tolerance (a cell face grazing the surface) has no good
    // flip: its corners are all nearly on one line. Collapse its shorter edges instead.
    const int middle = 3 - shortest - longest;
    if (shortest != longest && (collapse(t, shortest) || collapse(t, middle))) return 2;
    return 0;
  }

  // Triangle t = (a, b, c) with its long edge a -> b, and t2 = (b, a, d) across it, become (c, a, d)
  // and (d, b, c). The enclosed volume changes by the tetrahedron (a, b, c, d).
  bool flip(std::uint32_t t, int edge) {
    const Triangle tri = m_.triangles[t];
    const std::uint32_t a = tri[edge], b = tri[(edge + 1) % 3], c = tri[(edge + 2) % 3];
    if (touchesLocked(tri)) return false;
    const long other = across(a, b, t);
    if (other < 0) return false;
    const std::uint32_t t2 = std::uint32_t(other), d = third(m_.triangles[t2], a, b);
    if (touchesLocked(m_.triangles[t2])) return false;
    if (d == c || edges_.count(edgeKey(c, d)) || edges_.count(edgeKey(d, c))) return false;
    // The flip must leave a better worst triangle than the pair had; a sliver it leaves (the next
    // corner along a run of nearly collinear ones) is taken in a later sweep.
    const Triangle n1{c, a, d}, n2{d, b, c};
    const double worst_before =
        std::min(detail::triangleHeight(m_.vertices, tri), detail::triangleHeight(m_.vertices, m_.triangles[t2]));
    if (!(std::min(detail::triangleHeight(m_.vertices, n1), detail::triangleHeight(m_.vertices, n2)) >
          kImprovement * worst_before))
      return false;
    const Vec3 facing = normal(tri) + normal(m_.triangles[t2]);
    if (!(normal(n1).dot(facing) > 0) || !(normal(n2).dot(facing) > 0)) return false;
    // Within one face (same tags) and one plane the flip is exact. Otherwise the apex goes onto the
    // edge first, and both new triangles then lie in t2's face and take its tags.
    const bool same_face = f_.cap[t] == f_.cap[t2] && m_.source[t] == m_.source[t2];
    const double dv = (at(b) - at(a)).cross(at(c) - at(a)).dot(at(d) - at(a)) / 6.0;
    const bool snapped = !(same_face && std::abs(dv) <= volume_);
    if (snapped && !snapOnto(t, c, a, b)) return false;
    // UVs from t2 when snapped, else from the larger of the two (a sliver's own map is ill-conditioned).
    const std::uint32_t map = snapped || normal(tri).norm() < normal(m_.triangles[t2]).norm() ? t2 : t;
    const std::array<std::array<float, 2>, 3> uv1{uvAt(map, at(c)), uvAt(map, at(a)), uvAt(map, at(d))};
    const std::array<std::array<float, 2>, 3> uv2{uvAt(map, at(d)), uvAt(map, at(b)), uvAt(map, at(c))};
    eraseEdges(t), eraseEdges(t2);
    m_.triangles[t] = n1, m_.triangles[t2] = n2;
    if (snapped) f_.cap[t] = f_.cap[t2], m_.source[t] = m_.source[t2];
    setUv(t, uv1), setUv(t2, uv2);
    addEdges(t), addEdges(t2);
    forget(a, t2), forget(b, t);
    around_[c].push_back(t2), around_[d].push_back(t);
    return true;
  }

  // Where the triangle across a cap's long edge a -> b is not in its plane (the edge runs along a
  // crease: a cell edge, an input edge), flipping would move the volume by the tetrahedron. Moving
  // the apex c onto the edge instead, within the cap's plane, leaves every triangle around c that
  // lies in that plane where it was; it is done when the volume of all of them moves by at most the
  // tolerance, and makes the flip exact (c on a -> b).
  bool snapOnto(std::uint32_t t, std::uint32_t c, std::uint32_t a, std::uint32_t b) {
    if (locked_[c]) return false;
    const Vec3 ab = at(b) - at(a);
    const double s = (at(c) - at(a)).dot(ab) / ab.squaredNorm();
    if (!(s > 0 && s < 1)) return false;
    const Vec3 onto = at(a) + s * ab, from = at(c);
    double dv = 0;
    for (std::uint32_t q : around_[c]) {
      if (q == t) continue;
      const Triangle& tri = m_.triangles[q];
      const Vec3 before = normal(tri);
      dv -= volumeFrom(tri, onto);
      m_.vertices[c] = onto;
      const bool bad = isSliver(tri) || !(normal(tri).dot(before) > 0);
      m_.vertices[c] = from;
      if (bad) return false;
    }
    dv += volumeFrom(m_.triangles[t], onto); // the cap itself (0 once c is on its edge)
    if (!(std::abs(dv) <= volume_)) return false;
    for (std::uint32_t q : around_[c])
      if (q != t && f_.cap[q]) {
        const std::array<float, 2> uv = uvAt(q, onto);
        for (int k = 0; k < 3; ++k)
          if (m_.triangles[q][k] == c) f_.uv[q][2 * k] = uv[0], f_.uv[q][2 * k + 1] = uv[1];
      }
    m_.vertices[c] = onto;
    return true;
  }

  // The needle t's short edge u -> v, with t2 across it, shrinks to one of its ends: t and t2 go,
  // and the other triangles around the end that goes take the end that stays.
  bool collapse(std::uint32_t t, int edge) {
    if (alive_count_ <= 4) return false;
    const Triangle tri = m_.triangles[t];
    const std::uint32_t u = tri[edge], v = tri[(edge + 1) % 3], x = tri[(edge + 2) % 3];
    if (locked_[u] && locked_[v]) return false;
    const long other = across(u, v, t);
    if (other < 0) return false;
    const std::uint32_t t2 = std::uint32_t(other), y = third(m_.triangles[t2], u, v);
    if (x == y) return false;
    // The link condition: u and v share exactly the neighbours x and y, or the result is not manifold.
    auto neighbours = [&](std::uint32_t p) {
      std::vector<std::uint32_t> out;
      for (std::uint32_t s : around_[p])
        for (std::uint32_t q : m_.triangles[s])
          if (q != p) out.push_back(q);
      std::sort(out.begin(), out.end());
      out.erase(std::unique(out.begin(), out.end()), out.end());
      return out;
    };
    const auto nu = neighbours(u), nv = neighbours(v);
    std::vector<std::uint32_t> common;
    std::set_intersection(nu.begin(), nu.end(), nv.begin(), nv.end(), std::back_inserter(common));
    if (common.size() != 2) return false;
    // The volume change of moving `drop` onto `keep`, or NaN when that would make a sliver or turn a
    // triangle over.
    auto change = [&](std::uint32_t keep, std::uint32_t drop) -> double {
      double dv = 0;
      for (std::uint32_t s : around_[drop]) {
        if (s == t || s == t2) continue;
        Triangle moved = m_.triangles[s];
        for (auto& q : moved)
          if (q == drop) q = keep;
        // No new sliver (one that already was may stay, for a later fix) and nothing turned over.
        if ((isSliver(moved) && !isSliver(m_.triangles[s])) || !(normal(moved).dot(normal(m_.triangles[s])) > 0))
          return std::numeric_limits<double>::quiet_NaN();
        dv -= volumeFrom(m_.triangles[s], at(keep));
      }
      return dv;
    };
    // The end that goes must be free: its triangles all lie in one disc of manifold edges.
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double keep_u = locked_[v] ? nan : change(u, v), keep_v = locked_[u] ? nan : change(v, u);
    const bool by_u = std::isfinite(keep_u) && (!std::isfinite(keep_v) || std::abs(keep_u) <= std::abs(keep_v));
    const double dv = by_u ? keep_u : keep_v;
    if (!(std::abs(dv) <= volume_)) return false;
    const std::uint32_t keep = by_u ? u : v, drop = by_u ? v : u;
    const std::vector<std::uint32_t> moving = around_[drop];
    eraseEdges(t), eraseEdges(t2);
    alive_[t] = alive_[t2] = 0;
    alive_count_ -= 2;
    for (std::uint32_t s : moving) {
      if (s == t || s == t2) continue;
      std::array<std::array<float, 2>, 3> uv;
      for (int c = 0; c < 3; ++c) {
        const std::uint32_t q = m_.triangles[s][c];
        uv[c] = q == drop ? uvAt(s, at(keep)) : std::array<float, 2>{f_.uv[s][2 * c], f_.uv[s][2 * c + 1]};
      }
      eraseEdges(s);
      for (auto& q : m_.triangles[s])
        if (q == drop) q = keep;
      setUv(s, uv);
      addEdges(s);
      around_[keep].push_back(s);
    }
    around_[drop].clear();
    for (std::uint32_t p : {keep, x, y}) forget(p, t), forget(p, t2);
    return true;
  }

  // A closed piece made of slivers only (two triangles back to back, a flattened tetrahedron: crumbs
  // of a surface extraction) encloses no volume worth keeping: the whole piece goes when its volume
  // is within the tolerance. Returns how many pieces went.
  std::size_t dropFlatComponents() {
    std::vector<std::uint32_t> piece(m_.triangleCount(), ~0u), stack;
    std::size_t dropped = 0;
    for (std::uint32_t seed = 0; seed < m_.triangleCount(); ++seed) {
      if (!alive_[seed] || piece[seed] != ~0u) continue;
      std::vector<std::uint32_t> members;
      bool flat = true;
      piece[seed] = seed, stack.push_back(seed);
      while (!stack.empty()) {
        const std::uint32_t t = stack.back();
        stack.pop_back();
        members.push_back(t);
        flat = flat && isSliver(m_.triangles[t]) && !touchesLocked(m_.triangles[t]);
        for (int c = 0; c < 3; ++c) {
          const long o = across(m_.triangles[t][c], m_.triangles[t][(c + 1) % 3], t);
          if (o >= 0 && piece[std::size_t(o)] == ~0u) piece[std::size_t(o)] = seed, stack.push_back(std::uint32_t(o));
        }
      }
      if (!flat || members.size() == alive_count_) continue;
      double v = 0;
      for (std::uint32_t t : members) v += volumeFrom(m_.triangles[t], at(m_.triangles[seed][0]));
      if (!(std::abs(v) <= volume_)) continue;
      for (std::uint32_t t : members) {
        eraseEdges(t);
        alive_[t] = 0;
        for (std::uint32_t q : m_.triangles[t]) forget(q, t);
      }
      alive_count_ -= members.size();
      ++dropped;
    }
    return dropped;
  }

  // Drops the dead triangles and the vertices nothing uses, keeping the order of the rest.
  void compact() {
    std::vector<std::uint32_t> id(m_.vertexCount(), ~0u);
    TriangleMesh out;
    std::vector<std::uint8_t> cap;
    std::vector<std::array<float, 6>> uv;
    for (std::uint32_t t = 0; t < m_.triangleCount(); ++t) {
      if (!alive_[t]) continue;
      Triangle tri = m_.triangles[t];
      for (auto& q : tri) {
        if (id[q] == ~0u) id[q] = std::uint32_t(out.vertices.size()), out.vertices.push_back(m_.vertices[q]);
        q = id[q];
      }
      out.triangles.push_back(tri);
      out.source.push_back(m_.source[t]);
      cap.push_back(f_.cap[t]);
      uv.push_back(f_.uv[t]);
    }
    m_ = std::move(out);
    f_.cap = std::move(cap);
    f_.uv = std::move(uv);
  }

  Fragment& f_;
  TriangleMesh& m_;
  double height_, volume_;
  std::vector<std::uint8_t> alive_;
  std::vector<std::uint8_t> locked_; // per vertex: on an edge not used once each way (left alone)
  std::size_t alive_count_ = 0;
  std::vector<std::vector<std::uint32_t>> around_;
  std::unordered_map<std::uint64_t, std::uint32_t> edges_;
};

} // namespace

SliverReport removeSlivers(Fragment& fragment, double height, double volume) {
  if (fragment.cap.size() != fragment.mesh.triangleCount() || fragment.uv.size() != fragment.mesh.triangleCount() ||
      fragment.mesh.source.size() != fragment.mesh.triangleCount())
    return {};
  // Most fragments have none: find that out before building any adjacency, without square roots
  // (height <= h exactly when |2·area|² <= h² · longest²).
  const auto& v = fragment.mesh.vertices;
  auto sliver = [&](const Triangle& t) {
    const Vec3 ab = v[t[1]] - v[t[0]], bc = v[t[2]] - v[t[1]], ca = v[t[0]] - v[t[2]];
    const double longest2 = std::max({ab.squaredNorm(), bc.squaredNorm(), ca.squaredNorm()});
    return !(ab.cross(-ca).squaredNorm() > height * height * longest2);
  };
  const auto& tris = fragment.mesh.triangles;
  if (std::none_of(tris.begin(), tris.end(), sliver)) return {};
  return SliverRemover(fragment, height, volume).run();
}

} // namespace cleave::mesh

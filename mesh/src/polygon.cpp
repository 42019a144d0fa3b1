#include "polygon.hpp"

#include <cstring>
#include <unordered_map>

namespace cleave::mesh::detail {

namespace {

// Signed area of the 2D triangle (a, b, c), positive when counter-clockwise.
double orient2d(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

// Inside or on the boundary: a corner touching a candidate ear (a polygon that touches itself) blocks
// it, or the ear would cover the notch behind that corner.
bool insideOrOn(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                const Eigen::Vector2d& c) {
  return orient2d(a, b, p) >= 0 && orient2d(b, c, p) >= 0 && orient2d(c, a, p) >= 0;
}

} // namespace

void triangulatePolygon(const std::vector<Vec3>& corners, std::vector<std::array<std::uint32_t, 3>>& out) {
  const std::size_t n = corners.size();
  if (n < 3) return;
  if (n == 3) {
    out.push_back({0, 1, 2});
    return;
  }
  auto fan = [&] {
    for (std::uint32_t i = 1; i + 1 < n; ++i) out.push_back({0, i, i + 1});
  };
  // Newell's normal is robust for non-planar and concave polygons.
  Vec3 normal = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& p = corners[i];
    const Vec3& q = corners[(i + 1) % n];
    normal +=
        Vec3((p.y() - q.y()) * (p.z() + q.z()), (p.z() - q.z()) * (p.x() + q.x()), (p.x() - q.x()) * (p.y() + q.y()));
  }
  if (!(normal.norm() > 0)) return fan();
  normal.normalize();
  const Vec3 u = normal.unitOrthogonal();
  const Vec3 v = normal.cross(u);
  std::vector<Eigen::Vector2d> p2(n);
  for (std::size_t i = 0; i < n; ++i) p2[i] = {corners[i].dot(u), corners[i].dot(v)};

  std::vector<std::uint32_t> ring(n);
  for (std::uint32_t i = 0; i < n; ++i) ring[i] = i;
  std::vector<std::array<std::uint32_t, 3>> tris;
  while (ring.size() > 3) {
    bool clipped = false;
    for (std::size_t k = 0; k < ring.size(); ++k) {
      const std::uint32_t a = ring[(k + ring.size() - 1) % ring.size()], b = ring[k], c = ring[(k + 1) % ring.size()];
      if (orient2d(p2[a], p2[b], p2[c]) <= 0) continue; // reflex or flat corner: not an ear
      bool empty = true;
      for (std::uint32_t w : ring)
        if (w != a && w != b && w != c && p2[w] != p2[a] && p2[w] != p2[b] && p2[w] != p2[c] &&
            insideOrOn(p2[w], p2[a], p2[b], p2[c])) {
          empty = false;
          break;
        }
      if (!empty) continue;
      tris.push_back({a, b, c});
      ring.erase(ring.begin() + static_cast<std::ptrdiff_t>(k));
      clipped = true;
      break;
    }
    if (!clipped) return fan(); // self-overlapping outline: no ear exists
  }
  tris.push_back({ring[0], ring[1], ring[2]});
  out.insert(out.end(), tris.begin(), tris.end());
}

std::size_t mergeExactDuplicates(TriangleMesh& mesh) {
  struct Key {
    std::uint64_t bits[3];
    bool operator==(const Key& o) const { return std::memcmp(bits, o.bits, sizeof bits) == 0; }
  };
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = 1469598103934665603ull;
      for (std::uint64_t b : k.bits) h = (h ^ b) * 1099511628211ull;
      return static_cast<std::size_t>(h ^ (h >> 29));
    }
  };
  std::unordered_map<Key, std::uint32_t, KeyHash> first;
  first.reserve(mesh.vertices.size());
  std::vector<std::uint32_t> remap(mesh.vertices.size());
  std::vector<Vec3> kept;
  kept.reserve(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    Key key;
    for (int c = 0; c < 3; ++c) {
      const double x = mesh.vertices[i][c] == 0.0 ? 0.0 : mesh.vertices[i][c]; // -0 -> +0
      std::memcpy(&key.bits[c], &x, sizeof x);
    }
    auto [it, inserted] = first.emplace(key, static_cast<std::uint32_t>(kept.size()));
    if (inserted) kept.push_back(mesh.vertices[i]);
    remap[i] = it->second;
  }
  const std::size_t removed = mesh.vertices.size() - kept.size();
  for (Triangle& t : mesh.triangles)
    for (std::uint32_t& v : t) v = remap[v];
  mesh.vertices = std::move(kept);
  return removed;
}

} // namespace cleave::mesh::detail

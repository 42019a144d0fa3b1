#include <cleave/mesh/primitives.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>

namespace cleave::mesh {

namespace {

void finish(TriangleMesh& m) {
  m.source.resize(m.triangles.size());
  for (std::uint32_t t = 0; t < m.source.size(); ++t) m.source[t] = t;
}

} // namespace

TriangleMesh makeBox(const Vec3& size) {
  TriangleMesh m;
  const Vec3 h = 0.5 * size;
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back(i & 1 ? h.x() : -h.x(), i & 2 ? h.y() : -h.y(), i & 4 ? h.z() : -h.z());
  // Two triangles per face, counter-clockwise seen from outside.
  m.triangles = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                 {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  finish(m);
  return m;
}

TriangleMesh makeIcosphere(double radius, int subdivisions) {
  subdivisions = std::clamp(subdivisions, 0, 8);
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  TriangleMesh m;
  m.vertices = {{-1, phi, 0},  {1, phi, 0},  {-1, -phi, 0}, {1, -phi, 0}, {0, -1, phi},  {0, 1, phi},
                {0, -1, -phi}, {0, 1, -phi}, {phi, 0, -1},  {phi, 0, 1},  {-phi, 0, -1}, {-phi, 0, 1}};
  m.triangles = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (Vec3& v : m.vertices) v.normalize();
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> midpoint;
    auto mid = [&](std::uint32_t a, std::uint32_t b) {
      const auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      m.vertices.push_back((m.vertices[a] + m.vertices[b]).normalized());
      const auto id = static_cast<std::uint32_t>(m.vertices.size() - 1);
      midpoint.emplace(key, id);
      return id;
    };
    std::vector<Triangle> next;
    next.reserve(m.triangles.size() * 4);
    for (const Triangle& t : m.triangles) {
      const std::uint32_t ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    m.triangles = std::move(next);
  }
  for (Vec3& v : m.vertices) v *= radius;
  finish(m);
  return m;
}

TriangleMesh makeCylinder(double radius, double height, int segments) {
  segments = std::max(3, segments);
  TriangleMesh m;
  const auto n = static_cast<std::uint32_t>(segments);
  for (std::uint32_t i = 0; i < n; ++i) {
    const double a = 2.0 * std::numbers::pi * i / n;
    m.vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), -0.5 * height);
    m.vertices.emplace_back(radius * std::cos(a), radius * std::sin(a), 0.5 * height);
  }
  const std::uint32_t bottom = 2 * n, top = 2 * n + 1;
  m.vertices.emplace_back(0, 0, -0.5 * height);
  m.vertices.emplace_back(0, 0, 0.5 * height);
  for (std::uint32_t i = 0; i < n; ++i) {
    const std::uint32_t j = (i + 1) % n;
    m.triangles.push_back({2 * i, 2 * j, 2 * j + 1});
    m.triangles.push_back({2 * i, 2 * j + 1, 2 * i + 1});
    m.triangles.push_back({bottom, 2 * j, 2 * i});
    m.triangles.push_back({top, 2 * i + 1, 2 * j + 1});
  }
  finish(m);
  return m;
}

TriangleMesh makeCornerTetrahedron(double a) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {a, 0, 0}, {0, a, 0}, {0, 0, a}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  finish(m);
  return m;
}

// An object's lowest point may lie this far (relative to its box's diagonal) under the ground before
// it counts as below it: the rounding of the move that put it there.
constexpr double kGroundSlack = 1e-6;

Result<Placed> place(TriangleMesh m, const Placement& p) {
  Placed out;
  Aabb box;
  for (const Vec3& v : m.vertices) box.extend(v);
  const double extent = box.extent().maxCoeff();
  if (!(extent > 0) || !std::isfinite(extent)) return {ErrorCode::Degenerate, "the mesh has no extent"};
  if (p.size != 0 && !(p.size > 0 && std::isfinite(p.size)))
    return {ErrorCode::InvalidArgument, "placement: the size must be positive and finite"};
  if (!(p.scale > 0 && std::isfinite(p.scale)))
    return {ErrorCode::InvalidArgument, "placement: the scale must be positive and finite"};
  if (p.drop_height && !(*p.drop_height >= 0 && std::isfinite(*p.drop_height)))
    return {ErrorCode::InvalidArgument, "placement: the drop height must be zero or more, and finite"};
  const double scale = p.size > 0 ? p.size / extent : p.scale;
  if (scale != 1)
    for (Vec3& v : m.vertices) v *= scale;
  if (p.size > 0) out.notes.push_back("scaled by " + std::to_string(scale) + " to " + std::to_string(p.size) + " m");
  const double d2r = std::numbers::pi / 180.0;
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(p.rotation_degrees.z() * d2r, Vec3::UnitZ()) *
                             Eigen::AngleAxisd(p.rotation_degrees.y() * d2r, Vec3::UnitY()) *
                             Eigen::AngleAxisd(p.rotation_degrees.x() * d2r, Vec3::UnitX()))
                                .toRotationMatrix();
  for (Vec3& v : m.vertices) v = R * v;
  box = Aabb();
  for (const Vec3& v : m.vertices) box.extend(v);
  Vec3 shift = p.position - box.center();
  const double ground = p.ground_height.value_or(0.0);
  if (p.drop_height) shift.z() = ground + *p.drop_height - box.min.z();
  for (Vec3& v : m.vertices) v += shift;
  if (p.ground_height) {
    const double low = box.min.z() + shift.z();
    if (low < ground - kGroundSlack * box.diagonal())
      return {ErrorCode::InvalidArgument, "placement: the object starts below the ground (its lowest point is " +
                                              std::to_string(ground - low) + " under it)"};
  }
  out.transform = Eigen::Translation3d(shift) * Eigen::Affine3d(R) * Eigen::Scaling(scale);
  out.mesh = std::move(m);
  return out;
}

} // namespace cleave::mesh

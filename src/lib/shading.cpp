#include "shading.hpp"

#include <cmath>

namespace cleave::detail {

std::vector<mesh::Vec3> cornerNormals(const mesh::TriangleMesh& m, std::span<const std::uint8_t> cap,
                                      double crease_degrees) {
  const std::size_t nt = m.triangles.size();
  std::vector<mesh::Vec3> face(nt);
  std::vector<std::vector<std::uint32_t>> around(m.vertices.size());
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& tri = m.triangles[t];
    face[t] = (m.vertices[tri[1]] - m.vertices[tri[0]]).cross(m.vertices[tri[2]] - m.vertices[tri[0]]);
    for (int c = 0; c < 3; ++c) around[tri[c]].push_back(std::uint32_t(t));
  }
  const double crease = std::cos(crease_degrees * 3.14159265358979323846 / 180.0);
  std::vector<mesh::Vec3> out(3 * nt, mesh::Vec3::Zero());
  for (std::size_t t = 0; t < nt; ++t) {
    if (!(face[t].norm() > 0)) continue;
    const mesh::Vec3 own = face[t].normalized();
    const bool is_cap = t < cap.size() && cap[t];
    for (int c = 0; c < 3; ++c) {
      if (is_cap) {
        out[3 * t + c] = own;
        continue;
      }
      mesh::Vec3 n = mesh::Vec3::Zero();
      for (std::uint32_t u : around[m.triangles[t][c]]) {
        const bool other_cap = u < cap.size() && cap[u];
        if (!other_cap && face[u].norm() > 0 && face[u].normalized().dot(own) >= crease) n += face[u];
      }
      out[3 * t + c] = n.norm() > 0 ? mesh::Vec3(n.normalized()) : own;
    }
  }
  return out;
}

mesh::Vec3 uvTangent(const mesh::TriangleMesh& m, std::size_t t, const std::array<float, 6>& uv) {
  const auto& tri = m.triangles[t];
  const mesh::Vec3 e1 = m.vertices[tri[1]] - m.vertices[tri[0]], e2 = m.vertices[tri[2]] - m.vertices[tri[0]];
  const double du1 = uv[2] - uv[0], dv1 = uv[3] - uv[1], du2 = uv[4] - uv[0], dv2 = uv[5] - uv[1];
  const double det = du1 * dv2 - du2 * dv1;
  if (std::abs(det) > 0) {
    const mesh::Vec3 tangent = ((e1 * dv2 - e2 * dv1) / det).normalized();
    if (tangent.allFinite()) return tangent;
  }
  const mesh::Vec3 n = e1.cross(e2);
  return n.norm() > 0 ? mesh::Vec3(n.normalized().unitOrthogonal()) : mesh::Vec3::UnitX();
}

} // namespace cleave::detail

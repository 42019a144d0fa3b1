// Normals and tangents for drawing and exporting fragments. Internal to cleave::cleave.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace cleave::detail {

/// Per triangle corner (3 per triangle, unit length or zero for a degenerate triangle): cap triangles
/// (cap[t] != 0) get their plane's normal; outer triangles the area-weighted mean of the outer
/// triangles around the corner's vertex whose normals lie within `crease_degrees` of their own.
std::vector<mesh::Vec3> cornerNormals(const mesh::TriangleMesh& m, std::span<const std::uint8_t> cap,
                                      double crease_degrees);

/// The direction of increasing u across triangle t with corner UVs `uv` (u0 v0 u1 v1 u2 v2), unit
/// length; a vector orthogonal to the triangle's normal when the UVs are degenerate.
mesh::Vec3 uvTangent(const mesh::TriangleMesh& m, std::size_t t, const std::array<float, 6>& uv);

} // namespace cleave::detail

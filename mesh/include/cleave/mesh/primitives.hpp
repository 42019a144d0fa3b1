/// @file primitives.hpp
/// @brief Closed, outward-oriented primitive solids: the built-in objects of scenes and the analytic
///        references of the tests.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

namespace cleave::mesh {

/// Axis-aligned box centred at the origin with edge lengths `size` (length units, all > 0).
/// 8 vertices, 12 triangles.
TriangleMesh makeBox(const Vec3& size);

/// Sphere of `radius` centred at the origin: an icosahedron subdivided `subdivisions` times (0..8) with
/// its vertices pushed onto the sphere. 20·4^s triangles; its volume approaches 4/3 π r³ from below.
TriangleMesh makeIcosphere(double radius, int subdivisions);

/// Cylinder of `radius` and `height` along z, centred at the origin, with `segments` (>= 3) sides.
TriangleMesh makeCylinder(double radius, double height, int segments);

/// The tetrahedron (0,0,0), (a,0,0), (0,a,0), (0,0,a): volume a³/6.
TriangleMesh makeCornerTetrahedron(double a);

} // namespace cleave::mesh

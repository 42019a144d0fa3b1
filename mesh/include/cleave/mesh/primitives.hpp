/// @file primitives.hpp
/// @brief Closed, outward-oriented primitive solids: the built-in objects of scenes and the analytic
///        references of the tests; and placing any mesh in the world.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <vector>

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

/// Where and how large a mesh goes in a z-up world: scaled, then turned, then moved.
struct Placement {
  double size = 0;  ///< > 0: scaled so that its largest box extent is this (world units); 0: by `scale`
  double scale = 1; ///< world units per mesh unit, where `size` is 0 (> 0)
  Vec3 rotation_degrees{0.0, 0.0, 0.0}; ///< about x, then y, then z (degrees), after the scaling
  Vec3 position{0.0, 0.0, 0.0};         ///< where the box's centre goes (world units)
  /// Where the ground is (the plane z = ground_height); empty: no ground. With a ground, an object
  /// that reaches below it is refused.
  std::optional<double> ground_height;
  /// With a ground: the lowest point this far above it (>= 0; replaces position.z). Without one:
  /// above z = 0.
  std::optional<double> drop_height;
};

/// A placed mesh: its vertices, the transform that took the mesh there (x' = transform · x) and what
/// was done, one line each.
struct Placed {
  TriangleMesh mesh;
  Eigen::Affine3d transform = Eigen::Affine3d::Identity();
  std::vector<std::string> notes;
};

/// Places `mesh` (triangles kept as they are). The transform also turns a mesh's attributes
/// (SurfaceAttributes::transform).
/// @return Degenerate for a mesh without extent or with non-finite coordinates; InvalidArgument for a
///         non-positive or non-finite size or scale, a negative drop height, or an object that starts
///         below the ground (the message says by how much).
Result<Placed> place(TriangleMesh mesh, const Placement& placement);

} // namespace cleave::mesh

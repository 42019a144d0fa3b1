/// @file mass_properties.hpp
/// @brief Volume, mass, centroid and inertia tensor of a closed surface by the divergence theorem
///        (paper eq. 7-9), and the exact generalized winding number.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

namespace cleave::mesh {

struct MassProperties {
  double volume = 0;            ///< length³ (m³ when the mesh is in metres)
  double mass = 0;              ///< density × volume (kg for density in kg/m³)
  Vec3 centroid{0.0, 0.0, 0.0}; ///< centre of mass (length units)
  /// Inertia tensor about the centroid, in the mesh's axes: kg·m² for metres and kg/m³.
  Mat3 inertia{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}};
};

/// Signed volume enclosed by the triangles (length³), summed about the bounding-box centre to limit
/// cancellation. Exact for a closed outward-oriented mesh; negative when inverted.
double signedVolume(const TriangleMesh& mesh);

/// Surface area (length²): the triangles' areas summed in their order. Any mesh; 0 for none.
double surfaceArea(const TriangleMesh& mesh);

/// Signed volume summed over tetrahedra from `origin` (length³). For a closed mesh the origin cancels
/// out up to rounding, so comparing two origins measures how closed the surface really is.
double signedVolumeAbout(const TriangleMesh& mesh, const Vec3& origin);

/// Mass properties of a closed, consistently outward-oriented surface of uniform `density` (> 0).
/// The caller ensures closure (diagnose().closed); an open mesh gives a number that depends on where
/// its holes are.
/// @return InvalidArgument for a non-positive or non-finite density, Degenerate when the volume is not
///         positive (inverted or flat mesh: repair it first).
Result<MassProperties> massProperties(const TriangleMesh& mesh, double density);

/// Generalized winding number of the surface at `p` (Jacobson et al. 2013): the signed solid angle of
/// all triangles seen from p, over 4π. 1 inside a closed outward mesh, 0 outside, fractional near holes.
/// Exact O(n) sum; cleave::volume has the fast hierarchical form. Undefined on the surface itself.
double windingNumber(const TriangleMesh& mesh, const Vec3& p);

} // namespace cleave::mesh

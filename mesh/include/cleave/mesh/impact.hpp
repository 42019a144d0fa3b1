/// @file impact.hpp
/// @brief Where an object will be hit first: by a moving sphere, or by the ground when it is dropped.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <vector>

namespace cleave::mesh {

struct Impact {
  Vec3 point{0.0, 0.0, 0.0};  ///< first point of contact on the object (length units)
  Vec3 normal{0.0, 0.0, 1.0}; ///< unit normal there, pointing out of the object toward the impactor
  double normal_speed = 0;    ///< closing speed along the normal (length units / s), > 0 when approaching
  double time = 0;            ///< seconds until contact at the given speed
  double travel = 0;          ///< distance the impactor (or the object) moves before contact (length units)
  bool overlapping = false;   ///< the sphere already touches or overlaps the object at time 0
};

/// A sphere of `radius` at `center` moving with constant `velocity` (length units, length units / s):
/// the first triangle it touches, exactly (swept sphere against faces, edges and corners).
/// @return NotFound-free errors: InvalidArgument for a non-positive radius, zero velocity or non-finite
///         input; Degenerate when the sphere's path misses the object.
Result<Impact> predictSphereImpact(const TriangleMesh& mesh, const Vec3& center, double radius, const Vec3& velocity);

/// A mesh made ready for many predictSphereImpact queries: each triangle's bounding sphere and the
/// mesh's box, found once. It refers to `mesh`, which must outlive it unchanged. Queries on one
/// target may run at once from several threads.
class SphereImpactTarget {
public:
  explicit SphereImpactTarget(const TriangleMesh& mesh);
  /// predictSphereImpact(mesh, center, radius, velocity), with the same result and errors. Without
  /// `test_inside`, a sphere that touches nothing is not tested for lying wholly inside (the winding
  /// number, a pass over every triangle): for a caller that knows it is outside (a path swept in
  /// pieces, from the end of a piece that hit nothing).
  Result<Impact> predict(const Vec3& center, double radius, const Vec3& velocity, bool test_inside = true) const;

private:
  const TriangleMesh* mesh_;
  std::vector<Vec3> centre_;  // per triangle: the centroid of its corners
  std::vector<double> reach_; // per triangle: its farthest corner from centre_
  Aabb box_;
};

/// The object falls from rest along −`up` (unit) under gravity `g` (> 0, length units / s²) until its
/// lowest point, `height` above the ground (length units), touches it. The contact is that lowest
/// vertex (the first in index order among equals), the normal is −`up` (toward the ground), the speed sqrt(2 g height).
/// @return InvalidArgument for negative height, non-positive g or a zero `up`; EmptyMesh without triangles.
Result<Impact> predictDrop(const TriangleMesh& mesh, const Vec3& up, double height, double g = 9.81);

} // namespace cleave::mesh

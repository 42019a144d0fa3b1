/// @file convex_cell.hpp
/// @brief A convex polyhedron as an intersection of half-spaces: the shape of a Voronoi cell.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <algorithm>
#include <limits>
#include <vector>

namespace cleave::mesh {

/// The half-space n·x <= offset, with n a unit vector pointing out of the cell (length units).
struct Plane {
  Vec3 normal{0.0, 0.0, 1.0};
  double offset = 0;
  /// normal · p − offset, summed as Eigen's dot sums (x, then y, then z): the same bits.
  double signedDistance(const Vec3& p) const {
    return normal.x() * p.x() + normal.y() * p.y() + normal.z() * p.z() - offset;
  }
};

/// Intersection of half-spaces. An empty plane list is all of space.
struct ConvexCell {
  std::vector<Plane> planes;

  /// max over the planes of their signed distances: negative inside, positive outside. Exact on the
  /// faces; inside it is the true distance, outside near edges and corners it underestimates it.
  double signedDistance(const Vec3& p) const {
    double d = -std::numeric_limits<double>::infinity();
    for (const Plane& pl : planes) d = std::max(d, pl.signedDistance(p));
    return d;
  }
  bool contains(const Vec3& p) const { return signedDistance(p) <= 0; }

  /// The axis-aligned box [min, max] as a cell of six planes. Precondition: min <= max.
  static ConvexCell box(const Vec3& min, const Vec3& max);
};

} // namespace cleave::mesh

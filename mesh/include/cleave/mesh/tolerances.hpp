/// @file tolerances.hpp
/// @brief Every geometric tolerance of the mesh stage, in one place, relative to the object's size.
///
/// A tolerance is never a bare literal in the code: it is one of the relative factors below, scaled by
/// the bounding-box diagonal of the object it applies to (Manifold's habit: each body carries its own
/// epsilon).
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

namespace cleave::mesh {

/// Relative factors (dimensionless, multiplied by the bounding-box diagonal).
struct RelativeTolerance {
  /// Two vertices closer than this are the same point (weld, duplicate-vertex diagnostics).
  /// 1e-6 is above the rounding of coordinates written with 7 significant digits, the usual worst case
  /// in real files, and far below any feature a fracture tool must keep.
  static constexpr double kWeld = 1e-6;
  /// A triangle whose height over its longest edge is below this is degenerate (a needle or a cap).
  /// Equal to the weld distance: dropping such a triangle moves the surface by less than a weld does.
  static constexpr double kDegenerateHeight = kWeld;
  /// Dropping needles whose neighbours are needles too (two along one edge) leaves a slit: open edges
  /// whose corners lie on one another's edges. A corner within this of an open edge is split into it,
  /// which zips the slit. Twice the degenerate height: both needles' corners are within it of the edge.
  static constexpr double kSlitReach = 2 * kDegenerateHeight;
  /// Coordinates of a soup closer than this along one axis are one value (snapAxisCoordinates, before
  /// the solid's arrangement): the weld distance, per axis. Above the single-precision rounding of
  /// coordinates (6e-8 of their size) that leaves axis-aligned faces a modeller meant to be coplanar a
  /// few ulps apart.
  static constexpr double kAxisSnap = kWeld;
  /// Volumes below this fraction of the bounding-box volume count as zero (mass properties, orientation).
  static constexpr double kZeroVolume = 1e-12;
};

/// The range of coordinates cleave takes (absolute, in the file's units): beyond it, products that the
/// stages form (areas, volumes, inertia: up to the fifth power of a length) would overflow a double or
/// lose every digit, so the loader refuses the file instead of printing inf or NaN. 1e15 keeps a fifth
/// power (1e75) and any difference of two coordinates far inside a double's range; a file in
/// millimetres may span 1e12 m.
inline constexpr double kMaxCoordinate = 1e15;

/// Absolute tolerances of one object, derived from its bounding box.
struct Tolerances {
  double weld = 0;              ///< length units
  double degenerate_height = 0; ///< length units
  double zero_volume = 0;       ///< length³

  /// Precondition: a non-empty box. A box of zero size yields zero tolerances (every comparison exact).
  static Tolerances forBounds(const Aabb& box) {
    const double d = box.diagonal();
    Tolerances t;
    t.weld = RelativeTolerance::kWeld * d;
    t.degenerate_height = RelativeTolerance::kDegenerateHeight * d;
    t.zero_volume = RelativeTolerance::kZeroVolume * d * d * d;
    return t;
  }
};

} // namespace cleave::mesh

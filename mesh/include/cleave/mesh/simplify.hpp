// Fewer triangles for a closed surface that a mesher made finer than its shape needs.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <cstddef>
#include <string>

namespace cleave::mesh {

/// What `simplifyClosed` did.
struct SimplifyReport {
  std::size_t triangles_before = 0;
  std::size_t triangles_after = 0; ///< equal to triangles_before where the result was refused
  double volume_change = 0;        ///< signed, length³: the result's volume minus the input's
  bool simplified = false;         ///< false: the input came back unchanged, for `why`
  std::string why;                 ///< why the input came back unchanged (empty where it did not)
  bool self_intersecting = false;  ///< refused because the result intersects itself (a smaller bound may do)
};

/// Collapses edges of a closed, outward-oriented 2-manifold (CGAL's edge collapse; each collapse
/// costed by Garland and Heckbert's plane quadric at Lindstrom and Turk's placement, which keeps the
/// volume) for as long as the cheapest stays within `max_error` of the planes of every input face it has
/// absorbed, so flat and gently curved regions (a level set's cap on a cell's plane, a petal's sides)
/// lose most of their triangles while creases stay. A collapse is refused where it would turn a
/// triangle about it, make one thinner than 1/20 (height over longest edge; or than it was, where it was
/// thinner already), or leave a vertex in more than 12 triangles. The result is kept only where it is still a closed,
/// consistently oriented 2-manifold with no more degenerate triangles (Tolerances::degenerate_height of its box) than
/// the input and no self-intersections (exact predicates), and its volume is within `max_volume_change` of the input's;
/// otherwise the input comes back unchanged and the report says why. `source` of every result triangle is the input's
/// first triangle's (the caller's surfaces have one source throughout: a re-extraction's kUnknownSource). Units: the
/// mesh's; `max_error` and `max_volume_change` > 0 and finite. Deterministic (one thread). Never throws.
/// @return InvalidArgument for a structurally invalid mesh or a bound that is not positive and finite.
Result<TriangleMesh> simplifyClosed(const TriangleMesh& mesh, double max_error, double max_volume_change,
                                    SimplifyReport* report = nullptr);

} // namespace cleave::mesh

/// @file repair.hpp
/// @brief Repair that never changes the shape beyond the weld tolerance: weld, drop degenerate and
///        duplicate triangles, orient every component consistently and outward.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <string>
#include <vector>

namespace cleave::mesh {

struct RepairOptions {
  bool weld = true;              ///< merge vertices within the weld distance
  bool drop_degenerate = true;   ///< remove needles and caps, splitting the neighbour at T-junctions
  bool drop_duplicates = true;   ///< remove repeated triangles
  bool orient = true;            ///< make orientation consistent and outward per component
  bool drop_unreferenced = true; ///< remove vertices no triangle uses
  /// Weld distance relative to the bounding-box diagonal (default RelativeTolerance::kWeld).
  double weld_relative = -1;
};

/// What the repair changed. Every change is counted; `actions` says it in words.
struct RepairReport {
  std::size_t vertices_welded = 0;
  double max_vertex_shift = 0;                 ///< largest distance a vertex moved (length units), <= weld distance
  std::size_t collapsed_triangles_dropped = 0; ///< two corners welded into one
  std::size_t degenerate_triangles_dropped = 0;
  std::size_t tjunction_splits = 0; ///< neighbours split where a dropped needle's middle corner lay
  std::size_t duplicate_triangles_dropped = 0;
  std::size_t triangles_flipped = 0; ///< orientation changed
  std::size_t components = 0;
  std::size_t components_inverted = 0;   ///< whole components turned inside out (e.g. head.off)
  std::size_t components_nested = 0;     ///< closed components found inside another (cavities)
  std::size_t orientation_conflicts = 0; ///< edges left inconsistent (non-orientable surfaces)
  std::size_t unreferenced_vertices_dropped = 0;
  double weld_tolerance = 0;
  std::vector<std::string> actions;
  bool changed() const { return !actions.empty(); }
};

struct RepairedMesh {
  TriangleMesh mesh;
  RepairReport report;
};

/// Repair `mesh` (see RepairOptions). Source ids travel with their triangles; triangles added by
/// T-junction splits keep the id of the triangle they were split from.
///
/// Outward means: for every closed component, positive enclosed volume, or negative when it lies inside
/// another closed component (an inner wall of a cavity). Open components are turned so that their
/// signed volume about their own bounding-box centre is positive.
/// @return InvalidArgument when the mesh is structurally invalid (bad index, non-finite coordinate).
Result<RepairedMesh> repair(const TriangleMesh& mesh, const RepairOptions& options = {});

/// What snapAxisCoordinates changed.
struct AxisSnapReport {
  std::size_t coordinates_moved = 0; ///< vertex coordinates (x, y or z) set to a neighbour's value
  std::size_t vertices_merged = 0;   ///< vertices that came to coincide with another, merged
  std::size_t triangles_dropped = 0; ///< triangles collapsed by the merge
  double largest_move = 0;           ///< length units, at most the tolerance per axis
};

/// Makes coordinates that differ by rounding alone equal, axis by axis: the values of one axis, sorted, fall into
/// runs that span at most `tolerance` (length units), each run starting at its smallest value; where at least three
/// vertices hold the run's most common value (an axis-aligned face), every coordinate of the run is set to it (the
/// smallest such value on a tie). Faces a modeller meant to be coplanar and axis-aligned, written through single
/// precision (21, 20.999998 and 21.000002), become coplanar, so the solid's arrangement merges them instead of
/// cutting slivers between them. Vertices that then coincide are merged and the triangles that collapse are
/// dropped; source ids travel with their triangles, the vertices are renumbered in order of first use. A mesh whose
/// coordinates are all further apart than `tolerance` comes back as it is. Precondition: isStructurallyValid(mesh),
/// tolerance >= 0. Deterministic; never throws.
TriangleMesh snapAxisCoordinates(const TriangleMesh& mesh, double tolerance, AxisSnapReport* report = nullptr);

} // namespace cleave::mesh

namespace cleave::mesh {

/// What hole filling did.
struct HoleFillReport {
  std::size_t holes = 0; ///< boundary loops closed
  std::size_t triangles_added = 0;
  std::size_t vertices_added = 0; ///< one centre per loop longer than three edges
  double area_added = 0;          ///< length²
};

/// Source id of the triangles that fill holes.
inline constexpr std::uint32_t kHoleFillSource = 0xfffffffeu;

/// Closes every loop of the surface's boundary chain (directed edges whose reverse is missing, counted
/// with multiplicity, so fins and orientation seams count too) with a fan around the loop's centroid,
/// oriented to match its neighbours. The result is closed in the edge sense; where a loop is far from
/// planar the fan approximates the w = 1/2 surface across the hole, which the level set then checks.
/// Precondition: isStructurallyValid(mesh). Deterministic. A closed mesh is returned unchanged.
TriangleMesh fillHoles(const TriangleMesh& mesh, HoleFillReport* report = nullptr);

} // namespace cleave::mesh

/// @file diagnostics.hpp
/// @brief What a user needs to know before trusting a mesh: topology, orientation, degeneracies,
///        duplicates, self-intersections, closedness, volume.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

namespace cleave::mesh {

struct DiagnoseOptions {
  /// Self-intersection search (CGAL boxes + exact predicates). O(n log n) but the slowest check.
  bool check_self_intersections = true;
};

/// Counts and flags of one mesh, as given (before any repair).
///
/// Topology counts use the indices as they are. Duplicate vertices and self-intersections use the weld
/// tolerance (`Tolerances::weld`): two triangles meeting at near-coincident vertices touch, they do not
/// intersect.
struct MeshDiagnostics {
  std::size_t vertices = 0;
  std::size_t triangles = 0;
  std::size_t unreferenced_vertices = 0;
  std::size_t components = 0;           ///< connected through shared vertices
  std::size_t boundary_edges = 0;       ///< edges with one triangle
  std::size_t nonmanifold_edges = 0;    ///< edges with three or more triangles
  std::size_t nonmanifold_vertices = 0; ///< vertices whose triangles form more than one fan
  std::size_t inconsistent_edges = 0;   ///< two-triangle edges traversed the same way by both
  std::size_t degenerate_triangles = 0; ///< repeated index, or height below the degenerate tolerance
  std::size_t duplicate_triangles = 0;  ///< same three vertices as an earlier triangle (either winding)
  std::size_t duplicate_vertices = 0;   ///< within the weld distance of an earlier vertex
  bool self_intersection_checked = false;
  std::size_t self_intersecting_pairs = 0; ///< pairs of triangles that cross or overlap
  bool self_intersecting = false;
  bool closed = false;   ///< no boundary and no non-manifold edge (a watertight 2-manifold surface)
  bool oriented = false; ///< no inconsistent edge
  /// Signed volume by the divergence theorem (length³). The enclosed volume when the mesh is closed
  /// and outward-oriented; negative for an inverted mesh; only indicative for an open mesh.
  double signed_volume = 0;
  double surface_area = 0; ///< length²
  Aabb bounds;             ///< of the referenced vertices
  double weld_tolerance = 0;
};

/// Diagnose `mesh`. Precondition: isStructurallyValid(mesh) (the loaders guarantee it).
/// Never fails: an empty mesh gives zero counts.
MeshDiagnostics diagnose(const TriangleMesh& mesh, const DiagnoseOptions& options = {});

/// The cheap part of `diagnose` that fracture needs, by vertex index (no welding): directed edges
/// without their reverse (open or inconsistently oriented) and directed edges used more than once
/// (non-manifold). `closed` means both are zero and there is at least one triangle.
struct EdgeTopology {
  std::size_t open_edges = 0;
  std::size_t nonmanifold_edges = 0;
  bool closed = false;
};
EdgeTopology edgeTopology(const TriangleMesh& mesh);

/// Pairs of triangles (i < j) that intersect other than along shared vertices or edges, sharing decided
/// after merging vertices within `weld` of each other. Degenerate triangles are skipped.
/// Exact predicates (CGAL), so the answer does not depend on rounding.
std::vector<std::pair<std::uint32_t, std::uint32_t>> selfIntersections(const TriangleMesh& mesh, double weld);

/// What segmentCrossing finds.
enum class Crossing : std::int8_t {
  kMisses,      ///< the segment and the triangle do not meet
  kFrontToBack, ///< through the interior from the side the normal (b − a) × (c − a) points to
  kBackToFront, ///< through the interior the other way
  kTouches,     ///< they meet otherwise: at an end of the segment, an edge or a corner, or in the plane
};

/// How the segment p→q meets the triangle abc. Along a path through the interior front to back, the
/// triangle's winding number rises by exactly 1 (it falls by 1 back to front); no other point of space
/// changes it discontinuously but the triangle's edges. Exact for any finite input (CGAL's filtered
/// predicates); a degenerate triangle gives kTouches where the segment meets its line or point, and
/// a degenerate segment (p = q) kTouches where p lies on the triangle.
Crossing segmentCrossing(const Vec3& p, const Vec3& q, const Vec3& a, const Vec3& b, const Vec3& c);

} // namespace cleave::mesh

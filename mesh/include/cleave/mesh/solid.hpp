/// @file solid.hpp
/// @brief The surface of the solid of any triangle soup: every intersection resolved exactly, and the
///        pieces kept across which the generalized winding number crosses 1/2.
#pragma once

#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace cleave::mesh {

/// What `solidSurface` found and did.
struct SolidReport {
  std::size_t input_triangles = 0;
  std::size_t intersecting_pairs = 0; ///< pairs of triangles that cross, touch beyond shared corners or overlap
  std::size_t triangles_split = 0;    ///< input triangles cut along intersection segments
  /// Pairs in general position (no corner on the other's plane, no edge through the other's rim): their
  /// cuts are found by exact predicates on the input and built as edge–plane crossings; the others by
  /// CGAL's exact triangle–triangle intersection.
  std::size_t generic_pairs = 0;
  std::size_t pieces = 0;            ///< triangles of the refined arrangement, coincident ones counted once
  std::size_t coincident_pieces = 0; ///< pieces that coincide with another (coplanar overlaps), merged
  std::size_t kept = 0;              ///< pieces on the solid's surface, as given
  std::size_t flipped = 0;           ///< pieces on the solid's surface, turned so the solid is behind them
  std::size_t inside = 0;            ///< dropped: solid on both sides (a part buried in another)
  std::size_t outside = 0;           ///< dropped: solid on neither side (a sheet's far part, a fin)
  std::size_t rounded_away = 0;      ///< pieces collapsed by welding corners within the weld distance
  /// Winding-number evaluations that labelled the pieces: two per patch where the soup is closed in the
  /// edge sense (see solidSurface), one per piece otherwise.
  std::size_t evaluations = 0;
  std::size_t coarse_evaluations = 0; ///< of `evaluations`, those the coarse winding number decided
  /// Patches whose two samples disagreed (a cut missed, a weld across parts): each of their pieces was
  /// evaluated on its own.
  std::size_t patches_split = 0;
  std::size_t boundary_edges = 0;    ///< directed edges of the result without their reverse
  std::size_t nonmanifold_edges = 0; ///< edges of the result used by more than two triangles
  bool closed = false;               ///< every directed edge of the result has exactly one reverse
  /// Set by callers that fill the result's holes and resolve it again: the second pass's pairs.
  std::size_t fill_pairs = 0;
  std::size_t fill_evaluations = 0; ///< set by the same callers: the second pass's `evaluations`
  bool changed = false;             ///< the result differs from the input
  /// Seconds: finding the intersecting pairs, splitting the cut triangles, welding and grouping the
  /// pieces, and labelling them by the winding number.
  double seconds_pairs = 0, seconds_split = 0, seconds_group = 0, seconds_label = 0;
};

/// Relative factors of the solid extraction (multiplied by the soup's bounding-box diagonal).
struct SolidTolerances {
  /// A piece's winding number is sampled this far behind it (at most; a quarter of the piece's
  /// smallest height where that is less), along its source triangle's normal. Far below any feature,
  /// far above the rounding of the sampling point.
  static constexpr double kProbe = 1e-7;
  /// Corners of the arrangement nearer than this are one vertex: the clip's weld (ClipTolerances), so
  /// that nothing the clip would merge stays apart here. Far above the rounding of a cut point (a few
  /// ulps), far below the input's own weld (RelativeTolerance::kWeld): gaps between parts a modeller
  /// left at 1e-6 stay gaps.
  static constexpr double kWeld = 1e-9;
};

/// A cheaper winding number of the same soup and a bound on its error (dimensionless): where its value
/// lies within 1/2 − error of an integer it labels a piece as the full one would, and the full one is
/// not evaluated. volume::WindingNumber::at with LevelSetOptions' sign_beta (1.2) is one, with error
/// sign_margin (0.25).
struct CoarseWinding {
  WindingFunction at;
  double error = 0.25;
};

/// The surface of the solid { p : w(p) > 1/2 } of a triangle soup, made only of pieces of the soup's
/// triangles.
///
/// Every pair of triangles that intersects beyond shared corners and edges (mesh::selfIntersections) is
/// intersected exactly (CGAL's exact constructions); each cut triangle is split along its segments by a
/// constrained triangulation in its plane, so the arrangement meets only at shared edges and corners.
/// Coincident pieces (coplanar overlaps) are merged with their signed multiplicity k. Each piece is then
/// labelled by `winding` sampled just behind it: w_behind, and w_front = w_behind − k (the jump across a
/// surface is exact). A piece is kept where exactly one side is inside (w > 1/2), turned so the inside
/// is behind it. Where the soup is closed in the edge sense (w an integer), the pieces joined across
/// edges that only they share form patches, each labelled by two samples (every piece of a patch whose
/// two samples disagree is sampled). New corners are rounded to doubles from their interval approximations and welded
/// to the corners within SolidTolerances::kWeld of the diagonal, input corners first; pieces that collapse in the weld
/// are dropped.
///
/// Where the soup is closed and free of intersections this returns it unchanged (up to dropping pieces
/// buried inside or lying outside). Where parts are open the result has boundary edges where the
/// w = 1/2 surface leaves the soup; `fillHoles` closes them.
///
/// Units: the soup's. `winding` is the soup's generalized winding number (for speed the hierarchical
/// volume::WindingNumber; mesh::windingNumber is the exact reference). `source` of every output
/// triangle is its input triangle's. Deterministic, whatever the thread count.
/// Preconditions: isStructurallyValid(soup), vertices welded (mesh::repair).
/// `known_pairs`, when given, must be selfIntersections(soup, 0) (a caller that already has them).
/// @return InvalidArgument for a structurally invalid soup; EmptyMesh for a soup without triangles.
Result<TriangleMesh> solidSurface(const TriangleMesh& soup, const WindingFunction& winding,
                                  SolidReport* report = nullptr, const CoarseWinding* coarse = nullptr,
                                  const std::vector<std::pair<std::uint32_t, std::uint32_t>>* known_pairs = nullptr);

} // namespace cleave::mesh

namespace cleave::mesh {

/// A fragment split into its connected solids: triangles joined across shared edges form a shell; each
/// shell of positive volume is a solid of its own, and a shell of negative volume (a cavity's wall)
/// goes with the smallest solid whose winding number at the cavity's first corner exceeds 1/2 (with the
/// largest solid if none holds it). A shell holding under 1e-4 of the largest shell's volume (a crumb
/// of surface in a cell's corner) also stays with the largest solid, so that a solid splits the same
/// way again. At an edge of more than two triangles (solids touching along it) the triangles are
/// paired around the edge, so the solids come apart there. Triangle order, source ids, cap tags and
/// UVs are kept within each solid; unused vertices are dropped. Solids come in the order of their
/// first triangle. Each solid's pinches are then unzipped (unzipPinches), so a solid that touches
/// itself along an edge or at a corner is a closed 2-manifold too. A fragment of one shell comes back
/// whole (one element), its pinches unzipped. Deterministic. Units:
/// the fragment's. Precondition: the fragment's per-triangle arrays match its mesh (otherwise it comes
/// back whole).
std::vector<Fragment> splitSolids(const Fragment& fragment);

/// Makes a surface that touches itself a 2-manifold in the index sense: at an edge of more than two
/// triangles whose directions alternate about it (a solid pinched along the edge), the triangles are
/// paired across the solid sectors as splitSolids pairs them; then every vertex gets one copy, at the
/// same position, per fan of its triangles joined across its edges (a pinched edge's ends, a corner
/// where two parts of a solid meet). Open, misoriented and non-alternating edges keep their triangles
/// joined, so such a surface stays as open as it was. Geometry, triangle order and the per-triangle
/// arrays are unchanged; copies are appended after the existing vertices (deterministic). Returns the
/// number of vertex copies made (0 for a 2-manifold). Never throws.
std::size_t unzipPinches(TriangleMesh& m);

} // namespace cleave::mesh

namespace cleave::mesh {

/// What `shellOpenParts` did.
struct ShellReport {
  std::size_t parts = 0;          ///< edge-connected parts of the input
  std::size_t open_parts = 0;     ///< parts with boundary edges, each turned into a shell
  std::size_t boundary_edges = 0; ///< of the open parts, each stitched by a wall of two triangles
};

/// Gives every open part of `mesh` (an edge-connected component with boundary edges: a sheet, a card,
/// a single-sided wall, a bin open at the top) a thickness: the part is copied `thickness`/2 to either
/// side along its vertex normals (mitred, so flat regions are exactly `thickness` thick; at most 1.5
/// `thickness` at a sharp corner), the inner copy turned, and the two joined along the boundary by
/// walls. Closed parts stay as they are. Where offsets cross (a crease tighter than the thickness) the
/// result self-intersects; solidSurface resolves that. Source ids are the original triangle's.
/// Units: the mesh's; `thickness` > 0 and finite. Deterministic.
/// Precondition: isStructurallyValid(mesh), welded (mesh::repair).
/// @return InvalidArgument for a thickness that is not positive and finite.
Result<TriangleMesh> shellOpenParts(const TriangleMesh& mesh, double thickness, ShellReport* report = nullptr);

/// What `openPartsOutside` found.
struct OpenPartsReport {
  std::size_t parts = 0;             ///< edge-connected parts of the soup
  std::size_t open_parts = 0;        ///< parts with boundary edges
  std::size_t outside_parts = 0;     ///< open parts that bound no solid
  std::size_t outside_triangles = 0; ///< the triangles of those parts
  double outside_area = 0;           ///< their area (the soup's units, squared)
  double area = 0;                   ///< the whole soup's area (the soup's units, squared)
};

/// The open parts of a soup that bound no part of its solid { p : w(p) > 1/2 }: sheets, cards,
/// single-sided walls and petals that stand apart, which solidSurface drops whole as lying outside and
/// which shellOpenParts would give a thickness. Each open part (an edge-connected component with
/// boundary edges) is judged at its 8 largest triangles (the first in order among equals): `winding` is
/// sampled just in front of and just behind each centroid (SolidTolerances::kProbe of the diagonal, a
/// quarter of the triangle's height where that is less), and the part bounds nothing where the samples
/// with w <= 1/2 on both sides hold more than half of its sampled area. A part partly outside and
/// partly on the solid's surface is not counted. Units: the soup's. Deterministic, whatever the thread
/// count. Preconditions: vertices welded (mesh::repair); `winding` is the soup's winding number.
/// A structurally invalid or empty soup gives an empty report.
OpenPartsReport openPartsOutside(const TriangleMesh& soup, const WindingFunction& winding);

} // namespace cleave::mesh

/// @file voronoi.hpp
/// @brief Voronoi cells of seed points (the dual of CGAL's 3D Delaunay triangulation), clipped to a box,
///        as convex polyhedra with their planes, face polygons and neighbours.
///
/// CGAL stays in voronoi.cpp. Degenerate seed sets are normal input: duplicates (merged, counted), one
/// seed (the box), two seeds (one bisector), collinear, coplanar and cospherical seeds (a regular grid).
#pragma once

#include <cleave/mesh/convex_cell.hpp>
#include <cleave/mesh/result.hpp>

#include <span>

namespace cleave::mesh {

/// One face of a convex polytope: a convex polygon on one of its planes.
struct CellFace {
  std::uint32_t plane = 0;   ///< index into ConvexCell::planes
  std::vector<Vec3> corners; ///< counter-clockwise seen from outside (around the plane's normal)
  /// corner_planes[i]: the three planes (sorted) whose intersection is corners[i]; edge i runs from
  /// corners[i] to corners[i+1] along the plane edge_planes[i] (besides `plane`).
  std::vector<std::array<std::uint32_t, 3>> corner_planes;
  std::vector<std::uint32_t> edge_planes;
  double area = 0; ///< length²
};

/// A bounded convex cell with its faces. Planes that do not bound a face of positive area are kept in
/// `cell` but have no CellFace.
struct CellPolytope {
  ConvexCell cell;
  std::vector<CellFace> faces;
  Aabb bounds;       ///< of the corners
  double volume = 0; ///< length³, by the divergence theorem over the faces
};

/// The faces of a cell. Precondition: the planes bound a finite region (include a box's six planes).
/// `snap` (length units) is the distance under which a corner counts as lying on a plane; pass
/// Tolerances::forBounds(box).weld-scale values, not zero, so that four planes through one point (a
/// regular grid's Voronoi vertices) give one corner. An empty cell has no faces.
CellPolytope makePolytope(const ConvexCell& cell, double snap);

/// One Voronoi cell: the seed it belongs to, the cell (its bisector planes, then the box's), and per
/// plane the neighbouring cell's index or -1 for a box plane.
struct VoronoiCell {
  std::uint32_t seed = 0; ///< index into VoronoiDiagram::seeds
  CellPolytope polytope;
  std::vector<std::int64_t> neighbours; ///< one per plane of polytope.cell
};

struct VoronoiDiagram {
  std::vector<Vec3> seeds;              ///< distinct seeds, in order of first appearance
  std::vector<std::uint32_t> seed_cell; ///< for every input seed, the cell it ended up in (duplicates share)
  std::vector<VoronoiCell> cells;       ///< one per distinct seed, same order as `seeds`
  std::size_t duplicate_seeds = 0;      ///< input seeds bit-identical to an earlier one
  int delaunay_dimension = 0;           ///< 0 to 3: the affine dimension of the seed set
  double volume_error = 0;              ///< |Σ cell volumes − box volume| / box volume: the stage's error measure
};

/// Voronoi cells of `seeds` clipped to `box`. Seeds outside the box are clipped like the rest (their
/// cell may be empty: it then has no faces).
/// @return EmptyMesh-free errors: InvalidArgument for no seeds, an empty box or a non-finite seed.
Result<VoronoiDiagram> voronoiCells(std::span<const Vec3> seeds, const Aabb& box);

} // namespace cleave::mesh

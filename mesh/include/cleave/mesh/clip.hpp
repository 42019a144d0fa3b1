/// @file clip.hpp
/// @brief Boolean intersection of a triangle mesh with a convex cell: the mesh's surface clipped to the
///        cell plus cap polygons on the cell's faces wherever the cell lies inside the object.
///
/// Vertices are identified symbolically (a mesh vertex, a mesh edge on a plane, a triangle on two
/// planes, three planes), so the pieces of one fragment meet exactly, without a tolerance, and
/// neighbouring triangles take the same decisions. Caps are triangulated with CGAL's constrained
/// Delaunay triangulation and kept region by region where the winding number says "inside", which is
/// what decides caps on a messy mesh (holes, overlaps), not the closure of cut loops.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/voronoi.hpp>

#include <functional>
#include <memory>

namespace cleave::mesh {

/// A BSP tree over a mesh's triangles with axis-aligned splitting planes (a k-d tree) and a tight box
/// per node. Built once per object; each cell query walks only the nodes whose box meets the cell, and
/// takes whole subtrees that lie inside it without testing their triangles.
class TriangleBsp {
public:
  /// Precondition: isStructurallyValid(mesh). The tree refers to `mesh`, which must outlive it.
  explicit TriangleBsp(const TriangleMesh& mesh, int leaf_size = 8);
  TriangleBsp(TriangleBsp&&) noexcept;
  ~TriangleBsp();

  /// Triangles that lie wholly inside `cell` (every corner farther inside than `snap`) go to `whole`;
  /// the others that may meet it go to `straddling`. Both lists are in increasing triangle order.
  void query(const ConvexCell& cell, double snap, std::vector<std::uint32_t>& whole,
             std::vector<std::uint32_t>& straddling) const;

  std::size_t nodeCount() const;
  const TriangleMesh& mesh() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Winding number of the object at a point (dimensionless; > 1/2 is inside).
using WindingFunction = std::function<double(const Vec3&)>;

/// Length scales of clipping, from the object's size (see Tolerances).
struct ClipTolerances {
  double snap = 0;  ///< a vertex closer than this to a plane lies on it (length units)
  double probe = 0; ///< cap regions are classified this far inside the cell, off the plane (length units)
  double weld = 0;  ///< corners of one fragment nearer than this are one vertex (length units)
  static ClipTolerances forBounds(const Aabb& object);
};

/// A fragment: a closed mesh with its fracture faces tagged.
struct Fragment {
  TriangleMesh mesh;                    ///< `source` is the input's face id; caps carry kCapSource
  std::vector<std::uint8_t> cap;        ///< per triangle: 1 on a fracture (cap) face
  std::vector<std::array<float, 6>> uv; ///< per triangle: planar (u,v) of its corners on caps, 0 elsewhere
  static constexpr std::uint32_t kCapSource = 0xffffffffu;
};

/// What clipping one cell found.
struct ClipReport {
  std::size_t whole_triangles = 0;   ///< taken without clipping
  std::size_t clipped_triangles = 0; ///< cut by at least one plane
  std::size_t cap_triangles = 0;
  std::size_t welded_vertices = 0;   ///< symbolic vertices that met another within the weld distance
  std::size_t open_edges = 0;        ///< directed edges without their opposite (0 for a closed fragment)
  std::size_t nonmanifold_edges = 0; ///< directed edges used more than once
  std::size_t degenerate_triangles = 0;
  bool closed = false; ///< every edge used once in each direction: a closed, oriented 2-manifold (edges)
  /// Every edge used as often in one direction as in the other: closed, but possibly with edges where
  /// solids touch (more than two triangles), which splitSolids separates.
  bool balanced = false;
  double volume = 0; ///< signed, by the divergence theorem (length³)
  double area = 0;   ///< surface area (length²)
};

/// The mesh ∩ cell. `uv_scale` (length units) is the size of one unit of cap texture space.
/// The result may be empty (no triangles) when the cell holds none of the object, or open when the
/// input is messy; `report.closed` says which. Never throws; deterministic.
Fragment clipToCell(const TriangleBsp& bsp, const CellPolytope& cell, const WindingFunction& winding,
                    const ClipTolerances& tolerances, double uv_scale, ClipReport& report);

/// What removeSlivers found and did.
struct SliverReport {
  std::size_t found = 0;     ///< slivers in the fragment as given
  std::size_t flipped = 0;   ///< edges flipped (a cap's long edge)
  std::size_t collapsed = 0; ///< edges collapsed (a needle's short edge, or a thin strip's), and closed
                             ///< pieces of slivers only that enclosed no volume, dropped
  std::size_t left = 0;      ///< slivers no allowed change could remove
};

/// Removes sliver triangles from an oriented fragment or surface: those whose height over their longest
/// edge is at most `height` (length units; diagnose() counts Tolerances::degenerate_height of the
/// fragment's own box). A cap (a corner next to the opposite edge) has that edge flipped with the
/// triangle across it, its corner first moved onto the edge within its own plane where the edge is a
/// crease; a needle (an edge at most `height` long), or a cap in a strip too thin for any flip, has its
/// short edge collapsed into whichever end moves the surface less. A change is made only where the result stays a
/// closed, oriented 2-manifold, makes no new sliver, turns no triangle over, and moves the enclosed volume by at most
/// `volume` (length³): flips within one planar cap or one input face, collapses of a needle lying
/// flat. A closed piece made of slivers alone, enclosing at most `volume`, is dropped. Cap tags,
/// source ids and UVs follow the triangles; vertices no triangle uses are dropped.
/// Deterministic. Works on any surface: the vertices of an edge not used exactly once in each
/// direction (a rim, a fin, an edge where two solids touch) are locked, and nothing that touches them
/// changes (their slivers are counted as left). A fragment whose per-triangle arrays do not match its
/// mesh is left as it is, with nothing counted.
SliverReport removeSlivers(Fragment& fragment, double height, double volume);

} // namespace cleave::mesh

/// @file level_set.hpp
/// @brief OpenVDB signed-distance level set of a (possibly messy) triangle mesh, signed by the
///        generalized winding number: O(1) inside and distance queries, volumes, volumes inside convex
///        cells, and re-extraction of a cell's part of the solid as a closed mesh.
///
/// OpenVDB stays out of this header (it compiles slowly); the grid lives behind a pointer.
#pragma once

#include <cleave/mesh/convex_cell.hpp>
#include <cleave/mesh/progress.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>
#include <cleave/volume/winding_number.hpp>

#include <memory>

namespace cleave::volume {

struct LevelSetOptions {
  /// Voxel edge (length units). 0 means bounding-box diagonal / resolution.
  double voxel_size = 0;
  /// Voxels along the bounding-box diagonal when voxel_size is 0 (default: diagonal / 256).
  int resolution = 256;
  /// Narrow band on each side of the surface, in voxels (>= 2). Beyond it, values are ±band (clamped).
  double half_width = 2;
  /// Expansion threshold for the first, coarse winding-number pass that signs voxels (dimensionless,
  /// see WindingNumberOptions::beta). Measured on bunny00 at band points: worst error 0.095, 2.7x
  /// cheaper than beta 2.
  double sign_beta = 1.2;
  /// A coarse answer within this of 1/2 is evaluated again with `winding.beta` (dimensionless; must
  /// exceed the coarse pass's error, so that no sign it settles can be wrong).
  double sign_margin = 0.25;
  /// A solid must reach this winding number somewhere more than a voxel inside (dimensionless): 1 deep
  /// inside a closed surface, 5/6 in a cube missing a face, but only a little over 1/2 in the lens
  /// beside a curved open sheet, which is not an object.
  double solid_winding = 0.75;
  /// Refuse grids whose estimated memory exceeds this (bytes).
  double memory_budget_bytes = 4.0 * (1ull << 30);
  WindingNumberOptions winding;
  /// Stage "level set": 0 at the start, about 1% steps while the voxels are signed, 1 at the end.
  /// Returning false stops the build with ErrorCode::Cancelled.
  Progress progress;
  /// Worker threads; 0: those of the calling context (all cores by default). The grid does not depend
  /// on it. Negative: InvalidArgument.
  int threads = 0;
};

/// What building the level set cost and found, stage by stage.
struct LevelSetReport {
  double voxel_size = 0;
  std::size_t active_voxels = 0;
  std::size_t band_voxels_signed = 0;  ///< winding-number evaluations for leaf voxels (the rest are carried)
  std::size_t tiles_signed = 0;        ///< winding-number evaluations on interior/exterior tiles
  std::size_t refined_evaluations = 0; ///< coarse answers near 1/2 evaluated again at full accuracy
  std::size_t boundary_edges = 0;      ///< edges where the surface's orientation does not cancel (holes)
  std::size_t boundary_leaves = 0;     ///< leaves near those edges, where w changes fast off the surface
  std::size_t voxels_carried = 0;      ///< leaf voxels signed by a neighbour's w, the exact crossings of
                                       ///< the step between them and a bound on w's gradient, without an
                                       ///< evaluation of their own
  double estimated_bytes = 0;          ///< the memory estimate checked against the budget
  double deep_winding = 0;             ///< largest winding number seen more than a voxel inside
  double seconds_band = 0;             ///< unsigned distance band (OpenVDB)
  double seconds_winding_tree = 0;     ///< building the winding-number tree
  double seconds_sign = 0;             ///< signing band voxels and tiles
};

/// A signed-distance grid: negative inside, with the sign decided by winding number > 1/2.
class LevelSet {
public:
  /// Build from a mesh: OpenVDB's unsigned distance in a narrow band, then every voxel of every leaf
  /// and every tile signed by the fast winding number (so holes do not leak the sign the way ray parity
  /// and exterior flood fill do). Orientation matters: repair flipped patches first (mesh::repair).
  /// Precondition: mesh::isStructurallyValid(mesh).
  /// Within a leaf, w found at one voxel is carried from voxel to voxel by the exact count of triangle
  /// crossings between them, while a bound on its gradient off the surface (from the boundary edges:
  /// zero for a closed surface) keeps it clear of 1/2; near holes, where w changes fast without
  /// crossing the surface, voxels are evaluated one by one.
  /// @return EmptyMesh for a mesh without triangles; NonFiniteInput for NaN or infinite coordinates;
  ///         InvalidArgument for a non-positive voxel size, a grid over 2^20 voxels along an axis or one
  ///         whose estimated memory exceeds the budget (the message gives the estimate); Degenerate when
  ///         no voxel lies more than a voxel deep inside (an open sheet, a plane, a single triangle, or
  ///         a solid thinner than two voxels), or w never reaches `solid_winding` there: "no interior";
  ///         InvalidArgument for a negative thread count; Cancelled when the progress callback says stop.
  static Result<LevelSet> fromMesh(const mesh::TriangleMesh& mesh, const LevelSetOptions& options = {});

  LevelSet(LevelSet&&) noexcept;
  LevelSet& operator=(LevelSet&&) noexcept;
  ~LevelSet();

  double voxelSize() const;
  std::size_t activeVoxelCount() const;
  const LevelSetReport& report() const;

  /// Signed distance at p (length units), trilinear; clamped to ±half_width·voxel beyond the band.
  double distance(const mesh::Vec3& p) const;
  /// distance(p) < 0. O(1).
  bool inside(const mesh::Vec3& p) const;
  /// The centres (length units) of the band's voxels inside the surface (φ < 0), in the grid's fixed
  /// order; the interior beyond the band, held as tiles, is not listed. Empty for a grid with none.
  /// O(active voxels) time and memory.
  std::vector<mesh::Vec3> insideVoxelCentres() const;

  /// Enclosed volume (length³): Σ over voxels of a smoothed Heaviside of φ, one voxel wide. A count
  /// of voxels, not a surface integral over the zero crossing (OpenVDB's LevelSetMeasure), which is
  /// wrong wherever the band is open, as it is across a mesh's holes. Deterministic.
  double volume() const;

  /// Volume of the solid inside `cell` (length³): Σ over voxels of a smoothed Heaviside of
  /// max(φ, cell distance), one voxel wide. The reference that validates clipped fragments.
  double volumeInside(const mesh::ConvexCell& cell) const;
  /// The same, summed only over voxels within `bounds` (grown by two voxels): precondition, the cell
  /// lies inside `bounds`. Cost in proportion to the box, not to the whole grid.
  double volumeInside(const mesh::ConvexCell& cell, const mesh::Aabb& bounds) const;

  /// The generalized winding number of the mesh at `p` (world coordinates; dimensionless), from the
  /// evaluator the grid was signed with (built once per object; reuse it for every later inside test
  /// instead of building another). Thread-safe.
  double winding(const mesh::Vec3& p) const;

  /// The solid ∩ cell as a closed, outward-oriented triangle mesh (OpenVDB volumeToMesh of
  /// max(φ, cell distance)). `adaptivity` in [0, 1] merges flat regions (0: none).
  /// @return Degenerate when the cell holds none of the solid.
  Result<mesh::TriangleMesh> extract(const mesh::ConvexCell& cell, double adaptivity = 0) const;
  /// The same over voxels within `bounds` (grown by two voxels) only; precondition: the cell lies inside.
  /// `grow` (length units, |grow| ≤ 2 voxels) moves the solid's surface outward (inward when negative)
  /// before the cut, max(φ − grow, cell distance): the cell's faces stay where they are.
  Result<mesh::TriangleMesh> extract(const mesh::ConvexCell& cell, const mesh::Aabb& bounds, double adaptivity = 0,
                                     double grow = 0) const;

  /// FNV-1a hash of every voxel's and tile's coordinate, depth and value bits, in tree order:
  /// equal hashes mean bit-identical grids (the determinism check across thread counts).
  std::uint64_t stateHash() const;

  /// Write the grid to a .vdb file, atomically. A mesh too small for OpenVDB's transforms (a voxel
  /// under 1.44e-5 units) or too far from the origin for its 32-bit voxel indices is gridded scaled by
  /// a power of two and moved; the file then holds that grid, with the world's origin and the scale in
  /// its metadata ("cleave_world_origin", "cleave_world_scale": world = grid / scale + origin).
  /// @return IoError on failure.
  Status write(const std::string& path) const;

private:
  struct Impl;
  explicit LevelSet(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// The unsigned distance to a triangle soup within a band: the field a static collider's contacts are
/// found in (sim::EventCollider). Any soup will do (open, single-sided, self-intersecting parts): no
/// inside is decided, only how far a point is from the nearest triangle. Built from OpenVDB's tree of
/// exact point-triangle distances at voxel centres; between them it is trilinear (distance(p)), so
/// that the surface reads up to half a voxel thick where it passes between voxel centres; the
/// gradient's overload is exact, from the triangles the band lists near p. Move-only; thread-safe
/// to query.
class DistanceField {
public:
  /// @param mesh the soup (any units; the field's are the same).
  /// @param voxel edge length, > 0 and finite.
  /// @param reach the band's half width, >= 2 voxels (length units): distances up to it are held,
  ///        beyond it (and outside bounds()) distance() reads `reach`.
  /// @param budget_voxels refuse a band estimated to hold more voxels than this.
  /// @param domain when not empty, only the band within it (grown by the reach) is built, and outside
  ///        it distance() reads `reach` (a large floor under a small object; length units).
  /// @return EmptyMesh for no triangles; NonFiniteInput for NaN or infinite coordinates;
  ///         InvalidArgument for out-of-range indices, a bad voxel or reach, more than 2^20 voxels along
  ///         an axis, or a band over the budget (the message gives the estimate).
  static Result<DistanceField> fromMesh(const mesh::TriangleMesh& mesh, double voxel, double reach,
                                        double budget_voxels = 2e7, const mesh::Aabb& domain = {});
  /// The surface area (length²) whose band a field of this reach within `domain` holds: each
  /// triangle's, at most the domain's cross-section grown by the reach (all of it with no domain).
  /// The band holds about 2 · bandArea · reach / voxel³ voxels. Precondition: the indices are in range.
  static double bandArea(const mesh::TriangleMesh& mesh, double reach, const mesh::Aabb& domain = {});
  DistanceField(DistanceField&&) noexcept;
  DistanceField& operator=(DistanceField&&) noexcept;
  ~DistanceField();

  double voxelSize() const;
  double reach() const;
  std::size_t activeVoxelCount() const;
  /// The mesh's box grown by the reach (cut to the domain's grown by it): outside it, every distance
  /// reads the reach.
  const mesh::Aabb& bounds() const;
  /// Unsigned distance at p (length units), clamped to reach().
  double distance(const mesh::Vec3& p) const;
  /// The exact distance to the nearest triangle (among those the band lists for p's nearest voxel's
  /// leaf: every one within the reach of it), and its gradient: the unit vector from that closest
  /// point to p (zero on the surface and beyond the reach, where it reads `reach`). A true distance
  /// function, so that a penalty along its gradient is conservative away from the medial axis.
  double distance(const mesh::Vec3& p, mesh::Vec3& gradient) const;
  /// For a closed, outward-oriented mesh: the exact distance signed negative inside, and its gradient
  /// (out of the solid). The side is that of the closest triangle's normal, or where the closest point
  /// is on an edge or corner shared by several, of the sum of their normals (a pseudo-normal). Within
  /// the reach of the surface; beyond it `reach` (outside or in, the band does not say).
  double signedDistance(const mesh::Vec3& p, mesh::Vec3& gradient) const;

private:
  struct Impl;
  explicit DistanceField(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

} // namespace cleave::volume

/// @file winding_number.hpp
/// @brief Fast generalized winding number of a triangle soup (Barill et al. 2018): a bounding-volume
///        tree over the triangles whose far nodes are replaced by their dipole expansion.
///
/// The winding number decides "inside" for messy meshes (holes, flips, overlaps) where ray parity and
/// flood fills fail: inside means w > 1/2. The exact O(n) sum is `cleave::mesh::windingNumber`.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <span>
#include <vector>

namespace cleave::volume {

using mesh::Vec3;

struct WindingNumberOptions {
  /// A node is expanded instead of summed exactly when the query is farther than `beta` times the
  /// node's radius from its centre (dimensionless). Larger is more accurate and slower; Barill et al.
  /// use 2 (measured on bunny00 over 1000 points in its box: worst error 0.005, ~400x faster than the
  /// exact sum). The expansion keeps the dipole, first and second derivative terms (Barill et al.'s
  /// second order), so a node's error falls as (1/beta)³.
  double beta = 2.0;
  /// Most triangles in a leaf (summed exactly).
  int leaf_size = 8;
};

/// Reusable evaluator: build once per mesh (O(n log n)), query in O(log n) per point.
/// Thread-safe for concurrent queries. Keeps a copy of the mesh's vertices and triangles.
class WindingNumber {
public:
  /// Precondition: mesh::isStructurallyValid(mesh). An empty mesh gives 0 everywhere.
  explicit WindingNumber(const mesh::TriangleMesh& mesh, const WindingNumberOptions& options = {});

  /// Winding number at p (dimensionless): ~1 inside a closed outward surface, ~0 outside.
  double operator()(const Vec3& p) const { return at(p, options_.beta); }

  /// Winding number at p with a given expansion threshold `beta` (> 0; see WindingNumberOptions):
  /// a cheaper, coarser answer for queries that only need to know which side of 1/2 they are on.
  double at(const Vec3& p, double beta) const;

  /// Winding numbers at many points, in parallel (TBB); `out.size()` must equal `points.size()`.
  /// Each value is identical to operator()(points[i]) whatever the thread count.
  void evaluate(std::span<const Vec3> points, std::span<double> out) const;

  std::size_t nodeCount() const { return nodes_.size(); }

private:
  // What a traversal reads at every node it visits, kept apart from the expansion coefficients that
  // only an accepted far node needs (48 bytes against 288: a visit touches one cache line).
  struct Node {
    Vec3 center{0.0, 0.0, 0.0};         ///< area-weighted centroid of the node's triangles
    double radius = 0;                  ///< largest distance from `center` to a corner in the node
    std::uint32_t first = 0, count = 0; ///< leaf: range in corners_; inner: count == 0
    std::uint32_t left = 0, right = 0;  ///< inner: children
  };
  struct Moments {
    Vec3 area_normal{0.0, 0.0, 0.0}; ///< sum of area × unit normal (the dipole moment)
    mesh::Mat3 spread{
        {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}}; ///< Σ ∫ y nᵀ dA, y = x − center (first derivative term)
    mesh::Mat3 second[3] = {mesh::Mat3{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}},
                            mesh::Mat3{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}},
                            mesh::Mat3{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}}}; ///< Σ n_i ∫ y yᵀ dA
  };
  std::uint32_t build(std::uint32_t first, std::uint32_t count, int depth);

  // Build-time only (cleared once the tree is built).
  std::vector<Vec3> vertices_;
  std::vector<mesh::Triangle> triangles_;
  std::vector<std::uint32_t> order_;
  std::vector<Vec3> centroid_;
  // The tree, and each triangle's corners in the order its leaves list them.
  std::vector<Node> nodes_;
  std::vector<Moments> moments_;
  std::vector<std::array<Vec3, 3>> corners_;
  WindingNumberOptions options_;
};

} // namespace cleave::volume

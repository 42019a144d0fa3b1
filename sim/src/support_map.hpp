#pragma once
/// \file
/// The support map of a convex polytope by climbing its edges (internal to cleave::sim): the rigid
/// world's hulls answer GJK's "farthest point along d" with it. Bullet-free, so that it is tested alone.

#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace cleave::sim::detail {

using mesh::Vec3;

/// The farthest vertex of a convex polytope along a direction, found by climbing from a vertex to a
/// neighbour that lies farther along it until none does. On a convex polytope a vertex that no edge
/// improves on is the farthest (a linear function has no other local maximum on its edge graph), so
/// the answer's distance along the direction equals a scan's. The climb starts from the vertex that is
/// farthest along the centre of the direction's cell on a cube around the origin (6 faces of kCells ×
/// kCells, filled once by scanning), so it takes a step or two, and the answer depends on nothing but
/// the direction. Ties (a face across the direction) may end on another vertex of that face than a scan
/// would.
class SupportMap {
public:
  static constexpr int kCells = 4; ///< cells per side of each face of the start cube

  SupportMap() = default;
  /// \param points the polytope's vertices (any units; each one a vertex of the hull).
  /// \param neighbours for each vertex, the vertices it shares an edge with (each edge listed from both
  ///        ends). Preconditions: points is not empty; neighbours has one list per point, each index
  ///        below points.size(); the points are in convex position with those edges. A neighbour list
  ///        that is wrong makes the climb stop early (a nearer vertex), never loop.
  SupportMap(std::vector<Vec3> points, const std::vector<std::vector<std::uint32_t>>& neighbours);

  /// The index of a farthest vertex along d (any length; the zero vector gives a vertex).
  std::uint32_t farthest(const Vec3& d) const;
  const Vec3& point(std::uint32_t i) const { return points_[i]; }
  std::size_t size() const { return points_.size(); }

private:
  static constexpr int cell(int axis, int negative, int a, int b) {
    return ((axis * 2 + negative) * kCells + a) * kCells + b;
  }
  std::vector<Vec3> points_;
  std::vector<std::uint32_t> offset_, neighbour_; // each vertex's neighbours, as one list
  std::array<std::uint32_t, 6 * kCells * kCells> start_{};
};

} // namespace cleave::sim::detail

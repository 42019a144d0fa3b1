// Internal: triangulation of one planar-ish polygon face, used by the readers.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <vector>

namespace cleave::mesh::detail {

/// Split the polygon with corners `corners` (in order) into triangles given as corner positions
/// (0..n-1), keeping its winding. Ear clipping in the plane of the Newell normal, so concave faces come
/// out right; a fan when the polygon is too degenerate to clip. Appends n-2 triangles to `out`.
void triangulatePolygon(const std::vector<Vec3>& corners, std::vector<std::array<std::uint32_t, 3>>& out);

/// Merge vertices with bit-identical coordinates (+0 and -0 are equal). Rewrites indices in place.
/// @return the number of vertices removed.
std::size_t mergeExactDuplicates(TriangleMesh& mesh);

} // namespace cleave::mesh::detail

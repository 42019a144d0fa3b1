/// @file triangle_mesh.hpp
/// @brief The indexed triangle mesh that every stage of cleave exchanges, and its bounding box.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

namespace cleave::mesh {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
/// Three vertex indices. Counter-clockwise seen from outside means the normal points outward.
using Triangle = std::array<std::uint32_t, 3>;

/// The source id of a triangle that no input face gave (a level-set re-extraction's surface). Other
/// reserved ids: repair's kHoleFillSource and clipping's Fragment::kCapSource.
inline constexpr std::uint32_t kUnknownSource = 0xfffffffdu;

/// An indexed triangle mesh. Units are the file's (metres once the scene says so).
///
/// Invariants a valid mesh keeps (checked by `validate`): every index is < vertices.size(), every
/// coordinate is finite, and `source.size() == triangles.size()`. Nothing else is assumed: the mesh may
/// be open, non-manifold, inconsistently oriented or self-intersecting. `diagnose()` says which.
struct TriangleMesh {
  std::vector<Vec3> vertices;
  std::vector<Triangle> triangles;
  /// Per triangle: the index of the face of the input it came from (see `LoadReport` for how readers
  /// number faces). Repair and later stages carry it along, so every output triangle can be traced.
  std::vector<std::uint32_t> source;

  std::size_t vertexCount() const { return vertices.size(); }
  std::size_t triangleCount() const { return triangles.size(); }
};

/// Axis-aligned bounding box. An empty box has min > max.
///
/// The inline members and the default values of this header and the other public ones are written
/// per coordinate, without Eigen's expression templates (Vec3::Zero(), cwiseMin, dot, ...): each
/// such expression is compiled by every application that includes cleave/cleave.hpp, and together
/// they cost it a third of a second (bench/consumer_compile.sh). The library's own code uses Eigen's.
struct Aabb {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  Vec3 min{kInf, kInf, kInf};
  Vec3 max{-kInf, -kInf, -kInf};

  bool empty() const { return min.x() > max.x() || min.y() > max.y() || min.z() > max.z(); }
  void extend(const Vec3& p) {
    for (int i = 0; i < 3; ++i) {
      min[i] = p[i] < min[i] ? p[i] : min[i];
      max[i] = p[i] > max[i] ? p[i] : max[i];
    }
  }
  Vec3 center() const; ///< the midpoint of min and max (not meaningful for an empty box)
  Vec3 extent() const; ///< max − min; zero for an empty box
  /// Length of the diagonal; 0 for an empty box or a single point.
  double diagonal() const;
};

/// Bounding box of the vertices referenced by at least one triangle (unreferenced vertices do not count).
Aabb referencedBounds(const TriangleMesh& mesh);

/// Bounding box of all vertices.
Aabb vertexBounds(const TriangleMesh& mesh);

/// True when indices are in range, coordinates finite and `source` has one entry per triangle.
bool isStructurallyValid(const TriangleMesh& mesh);

/// Twice the area vector of triangle t (cross product of two edges). Units: length².
Vec3 doubleAreaVector(const TriangleMesh& mesh, std::size_t t);

} // namespace cleave::mesh

#include <cleave/mesh/triangle_mesh.hpp>

namespace cleave::mesh {

// Out of line so that an application's compile does not instantiate these Eigen expressions.
Vec3 Aabb::center() const { return 0.5 * (min + max); }
Vec3 Aabb::extent() const { return empty() ? Vec3::Zero() : Vec3(max - min); }
double Aabb::diagonal() const { return extent().norm(); }

Aabb referencedBounds(const TriangleMesh& mesh) {
  Aabb box;
  for (const Triangle& t : mesh.triangles)
    for (std::uint32_t v : t)
      if (v < mesh.vertices.size()) box.extend(mesh.vertices[v]);
  return box;
}

Aabb vertexBounds(const TriangleMesh& mesh) {
  Aabb box;
  for (const Vec3& p : mesh.vertices) box.extend(p);
  return box;
}

bool isStructurallyValid(const TriangleMesh& mesh) {
  if (mesh.source.size() != mesh.triangles.size()) return false;
  for (const Vec3& p : mesh.vertices)
    if (!p.allFinite()) return false;
  for (const Triangle& t : mesh.triangles)
    for (std::uint32_t v : t)
      if (v >= mesh.vertices.size()) return false;
  return true;
}

Vec3 doubleAreaVector(const TriangleMesh& mesh, std::size_t t) {
  const Triangle& tri = mesh.triangles[t];
  const Vec3& a = mesh.vertices[tri[0]];
  return (mesh.vertices[tri[1]] - a).cross(mesh.vertices[tri[2]] - a);
}

} // namespace cleave::mesh

#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/tolerances.hpp>

#include "edges.hpp"
#include <cleave/mesh/solid_angle.hpp>

#include <cmath>
#include <numbers>

namespace cleave::mesh {

namespace {

// Integrals over the solid of 1, x and x xᵀ (unit density), about origin `o`. Each triangle (a, b, c)
// contributes the signed tetrahedron (o, a, b, c) of determinant D = a·(b×c):
//   ∫1 = D/6,   ∫x = D/24 (a+b+c),   ∫x xᵀ = D/120 (a aᵀ + b bᵀ + c cᵀ + s sᵀ), s = a+b+c.
struct VolumeIntegrals {
  double v = 0;
  Vec3 first = Vec3::Zero();
  Mat3 second = Mat3::Zero();
};

VolumeIntegrals integrate(const TriangleMesh& mesh, const Vec3& o) {
  VolumeIntegrals I;
  for (const Triangle& t : mesh.triangles) {
    const Vec3 a = mesh.vertices[t[0]] - o, b = mesh.vertices[t[1]] - o, c = mesh.vertices[t[2]] - o;
    const double d = a.dot(b.cross(c));
    const Vec3 s = a + b + c;
    I.v += d / 6.0;
    I.first += (d / 24.0) * s;
    I.second += (d / 120.0) * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
  }
  return I;
}

} // namespace

double signedVolumeAbout(const TriangleMesh& mesh, const Vec3& origin) {
  double v = 0;
  for (const Triangle& t : mesh.triangles)
    v += detail::tetraVolume6(origin, mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]);
  return v / 6.0;
}

double surfaceArea(const TriangleMesh& mesh) {
  double area = 0;
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) area += 0.5 * doubleAreaVector(mesh, t).norm();
  return area;
}

double signedVolume(const TriangleMesh& mesh) {
  const Aabb box = referencedBounds(mesh);
  return box.empty() ? 0.0 : signedVolumeAbout(mesh, box.center());
}

Result<MassProperties> massProperties(const TriangleMesh& mesh, double density) {
  if (!std::isfinite(density) || !(density > 0))
    return {ErrorCode::InvalidArgument, "density must be positive and finite, got " + std::to_string(density)};
  const Aabb box = referencedBounds(mesh);
  if (box.empty()) return {ErrorCode::EmptyMesh, "mass properties of an empty mesh"};
  const Vec3 o = box.center();
  const VolumeIntegrals I = integrate(mesh, o);
  const Tolerances tol = Tolerances::forBounds(box);
  if (!(I.v > tol.zero_volume))
    return {ErrorCode::Degenerate, "enclosed volume is " + std::to_string(I.v) +
                                       " (not positive): the mesh is inverted, flat or open; repair it first"};
  MassProperties m;
  m.volume = I.v;
  m.mass = density * I.v;
  const Vec3 c = I.first / I.v;
  m.centroid = o + c;
  // Second moment about the centroid (parallel-axis shift), then I = tr(C)·1 − C, scaled by density.
  const Mat3 C = I.second - I.v * (c * c.transpose());
  m.inertia = density * (C.trace() * Mat3::Identity() - C);
  return m;
}

double windingNumber(const TriangleMesh& mesh, const Vec3& p) {
  double omega = 0;
  for (const Triangle& t : mesh.triangles)
    omega += solidAngle(mesh.vertices[t[0]] - p, mesh.vertices[t[1]] - p, mesh.vertices[t[2]] - p);
  return omega / (4.0 * std::numbers::pi);
}

} // namespace cleave::mesh

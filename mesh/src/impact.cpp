#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/mass_properties.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace cleave::mesh {

namespace {

// Closest point to p on triangle (a, b, c) (Ericson, Real-Time Collision Detection, 5.1.5).
Vec3 closestOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// Smallest s >= 0 with |o + s d - q|² = r² (d unit), or +inf.
double sphereHit(const Vec3& o, const Vec3& d, const Vec3& q, double r) {
  const Vec3 m = o - q;
  const double b = m.dot(d), c = m.squaredNorm() - r * r;
  const double disc = b * b - c;
  if (disc < 0) return std::numeric_limits<double>::infinity();
  const double s = -b - std::sqrt(disc);
  return s >= 0 ? s : std::numeric_limits<double>::infinity();
}

// Smallest s >= 0 at which the moving sphere touches the segment a-b's interior, or +inf.
double cylinderHit(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, double r) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  if (!(len2 > 0)) return std::numeric_limits<double>::infinity();
  const Vec3 m = o - a;
  // Components perpendicular to the edge.
  const Vec3 dp = d - ab * (d.dot(ab) / len2), mp = m - ab * (m.dot(ab) / len2);
  const double A = dp.squaredNorm(), B = mp.dot(dp), C = mp.squaredNorm() - r * r;
  if (!(A > 0)) return std::numeric_limits<double>::infinity();
  const double disc = B * B - A * C;
  if (disc < 0) return std::numeric_limits<double>::infinity();
  const double s = (-B - std::sqrt(disc)) / A;
  if (s < 0) return std::numeric_limits<double>::infinity();
  const double along = (m + s * d).dot(ab) / len2;
  return along >= 0 && along <= 1 ? s : std::numeric_limits<double>::infinity();
}

} // namespace

Result<Impact> predictSphereImpact(const TriangleMesh& m, const Vec3& center, double radius, const Vec3& velocity) {
  return SphereImpactTarget(m).predict(center, radius, velocity);
}

// Each triangle's bounding sphere (centre and radius) culls the exact tests of predict(): a triangle
// whose sphere stays farther than `radius` from the path cannot be hit, and one farther from a point
// than the nearest found so far cannot be nearer. The results are those of testing every triangle.
SphereImpactTarget::SphereImpactTarget(const TriangleMesh& m)
    : mesh_(&m), centre_(m.triangles.size()), reach_(m.triangles.size()) {
  for (std::size_t k = 0; k < m.triangles.size(); ++k) {
    const Triangle& t = m.triangles[k];
    const Vec3 &a = m.vertices[t[0]], &b = m.vertices[t[1]], &c = m.vertices[t[2]];
    centre_[k] = (a + b + c) / 3;
    reach_[k] = std::sqrt(
        std::max({(a - centre_[k]).squaredNorm(), (b - centre_[k]).squaredNorm(), (c - centre_[k]).squaredNorm()}));
    box_.extend(a), box_.extend(b), box_.extend(c);
  }
}

Result<Impact> SphereImpactTarget::predict(const Vec3& center, double radius, const Vec3& velocity,
                                           bool test_inside) const {
  const TriangleMesh& m = *mesh_;
  const std::vector<Vec3>& centre = centre_;
  const std::vector<double>& reach = reach_;
  const Aabb& box = box_;
  if (m.triangles.empty()) return {ErrorCode::EmptyMesh, "impact on a mesh without triangles"};
  if (!center.allFinite() || !velocity.allFinite() || !std::isfinite(radius))
    return {ErrorCode::NonFiniteInput, "impactor position, radius or velocity is not finite"};
  if (!(radius > 0)) return {ErrorCode::InvalidArgument, "impactor radius must be positive"};
  const double speed = velocity.norm();
  if (!(speed > 0)) return {ErrorCode::InvalidArgument, "impactor velocity is zero"};
  const Vec3 d = velocity / speed;
  double best = std::numeric_limits<double>::infinity();
  bool touching = false;
  for (std::size_t k = 0; k < m.triangles.size(); ++k) {
    const Vec3 q = centre[k] - center;
    const double ahead = q.dot(d), side = (q - ahead * d).norm(), clear = radius + reach[k];
    if (!touching && q.norm() - reach[k] <= radius) {
      const Triangle& t = m.triangles[k];
      touching =
          (closestOnTriangle(center, m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]) - center).norm() <= radius;
    }
    if (side > clear || ahead < -clear || ahead - clear >= best) continue;
    const Triangle& t = m.triangles[k];
    const Vec3 &a = m.vertices[t[0]], &b = m.vertices[t[1]], &c = m.vertices[t[2]];
    const Vec3 n0 = (b - a).cross(c - a);
    const double nn = n0.norm();
    if (nn > 0) {
      const Vec3 n = n0 / nn;
      const double e0 = n.dot(center - a), rate = n.dot(d);
      if (rate != 0)
        for (double face_side : {radius, -radius}) {
          const double s = (face_side - e0) / rate;
          if (s < 0 || s >= best) continue;
          const Vec3 p = center + s * d - face_side * n; // the touching point on the plane
          // Inside the triangle: same side of all three edges.
          const double w0 = n.dot((b - a).cross(p - a)), w1 = n.dot((c - b).cross(p - b)),
                       w2 = n.dot((a - c).cross(p - c));
          if (w0 >= 0 && w1 >= 0 && w2 >= 0) best = s;
        }
    }
    best = std::min({best, sphereHit(center, d, a, radius), sphereHit(center, d, b, radius),
                     sphereHit(center, d, c, radius), cylinderHit(center, d, a, b, radius),
                     cylinderHit(center, d, b, c, radius), cylinderHit(center, d, c, a, radius)});
  }
  Impact out;
  // Touching the surface, or wholly inside the solid (winding number > 1/2 at the centre). Outside the
  // mesh's box the winding number of a closed surface is 0, and the sum is skipped there.
  const bool in_box = (center.array() >= box.min.array()).all() && (center.array() <= box.max.array()).all();
  if (touching || (test_inside && in_box && windingNumber(m, center) > 0.5)) {
    out.overlapping = true;
    best = 0;
  }
  if (!std::isfinite(best)) return {ErrorCode::Degenerate, "the impactor's path misses the object"};
  const Vec3 at = center + best * d;
  double nearest = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < m.triangles.size(); ++k) {
    if ((centre[k] - at).norm() - reach[k] > nearest) continue;
    const Triangle& t = m.triangles[k];
    const Vec3 q = closestOnTriangle(at, m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]);
    const double dist = (q - at).norm();
    if (dist < nearest) nearest = dist, out.point = q;
  }
  out.normal = nearest > 0 ? Vec3((at - out.point) / nearest) : Vec3(-d);
  out.normal_speed = -velocity.dot(out.normal);
  out.travel = best;
  out.time = best / speed;
  return out;
}

Result<Impact> predictDrop(const TriangleMesh& m, const Vec3& up, double height, double g) {
  if (m.triangles.empty()) return {ErrorCode::EmptyMesh, "drop of a mesh without triangles"};
  if (!up.allFinite() || !(up.norm() > 0)) return {ErrorCode::InvalidArgument, "the up direction is zero"};
  if (!(height >= 0) || !std::isfinite(height)) return {ErrorCode::InvalidArgument, "drop height must be >= 0"};
  if (!(g > 0) || !std::isfinite(g)) return {ErrorCode::InvalidArgument, "gravity must be positive"};
  const Vec3 u = up.normalized();
  double low = std::numeric_limits<double>::infinity();
  Impact out;
  for (const Triangle& t : m.triangles)
    for (std::uint32_t v : t) {
      const double h = u.dot(m.vertices[v]);
      if (h < low) low = h, out.point = m.vertices[v];
    }
  out.normal = -u; // out of the object, toward the ground below it
  out.normal_speed = std::sqrt(2 * g * height);
  out.time = std::sqrt(2 * height / g);
  out.travel = height;
  return out;
}

} // namespace cleave::mesh

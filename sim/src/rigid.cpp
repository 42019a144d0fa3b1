#include <cleave/sim/rigid.hpp>

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

namespace cleave::sim {

Vec3 RigidTransform::apply(const Vec3& X) const { return rotation * (X - reference_centroid) + centroid; }

namespace {
// H's second singular value below this fraction of its first: the points lie on a line.
constexpr double kCollinearRatio = 1e-9;
// Points spread less than this fraction of their coordinates' size about their centroid are one point.
constexpr double kPointRatio = 1e-12;
} // namespace

Result<RigidTransform> fitRigidTransform(std::span<const Vec3> reference, std::span<const Vec3> current,
                                         std::span<const double> weights) {
  const std::size_t n = reference.size();
  if (n == 0 || current.size() != n || weights.size() != n)
    return {ErrorCode::InvalidArgument, "a rigid fit needs as many current positions and weights as points"};
  double total = 0;
  Vec3 X0 = Vec3::Zero(), x0 = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    if (!reference[i].allFinite() || !current[i].allFinite() || !std::isfinite(weights[i]) || weights[i] < 0)
      return {ErrorCode::InvalidArgument, "a rigid fit needs finite positions and non-negative weights"};
    total += weights[i], X0 += weights[i] * reference[i], x0 += weights[i] * current[i];
  }
  if (!(total > 0)) return {ErrorCode::InvalidArgument, "a rigid fit needs a positive total weight"};
  X0 /= total, x0 /= total;
  // H = Σ w (x − x̄)(X − X̄)ᵀ; R = U diag(1, 1, det(U Vᵀ)) Vᵀ maximises tr(Rᵀ H).
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) H += weights[i] * (current[i] - x0) * (reference[i] - X0).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3 sv = svd.singularValues();
  RigidTransform t;
  // The spread of each set about its centroid, against the rounding of the coordinates themselves:
  // one point leaves H at rounding noise (x̄ is not exactly x), whose SVD is an arbitrary rotation.
  double spread_ref = 0, spread_cur = 0, magnitude = 0;
  for (std::size_t i = 0; i < n; ++i) {
    spread_ref += weights[i] * (reference[i] - X0).squaredNorm();
    spread_cur += weights[i] * (current[i] - x0).squaredNorm();
    magnitude = std::max({magnitude, reference[i].norm(), current[i].norm()});
  }
  const double noise = kPointRatio * magnitude;
  if (!(sv(0) > 0) || spread_ref <= total * noise * noise || spread_cur <= total * noise * noise) {
    // One point (or all at one place): no rotation can be seen.
    t.rotation = Eigen::Quaterniond::Identity();
  } else if (sv(1) <= kCollinearRatio * sv(0)) {
    // Collinear points (two fragments' points, a line of points): the twist about the line cannot be
    // seen, and the SVD's other axes are arbitrary. Take the least rotation that turns the reference
    // line (V's first axis) onto the current one (U's first).
    t.rotation = Eigen::Quaterniond::FromTwoVectors(svd.matrixV().col(0), svd.matrixU().col(0)).normalized();
  } else {
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
    const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
    t.rotation = Eigen::Quaterniond(R).normalized();
  }
  t.reference_centroid = X0;
  t.centroid = x0;
  double sq = 0;
  for (std::size_t i = 0; i < n; ++i) sq += weights[i] * (t.apply(reference[i]) - current[i]).squaredNorm();
  t.rms_error = std::sqrt(sq / total);
  return t;
}

Vec3 RigidBody::velocityAt(const Vec3& x) const { return velocity + angular_velocity.cross(x - centroid); }

Result<RigidBody> rigidBodyFromPoints(std::span<const Vec3> positions, std::span<const Vec3> velocities,
                                      std::span<const double> masses, double point_spread) {
  const std::size_t n = positions.size();
  if (n == 0 || velocities.size() != n || masses.size() != n)
    return {ErrorCode::InvalidArgument, "a rigid body needs as many velocities and masses as points"};
  if (!std::isfinite(point_spread) || point_spread < 0)
    return {ErrorCode::InvalidArgument, "a point's own spread must be finite and >= 0"};
  RigidBody b;
  for (std::size_t i = 0; i < n; ++i) {
    if (!positions[i].allFinite() || !velocities[i].allFinite() || !std::isfinite(masses[i]) || !(masses[i] > 0))
      return {ErrorCode::InvalidArgument, "a rigid body needs finite positions and velocities and positive masses"};
    b.mass += masses[i], b.centroid += masses[i] * positions[i], b.momentum += masses[i] * velocities[i];
  }
  b.centroid /= b.mass;
  b.velocity = b.momentum / b.mass;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 r = positions[i] - b.centroid;
    // A point's own isotropic spread s adds m (s_yy + s_zz) = 2 m s about every axis.
    b.inertia += masses[i] * ((r.squaredNorm() + 2 * point_spread) * Eigen::Matrix3d::Identity() - r * r.transpose());
    b.angular_momentum += masses[i] * r.cross(velocities[i] - b.velocity);
  }
  // ω = I⁻¹ L; a singular inertia (collinear points without their own spread) turns about the
  // directions it can only.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(b.inertia, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const double largest = svd.singularValues()(0);
  Eigen::Vector3d inverse = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k)
    if (svd.singularValues()(k) > 1e-12 * largest) inverse(k) = 1.0 / svd.singularValues()(k);
  b.angular_velocity = svd.matrixV() * inverse.asDiagonal() * svd.matrixU().transpose() * b.angular_momentum;
  return b;
}

} // namespace cleave::sim

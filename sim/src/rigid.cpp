#include <cleave/sim/rigid.hpp>

#include <Eigen/SVD>

#include <cmath>

namespace cleave::sim {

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
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  RigidTransform t;
  t.rotation = Eigen::Quaterniond(R).normalized();
  t.reference_centroid = X0;
  t.centroid = x0;
  double sq = 0;
  for (std::size_t i = 0; i < n; ++i) sq += weights[i] * (t.apply(reference[i]) - current[i]).squaredNorm();
  t.rms_error = std::sqrt(sq / total);
  return t;
}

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

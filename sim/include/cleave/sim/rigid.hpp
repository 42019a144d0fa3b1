/// @file rigid.hpp
/// @brief Rigid motion of fragments from their material points: the least-squares rigid transform
///        (polar decomposition) that carries reference positions to current ones, and the rigid
///        body (mass, centroid, inertia, linear and angular momentum) of a cluster of points.
///        SI units throughout.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <Eigen/Geometry>

#include <span>

namespace cleave::sim {

using mesh::Vec3;

/// Where a rigid piece is: its centroid's position (m) and its rotation since a reference pose. A
/// point X of the piece at the reference pose (centroid c) is at rotation · (X − c) + position.
struct Pose {
  Vec3 position{0.0, 0.0, 0.0};
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
};

/// x ≈ rotation · (X − reference_centroid) + centroid.
struct RigidTransform {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Vec3 reference_centroid{0.0, 0.0, 0.0}; ///< m, weighted mean of the reference positions
  Vec3 centroid{0.0, 0.0, 0.0};           ///< m, weighted mean of the current positions
  double rms_error = 0;                   ///< m, weighted RMS distance of the points from the fit
  Vec3 apply(const Vec3& X) const;        ///< m: where the fit puts the reference point X (m)
};

/// The rotation R and translation minimising Σ w_i |R (X_i − X̄) + x̄ − x_i|², from the polar
/// decomposition of the weighted cross-covariance (Eigen's SVD, a proper rotation: det R = +1).
/// Collinear points (two, say) give the least rotation that turns their line onto its new direction
/// (no twist about it, which they cannot show); one point gives the identity.
/// @return InvalidArgument for sizes that differ, no points, negative or zero total weight, or
///         non-finite input.
Result<RigidTransform> fitRigidTransform(std::span<const Vec3> reference, std::span<const Vec3> current,
                                         std::span<const double> weights);

/// A rigid body made of points: its mass, centroid, inertia about the centroid (in world axes), and
/// the linear and angular momentum of the points' motion (about the centroid). velocity and
/// angular_velocity are the rigid motion with exactly that momentum (ω = I⁻¹ L).
struct RigidBody {
  double mass = 0;                                                            ///< kg
  Vec3 centroid{0.0, 0.0, 0.0};                                               ///< m
  Eigen::Matrix3d inertia{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}}; ///< kg·m², about the centroid
  Vec3 momentum{0.0, 0.0, 0.0};                                               ///< kg·m/s
  Vec3 angular_momentum{0.0, 0.0, 0.0};                                       ///< kg·m²/s, about the centroid
  Vec3 velocity{0.0, 0.0, 0.0};                                               ///< m/s, of the centroid
  Vec3 angular_velocity{0.0, 0.0, 0.0};                                       ///< rad/s
  /// The rigid velocity field at x: velocity + ω × (x − centroid).
  Vec3 velocityAt(const Vec3& x) const;
};

/// The rigid body of point masses m_i at x_i moving at v_i. `point_spread` (m²) is the second moment
/// per axis of each point's own mass (h²/12 for a lattice cell of side h); it adds 2 m·spread to each
/// axis of the inertia, so that a body of one point, or of collinear points, can still turn.
/// @return InvalidArgument for sizes that differ, no points, a non-positive mass, or non-finite input.
Result<RigidBody> rigidBodyFromPoints(std::span<const Vec3> positions, std::span<const Vec3> velocities,
                                      std::span<const double> masses, double point_spread = 0);

} // namespace cleave::sim

/// @file rigid_world.hpp
/// @brief The rigid phase: bodies made of convex pieces, spheres and a ground plane, with friction,
///        restitution and contacts between everything, stepped at a fixed rate. Bullet (double
///        precision) does the collision detection and the contact solve; this header keeps it out of
///        sight. SI units throughout.
#pragma once

#include <cleave/sim/rigid.hpp>

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

namespace cleave::sim {

struct RigidGround {
  Vec3 normal = Vec3::UnitZ(); ///< unit, pointing out of the ground
  double offset = 0;           ///< m: the plane is normal·x = offset
  double friction = 0.5;       ///< Coulomb coefficient
  double restitution = 0.2;    ///< 0 to 1
};

/// A static triangle mesh (any soup: open, single-sided or overlapping parts), collided with from
/// either side of every triangle. It never moves.
/// A static collider of triangles. One that is closed and convex (a box: a shelf's board, a table's
/// top, a step) is collided as a solid, its convex hull, so that nothing can end up inside it; any
/// other as its triangles, hollow and two-sided (a piece that passes one of them is inside).
struct RigidStaticMesh {
  std::vector<Vec3> vertices;                          ///< m, world coordinates
  std::vector<std::array<std::uint32_t, 3>> triangles; ///< indices into vertices
  double friction = 0.5, restitution = 0.2;
};

struct RigidWorldOptions {
  Vec3 gravity = Vec3(0, 0, -9.81);
  std::optional<RigidGround> ground;
  std::vector<RigidStaticMesh> meshes; ///< static colliders besides the ground
  double step = 1.0 / 240.0;           ///< s, fixed
  /// A body whose speed stays below `rest_speed` (m/s) and spin below `rest_spin` (rad/s) for
  /// `rest_time` seconds is put to sleep (Bullet's deactivation) and stays still until something hits it.
  double rest_speed = 0.03, rest_spin = 0.3, rest_time = 0.25;
  /// Sleep by the body, not only by the island. Bullet puts a group of touching bodies to sleep only
  /// when every one of them is still, so one piece that keeps creeping in a pile keeps the whole pile
  /// awake and every contact in it computed. With this, a body that has been still for `rest_time`
  /// and touches nothing that moves (no moving body's bounds overlap its own) becomes a fixed collider
  /// with its pose: its velocity (below the rest speed) is dropped, and contacts between two fixed
  /// bodies are no longer computed. It is a body again, with its mass, as soon as a moving body's bounds
  /// (Bullet's, which cover the next step's motion) overlap its own: before that body can touch it.
  bool sleep_by_body = true;
  double angular_damping = 0.3;    ///< fraction of spin lost per second (air, and losses in contacts)
  double linear_damping = 0.02;    ///< fraction of speed lost per second (air)
  double rolling_resistance = 0.3; ///< rolling and spinning friction, as a fraction of each body's size
  int solver_iterations = 20;
};

/// A body at its creation pose: mass, centroid and inertia tensor (world axes, about the centroid),
/// velocity and spin, and its shape as convex hulls of the given points (world coordinates). A body of
/// several hulls (a cluster of fragments that stayed joined) collides as their union.
struct RigidBodySpec {
  double mass = 0;                                   ///< kg
  Vec3 centroid = Vec3::Zero();                      ///< m
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero(); ///< kg·m², symmetric positive definite
  Vec3 velocity = Vec3::Zero();                      ///< m/s
  Vec3 angular_velocity = Vec3::Zero();              ///< rad/s
  std::vector<std::vector<Vec3>> hulls;              ///< m, at least 4 non-coplanar points each
  /// A contact between two objects uses the geometric mean of their coefficients (so two objects of
  /// one material, or a body and a ground of the same values, get exactly these).
  double friction = 0.5, restitution = 0.2;
};

/// The corners of the convex hull of `points` (any units), in a fixed order; the points themselves
/// when they span no volume (fewer than 4, or flat). Failures: none.
std::vector<Vec3> convexHullCorners(std::span<const Vec3> points);
/// The faces of that hull as planes (unit normal n out of it and offset h: the hull is n·y <= h for
/// every plane), in a fixed order; empty when the points span no volume. Failures: none.
std::vector<Eigen::Vector4d> convexHullPlanes(std::span<const Vec3> points);

class RigidWorld {
public:
  /// @return InvalidArgument for a non-positive step, a ground normal that is not unit length, or a
  ///         static mesh with no triangle, an index out of range or a coordinate that is not finite.
  static Result<RigidWorld> create(const RigidWorldOptions& options);
  RigidWorld(RigidWorld&&) noexcept;
  RigidWorld& operator=(RigidWorld&&) noexcept;
  ~RigidWorld();

  /// Adds a body; its index is the count of bodies and spheres added before it.
  /// @return InvalidArgument for a non-positive or non-finite mass, an inertia that is not positive
  ///         definite, no hull, or a hull that is flat (fewer than 4 non-coplanar points).
  Result<std::size_t> addBody(const RigidBodySpec& body);
  /// Adds a solid sphere (radius m, mass kg). @return InvalidArgument for a non-positive radius or mass.
  Result<std::size_t> addSphere(double radius, double mass, const Vec3& center, const Vec3& velocity,
                                double friction = 0.5, double restitution = 0.3);

  /// What separate() did.
  struct Separation {
    int passes = 0;          ///< collision passes run
    double largest_move = 0; ///< m, the farthest any body was moved
    double deepest_left = 0; ///< m, the deepest overlap left (≤ the tolerance unless passes ran out)
  };
  /// Pushes overlapping bodies apart before the first step, by translation only (velocities, spins and
  /// rotations untouched, so momentum and kinetic energy are exactly kept): for every pair that overlaps
  /// by more than `tolerance` (m, > 0), its deepest contact is undone along the contact normal, shared in
  /// the inverse ratio of the masses (the ground does not move), for at most `max_passes` passes of
  /// collision detection (what is left after that, a piece turned against its pocket, the contact
  /// solver takes over). Bodies handed over from a simulation that knows nothing of their shapes (one
  /// PD point per fragment) can overlap by centimetres; left so, the contact solver pushes them apart
  /// step after step, and a piece wedged between two hulls of a cluster never comes to rest.
  /// Precondition: before the first step(). Failures: none (a pair that cannot be freed is left).
  /// `homes` (optional) gives bodies 0 to homes.size() − 1 their centroids (m) in a configuration where
  /// they did not overlap (the unbroken object), and their rotations since then. A pair that still
  /// overlaps after `push_passes` passes (pushing along the normal cannot free a piece wedged in a
  /// pocket: the normals alternate) is instead drawn halfway back to its home offset each pass, turned
  /// with the heavier body of the two, which frees it as the pocket fitted it. `groups` (optional, one
  /// per home): only two bodies of the same group share a home configuration (the pieces of one
  /// object; two objects of a world were never fitted together).
  Separation separate(double tolerance, int max_passes = 60, std::span<const Pose> homes = {}, int push_passes = 10,
                      std::span<const std::uint32_t> groups = {});

  /// Advances by one fixed step.
  void step();
  double time() const;
  std::size_t bodies() const;

  /// Body k's pose: the rotation since it was added and its centroid's position now.
  Pose pose(std::size_t k) const;
  Vec3 velocity(std::size_t k) const;
  Vec3 angularVelocity(std::size_t k) const;
  /// Σ ½ m v² + ½ ωᵀ I ω over all bodies and spheres, J.
  double kineticEnergy() const;
  /// Σ m v over all bodies and spheres, kg·m/s.
  Vec3 momentum() const;
  /// Whether body k is asleep or below the rest speed and spin.
  bool atRest(std::size_t k) const;
  /// Whether body k is asleep (Bullet's deactivation, or fixed by `sleep_by_body`): it will not move
  /// until something wakes it.
  bool asleep(std::size_t k) const;
  /// A contact point of the last step: the two entries it joins (bodies and spheres by their index;
  /// -1 for the ground or a static mesh), where it is (m, on b), its normal (from b toward a) and the
  /// impulse the solver applied along it (N·s).
  struct Contact {
    int a = -1, b = -1;
    Vec3 point = Vec3::Zero(), normal = Vec3::UnitZ();
    double impulse = 0;
  };
  /// Every contact point of the last step that the solver pushed on (impulse > 0), in a fixed order
  /// (by the pair's entries, then Bullet's points).
  std::vector<Contact> contacts() const;
  /// How many bodies are fixed by `sleep_by_body` now, and how many times one was fixed or freed.
  struct SleepCounts {
    std::size_t fixed_now = 0, fixings = 0, freeings = 0;
  };
  SleepCounts sleepCounts() const;

private:
  RigidWorld() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace cleave::sim

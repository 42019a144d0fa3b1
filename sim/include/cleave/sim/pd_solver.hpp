/// @file pd_solver.hpp
/// @brief Explicit bond-based peridynamics (PMB): velocity Verlet, bond breaking with compression
///        strengthening, damage, and an energy account per step. SI units throughout.
#pragma once

#include <cleave/sim/bonds.hpp>
#include <cleave/sim/material.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <memory>
#include <new>
#include <optional>
#include <string>

namespace cleave::sim {

/// How compression raises a point's critical stretch (s_min: the smallest stretch over its bonds).
enum class Strengthening {
  Paper,  ///< s0' = s0 − α·min(0, s_min) (the paper's eq. 14)
  Lammps, ///< s0' = s00 − α·s_min, no clamp (LAMMPS pair peri/pmb)
};

/// A kinematic sphere that pushes points out with LAMMPS's `fix indent` law: force K (R − r)² (times
/// the point's volume: LAMMPS's peri atoms carry force densities) along the radius, for r < R.
struct Indenter {
  Vec3 center = Vec3::Zero();   ///< m, at time 0
  Vec3 velocity = Vec3::Zero(); ///< m/s, constant
  double radius = 0;            ///< m
  double stiffness = 0;         ///< K, N/m⁵ (force density per length²)
};

/// A rigid sphere with mass that moves under the points' reactions (two-way momentum exchange), with
/// the indenter's force law between it and the points.
struct DynamicSphere {
  Vec3 center = Vec3::Zero();   ///< m
  Vec3 velocity = Vec3::Zero(); ///< m/s
  double radius = 0;            ///< m
  double stiffness = 0;         ///< K, N/m⁵
  double mass = 0;              ///< kg
  /// Optional, one per point (empty: none), m. A point with `touches[i]` set meets this sphere at the
  /// fixed offset `touch[i]` from itself, as a bare point (the sphere's radius alone), instead of as a
  /// ball of its contact radius. One point per fragment uses it for the fragment's surface point that
  /// the sphere's path meets first, so that the push follows the surface normal there, not the line to
  /// the fragment's centroid.
  std::vector<Vec3> touch;
  std::vector<std::uint8_t> touches;
  /// 1: elastic. Below 1 (down to kMinContactRestitution) each point's contact follows the quadratic law while it
  /// presses deeper and unloads along K/e⁴ (δ − δ_r)² with δ_r = (1 − e²) δ_max (the quadratic law's form
  /// of the ground's Walton & Braun loop: it returns e² of the work that loaded it), so that a point
  /// leaves the sphere with e times their approach speed whatever its mass. The loss is
  /// EnergyAccount::damped; the stable step counts the unloading stiffness.
  double restitution = 1;
};

/// The least restitution a penalty contact can take (Ground::restitution, DynamicSphere::restitution):
/// below it the unloading stiffness, 1/e² the loading's and more, would shrink the stable step without
/// bound. Lower values are taken as this, and the event says so.
inline constexpr double kMinContactRestitution = 0.05;

/// A ground half-space n·x >= offset. Points below it are pushed out by a linear penalty: force
/// stiffness·depth·V_i along n (stiffness in N/m⁴, per unit volume and penetration depth; 0 picks
/// 15·c·h³/δ, the contact stiffness of one neighbour, which keeps the stable step).
struct Ground {
  Vec3 normal = Vec3::UnitZ();
  double offset = 0;    ///< m
  double stiffness = 0; ///< N/m⁴
  /// 1: elastic. Below 1 (down to kMinContactRestitution) the penalty unloads at stiffness/e² (Walton & Braun), so a
  /// point leaves with e times its approach speed; the loop's loss is EnergyAccount::damped, and the
  /// stable step counts the unloading stiffness.
  double restitution = 1;
  /// Coulomb friction coefficient (0: frictionless, as LAMMPS). A point pressed into the ground with
  /// normal force N gets the tangential force −min(μ N, m |v_t| / Δt) along its sliding velocity v_t
  /// (the half-step velocity): it can stop the sliding within a step but never reverse it. Without it a
  /// light point wedged between the ground and a heavy body squirts out sideways at several times the
  /// impact speed. Its loss goes to EnergyAccount::damped.
  double friction = 0;
};

/// A static collider of any shape, known by its distance field (an event's static meshes give
/// volume::DistanceField's). Point i is pushed out along the field's gradient n at its centre with
/// the ground's law (stiffness, restitution loop and Coulomb friction, Ground's), at the depth
/// R_i(n) − d(x_i): d is the distance of the point's centre from the collider and R_i(n) how far the
/// point's shape reaches toward it, the largest −n·o over its probes o (SolverOptions::probes: a
/// fragment's hull corners, so that a fragment meets a table with its face, not its centroid) or,
/// without probes, its contact radius. Exact for a flat collider, as the ground is; at an edge the
/// gradient turns over the distance the field is smooth over, and the energy balance shows the rest.
struct Obstacle {
  /// d (m) from p to the collider and its unit gradient (out of the collider, toward p); a zero
  /// gradient means out of reach (no force). Called from several threads at once.
  std::function<double(const Vec3& p, Vec3& gradient)> distance;
  double stiffness = 0;   ///< N/m⁴, as Ground::stiffness (0: the same default)
  double restitution = 1; ///< as Ground::restitution
  double friction = 0;    ///< as Ground::friction
  /// A thrown rigid mesh instead of a static one: mass (kg) > 0 and its velocity (m/s) at the start.
  /// It translates under the points' reactions (two-way, as a DynamicSphere; no spin: the reactions'
  /// torque is not taken, so the angular momentum is not kept) and `distance` is then asked at p less
  /// its displacement. Its kinetic energy is in EnergyAccount::kinetic, its momentum in momentum().
  double mass = 0;
  Vec3 velocity = Vec3::Zero();
  /// (`distance` may be signed, negative inside, without is_signed: a point then meets it at its own
  /// distance less its reach, which keeps pushing out along the outward gradient from inside.)
  /// `distance` is signed (negative inside a closed obstacle): then a point with probes meets it at
  /// its deepest probe, depth = max over the probes o of −d(x + o), pushed along the gradient there,
  /// which is exact for a convex fragment against any closed solid (a thrown box's corner on a
  /// fragment's face); without probes, depth = contact radius − d(x).
  bool is_signed = false;
  /// With is_signed: the obstacle's hull corners (m, where it is at the start; they move with it).
  /// Each one inside a point's hull (SolverOptions::probe_planes) presses it too, at the depth to
  /// that hull's nearest face, along the face's normal: a corner that strikes a face between the
  /// face's own corners.
  std::vector<Vec3> corners;
};

/// Coulomb friction between two points pressed together, for one point per fragment, whose points
/// stand for faceted cells that cannot slide freely past each other while pressed. A central-force
/// network has no other resistance to sliding: without it a fragment squeezed between compressed
/// neighbours whose centroids are not in line squirts out sideways at several times the impact speed
/// (the D1 camel: a 45 g shard at 16.9 m/s from a 6.3 m/s drop).
///
/// A pair is pressed when its bond is intact and compressed (normal force N = c λ f V_i V_j |s|) or
/// broken and within contact (the repulsion, N = k_c V_i V_j (d − r)). They then meet at the contact
/// point p on the line between them, R_i / (R_i + R_j) of the way from i (R = (3V / 4π)^(1/3)), and
/// resist the sliding there as Cundall and Strack's contact does (Géotechnique 29, 1979): a
/// tangential spring of stiffness `stiffness_ratio` × the pair's normal stiffness takes up the
/// relative tangential displacement at p, capped at `coefficient` × N (beyond it the pair slips and
/// the work goes to EnergyAccount::damped). It is static friction: below the cap nothing creeps. The
/// spring resets when the pair stops pressing.
///
/// A tangential force off the pair's line is a couple, so each point gets a spin (a rigid body's
/// angular velocity, with its inertia tensor held in world axes over the short PD phase) that takes it: total angular
/// momentum, Σ m x × v + Σ I ω, is conserved as linear momentum is, and a cluster turning rigidly slides on none of its
/// contacts. Balls that spin would roll out of a pinch with no sliding at all, which flat faces cannot: pressed faces
/// also resist turning against each other (rolling and twisting resistance, as Iwashita and Oda's for angular grains,
/// J. Eng. Mech. 124, 1998), with a rotational spring of stiffness k_n a² / 4 on their relative rotation, capped at N
/// a: the moment that tips a face of half-width a over its edge, a = `face_fraction` × the smaller R. The moments are
/// equal and opposite couples. The spins' energy is in EnergyAccount::kinetic and the springs' in
/// EnergyAccount::contact. Unbonded pairs from the contact list get no friction; the ground's friction acts at the
/// point without a spin.
struct PairFriction {
  double coefficient = 0; ///< Coulomb μ, >= 0 (0: off)
  /// Optional per point (empty: `coefficient` for every pair), each finite and >= 0: a pair takes the
  /// smaller of its two points' μ. Friction is on where the largest of them is above 0.
  std::vector<double> coefficients;
  double stiffness_ratio = 0.5; ///< tangential over normal stiffness, in (0, 1]
  double face_fraction =
      0.5; ///< the pressed faces' half-width a over the smaller R, in [0, 1] (0: no rolling resistance)
  /// Per point, kg·m²: its inertia tensor about its centre in world axes (a fragment's, from its
  /// mesh), symmetric positive definite. Empty: a ball's, (2/5) m R² · 1.
  std::vector<Eigen::Matrix3d> inertia;
};

struct SolverOptions {
  double safety = 0.7;            ///< fraction of the stable step (MISSION.md's formula)
  double max_move_fraction = 0.1; ///< no point moves more than this × h in one step
  double time_step = 0;           ///< s; 0 picks the step automatically
  bool clamp_time_step = false;   ///< a given step above the stable one: clamp (true) or refuse (false)
  Strengthening strengthening = Strengthening::Paper;
  double alpha = 0.25;         ///< α of the strengthening
  Vec3 gravity = Vec3::Zero(); ///< m/s²
  /// Short-range repulsion (LAMMPS pair peri/pmb): two points nearer than
  /// d = min(contact_shrink · r0, contact_reach · h) (r0 their reference distance) push apart with force
  /// density 15 c V_j (d − r) / δ. Bonded pairs are tested in the bond loop; other pairs come from a
  /// neighbour list with a skin of contact_skin × h. LAMMPS's values are 0.9 and 1.35. One point per
  /// fragment (space-filling cells) wants 1 and δ/h: two fragments whose centroids come nearer than they
  /// were at rest overlap, and LAMMPS's law lets them sink 10% into each other first.
  bool contact = true;
  double contact_shrink = 0.9;      ///< of r0, in (0, 1]
  double contact_reach = 1.35;      ///< × h, > 0
  bool contact_bonded_pairs = true; ///< also between bonded points, as LAMMPS does
  double contact_skin = 1.0;        ///< × h, >= 0: the neighbour list's margin (rebuilt after skin/2 of motion)
  /// Per point (m; empty: none): a pair that was never bonded (two bodies, or two pieces, that meet)
  /// touches at most at the sum of its two radii, not at its reference distance (which says only
  /// where the two were when the phase began).
  std::vector<double> near_contact_radius;
  /// The stable step also counts the contact list's pairs, twelvefold as every penalty that switches on
  /// abruptly (two bodies that strike each other: their points were never bonded, and the bonds'
  /// step let such a strike make energy). Off, the step is the bonds' and the boundaries' alone.
  bool step_for_contact_list = false;
  /// Friction between pressed pairs (PairFriction; off by default, as LAMMPS).
  PairFriction pair_friction;
  /// The bond loop's AVX-512 path where the CPU has one (8 bonds at a time); false forces the scalar
  /// loop. Either is deterministic; they agree to rounding.
  bool vectorise = true;
  /// With vectorise: run groups of 8 rows whose bonds line up as lattice groups (latticeBondFraction()); false
  /// runs every row through the row loop (to measure one against the other). They agree to rounding.
  bool lattice_groups = true;
  std::vector<Indenter> indenters;
  std::optional<Ground> ground;
  std::vector<DynamicSphere> spheres;
  std::vector<Obstacle> obstacles;
  /// The points' shapes toward the obstacles: point i's probes are probes[probe_offset[i] ..
  /// probe_offset[i + 1]), offsets (m, world axes) from the point, carried along with it without
  /// turning. Empty: each point is a ball of its contact radius. Otherwise one more offset than points.
  std::vector<std::uint32_t> probe_offset;
  std::vector<Vec3> probes;
  /// The points' hulls as planes (n, h: n·(y − x_i) <= h), probe_planes[plane_offset[i] ..
  /// plane_offset[i + 1]); with signed obstacles' corners. Empty: none.
  std::vector<std::uint32_t> plane_offset;
  std::vector<Eigen::Vector4d> probe_planes;
};

/// How deep (m) a closed obstacle (Obstacle::is_signed) presses a point that stands at `at` in the
/// obstacle's start frame (the point's position less the obstacle's displacement): the deepest of
/// the point's probes inside it, −d(at + o), and of the obstacle's corners inside the point's hull
/// (options.probe_planes), each at its depth to the hull's nearest face; `normal` is set to the push's
/// direction. Negative or −HUGE_VAL where nothing presses. Preconditions: options.probe_offset is not
/// empty, and `point` is below its size less one.
double signedObstacleDepth(const Obstacle& obstacle, const SolverOptions& options, std::size_t point, const Vec3& at,
                           Vec3& normal);

/// Energies in joules. balance_error = |E_k + E_el + E_released + E_damped − W_ext − E_0| /
/// max(E_0, W_ext, E_k + E_el, 1e-9 · E_crit), where E_crit is the energy that would stretch every bond
/// to the critical stretch s00 (so that a body at rest, whose energies are rounding, reads about 0, not
/// a relative error of its rounding); damped is what the ground has taken: its restitution loop
/// (Ground::restitution < 1) and its friction (Ground::friction > 0), and the pairs' slip
/// (PairFriction). With pair friction, kinetic includes the spins' energy and contact the tangential
/// springs'.
/// kinetic includes the dynamic spheres'; impactor is their contact energy with the points; ground
/// holds the obstacles' penalty energy too, and damped their losses.
struct EnergyAccount {
  double kinetic = 0, elastic = 0, contact = 0, ground = 0, impactor = 0, released = 0, external_work = 0, damped = 0,
         balance_error = 0;
};

class PdSolver {
public:
  /// Takes the points, their bonds and the PMB constants (micromodulus c in N/m⁶, critical stretch s00)
  /// for a material of density ρ (kg/m³). Points that carry their own density or s00
  /// (MaterialPoints::density, critical_stretch) take those instead; a bond's stiffness is c times its
  /// stiffness factor, so bodies of other moduli give their bonds their own factors.
  /// @return InvalidArgument for mismatched sizes, non-positive constants (a point's own density or
  ///         s00 among them), or a given time step above
  ///         the stable one (the message gives the stable value) unless clamp_time_step.
  static Result<PdSolver> create(MaterialPoints points, BondNetwork bonds, const PmbConstants& pmb, double density,
                                 const SolverOptions& options = {});

  /// The stable step at rest, s: safety · min_i sqrt(2ρ_i / k_i), with k_i = Σ_j λ f V_j c / |ξ_ij| (f the
  /// bond's stiffness factor) plus the ground's penalty stiffness and 2 K h for each indenter and
  /// dynamic sphere (their stiffness at a penetration of one spacing). create() refuses a scene where
  /// nothing bounds it (no bonds, ground or spheres) unless a time step is given.
  double stableTimeStep() const;
  /// The step the next call to step() uses (also limited by the current speeds), s.
  double timeStep() const;
  double time() const;
  std::size_t steps() const;

  /// Whether the bond loop runs its AVX-512 path (options and CPU).
  bool vectorised() const;
  /// The fraction of bonds (0 to 1) that the vectorised loop runs as lattice groups: eight
  /// consecutive points whose bonds line up, lane l's going to the first lane's neighbour plus l with the
  /// same length (a simple-cubic lattice along its fastest axis; lanes that lack a bond are masked),
  /// loaded and updated as whole vectors. 0 when not vectorised or when lattice_groups is off.
  double latticeBondFraction() const;
  /// Advances n steps. `progress(step, total)` may return false to stop early (then step() returns
  /// Ok with fewer steps taken).
  Status step(std::size_t n, const std::function<bool(std::size_t, std::size_t)>& progress = {});

  std::span<const Vec3> positions() const;
  std::span<Vec3> velocities();
  std::span<const Vec3> velocities() const;
  std::span<const Vec3> referencePositions() const;
  /// Per point, rad/s: its spin (PairFriction; empty without it).
  std::span<const Vec3> spins() const;
  /// Per point, kg·m²: the inertia tensor of its spin (PairFriction::inertia or a ball's; empty without
  /// pair friction).
  std::span<const Eigen::Matrix3d> spinInertia() const;
  /// Each point's owning fragment.
  std::span<const std::uint32_t> fragmentIds() const;
  /// Per point: 1 − Σ intact V_j / Σ initial V_j over its bonds (LAMMPS's damage/atom).
  std::vector<double> damage() const;
  std::size_t brokenBonds() const;
  /// Which fragments are still joined: per fragment id (0 .. max id), the smallest fragment id it is
  /// connected to through intact bonds (union-find over the bonds between fragments).
  std::vector<std::uint32_t> fragmentGroups() const;
  const BondNetwork& bonds() const;
  EnergyAccount energy() const;
  std::vector<std::string> warnings() const;
  /// The dynamic spheres' current state (same order as SolverOptions::spheres).
  std::span<const DynamicSphere> spheres() const;
  /// The obstacles' displacements since the start (m) and velocities (m/s), in their order (zero and
  /// their own for static ones).
  std::span<const Vec3> obstacleShifts() const;
  std::span<const Vec3> obstacleVelocities() const;
  /// Σ m v over points and spheres (kg·m/s).
  Vec3 momentum() const;
  /// Σ m x × v + Σ I ω over points and spheres, about the origin (kg·m²/s): conserved without the
  /// ground and indenters (external torques).
  Vec3 angularMomentum() const;
  /// How many times the unbonded-pair contact list has been made: never while no pair outside the
  /// bond network can be within reach (BondNetwork::complete_within), then whenever points have
  /// moved a half skin relative to each other.
  std::size_t contactListBuilds() const;
  /// Wall seconds spent in the bond loop (forces, stretches, breaking, bonded contact) over all
  /// steps so far, each phase counted from its first segment's start to its last one's end on any
  /// thread, and how many bond evaluations it
  /// made: the loop's own throughput, apart from integration, contact lists and the other forces.
  double bondLoopSeconds() const;
  std::size_t bondLoopUpdates() const;
  /// FNV-1a over positions and velocities: equal hashes mean bit-identical states.
  std::uint64_t stateHash() const;

  ~PdSolver();
  PdSolver(PdSolver&&) noexcept;
  PdSolver& operator=(PdSolver&&) noexcept;

  struct Impl; ///< the engine's state and passes (sim/src/pd_solver_impl.hpp)

private:
  explicit PdSolver(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

} // namespace cleave::sim

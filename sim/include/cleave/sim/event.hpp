/// @file event.hpp
/// @brief The phases of a fracture event: rigid flight until the first contact, peridynamics while
///        the object breaks, then rigid bodies (one per cluster of still-joined fragments) with contacts
///        until everything rests or the time is up. Every switch is accounted for in momentum and
///        energy. SI units throughout; the ground is the plane up·x = height.
///
/// Phase 1, flight: nothing touches, so the pre-fractured object moves as one rigid body without spin
/// under gravity, in closed form (no steps at all). The impactors fly the same way; as both feel the
/// same gravity their relative motion is a straight line, so the first contact with a ball is the swept
/// sphere's first hit on the object (mesh::predictSphereImpact) and the first contact with the ground
/// is the lowest vertex's parabola meeting the plane.
///
/// Phase 2, peridynamics: the points start from the rigid motion at the contact; bonds between
/// fragments can break, bonds inside a fragment cannot. It ends when, for `quiet_crossings` wave
/// crossings of the object, no bond has broken, and the elastic and contact energy have fallen below
/// `quiet_energy_fraction` of the elastic peak; or after `max_pd_crossings` crossings.
///
/// Phase 3, rigid bodies: each cluster of fragments still joined by intact bonds becomes a body with
/// the mass, centroid and inertia of its fragments' meshes and the linear and angular momentum of its
/// points (ω = I⁻¹ L), shaped as the convex hulls of its fragments (RigidWorld). The overlaps the PD
/// phase leaves between hulls (its points know nothing of the shapes) are pushed apart before the first
/// rigid step (RigidWorld::separate; EventResult::separation says how far). A later impact re-enters
/// the PD phase only with EventOptions::refracture_speed (secondary fracture).
///
/// A world of several bodies that break (EventOptions::bodies) has no flight in closed form: every
/// body starts whole in the rigid phase, each strike on one sends the world to peridynamics and back,
/// and a body given whole is cut where it is first struck (EventOptions::cut).
#pragma once

#include <cleave/mesh/progress.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/sim/bonds.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/sim/pd_solver.hpp>
#include <cleave/sim/rigid.hpp>
#include <cleave/volume/shatter.hpp>

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace cleave::sim {

/// A fragment at its rest pose at time 0 (world coordinates).
struct EventFragment {
  const mesh::TriangleMesh* mesh = nullptr;                                   ///< closed, m
  double volume = 0;                                                          ///< m³
  double mass = 0;                                                            ///< kg
  Vec3 centroid{0.0, 0.0, 0.0};                                               ///< m
  Eigen::Matrix3d inertia{{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}}; ///< kg·m², about the centroid, world axes
};

/// A shatter's fragments as the event takes them, owning their meshes: `fragments[i].mesh` points at
/// `meshes[i]`. Move-only, so that the pointers stay valid (a move keeps the meshes where they are).
struct EventFragments {
  std::vector<mesh::TriangleMesh> meshes; ///< closed, in the shatter's units (m for an event)
  std::vector<EventFragment> fragments;   ///< volume, mass, centroid and inertia from the shatter
  EventFragments() = default;
  EventFragments(EventFragments&&) noexcept = default;
  EventFragments& operator=(EventFragments&&) noexcept = default;
  EventFragments(const EventFragments&) = delete;
  EventFragments& operator=(const EventFragments&) = delete;
};

/// The event's fragments from a shatter (mass properties as the shatter computed them, with its
/// density). The result is moved in, so that its meshes are taken rather than copied; pass a copy to
/// keep it. Precondition: every fragment closed with a positive mass (what volume::shatter gives).
EventFragments toEventFragments(volume::ShatterResult shattered);

struct EventImpactor {
  double radius = 0;            ///< m
  double mass = 0;              ///< kg
  Vec3 position{0.0, 0.0, 0.0}; ///< m, at time 0 (with a mesh: the point its path follows)
  Vec3 velocity{0.0, 0.0, 0.0}; ///< m/s, at time 0
  /// Of the ball's contact with the object's points in the peridynamic phase (DynamicSphere::
  /// restitution), and its own in the rigid phase (where Bullet takes the geometric mean of the two
  /// bodies'). 0 to 1. The default is steel on glass: both are among the most elastic of solids, and
  /// glass marbles bounce off a hard floor with 0.92 to 0.93 (Pebralia 2022, by the bounces' sound).
  double restitution = 0.9;
  /// A thrown rigid mesh instead of a ball (a brick, a box, a hammer's head): world coordinates at
  /// time 0, not owned; `radius` is then unused. The flight finds its first contact both ways (its
  /// vertices in the object's field and the object's in its own), the PD phase pushes with it as a
  /// moving Obstacle of its mass (translating, not turning, over the phase's milliseconds), the
  /// rigid phase makes it a body of its convex hull with the hull's inertia at its mass.
  const mesh::TriangleMesh* mesh = nullptr;
};

struct EventGround {
  double height = 0;        ///< m, along `up`
  double friction = 0.5;    ///< Coulomb coefficient
  double restitution = 0.2; ///< 0 to 1 (rigid phase)
};

/// A static mesh the object can hit: it never moves or breaks (a table, a shelf, stairs, a floor made
/// of a mesh). Any soup will do: open, single-sided and overlapping parts are met from either side.
/// The flight finds the first contact with it and the PD phase pushes on the points with it through
/// its distance field (volume::DistanceField, Obstacle), both at a voxel of kColliderVoxelsPerDiagonal
/// of the object's diagonal; the rigid phase collides with its triangles.
struct EventCollider {
  const mesh::TriangleMesh* mesh = nullptr; ///< m, world coordinates; not owned
  double friction = 0.5;                    ///< Coulomb coefficient
  double restitution = 0.2;                 ///< 0 to 1
};

/// The distance fields of static colliders are sampled at this many voxels along the object's
/// bounding-box diagonal (the flight's and the PD phase's contacts are found to about half a voxel).
inline constexpr double kColliderVoxelsPerDiagonal = 256;

/// A breakable body of a world (EventOptions::bodies): the fragments it is cut into and its rigid
/// motion at time 0.
struct EventBody {
  std::vector<std::uint32_t> members;   ///< fragment indices; every fragment in exactly one body
  Vec3 velocity = Vec3::Zero();         ///< m/s, of its centre of mass
  Vec3 angular_velocity = Vec3::Zero(); ///< rad/s, world axes
  /// Not cut yet: `members` is one fragment, the body's whole mesh, and EventOptions::cut cuts it
  /// where it is first struck (nothing is cut or bonded for a body that nothing strikes).
  bool whole = false;
  /// What messages call it (a scene's JSON path, "/objects/2"); empty: "body K", its index.
  std::string name;
  /// Its own material (unset: EventOptions::material): its points' density, critical stretch and pair
  /// friction, and its bonds' stiffness, in every PD phase. The fragments' masses are the caller's, at
  /// its density. The bodies of one world share the horizon factor, stretch spread and compression α,
  /// and their bulk moduli lie within kWorldStiffnessRange of the stiffest's (the phase's c is the
  /// stiffest body's; each other body's bonds scale theirs by their K over its K, to the stiffness
  /// codes' 1.2e-4).
  std::optional<Material> material;
  double strike_speed = 0;      ///< m/s: a strike that cuts it while whole; 0: EventOptions::strike_speed
  double refracture_speed = -1; ///< m/s: a strike that sends a piece of it back to PD; < 0: the options'
};

/// The widest spread of bulk moduli among a world's breakable bodies: one PD phase steps them all at
/// the stiffest's step, and the softest's bond stiffness is a code of the stiffest's.
inline constexpr double kWorldStiffnessRange = 8;

/// Cuts a world's body lazily, where it is first struck: `body` its index in EventOptions::bodies,
/// `point` (m) the strike's point on it and `normal` the direction of the strike into it, both where
/// the body was at time 0, and `speed` (m/s) the closing speed. Returns its fragments at time 0 (world
/// coordinates, meshes owned by the caller and kept alive until the event returns), which together
/// make up the whole body; or a failure, which ends the event with it.
using BodyCutter = std::function<Result<std::vector<EventFragment>>(std::size_t body, const Vec3& point,
                                                                    const Vec3& normal, double speed)>;

enum class PdMode {
  PerFragment, ///< one point per fragment at its centroid (the paper's real-time mode)
  Volumetric,  ///< lattice points of spacing h inside the object, each owned by a fragment
};

struct EventOptions {
  Material material;
  Vec3 up{0.0, 0.0, 1.0};
  Vec3 gravity{0.0, 0.0, -9.81}; ///< m/s²
  Vec3 velocity{0.0, 0.0, 0.0};  ///< the object's at time 0, m/s
  std::optional<EventGround> ground;
  std::vector<EventImpactor> impactors;
  std::vector<EventCollider> colliders;
  PdMode mode = PdMode::PerFragment;
  /// Volumetric mode: the points (reference positions at time 0, fragment owners, spacing). Their
  /// volumes are rescaled per fragment so that each fragment's points weigh what its mesh weighs; a
  /// fragment that holds no point gets one at its centroid.
  MaterialPoints points;
  std::uint64_t seed = 1;     ///< for the bonds' strength draws
  double duration = 3;        ///< s
  double frame_rate = 60;     ///< frames per second
  double safety = 0.7;        ///< of the stable PD step
  double quiet_crossings = 3; ///< PD end: wave crossings without a broken bond
  double quiet_energy_fraction = 0.05;
  double max_pd_crossings = 400; ///< PD end at the latest
  /// The ground's PD penalty stiffness relative to the object's own contact stiffness (15 c h³/δ per
  /// unit volume): a floor is far softer than glass, and a ground as stiff as the object throws a coarse
  /// network back up like a spring (0.5 of the impact momentum at 1, 0.26 at 0.001, 10 m glass bunny).
  double ground_compliance = 0.001;
  double rigid_step = 1.0 / 240.0;
  double rest_speed = 0.03; ///< m/s, for "at rest"
  /// At the switch to rigid bodies, overlaps deeper than this fraction of the object's bounding-box
  /// diagonal are pushed apart (RigidWorld::separate) before the first rigid step.
  double overlap_tolerance = 1e-3;
  bool pd = true; ///< false: no PD phase (the object stays whole; a shatter-only or rigid scene)
  /// Secondary fracture (one point per fragment): a contact on a piece of two or more fragments
  /// closing faster than this (m/s, at the contact point as the bodies moved before the step: a ball,
  /// the ground or another piece struck it) sends the event back to peridynamics from the step before, every piece
  /// as it is then (bonds only within each piece), and then to rigid bodies again. 0: off (a piece
  /// stays whole once rigid).
  double refracture_speed = 0;
  std::size_t max_refractures = 4; ///< at most this many returns to peridynamics
  /// A world of breakable bodies instead of one object (a shelf of glasses, a stack of plates, two
  /// boxes that strike each other). Every body starts whole, as one rigid body (the union of its
  /// fragments' hulls) moving as its EventBody says, in the rigid phase from time 0. A contact on a
  /// whole body of two or more fragments closing faster than `strike_speed` sends the event to
  /// peridynamics from the step before (every body as it is then, bonds only within each), and from
  /// there to rigid bodies again; so does a strike on a piece of a broken body when
  /// refracture_speed > 0. At most max_refractures plus one per body such returns. One point per
  /// fragment only. Empty: one object of all fragments, moving with `velocity`, its first contact
  /// found in closed form (the flight).
  std::vector<EventBody> bodies;
  double strike_speed = 1.0; ///< m/s: for `bodies`, a contact on a whole body closing faster than this
  /// For bodies given whole (EventBody::whole): cuts each where it is first struck. The event's result
  /// then lists the fragments body by body: a body's whole mesh where it was never cut, else the
  /// fragments `cut` gave, in their order (EventResult::body_fragments says how many each has).
  BodyCutter cut;
  /// Worker threads for the event (the PD phase is threaded); 0: those of the calling context (all
  /// cores by default). The result does not depend on it.
  int threads = 0;
};

/// One phase as it ran: its span of simulated time, its wall time and its error measure.
struct PhaseRecord {
  std::string name; ///< "flight", "peridynamics", "rigid"
  bool ran = false;
  double start = 0, end = 0; ///< s, simulated
  double seconds = 0;        ///< wall clock
  std::size_t steps = 0;
  double error = -1;      ///< dimensionless; negative when none
  std::string error_kind; ///< what `error` measures
  std::string summary;
};

/// Momentum and energy on both sides of a phase switch, every joule in a named bucket:
/// energy_error = |E_before − E_after − E_vibration − E_stored − E_rotation| / E_before, where
/// E_vibration is the points' kinetic energy beyond their own rigid motion, E_stored the elastic and
/// contact energy the rigid bodies drop, and E_rotation the spin energy lost because a body's inertia
/// (from its fragments' meshes) exceeds its points' (their orbits, plus each point's own spin inertia
/// under PairFriction) while the angular momentum is kept; momentum_error = |P_before − P_after| /
/// |P_before|.
struct PhaseSwitch {
  std::string name; ///< "flight to peridynamics", "peridynamics to rigid"
  double time = 0;  ///< s
  Vec3 momentum_before{0.0, 0.0, 0.0}, momentum_after{0.0, 0.0, 0.0};
  double energy_before = 0, energy_after = 0, vibration = 0, stored = 0, rotation_dropped = 0;
  double momentum_error = 0, energy_error = 0;
};

struct EventResult {
  std::vector<std::vector<Pose>> frames;         ///< [frame][fragment], frame k at k / frame_rate
  std::vector<std::vector<Vec3>> impactor_paths; ///< [frame][impactor] centre
  /// [frame][impactor]: its turn since time 0 (a mesh impactor tumbles in the rigid phase; a ball's,
  /// and every turn before the rigid phase, is the identity).
  std::vector<std::vector<Eigen::Quaterniond>> impactor_turns;
  std::vector<Pose> final_pose;
  std::vector<Vec3> final_velocity; ///< of each fragment's centroid, m/s
  std::vector<std::uint32_t> piece; ///< per fragment: its cluster (the smallest fragment id in it)
  /// Pieces at the end: clusters of fragments still joined (a Scene's or ShatterRequest's `pieces`
  /// is the seed count asked for, which this is not).
  std::size_t clusters = 1;
  std::vector<PhaseRecord> phases;   ///< flight, peridynamics, rigid (in that order)
  std::vector<PhaseSwitch> switches; ///< the switches that happened
  double contact_time = -1;          ///< s, first contact; negative when nothing was hit
  Vec3 contact_point{0.0, 0.0, 0.0}; ///< m
  double contact_speed = 0;          ///< closing speed, m/s
  std::size_t points = 0, bonds = 0, broken_bonds = 0;
  double pd_time_step = 0;    ///< s
  double wave_crossing = 0;   ///< s: the object's size / its P-wave speed
  double pd_energy_error = 0; ///< worst energy balance error during the PD phase
  /// The PD phase's energy account at its end (J): `released` is what the broken bonds took (the new
  /// crack surface, G times its area), `damped` what the ground's and the balls' restitution loops and
  /// the frictions took, beside the kinetic and stored energies; zero where there was no PD phase.
  EnergyAccount pd_energy;
  double fastest_speed = 0;       ///< m/s: the fastest piece as the rigid phase begins
  double ground_lift = 0;         ///< m: the most a piece was lifted out of the ground at the switch
  double separation = 0;          ///< m: the farthest a body was moved at the switch to undo overlaps
  double overlap_left = 0;        ///< m: the deepest overlap left after that (≤ the tolerance)
  bool at_rest = false;           ///< every piece below rest_speed at the end (impactors aside)
  double rest_time = -1;          ///< s, from when every piece stayed at rest; negative if never
  std::vector<std::string> notes; ///< what the event chose and found, one line each
  std::size_t refractures = 0;    ///< returns to peridynamics (EventOptions::refracture_speed)
  /// A world (EventOptions::bodies): per body, how many of the result's fragments are its, in order
  /// (1 for a body given whole and never cut); empty otherwise.
  std::vector<std::size_t> body_fragments;
  /// A world: per body, when it was cut where first struck (s; its fragments then take over from its
  /// whole mesh, and in the frames before it they move as that whole did); negative for a body given
  /// cut and for one never struck.
  std::vector<double> body_cut_time;
};

/// The first contact of the object (its vertices `object`, world coordinates at time 0) with the ground,
/// an impactor or a static collider, when it moves with `options.velocity` under gravity. Negative
/// time: no contact. A collider is found by conservative advancement of the object's vertices in its
/// distance field (the object turns not in flight): the contact is where the nearest vertex comes
/// within a voxel of it, so the time is early by at most a voxel's travel.
/// @return what the swept sphere refuses; InvalidArgument for a collider without a mesh or that the
///         object already overlaps while moving, or one whose distance field is refused.
struct FirstContact {
  double time = -1;
  Vec3 point{0.0, 0.0, 0.0};           ///< m, where the contact happens
  Vec3 point_on_object{0.0, 0.0, 0.0}; ///< m, the same point of the object at time 0
  Vec3 normal{0.0, 0.0, 1.0};          ///< out of the object, toward what it hits
  double speed = 0;                    ///< closing speed along the normal, m/s
  int impactor = -1;                   ///< which impactor; -1: the ground or a collider
  int collider = -1;                   ///< which static collider; -1: the ground or an impactor
  /// A collider the object rests on at time 0 (touching it, not moving): it holds the object still,
  /// and only an impactor can start the event. -1: none.
  int resting_on = -1;
};
Result<FirstContact> firstContact(const mesh::TriangleMesh& object, const EventOptions& options);

/// What the flight hands to the next phase: the object at its first contact (or at the end).
/// The thrown meshes' turns and spins (EventImpactor::mesh) as one phase hands them to the next: per
/// impactor, in their order (a ball's entries are unused). Empty: unturned and still. A PD phase
/// moves a mesh without turning it (its milliseconds), and hands its turn and spin on as they came.
struct ImpactorTurns {
  std::vector<Eigen::Matrix3d> turn; ///< since time 0, world axes
  std::vector<Vec3> spin;            ///< rad/s, world axes
  Eigen::Matrix3d turnOf(std::size_t k) const {
    return k < turn.size() ? turn[k] : Eigen::Matrix3d(Eigen::Matrix3d::Identity());
  }
  Vec3 spinOf(std::size_t k) const { return k < spin.size() ? spin[k] : Vec3(Vec3::Zero()); }
};

struct FlightEnd {
  FirstContact contact;         ///< as firstContact found it (negative time: nothing is ever hit)
  double end = 0;               ///< s: the contact, or the duration when nothing is hit before it
  Vec3 velocity = Vec3::Zero(); ///< m/s: the object's at `end`
  Vec3 shift = Vec3::Zero();    ///< m: how far the object moved by `end`
  std::vector<Vec3> centroids;  ///< m: each fragment's centroid at `end`
  /// A return to peridynamics from the rigid phase (secondary fracture) starts from pieces that have
  /// moved apart and turned; all empty after a flight.
  std::vector<Eigen::Matrix3d> rotations; ///< per fragment: its turn since time 0
  std::vector<Vec3> velocities;           ///< per fragment: its centroid's velocity, m/s
  std::vector<Vec3> angular_velocities;   ///< per fragment: its piece's spin, rad/s
  std::vector<std::uint32_t> piece;       ///< per fragment: its piece; bonds join one piece's only
  std::vector<DynamicSphere> balls;       ///< the impactors as they are at `end` (a mesh's: its point)
  ImpactorTurns impactor_turns;           ///< the thrown meshes' turns and spins at `end`
  double hold = 0; ///< s: the PD phase runs at least this long (a return: until the strike has come)
  /// A strike in the rigid phase: the struck piece's index in the phase's clusters, then the other
  /// one's when the strike came from another piece (empty after a flight).
  std::vector<std::uint32_t> struck_pieces;
};

/// The event's first phase, on its own: the object (its fragments, which make up `object`) moves with
/// `options.velocity` under gravity (less what the ground carries when it stands on it) in closed
/// form until its first contact with the ground or an impactor, or to the end; the impactors fly under
/// gravity. It sets `result`'s contact time (negative when nothing is hit before the end), point and
/// speed, appends the frames before the contact (every frame when nothing is hit) from
/// `result.frames.size()` on, and the "flight" PhaseRecord. `progress` gets "flight".
/// @return InvalidArgument for a non-positive or non-finite duration or frame rate, non-finite up,
///         gravity, velocity or centroids, an impactor that already touches the object (named), or
///         what firstContact refuses; Cancelled when `progress` says stop.
Result<FlightEnd> simulateFlight(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                 const EventOptions& options, EventResult& result, const Progress& progress = {});

/// A piece as one phase of the event hands it to the next: fragments still joined, all placed by one
/// rigid motion.
struct EventCluster {
  std::vector<std::uint32_t> members; ///< fragment indices
  /// m/s: a contact closing faster than this on the cluster (of two or more fragments) stops the rigid
  /// phase for peridynamics (simulateRigidPhase's `struck`); 0: options.refracture_speed.
  double strike_speed = 0;
  /// m/s: for a piece of two or more fragments, the speed that sends it back to PD when strike_speed
  /// is 0; < 0: options.refracture_speed.
  double refracture_speed = -1;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity(); ///< the members' turn since time 0
  std::vector<Vec3> placed;                               ///< m: each member's centroid at the hand-over
  Vec3 velocity = Vec3::Zero();                           ///< m/s, of the cluster's centre of mass
  Vec3 angular_velocity = Vec3::Zero();                   ///< rad/s, world axes
};

/// The switch accounting for one piece at the switch from peridynamics to rigid bodies: the body
/// that takes over its points' motion, and the three energies the books compare.
/// points_kinetic − points_rigid is the vibration the body drops (PhaseSwitch::vibration), and
/// points_rigid − body_kinetic the spin its larger inertia cannot carry (PhaseSwitch::rotation_dropped);
/// both are >= 0 up to rounding when the body's inertia is at least the points'.
struct SwitchedBody {
  Vec3 velocity = Vec3::Zero();         ///< m/s, of the body's centroid: the points' momentum over its mass
  Vec3 angular_velocity = Vec3::Zero(); ///< rad/s: the points' angular momentum about its centroid, kept
  double points_kinetic = 0;            ///< J: ½ Σ m v² of the points, plus their own spins' energy
  double points_rigid = 0;              ///< J: of the points' rigid motion alone (their momentum and angular momentum)
  double body_kinetic = 0;              ///< J: the body's, ½ M |v|² + ½ ω·I ω
};

/// The points' own spins (SolverOptions::pair_friction), summed over a piece: their angular momentum
/// (kg·m²/s), energy (J) and inertia (kg·m², each point's about its own centre).
struct PointSpins {
  Vec3 momentum = Vec3::Zero();
  double energy = 0;
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
};

/// The rigid body (mass `mass` in kg, centroid `centroid` in m, inertia `inertia` in kg·m² about it, from
/// the fragments' meshes) that takes over points of masses `m` (kg) at `x` (m) moving at `v` (m/s), each of
/// per-axis second moment `point_spread` (m², as rigidBodyFromPoints) and with their own `spins`: it keeps
/// their momentum and their angular momentum about its centroid. The accounting stage of the switch
/// (simulatePdPhase books every piece with it).
/// @return InvalidArgument as rigidBodyFromPoints, or for a mass that is not positive and finite or an
///         inertia that cannot be inverted.
Result<SwitchedBody> switchToBody(std::span<const Vec3> x, std::span<const Vec3> v, std::span<const double> m,
                                  double point_spread, const PointSpins& spins, double mass, const Vec3& centroid,
                                  const Eigen::Matrix3d& inertia);

/// What the PD phase hands to the rigid phase.
struct PdPhaseEnd {
  double end = 0;                     ///< s: when the PD phase stopped
  std::vector<EventCluster> clusters; ///< the pieces: fragments whose bonds still join them
  std::vector<DynamicSphere> balls;   ///< the impactors at `end`, in their order (a mesh's: its point)
  ImpactorTurns impactor_turns;       ///< the thrown meshes' turns and spins, as they came
};

/// The event's second phase, on its own: from the flight's end (`flown`: the object at its first
/// contact, moving at flown.velocity), the fragments as PD points (one per fragment at its centroid,
/// or `options.points` in volumetric mode) joined by bonds, against the ground and the impactors,
/// until no bond has broken for `quiet_crossings` wave crossings and the stored energy has fallen
/// below `quiet_energy_fraction` of its peak (or `max_pd_crossings`, or the duration). Then the
/// switch: each cluster of fragments still joined becomes one rigid body with the points' momentum
/// and angular momentum, lifted out of the ground if the penalty pressed it in. It appends the
/// frames of the phase from `result.frames.size()` on, the "peridynamics" PhaseRecord and both
/// PhaseSwitch records (flight to peridynamics, peridynamics to rigid: momentum and energy booked,
/// the vibration and the stored energy the rigid bodies drop named), and sets points, bonds,
/// broken_bonds, pd_time_step, wave_crossing, pd_energy_error, pd_energy, fastest_speed and ground_lift.
/// `progress` gets "peridynamics".
/// @return InvalidArgument for no fragments, a fragment without a mesh or with a non-positive mass,
///         a flight end that does not place every fragment, bad timing or motion, a material that fails
///         validate(), volumetric mode without points; the PD solver's own refusals (named);
///         Degenerate when the simulation goes non-finite; Cancelled when `progress` says stop.
Result<PdPhaseEnd> simulatePdPhase(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                   const FlightEnd& flown, const EventOptions& options, EventResult& result,
                                   const Progress& progress = {});

/// The event's third phase, on its own: `clusters` as rigid bodies (each the union of its members'
/// convex hulls, with their mass properties) and `balls` as spheres, from `start` (s) to
/// `options.duration`, on `options.ground` under `options.gravity` (Bullet, `options.rigid_step`;
/// overlaps at the start undone first). Without a ground or balls, or with no time left, the clusters
/// fly on in closed form. It appends frames `result.frames.size()` onwards (frame k at k / frame_rate)
/// to `result.frames` and `result.impactor_paths`, and sets `final_pose`, `final_velocity`, `at_rest`,
/// `rest_time`, `separation`, `overlap_left` and the "rigid" PhaseRecord. `progress` gets "rigid".
/// A thrown mesh starts turned and spinning as `turns` says (a PD phase's PdPhaseEnd::impactor_turns).
/// Preconditions: each fragment in exactly one cluster, `placed` one per member.
/// @return InvalidArgument when a cluster breaks those, a fragment's hull is flat (named), the
///         duration or frame rate is not positive and finite, the start, up, gravity or velocity is
///         not finite (or up is zero); Cancelled when `progress` says stop.
Status simulateRigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                          std::span<const DynamicSphere> balls, double start, const EventOptions& options,
                          EventResult& result, const Progress& progress = {}, const ImpactorTurns& turns = {});
/// The same, stopping where a piece of two or more fragments is struck (a contact closing faster
/// than its EventCluster::strike_speed, or options.refracture_speed where that is 0): `struck` is
/// then set to the state of every piece and ball before the step that struck it (its `end` that
/// step's start, its `piece` the pieces' indices in `clusters`, its `contact` the strike's time,
/// point, normal out of the struck piece and closing speed; a thrown mesh's point in `balls`, its turn
/// and spin in `impactor_turns`), the frames end before it, and the phase is recorded as "rigid,
/// until struck". Unset: it ran to the end, as the overload above.
Status simulateRigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                          std::span<const DynamicSphere> balls, double start, const EventOptions& options,
                          EventResult& result, std::optional<FlightEnd>& struck, const Progress& progress = {},
                          const ImpactorTurns& turns = {});

/// Runs the event for the pre-fractured object (`fragments`, which make up `object`).
/// `progress` gets the stages "flight", "peridynamics" and "rigid" (each to 1 when it is done);
/// returning false stops the event with ErrorCode::Cancelled.
/// @return InvalidArgument for no fragments, a fragment without mesh or with a non-positive mass, a
///         negative thread count,
///         a non-positive duration or frame rate, or a material that fails validate(); the PD solver's
///         own refusals (named).
Result<EventResult> simulateEvent(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                  const EventOptions& options, const Progress& progress = {});

} // namespace cleave::sim

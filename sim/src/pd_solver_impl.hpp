// PdSolver's state and passes, behind its pointer so that the public header shows the interface only.
// Internal to cleave::sim (pd_solver.cpp, bond_kernel.cpp).
#pragma once

#include <cleave/sim/pd_solver.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <new>
#include <vector>

namespace cleave::sim {

namespace detail {

struct BondKernel; // bond_kernel.hpp

/// An allocator whose blocks start on a 64-byte boundary, so that a copied vector keeps its elements
/// aligned as the original's were (the bond loop reads whole aligned rows). Internal to PdSolver.
template <class T> struct CacheAligned {
  using value_type = T;
  CacheAligned() = default;
  template <class U> CacheAligned(const CacheAligned<U>&) {}
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U> bool operator==(const CacheAligned<U>&) const { return true; }
};

/// Groups of 8 consecutive rows i0..i0+7 whose bonds line up: each of a group's entries is one bond
/// shape, held by some of the 8 lanes, lane l's bond going from row i0 + l to point j0 + l, all with
/// the same reference length (to kLatticeLength) and stiffness code. In a simple-cubic lattice the
/// points along its fastest axis form such groups, the lanes that reach past a surface simply lacking
/// the bond. The vector loop runs an entry as eight lanes whose neighbours are contiguous: whole-vector
/// loads and updates, no transposes, no gathers. Internal to PdSolver (bond_kernel.cpp).
/// One entry of a lattice group: one bond shape, held by the lanes in `lanes`. All of an entry is one
/// 56-byte record, so the loop walks a single pointer through them.
struct LatticeEntry {
  double length;         ///< r0, m
  double inverse_length; ///< 1 / r0, 1/m
  double modulus;        ///< c λ f, the bond's micromodulus, N/m⁶
  /// dij², m²: the squared distance min(contact_shrink · r0, contact_reach · h) under which the pair's
  /// contact pushes, a margin of 1e-12 up (latticeGroups sets it from the solver's contact options).
  double contact2;
  /// The lanes' strength codes (kBroken where a lane lacks the bond). The loop reads these, and marks a
  /// bond that breaks both here and in the network.
  std::uint16_t strength[8];
  std::uint32_t target; ///< j0
  std::uint8_t lanes;   ///< bit l is set where lane l has the bond
};
static_assert(sizeof(LatticeEntry) == 56);
struct LatticeGroups {
  std::vector<std::uint32_t> row;   ///< per group: its first row i0, increasing
  std::vector<std::uint32_t> first; ///< per group, and one more: its first entry
  std::vector<LatticeEntry> entry;
  std::size_t bonds = 0; ///< how many of the network's bonds the groups hold
  /// The smallest and largest strength scale (code · kStrengthUnit) of the lanes that can break, from
  /// when the groups formed: a break only removes lanes, so they stay bounds.
  double weakest = 1, strongest = 1;
};

} // namespace detail

struct PdSolver::Impl {
  // The public calls' bodies (PdSolver forwards to them).
  double timeStep() const;
  bool vectorised() const;
  double latticeBondFraction() const;
  Status step(std::size_t n, const std::function<bool(std::size_t, std::size_t)>& progress);
  std::vector<double> damage() const;
  std::vector<std::uint32_t> fragmentGroups() const;
  EnergyAccount energy() const;
  Vec3 momentum() const;
  std::uint64_t stateHash() const;

  // dt: the step being taken, for the ground's friction (0 at set-up: no friction, nothing breaks).
  // kick: the half step (s) by which the new accelerations advance the velocities (0: none).
  void computeForces(bool break_bonds, double dt, double kick);
  // The step's pieces (step() runs them through its stages; computeForces composes the force half).
  // The bond loop's kernel over the current positions (packing them first unless the drift has).
  detail::BondKernel bondKernel(bool break_bonds);
  std::size_t phaseSegments(std::size_t phase) const;
  // f(phase, q) for every segment, phase after phase, a phase's segments in parallel (outside step()).
  template <class F> void forSegments(F&& f) const;
  void bondSegment(const detail::BondKernel& k, std::size_t phase, std::size_t q); // phase's q-th segment
  void bondsDone(); // the segments' released energy and breaks, and the loop's time
  // SolverOptions::pair_friction's forces and torques, per step (step() only: until the first step
  // they are zero): the spins' first half kick in the drift, the friction chunks as a stage of their
  // own after the bond loop, each point's sum and its second half kick in the force pass.
  void kickSpins(std::size_t begin, std::size_t end, double half_dt); // points [begin, end), by I⁻¹ torque
  // Row chunk c's pairs over a step dt (s): each bond's push into pair_push_ (pair_pushed_ 1 where
  // it has one), the chunk's loss into pair_chunk_loss_[c] (J). Writes nothing another chunk writes.
  void pairChunk(std::size_t c, double dt);
  void gatherPairs(std::size_t begin, std::size_t end); // pair_friction_ and torque_ of points [begin, end)
  struct ForcePlan {
    double dt = 0, kick = 0; // the step (for the ground's friction) and the half kick, s
    bool contact = false;    // unbonded contact: the list is up to date
    double spin_kick = 0;    // > 0: gather the pair pushes and kick the spins by this (s) first
  };
  ForcePlan forcePlan(double dt, double kick); // also brings the contact list up to date
  void forceChunk(const ForcePlan& plan, std::size_t chunk);
  template <bool Rare> void forceLoop(const ForcePlan& plan, std::size_t chunk); // Rare: ground or spheres
  void forcesDone();
  struct DriftPlan {
    double dt = 0;
    bool listed = false, moves = false; // measure the spread from x_listed_, the largest move
    Vec3 c_listed = Vec3::Zero();       // the shift the spread is measured about
  };
  DriftPlan driftPlan(double dt) const;
  void driftChunk(const DriftPlan& plan, std::size_t chunk);
  void driftDone(const DriftPlan& plan);
  void refreshContactList();
  void buildContactList(double still);
  Vec3 medianDisplacement() const;
  double stepFor(double vmax) const;
  // The stiffest point per unit volume and displacement, N/m⁴ (stable_dt_): its sums kept per point
  // (point_stiffness_, and spin_stiffness_ with pair friction, N·m/rad), the bonds broken since the
  // last call moved from their bond's stiffness to the broken pair's.
  double worstStiffness();
  double bondStiffness(std::uint32_t e) const; // intact bond e's λ f c / r0, per unit volume², N/m⁷
  bool brokenPairsRepel() const; // a broken pair repels in its bond's place (contact without bonded contact)
  // Bond e (row i) into those sums: `sign` × its stiffness, that of a broken pair when as_broken.
  void addPairStiffness(std::size_t i, std::uint32_t e, bool as_broken, double sign);
  std::vector<double> point_stiffness_, spin_stiffness_, spin_scale_; // spin_scale_: ρ ‖I⁻¹‖
  std::vector<std::uint8_t> counted_broken_;                          // per bond: summed as broken
  std::size_t broken_stepped_ = 0;                                    // broken_ when stable_dt_ was last made
  // Per point, Σ k_c V_j over the unbonded pairs of the contact list (never-bonded pairs that may
  // press: two bodies that meet), made with each list; near_listed_: a list was made since stable_dt_.
  std::vector<double> near_stiffness_;
  bool near_listed_ = false;
  // Brings stable_dt_ down to what a new contact list or new broken pairs need (not below a given step).
  void restabilise();
  double elasticEnergy() const;
  double contactEnergy() const;
  double groundEnergy() const;
  double groundStiffness() const;
  bool hasExternalForces() const;  // gravity or indenters: the drift books their work
  bool unbondedContact() const;    // contact on, a spacing and two points: pairs outside the network may touch
  double contactRoom() const;      // complete_within − reach, m: the deformation below which none can
  double contactStiffness() const; // kContactStiffness · c / δ, N/m⁷ per unit volume²
  double sphereEnergy() const;

  MaterialPoints points_;
  BondNetwork bonds_;
  PmbConstants pmb_;
  double density_ = 0;
  /// Per point: density_ / ρ_i, where points carry their own densities (empty: 1 for each). The
  /// stable step weighs each point's stiffness by it.
  std::vector<double> density_weight_;
  std::vector<double> s00_;           ///< per point: the critical stretch before strengthening
  std::vector<double> pair_mu_point_; ///< per point: its pair friction μ (empty: the options' one μ)
  SolverOptions options_;
  std::vector<Vec3> x_, v_, a_, f_ext_;
  std::vector<double> mass_, inverse_mass_, s0_, lift_; // lift_: each point's contact radius (0 when none given)
  double stable_dt_ = 0, time_ = 0;
  std::size_t steps_ = 0, broken_ = 0;
  double released_ = 0, external_work_ = 0, initial_energy_ = 0;
  double critical_energy_ = 0; // Σ ½ c λ f s00² r0 V_i V_j over the bonds (J; energy())
  double groundPressure(std::size_t i, double depth);
  // Obstacle k's depth at point i (m; negative: clear of it) and its normal there.
  double obstacleDepth(std::size_t k, std::size_t i, Vec3& normal) const;
  double obstacleStiffness(std::size_t k) const;
  double obstacleEnergy() const;
  std::vector<double> obstacle_deepest_, obstacle_loss_; // per obstacle and point (k·n + i); per point
  // Moving obstacles (Obstacle::mass > 0): per obstacle its displacement, velocity and the points'
  // total reaction; per obstacle and point (k·n + i) the force on the point, summed in index order.
  std::vector<Vec3> obstacle_shift_, obstacle_velocity_, obstacle_force_, obstacle_push_;
  std::vector<double> probe_reach_; // per point: its farthest probe (m)
  double groundRestitution2() const;
  // Sphere k's force on point i per unit volume and its stored energy per unit volume, at penetration
  // `depth` (m): the quadratic law, or its loading and unloading branches (DynamicSphere::restitution),
  // the loss booked in sphere_loss_ as the depth grows.
  double spherePressure(std::size_t k, std::size_t i, double depth);
  double sphereStored(std::size_t k, std::size_t i, double depth) const;
  std::vector<double> ground_deepest_, ground_loss_; // per point: this contact's deepest depth, the loss so far
  // Per sphere and point (sphere k, point i at k·n + i): the contact's deepest penetration (m); and
  // per point, the loss of its loops with every sphere so far (J).
  std::vector<double> sphere_deepest_, sphere_loss_;
  // PairFriction (all empty without it): per point its force (N), spin (rad/s), last torque (N·m),
  // inertia (kg·m²) and radius R (m); per bond its tangential spring's displacement (m).
  std::vector<Vec3> pair_friction_, spin_, torque_, tangential_, turned_; // turned_: per bond, j's turn from i (rad)
  std::vector<Eigen::Matrix3d> spin_inertia_, spin_inverse_;
  std::vector<double> radius_;
  double pair_friction_loss_ = 0; // J
  // Per bond, its pair's push in the last step: the force on i (N, the opposite on j) and the torques
  // on i and on j (N·m), valid where pair_pushed_ is 1. Per point, the bonds whose other end it is
  // (incoming_ from incoming_offset_), in bond order. Row chunk c: rows [pair_rows_[c], pair_rows_[c + 1]),
  // set by the bond counts alone, so the sums do not depend on the thread count.
  struct PairPush {
    Vec3 force, on_i, on_j;
  };
  std::vector<PairPush> pair_push_;
  std::vector<std::uint8_t> pair_pushed_;
  std::vector<std::uint32_t> incoming_offset_, incoming_;
  std::vector<std::size_t> pair_rows_;
  std::vector<double> pair_chunk_loss_;
  double tangentialEnergy() const;
  // Bond e's (in row i) normal stiffness, N/m: its own while intact (c λ f V_i V_j / r0), the contact
  // repulsion's once broken (k_c V_i V_j). Pair friction's springs are fractions of it.
  double pairStiffness(std::size_t i, std::size_t e) const;
  Vec3 angularMomentum() const;
  std::vector<std::string> warnings_;
  std::vector<DynamicSphere> spheres_;
  std::vector<Vec3> sphere_force_;
  // The bond loop's rows in segments [segment_[g], segment_[g + 1]), run in phases_ phases (segment g
  // in phase g mod phases_), so two segments that run at once never write the same point: the forces
  // are summed in an order that does not depend on the thread count (see create).
  std::vector<std::size_t> segment_{0, 0};
  std::size_t phases_ = 1;
  bool prefetch_ = false; // the lattice groups prefetch ahead (a body too large for the cache; create)
  double s0_floor_ = 0;   // the smallest s0_ (no bond below scale · s0_floor_ can break)
  // Per point, 4 doubles for the bond loop's rows: (x, y, z, V) and (f, s_min). Only the points the
  // rows touch (row_point_; empty: all) are kept up to date.
  std::vector<double, detail::CacheAligned<double>> point_buf_, acc_buf_;
  std::vector<std::uint8_t> row_point_;
  // The vector loop's regular groups of 8 rows (detail::latticeGroups), and for them the positions and
  // volumes again as four columns of column_stride_ doubles, and four columns of their reactions.
  detail::LatticeGroups groups_;
  double uniform_volume_ = 0; // every point's volume when they all have the same (m³), 0 otherwise
  std::vector<double, detail::CacheAligned<double>> column_buf_, reaction_buf_;
  std::size_t column_stride_ = 0;
  std::vector<double> segment_released_;
  std::vector<std::size_t> segment_broken_;
  std::vector<std::array<double, 2>> segment_span_; // each segment's start and end in its last run (s)
  // Pairs that are not bonded but near (within 1.35 h plus a skin), both directions, found at the
  // positions x_listed_ and found again once a point has moved half the skin.
  std::vector<std::uint32_t> near_offset_, near_;
  std::vector<Vec3> x_listed_;
  // The centres of the boxes of the displacements from x_listed_ at the last two steps (older first),
  // from which the shift they are measured about is predicted.
  std::array<Vec3, 2> shift_listed_{Vec3::Zero(), Vec3::Zero()};
  // While there is no list: a bound on max_i |Δ_i − reference_centre_| for the displacements Δ from
  // the reference (m), measured exactly now and then and grown by each step's largest move in between
  // (HUGE_VAL: unknown).
  Vec3 reference_centre_ = Vec3::Zero();
  double reference_bound_ = HUGE_VAL;
  std::size_t contact_lists_ = 0;
  double bond_loop_seconds_ = 0;
  std::size_t bond_loop_updates_ = 0;
  // How far displacements stray from a common shift c: their box, and max |d − c|² (refreshContactList).
  struct Spread {
    Vec3 lo = Vec3::Constant(HUGE_VAL), hi = Vec3::Constant(-HUGE_VAL);
    double worst = 0;
    [[gnu::always_inline]] void add(const Vec3& d, const Vec3& c) {
      lo = lo.cwiseMin(d), hi = hi.cwiseMax(d), worst = std::max(worst, (d - c).squaredNorm());
    }
    void merge(const Spread& o) { lo = lo.cwiseMin(o.lo), hi = hi.cwiseMax(o.hi), worst = std::max(worst, o.worst); }
  };
  // Per chunk of kChunk points: what a pass sums or bounds, combined in chunk order afterwards (so
  // the results do not depend on the thread count).
  struct ChunkResult {
    double work = 0, v2max = 0, s0_min = HUGE_VAL;
    bool finite = true, moved_finite = true; // the velocities after the kick, the positions after the drift
    double moved2 = 0;                       // the largest squared move of the drift
    Spread listed;
  };
  std::vector<ChunkResult> chunks_;
  // Set by the drift, which has already written this step's positions into the bond loop's arrays
  // (packed_), measured the largest move (moved_ready_) and the spread from x_listed_ (listed_ready_).
  bool packed_ = false, moved_ready_ = false, listed_ready_ = false;
  double drift_moved_ = 0; // m
  Spread drift_listed_;
  void groundAndSphereForces(std::size_t i, double dt, Vec3& force);
  struct IndenterNow {
    Vec3 centre;      // at the pass's time, m
    double reach2;    // kIndenterFilter · R², m²: a point farther is outside, whatever the rounding
    double radius;    // R, m
    double stiffness; // K, N/m⁵
  };
  std::vector<IndenterNow> indenter_now_; // scratch of the force pass
  Spread deformation(const std::vector<Vec3>& from, const Vec3& c) const;
  std::vector<Vec3> push_; // per sphere and point: the sphere's push (its reaction is their sum)
};

} // namespace cleave::sim

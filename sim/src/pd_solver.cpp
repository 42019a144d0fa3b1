#include <cleave/sim/pd_solver.hpp>

#include "bond_kernel.hpp"
#include "pd_solver_impl.hpp"
#include "memory.hpp"
#include "point_grid.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <algorithm>
#include <numbers>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>

namespace cleave::sim {

namespace {

// The square of a penalty contact's restitution, as its loading and unloading branches take it: e
// raised to kMinContactRestitution at least, 1 at most.
double restitution2(double e) {
  e = std::clamp(e, kMinContactRestitution, 1.0);
  return e * e;
}

// A linear penalty contact's force per unit volume at penetration `depth` (m), stiffness k (N/m⁴),
// with e² = `e2` < 1: it loads at k and unloads at k/e² along a line through the deepest point
// (Walton & Braun), so a point leaves with e times its approach speed whatever the mass behind it.
// `deepest` is the contact's deepest depth so far (reset when it opens); the loop's energy is added
// to `loss` (J, with the point's `volume`) as the depth grows.
double penaltyPressure(double k, double e2, double depth, double& deepest, double& loss, double volume) {
  if (e2 >= 1) return depth > 0 ? k * depth : 0.0;
  if (depth <= 0) {
    deepest = 0;
    return 0;
  }
  if (depth > deepest) {
    loss += 0.5 * k * (1 - e2) * (depth * depth - deepest * deepest) * volume;
    deepest = depth;
  }
  const double rest = deepest * (1 - e2);
  return depth > rest ? k / e2 * (depth - rest) : 0.0;
}

// The energy per unit volume that contact holds at `depth` (the integral of penaltyPressure back
// to where it lets go).
double penaltyStored(double k, double e2, double depth, double deepest) {
  if (e2 >= 1) return depth > 0 ? 0.5 * k * depth * depth : 0.0;
  const double rest = deepest * (1 - e2);
  return depth > rest && deepest > 0 ? 0.5 * k / e2 * (depth - rest) * (depth - rest) : 0.0;
}

// Fixed chunks of points for the passes that sum or bound something: each chunk's result is kept and
// the chunks are combined in order, so the result does not depend on the thread count.
constexpr std::size_t kChunk = 512;

template <class F> void forChunks(std::size_t n, F&& f) {
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, (n + kChunk - 1) / kChunk, 1),
      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t c = r.begin(); c != r.end(); ++c) f(c, c * kChunk, std::min(n, (c + 1) * kChunk));
      },
      tbb::static_partitioner());
}

// The shift each deformation bound is measured about, predicted from the last two steps' centres
// (exact for a steady drift).
Vec3 predictShift(const std::array<Vec3, 2>& c) { return 2 * c[1] - c[0]; }

constexpr double kNoStretch = std::numeric_limits<double>::infinity();

// The energy balance's error is relative to at least this fraction of the energy that would stretch
// every bond to s00 (critical_energy_): below it, the energies of a body at rest are rounding.
constexpr double kBalanceFloor = 1e-9;

// The contact list's search is centred on the median displacement of at least this many points
// (medianDisplacement).
constexpr std::size_t kMedianSample = 512;

// The reference bound of the contact list's test (refreshContactList) grows by this fraction more than
// the moves it adds, for the rounding of the sum.
constexpr double kBoundRounding = 1e-12;

// The bond loop's segments (see create): at least this many rows each, and at most this many.
constexpr std::size_t kShortestSegment = 512, kMostSegments = 512;
// Pair friction's row chunks hold about this many bonds each.
constexpr std::uint32_t kPairChunkBonds = 2048;

// The lattice groups prefetch the columns' lines ahead when the band of the eight columns that a group
// reaches over (the network's span of rows) is wider than this, in bytes: about half this machine's
// 1 MiB L2. On LAMMPS's example (42 KB) prefetching cost 3% on two threads; on the million-point block
// (1.9 MB) it gained 3% and 8% (medians of 6 and 8 interleaved runs, whole steps on two threads).
constexpr double kPrefetchBand = 512.0 * 1024;

// A point whose squared distance from an indenter's centre exceeds this multiple of R² is outside it,
// whatever the rounding of the root the exact test takes.
constexpr double kIndenterFilter = 1 + 1e-12;

template <class F> void forPoints(std::size_t n, F&& f) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) f(i);
  });
}

// The threads that run one call of PdSolver::step through its stages. Each stage is a count of
// independent pieces, and every member waits until all of a stage's pieces are done before it goes on
// (a spin on one counter, where a TBB parallel region per stage cost about 20 µs each on this 2-core
// VM, four a step). Member m owns the stage's m-th share of the pieces, the same share every step, so
// each thread keeps touching the same points and bonds and its cache stays warm; serial stages belong
// to the calling thread (member 0). The members are TBB tasks, which TBB may start late or run one
// after another, so no member may wait for one that is not there: a member that has done its own
// share takes the pieces of any member that has not yet reached the stage. A late member finds its
// earlier stages done or taken and catches up; a member alone runs every stage. Serial stages run in
// isolation, so a nested parallel loop in them never picks up a member's task. (Members do not take
// from a busy member's share: on the example that evened out the shares but cost 8% on 2 threads, the
// pieces' points and bonds moving between the cores' caches.)
class StageTeam {
public:
  explicit StageTeam(std::size_t members) : members_(members), slots_(members) {}

  class Member {
  public:
    Member(StageTeam& team, bool caller) : team_(team), index_(caller ? 0 : team.joined_.fetch_add(1)) {}
    template <class F> void parallel(std::size_t count, F&& piece) { stage(count, false, piece); }
    template <class F> void serial(F&& work) {
      stage(1, true, [&](std::size_t) { tbb::this_task_arena::isolate(work); });
    }

  private:
    template <class F> void stage(std::size_t count, bool serial, F&& piece) {
      // After a failure no piece starts (the state may be half-updated); every member leaves the
      // stages as soon as it sees it, and step() rethrows.
      if (team_.failed()) return;
      const std::size_t m = team_.members_, end = done_before_ + count;
      auto share = [&](std::size_t owner, std::size_t& lo, std::size_t& hi) {
        lo = serial ? (owner == 0 ? 0 : 1) : count * owner / m;
        hi = serial ? 1 : count * (owner + 1) / m;
      };
      auto run = [&](std::size_t owner, bool own) {
        while (!team_.failed()) {
          std::size_t p;
          if (!team_.claim(
                  owner, stage_, own, [&](std::size_t& lo, std::size_t& hi) { share(owner, lo, hi); }, p))
            return;
          try {
            piece(p);
          } catch (...) {
            team_.fail(std::current_exception());
          }
          team_.done_.fetch_add(1, std::memory_order_release);
        }
      };
      if (index_ < m) run(index_, true);
      if (!serial) // (a serial stage waits for the caller, which takes part from the start)
        for (std::size_t o = 0; o < m; ++o)
          if (o != index_) run(o, false);
      for (unsigned spin = 0; team_.done_.load(std::memory_order_acquire) < end && !team_.failed(); ++spin)
        if (spin < 4096)
          pause();
        else
          std::this_thread::yield();
      done_before_ = end;
      ++stage_;
    }
    StageTeam& team_;
    std::size_t index_;
    std::size_t stage_ = 1;       // this member's current stage (1, 2, …: the same sequence in every member)
    std::size_t done_before_ = 0; // the pieces of all earlier stages
  };
  bool failed() const { return failed_.load(std::memory_order_acquire); }
  void rethrow() {
    if (error_) std::rethrow_exception(error_);
  }

private:
  // One member's share of the current stage: [front, back) not yet claimed.
  struct alignas(64) Slot {
    std::atomic_flag lock = ATOMIC_FLAG_INIT;
    std::size_t stage = 0, front = 0, back = 0;
    bool taken = false; // opened by another member (its owner had not reached the stage)
  };
  // Claims a piece of owner's share in `stage` into p. The owner opens its own share; another member
  // opens it only while the owner has not reached the stage, and takes only from shares it opened.
  template <class Share> bool claim(std::size_t owner, std::size_t stage, bool own, Share&& share, std::size_t& p) {
    Slot& s = slots_[owner];
    while (s.lock.test_and_set(std::memory_order_acquire)) pause();
    bool got = false;
    if (s.stage < stage) { // nobody has opened this share for the stage yet
      s.stage = stage, s.taken = !own;
      share(s.front, s.back);
    }
    if (s.stage == stage && (own || s.taken) && s.front < s.back) p = s.front++, got = true;
    s.lock.clear(std::memory_order_release);
    return got;
  }
  static void pause() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  void fail(std::exception_ptr e) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!error_) error_ = e;
    failed_.store(true, std::memory_order_release);
  }
  std::size_t members_;
  std::vector<Slot> slots_;
  std::atomic<std::size_t> joined_{1}; // the next index for a member that is not the caller
  alignas(64) std::atomic<std::size_t> done_{0};
  std::atomic<bool> failed_{false};
  std::mutex mutex_;
  std::exception_ptr error_;
};

} // namespace

Result<PdSolver> PdSolver::create(MaterialPoints points, BondNetwork bonds, const PmbConstants& pmb, double density,
                                  const SolverOptions& options) {
  const std::size_t n = points.size();
  if (points.volume.size() != n || points.fragment.size() != n || bonds.offset.size() != n + 1)
    return {ErrorCode::InvalidArgument, "points and bonds do not match"};
  if (!points.contact_radius.empty() && points.contact_radius.size() != n)
    return {ErrorCode::InvalidArgument, "contact radii do not match the points"};
  for (double r : points.contact_radius)
    if (!(r >= 0) || !std::isfinite(r))
      return {ErrorCode::InvalidArgument, "a contact radius is negative or not finite"};
  if (!options.near_contact_radius.empty() && options.near_contact_radius.size() != n)
    return {ErrorCode::InvalidArgument, "near contact radii do not match the points"};
  for (double r : options.near_contact_radius)
    if (!(r > 0) || !std::isfinite(r))
      return {ErrorCode::InvalidArgument, "a near contact radius is not positive and finite"};
  if (!(pmb.micromodulus > 0) || !(pmb.critical_stretch > 0) || !(density > 0) || !std::isfinite(pmb.micromodulus))
    return {ErrorCode::InvalidArgument, "micromodulus, critical stretch and density must be positive"};
  auto positiveFinite = [](const std::vector<double>& values) {
    return std::all_of(values.begin(), values.end(), [](double x) { return std::isfinite(x) && x > 0; });
  };
  if ((!points.density.empty() && points.density.size() != n) ||
      (!points.critical_stretch.empty() && points.critical_stretch.size() != n))
    return {ErrorCode::InvalidArgument, "the points' own densities or critical stretches do not match the points"};
  if (!positiveFinite(points.density) || !positiveFinite(points.critical_stretch))
    return {ErrorCode::InvalidArgument, "a point's own density or critical stretch is not positive and finite"};
  if (!(options.safety > 0 && options.safety <= 1) || !(options.max_move_fraction > 0))
    return {ErrorCode::InvalidArgument, "safety must be in (0, 1] and the move fraction positive"};
  if (!(options.contact_shrink > 0 && options.contact_shrink <= 1) || !(options.contact_reach > 0) ||
      !std::isfinite(options.contact_reach))
    return {ErrorCode::InvalidArgument, "the contact shrink must be in (0, 1] and the contact reach positive"};
  if (!(options.contact_skin >= 0) || !std::isfinite(options.contact_skin))
    return {ErrorCode::InvalidArgument, "the contact skin must be zero or positive"};
  const PairFriction& pf = options.pair_friction;
  if (!pf.coefficients.empty() &&
      (pf.coefficients.size() != n || !std::all_of(pf.coefficients.begin(), pf.coefficients.end(),
                                                   [](double mu) { return mu >= 0 && std::isfinite(mu); })))
    return {ErrorCode::InvalidArgument, "the pair friction's coefficients do not match the points or are not >= 0"};
  const double mu_most =
      pf.coefficients.empty() ? pf.coefficient : *std::max_element(pf.coefficients.begin(), pf.coefficients.end());
  if (!(pf.coefficient >= 0) || !std::isfinite(pf.coefficient) ||
      !(pf.stiffness_ratio > 0 && pf.stiffness_ratio <= 1) || !(pf.face_fraction >= 0 && pf.face_fraction <= 1))
    return {ErrorCode::InvalidArgument,
            "the pair friction needs a finite coefficient >= 0, a stiffness ratio in (0, 1] "
            "and a face fraction in [0, 1]"};
  if (mu_most > 0 && !pf.inertia.empty()) {
    if (pf.inertia.size() != n)
      return {ErrorCode::InvalidArgument, "the pair friction's inertias do not match the points"};
    for (const Eigen::Matrix3d& I : pf.inertia) {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(I, Eigen::EigenvaluesOnly);
      if (!I.allFinite() || (I - I.transpose()).norm() > 1e-9 * I.norm() || !(eig.eigenvalues().minCoeff() > 0))
        return {ErrorCode::InvalidArgument,
                "the pair friction's inertias must be finite, symmetric and positive definite"};
    }
  }
  for (const Obstacle& ob : options.obstacles)
    if (!ob.distance || !(ob.stiffness >= 0) || !std::isfinite(ob.stiffness) || !(ob.restitution >= 0) ||
        !(ob.restitution <= 1) || !(ob.friction >= 0) || !std::isfinite(ob.friction) || !(ob.mass >= 0) ||
        !std::isfinite(ob.mass) || !ob.velocity.allFinite())
      return {ErrorCode::InvalidArgument,
              "an obstacle needs a distance, a stiffness >= 0, a restitution from 0 to 1 and a friction >= 0"};
  if (!options.probe_offset.empty()) {
    bool ok = options.probe_offset.size() == n + 1 && options.probe_offset.front() == 0 &&
              options.probe_offset.back() == options.probes.size();
    for (std::size_t i = 0; ok && i < n; ++i) ok = options.probe_offset[i] <= options.probe_offset[i + 1];
    for (const Vec3& o : options.probes) ok = ok && o.allFinite();
    if (!ok) return {ErrorCode::InvalidArgument, "the obstacle probes do not match the points or are not finite"};
  }
  auto impl = std::make_unique<Impl>();
  Impl& s = *impl;
  s.points_ = std::move(points);
  s.bonds_ = std::move(bonds);
  s.pmb_ = pmb;
  s.density_ = density;
  s.options_ = options;
  s.x_ = s.points_.position;
  s.v_.assign(n, Vec3::Zero());
  s.a_.assign(n, Vec3::Zero());
  s.mass_.resize(n);
  s.s00_ =
      s.points_.critical_stretch.empty() ? std::vector<double>(n, pmb.critical_stretch) : s.points_.critical_stretch;
  s.s0_ = s.s00_;
  s.pair_mu_point_ = pf.coefficients;
  s.lift_ = s.points_.contact_radius.empty() ? std::vector<double>(n, 0.0) : s.points_.contact_radius;
  s.ground_deepest_.assign(n, 0);
  s.ground_loss_.assign(n, 0);
  s.obstacle_deepest_.assign(options.obstacles.size() * n, 0);
  s.obstacle_loss_.assign(options.obstacles.empty() ? 0 : n, 0);
  s.obstacle_shift_.assign(options.obstacles.size(), Vec3::Zero());
  if (!options.probe_offset.empty()) {
    s.probe_reach_.assign(n, 0);
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t q = options.probe_offset[i]; q < options.probe_offset[i + 1]; ++q)
        s.probe_reach_[i] = std::max(s.probe_reach_[i], options.probes[q].norm());
  }
  s.obstacle_force_.assign(options.obstacles.size(), Vec3::Zero());
  s.obstacle_push_.assign(options.obstacles.size() * n, Vec3::Zero());
  for (const Obstacle& ob : options.obstacles) s.obstacle_velocity_.push_back(ob.mass > 0 ? ob.velocity : Vec3::Zero());
  s.inverse_mass_.resize(n);
  if (!s.points_.density.empty())
    for (double rho : s.points_.density) s.density_weight_.push_back(density / rho);
  for (std::size_t i = 0; i < n; ++i) {
    s.mass_[i] = (s.points_.density.empty() ? density : s.points_.density[i]) * s.points_.volume[i];
    s.inverse_mass_[i] = 1.0 / s.mass_[i];
  }
  const bool friction = mu_most > 0;
  if (friction) {
    s.pair_friction_.assign(n, Vec3::Zero());
    s.spin_.assign(n, Vec3::Zero());
    s.torque_.assign(n, Vec3::Zero());
    s.tangential_.assign(s.bonds_.bonds(), Vec3::Zero());
    s.turned_.assign(s.bonds_.bonds(), Vec3::Zero());
    s.pair_push_.resize(s.bonds_.bonds());
    s.pair_pushed_.assign(s.bonds_.bonds(), 0);
    // Each point's incoming bonds (rows before it that name it), in bond order.
    s.incoming_offset_.assign(n + 1, 0);
    for (const std::uint32_t j : s.bonds_.neighbour) ++s.incoming_offset_[j + 1];
    for (std::size_t i = 0; i < n; ++i) s.incoming_offset_[i + 1] += s.incoming_offset_[i];
    s.incoming_.resize(s.bonds_.bonds());
    std::vector<std::uint32_t> fill(s.incoming_offset_.begin(), s.incoming_offset_.end() - 1);
    for (std::uint32_t e = 0; e < s.bonds_.bonds(); ++e) s.incoming_[fill[s.bonds_.neighbour[e]]++] = e;
    // Row chunks of about kPairChunkBonds bonds each.
    s.pair_rows_ = {0};
    for (std::size_t i = 0; i < n; ++i)
      if (s.bonds_.offset[i + 1] - s.bonds_.offset[s.pair_rows_.back()] >= kPairChunkBonds || i + 1 == n)
        s.pair_rows_.push_back(i + 1);
    s.pair_chunk_loss_.assign(s.pair_rows_.size() - 1, 0);
    s.radius_.resize(n);
    s.spin_inertia_.resize(n);
    s.spin_inverse_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      s.radius_[i] = std::cbrt(3 * s.points_.volume[i] / (4 * std::numbers::pi));
      s.spin_inertia_[i] =
          pf.inertia.empty()
              ? Eigen::Matrix3d(0.4 * s.mass_[i] * s.radius_[i] * s.radius_[i] * Eigen::Matrix3d::Identity())
              : pf.inertia[i];
      s.spin_inverse_[i] = s.spin_inertia_[i].inverse();
    }
  }
  // The energy scale of the balance (critical_energy_): Σ ½ c λ f s00² r0 V_i V_j over the bonds (s00
  // the smaller of the two ends').
  double critical = 0;
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t e = s.bonds_.offset[i]; e < s.bonds_.offset[i + 1]; ++e) {
      const double r0 = s.bonds_.length[e], s00 = std::min(s.s00_[i], s.s00_[s.bonds_.neighbour[e]]);
      critical +=
          s00 * s00 * s.bondStiffness(e) * r0 * r0 * s.points_.volume[i] * s.points_.volume[s.bonds_.neighbour[e]];
    }
  s.critical_energy_ = 0.5 * critical;
  const double worst = s.worstStiffness();
  if (!std::isfinite(worst)) return {ErrorCode::InvalidArgument, "a stiffness is not finite: no stable step exists"};
  s.stable_dt_ = worst > 0 ? options.safety * std::sqrt(2 * density / worst) : std::numeric_limits<double>::infinity();
  if (!std::isfinite(s.stable_dt_) && !(options.time_step > 0))
    return {ErrorCode::InvalidArgument, "nothing limits the time step (no bonds, ground or spheres): give a time step"};
  if (options.time_step > 0 && options.time_step > s.stable_dt_) {
    char text[200];
    std::snprintf(text, sizeof text, "time step %.6g s exceeds the stable step %.6g s (safety %.3g)", options.time_step,
                  s.stable_dt_, options.safety);
    if (!options.clamp_time_step) return {ErrorCode::InvalidArgument, text};
    s.warnings_.push_back(std::string(text) + "; clamped to the stable step");
    s.options_.time_step = s.stable_dt_;
  }
  s.f_ext_.assign(n, Vec3::Zero());
  for (const DynamicSphere& d : options.spheres)
    if (!(d.radius > 0) || !(d.mass > 0) || !(d.stiffness > 0) || !d.center.allFinite() || !d.velocity.allFinite())
      return {ErrorCode::InvalidArgument, "a dynamic sphere needs a positive radius, mass and stiffness"};
    else if (!(d.restitution >= 0 && d.restitution <= 1))
      return {ErrorCode::InvalidArgument, "a dynamic sphere's restitution must be from 0 to 1"};
    else if (d.touch.size() != d.touches.size() || (!d.touch.empty() && d.touch.size() != n))
      return {ErrorCode::InvalidArgument, "a dynamic sphere's touch offsets do not match the points"};
    else
      for (const Vec3& o : d.touch)
        if (!o.allFinite()) return {ErrorCode::InvalidArgument, "a dynamic sphere's touch offset is not finite"};
  s.spheres_ = options.spheres;
  s.sphere_force_.assign(s.spheres_.size(), Vec3::Zero());
  s.push_.assign(s.spheres_.size() * n, Vec3::Zero());
  s.sphere_deepest_.assign(s.spheres_.size() * n, 0.0);
  s.sphere_loss_.assign(n, 0.0);
  // The bond loop's parallel work: an even number of segments of about equal bond counts, each at
  // least `reach` rows long (a row writes to points at most reach − 1 ahead), in two phases (segment g
  // in phase g mod 2): two segments of a phase have a whole segment between them, so they never write
  // the same point, and every phase's segments carry about the same work. All of it depends on the
  // bonds alone, not on the thread count.
  {
    const std::size_t reach = std::size_t(s.bonds_.span()) + 1;
    s.prefetch_ = double(reach) * 8 * sizeof(double) > kPrefetchBand;
    const std::size_t shortest = std::max<std::size_t>(reach, kShortestSegment);
    std::size_t segments = std::min<std::size_t>(n / shortest, kMostSegments);
    segments -= segments % 2;
    s.segment_ = {0};
    if (segments < 2) {
      s.segment_.push_back(n);
      s.phases_ = 1;
    } else {
      const double total = double(s.bonds_.bonds());
      for (std::size_t g = 1; g < segments; ++g) {
        const auto target = std::uint32_t(total * double(g) / double(segments));
        const auto end = std::size_t(std::lower_bound(s.bonds_.offset.begin(), s.bonds_.offset.end(), target) -
                                     s.bonds_.offset.begin());
        s.segment_.push_back(std::clamp(end, s.segment_.back() + shortest, n - (segments - g) * shortest));
      }
      s.segment_.push_back(n);
      s.phases_ = 2;
    }
  }
  if (s.vectorised() && options.lattice_groups) {
    s.groups_ = detail::latticeGroups(s.bonds_, s.segment_, pmb.micromodulus, s.bonds_.horizon - 0.5 * s.bonds_.spacing,
                                      s.bonds_.spacing > 0 ? 1.0 / s.bonds_.spacing : 0.0, options.contact_shrink,
                                      options.contact_reach * s.points_.spacing);
    s.column_stride_ = (n + 7) / 8 * 8;
  }
  // The loop's buffers, their pages faulted in with one request each.
  detail::assignPopulated(s.point_buf_, 4 * n, 0.0);
  detail::assignPopulated(s.acc_buf_, 4 * n, 0.0);
  if (!s.groups_.row.empty()) {
    detail::assignPopulated(s.column_buf_, 4 * s.column_stride_ + 8, 0.0);
    detail::assignPopulated(s.reaction_buf_, 4 * s.column_stride_ + 8, 0.0);
    // The rows the groups do not hold, and their neighbours, are all the row path touches.
    s.row_point_.assign(n, 0);
    std::size_t g = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (g < s.groups_.row.size() && s.groups_.row[g] == i) {
        i += 7, ++g;
        continue;
      }
      s.row_point_[i] = 1;
      for (std::uint32_t e = s.bonds_.offset[i]; e < s.bonds_.offset[i + 1]; ++e)
        s.row_point_[s.bonds_.neighbour[e]] = 1;
    }
  }
  if (n &&
      std::all_of(s.points_.volume.begin(), s.points_.volume.end(), [&](double v) { return v == s.points_.volume[0]; }))
    s.uniform_volume_ = s.points_.volume[0];
  s.chunks_.resize((n + kChunk - 1) / kChunk);
  s.s0_floor_ = n ? *std::min_element(s.s00_.begin(), s.s00_.end()) : pmb.critical_stretch;
  s.segment_released_.assign(s.segment_.size() - 1, 0);
  s.segment_broken_.assign(s.segment_.size() - 1, 0);
  s.segment_span_.assign(s.segment_.size() - 1, {0, 0});
  s.computeForces(false, 0, 0);
  s.restabilise();
  return PdSolver(std::move(impl));
}

bool PdSolver::Impl::vectorised() const { return options_.vectorise && detail::bondRowsVectorised(); }

double PdSolver::Impl::latticeBondFraction() const {
  return bonds_.bonds() ? double(groups_.bonds) / double(bonds_.bonds()) : 0.0;
}

double PdSolver::Impl::timeStep() const {
  double vmax = 0;
  for (const Vec3& v : v_) vmax = std::max(vmax, v.norm());
  return stepFor(vmax);
}

double PdSolver::Impl::bondStiffness(std::uint32_t e) const {
  const double r0 = bonds_.length[e];
  return partialVolume(r0, bonds_.horizon, bonds_.spacing) * bonds_.stiffnessFactor(e) * pmb_.micromodulus / r0;
}

bool PdSolver::Impl::brokenPairsRepel() const {
  return options_.contact && !options_.contact_bonded_pairs && points_.spacing > 0;
}

void PdSolver::Impl::addPairStiffness(std::size_t i, std::uint32_t e, bool as_broken, double sign) {
  const PairFriction& pf = options_.pair_friction;
  const bool friction = !pair_friction_.empty();
  const double stiffer = friction ? 1 + pf.stiffness_ratio : 1.0;
  const std::uint32_t j = bonds_.neighbour[e];
  const double r0 = bonds_.length[e];
  const double bond_k = bondStiffness(e);
  const double k = (as_broken ? std::max(bond_k, contactStiffness()) : bond_k) * sign;
  point_stiffness_[i] += stiffer * k * points_.volume[j];
  point_stiffness_[j] += stiffer * k * points_.volume[i];
  if (friction) {
    const double kt = pf.stiffness_ratio * k * points_.volume[i] * points_.volume[j];
    const double ai = r0 * radius_[i] / (radius_[i] + radius_[j]), aj = r0 - ai;
    const double a = pf.face_fraction * std::min(radius_[i], radius_[j]);
    const double kr = 0.25 * k * points_.volume[i] * points_.volume[j] * a * a;
    spin_stiffness_[i] += kt * ai * ai + kr, spin_stiffness_[j] += kt * aj * aj + kr;
  }
}

// The stiffest point, per unit volume and displacement (N/m⁴), for the stable step safety ·
// sqrt(2ρ / it): over both ends of every bond Σ_j k V_j, with k = λ f c / |ξ| while the bond is intact.
// Once it is broken, where the pair then repels in its bond's place (contact without bonded contact:
// from its rest distance on), k is the stiffer of that and the contact's k_c. Pair friction's springs
// stiffen a point by up to their ratio along its pairs, and its spin by k_t a² + k_r against I (a:
// its arm to the contact point), as ρ k_rot / I. Then the boundaries: the ground's penalty on top of
// the bonds, and each indenter's and sphere's 2 K (R − r) at a penetration of one spacing. A penalty
// switches on abruptly, so stability is not enough: each counts kContactResolution times, which
// spreads the shortest contact over about ten steps (one point per fragment bouncing on the ground:
// a 1% energy balance error instead of 10%).
double PdSolver::Impl::worstStiffness() {
  const std::size_t n = x_.size();
  const bool broken_repel = brokenPairsRepel();
  if (point_stiffness_.size() != n) {
    point_stiffness_.assign(n, 0.0);
    spin_stiffness_.assign(pair_friction_.empty() ? 0 : n, 0.0);
    spin_scale_.resize(spin_stiffness_.size());
    for (std::size_t i = 0; i < spin_scale_.size(); ++i) spin_scale_[i] = density_ * spin_inverse_[i].operatorNorm();
    counted_broken_.assign(bonds_.bonds(), 0);
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
        counted_broken_[e] = broken_repel && !bonds_.intact(e);
        addPairStiffness(i, e, counted_broken_[e], 1.0);
      }
  } else if (broken_repel) {
    // Only the bonds broken since: each moves from its bond's stiffness to the broken pair's.
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e)
        if (!counted_broken_[e] && !bonds_.intact(e)) {
          counted_broken_[e] = 1;
          addPairStiffness(i, e, false, -1.0);
          addPairStiffness(i, e, true, 1.0);
        }
  }
  constexpr double kNearResolution = 12;
  double worst = 0;
  const bool near = options_.step_for_contact_list && near_stiffness_.size() == n;
  // (A lighter point of the same stiffness moves faster: each weighed by density_ / ρ_i.)
  double weight_most = 1;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = density_weight_.empty() ? 1.0 : density_weight_[i];
    weight_most = std::max(weight_most, w);
    worst = std::max(worst, w * (point_stiffness_[i] + (near ? kNearResolution * near_stiffness_[i] : 0.0)));
    if (!spin_stiffness_.empty()) worst = std::max(worst, spin_scale_[i] * spin_stiffness_[i]);
  }
  constexpr double kContactResolution = 12;
  double boundary = 0;
  if (options_.ground) boundary += groundStiffness() / groundRestitution2(); // the unloading stiffness
  for (std::size_t k = 0; k < options_.obstacles.size(); ++k)
    boundary += obstacleStiffness(k) / restitution2(options_.obstacles[k].restitution);
  for (const Indenter& ind : options_.indenters) boundary += 2 * ind.stiffness * points_.spacing;
  for (const DynamicSphere& d : options_.spheres) { // the unloading stiffness: 1/e² the loading's at the deepest
    boundary += 2 * d.stiffness * points_.spacing / restitution2(d.restitution);
  }
  return worst + kContactResolution * boundary * weight_most;
}

// A broken pair that repels in its bond's place may be stiffer than the bond was, and the pairs a new
// contact list holds (two bodies, or two pieces, that come together) add their contact stiffness.
void PdSolver::Impl::restabilise() {
  const bool broken = broken_ != broken_stepped_ && brokenPairsRepel();
  if (!broken && !(near_listed_ && options_.step_for_contact_list)) return;
  broken_stepped_ = broken_;
  near_listed_ = false;
  stable_dt_ = std::min(stable_dt_, options_.safety * std::sqrt(2 * density_ / worstStiffness()));
}

double PdSolver::Impl::stepFor(double vmax) const {
  double dt = options_.time_step > 0 ? options_.time_step : stable_dt_;
  if (vmax > 0 && points_.spacing > 0) dt = std::min(dt, options_.max_move_fraction * points_.spacing / vmax);
  return dt;
}

// The bond loop's kernel over the current positions: its arrays, constants and flags (computeForces
// says what the loop does with them).
detail::BondKernel PdSolver::Impl::bondKernel(bool break_bonds) {
  const std::size_t n = x_.size();
  double* point = point_buf_.data();
  double* acc = acc_buf_.data();
  const bool columns = !groups_.row.empty();
  double* column = columns ? column_buf_.data() : nullptr;
  double* reaction = columns ? reaction_buf_.data() : nullptr;
  const std::size_t cs = column_stride_;
  // Every point's row and columns, unless the drift has just written what changed.
  if (!packed_)
    forPoints(n, [&](std::size_t i) {
      point[4 * i] = x_[i].x(), point[4 * i + 1] = x_[i].y(), point[4 * i + 2] = x_[i].z();
      point[4 * i + 3] = points_.volume[i];
      acc[4 * i] = acc[4 * i + 1] = acc[4 * i + 2] = 0, acc[4 * i + 3] = kNoStretch;
      if (columns) {
        column[i] = x_[i].x(), column[cs + i] = x_[i].y(), column[2 * cs + i] = x_[i].z();
        column[3 * cs + i] = points_.volume[i];
        reaction[i] = reaction[cs + i] = reaction[2 * cs + i] = 0, reaction[3 * cs + i] = kNoStretch;
      }
    });
  packed_ = false;
  return detail::BondKernel{bonds_.offset.data(),
                            bonds_.neighbour.data(),
                            bonds_.strength.data(),
                            bonds_.stiffness.data(),
                            bonds_.length.data(),
                            point,
                            s0_.data(),
                            acc,
                            pmb_.micromodulus,
                            contactStiffness(),
                            options_.contact_reach * points_.spacing,
                            options_.contact_shrink,
                            bonds_.horizon - 0.5 * bonds_.spacing,
                            bonds_.spacing > 0 ? 1.0 / bonds_.spacing : 0.0,
                            s0_floor_,
                            break_bonds,
                            options_.contact && points_.spacing > 0,
                            options_.contact_bonded_pairs,
                            columns ? &groups_ : nullptr,
                            column,
                            reaction,
                            cs,
                            uniform_volume_,
                            prefetch_};
}

std::size_t PdSolver::Impl::phaseSegments(std::size_t phase) const {
  return (segment_released_.size() + phases_ - 1 - phase) / phases_;
}

template <class F> void PdSolver::Impl::forSegments(F&& f) const {
  for (std::size_t phase = 0; phase < phases_; ++phase)
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, phaseSegments(phase), 1),
        [&](const tbb::blocked_range<std::size_t>& r) {
          for (std::size_t q = r.begin(); q != r.end(); ++q) f(phase, q);
        },
        tbb::static_partitioner());
}

void PdSolver::Impl::bondSegment(const detail::BondKernel& k, std::size_t phase, std::size_t q) {
  const std::size_t g = phases_ * q + phase;
  auto now = [] { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); };
  segment_span_[g][0] = now();
  segment_released_[g] = detail::bondRows(k, segment_[g], segment_[g + 1], segment_broken_[g], options_.vectorise);
  segment_span_[g][1] = now();
}

// The loop's time is each phase's span, from its first segment's start to its last segment's end on
// whichever thread: the phase's wall time less the team's wait before it and whatever ran after.
void PdSolver::Impl::bondsDone() {
  for (std::size_t phase = 0; phase < phases_; ++phase) {
    double first = HUGE_VAL, last = -HUGE_VAL;
    for (std::size_t g = phase; g < segment_span_.size(); g += phases_)
      first = std::min(first, segment_span_[g][0]), last = std::max(last, segment_span_[g][1]);
    if (last > first) bond_loop_seconds_ += last - first;
  }
  bond_loop_updates_ += bonds_.bonds();
  for (std::size_t g = 0; g < segment_released_.size(); ++g)
    released_ += segment_released_[g], broken_ += segment_broken_[g];
}

// Bond forces from the intact bonds at the current positions, then (when asked) the breaking check
// against each point's critical stretch of the previous step, then the new critical stretches: the
// order of LAMMPS's pair peri/pmb, so a bond still pulls in the step it breaks. Each bond is evaluated
// once and acts on both ends. Bonded pairs also get the contact repulsion here (LAMMPS tests every
// pair within the horizon for it). Serial composition of the pieces step() runs with its team, less
// pair friction, which needs a step (its forces are zero until the first).
void PdSolver::Impl::computeForces(bool break_bonds, double dt, double kick) {
  const detail::BondKernel k = bondKernel(break_bonds);
  forSegments([&](std::size_t phase, std::size_t q) { bondSegment(k, phase, q); });
  bondsDone();
  const ForcePlan plan = forcePlan(dt, kick);
  forChunks(x_.size(), [&](std::size_t chunk, std::size_t, std::size_t) { forceChunk(plan, chunk); });
  forcesDone();
}

void PdSolver::Impl::kickSpins(std::size_t begin, std::size_t end, double half_dt) {
  for (std::size_t i = begin; i < end; ++i) spin_[i] += half_dt * (spin_inverse_[i] * torque_[i]);
}

void PdSolver::Impl::pairChunk(std::size_t c, double dt) {
  const double mu_all = options_.pair_friction.coefficient, ratio = options_.pair_friction.stiffness_ratio;
  const double* mu_point = pair_mu_point_.empty() ? nullptr : pair_mu_point_.data();
  const double face = options_.pair_friction.face_fraction;
  const double reach = options_.contact_reach * points_.spacing, shrink = options_.contact_shrink;
  const bool contact = options_.contact;
  double loss = 0;
  for (std::size_t i = pair_rows_[c]; i < pair_rows_[c + 1]; ++i)
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      // The springs hold something only where the pair pushed in the step before (they are cleared
      // whenever it stops pressing).
      const bool holding = pair_pushed_[e];
      pair_pushed_[e] = 0;
      const std::uint32_t j = bonds_.neighbour[e];
      const Vec3 d = x_[j] - x_[i];
      const double r2 = d.squaredNorm(), r0 = bonds_.length[e];
      // Whether the pair presses, as the bond loop has it: an intact bond under compression, or a
      // broken (or never bonded) pair nearer than its contact distance.
      const bool intact = bonds_.intact(e);
      const double dij = std::min(shrink * r0, reach);
      const bool presses = r2 > 0 && (intact ? r2 < r0 * r0 : contact && r2 < dij * dij);
      if (!presses && !holding) continue; // it holds nothing and pushes nothing
      Vec3& u = tangential_[e];
      Vec3& turn = turned_[e];
      const double r = std::sqrt(r2);
      const double kn = pairStiffness(i, e);
      const double pressing = !presses ? 0.0 : intact ? -kn * (r - r0) : kn * (dij - r);
      const double kt = ratio * kn;
      const double a = face * std::min(radius_[i], radius_[j]), kr = 0.25 * kn * a * a;
      if (!(pressing > 0)) {
        // (At most (μN)² / 2k_t and (N a)² / 2k_r, and N has just reached 0.)
        loss += 0.5 * kt * u.squaredNorm() + 0.5 * kr * turn.squaredNorm();
        u = Vec3::Zero(), turn = Vec3::Zero();
        continue;
      }
      // The faces' resistance to turning against each other: a couple, capped at N a.
      Vec3 moment = Vec3::Zero(); // on i; the opposite on j
      if (kr > 0) {
        const double turn_before = turn.squaredNorm();
        const Vec3 relative = spin_[j] - spin_[i];
        const Vec3 held_moment = kr * turn;
        turn += relative * dt;
        moment = kr * turn;
        const double cap_m = pressing * a, m = moment.norm();
        if (m > cap_m) {
          moment *= cap_m / m;
          turn = moment / kr;
        }
        loss += 0.5 * (held_moment + moment).dot(relative) * dt - 0.5 * kr * (turn.squaredNorm() - turn_before);
      }
      const Vec3 nrm = d / r;
      const double ai = r * radius_[i] / (radius_[i] + radius_[j]), aj = r - ai;
      // The spring turns with the pair: its displacement stays in the plane across the line, its length kept.
      const double before = u.squaredNorm();
      if (before > 0) {
        const Vec3 across = u - nrm.dot(u) * nrm;
        const double len = across.norm();
        u = len > 0 ? Vec3(across * std::sqrt(before) / len) : Vec3::Zero();
      }
      // j's contact point relative to i's, across the line: spins included.
      const Vec3 w = (v_[j] + spin_[j].cross(-aj * nrm)) - (v_[i] + spin_[i].cross(ai * nrm));
      const Vec3 slide = w - nrm.dot(w) * nrm;
      const Vec3 held = kt * u; // the spring's force before this step's sliding
      u += slide * dt;
      Vec3 force = kt * u; // on i at p, along j's displacement; the opposite on j
      const double mu = mu_point ? std::min(mu_point[i], mu_point[j]) : mu_all;
      const double cap = mu * pressing, f = force.norm();
      if (f > cap) {
        force *= cap / f;
        u = force / kt;
      }
      pair_push_[e] = {force, moment + (ai * nrm).cross(force), -moment - (-aj * nrm).cross(force)};
      pair_pushed_[e] = 1;
      // The work the pair's surfaces take from the motion over the step (the trapezoid of the force
      // along the sliding, which an elastic spring returns exactly), less what the spring now holds:
      // zero while the pair sticks, the slip's loss when it slides.
      loss += 0.5 * (held + force).dot(slide) * dt - 0.5 * kt * (u.squaredNorm() - before);
    }
  pair_chunk_loss_[c] = loss;
}

void PdSolver::Impl::gatherPairs(std::size_t begin, std::size_t end) {
  for (std::size_t p = begin; p < end; ++p) {
    Vec3 force = Vec3::Zero(), torque = Vec3::Zero();
    for (std::uint32_t e = bonds_.offset[p]; e < bonds_.offset[p + 1]; ++e)
      if (pair_pushed_[e]) force += pair_push_[e].force, torque += pair_push_[e].on_i;
    for (std::uint32_t k = incoming_offset_[p]; k < incoming_offset_[p + 1]; ++k) {
      const std::uint32_t e = incoming_[k];
      if (pair_pushed_[e]) force -= pair_push_[e].force, torque += pair_push_[e].on_j;
    }
    pair_friction_[p] = force, torque_[p] = torque;
  }
}

double PdSolver::Impl::pairStiffness(std::size_t i, std::size_t e) const {
  const std::uint32_t j = bonds_.neighbour[e];
  const double r0 = bonds_.length[e], *volume = points_.volume.data();
  return bonds_.intact(e) ? pmb_.micromodulus * partialVolume(r0, bonds_.horizon, bonds_.spacing) *
                                bonds_.stiffnessFactor(e) * volume[i] * volume[j] / r0
                          : contactStiffness() * volume[i] * volume[j];
}

double PdSolver::Impl::tangentialEnergy() const {
  if (tangential_.empty()) return 0;
  const double ratio = options_.pair_friction.stiffness_ratio;
  double sum = 0;
  for (std::size_t i = 0; i + 1 < bonds_.offset.size(); ++i)
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      const double u2 = tangential_[e].squaredNorm(), t2 = turned_[e].squaredNorm();
      if (u2 == 0 && t2 == 0) continue;
      const std::uint32_t j = bonds_.neighbour[e];
      const double kn = pairStiffness(i, e);
      const double a = options_.pair_friction.face_fraction * std::min(radius_[i], radius_[j]);
      sum += 0.5 * ratio * kn * u2 + 0.5 * (0.25 * kn * a * a) * t2;
    }
  return sum;
}

Vec3 PdSolver::Impl::angularMomentum() const {
  Vec3 L = Vec3::Zero();
  for (std::size_t i = 0; i < x_.size(); ++i) L += mass_[i] * x_[i].cross(v_[i]);
  for (std::size_t i = 0; i < spin_.size(); ++i) L += spin_inertia_[i] * spin_[i];
  for (const DynamicSphere& sp : spheres_) L += sp.mass * sp.center.cross(sp.velocity);
  return L;
}

// What the force pass needs besides the state, worked out once per step (and the contact list
// brought up to date).
PdSolver::Impl::ForcePlan PdSolver::Impl::forcePlan(double dt, double kick) {
  ForcePlan plan;
  plan.dt = dt, plan.kick = kick;
  plan.contact = unbondedContact();
  if (plan.contact) refreshContactList();
  moved_ready_ = listed_ready_ = false;
  // The indenters' centres and reach² at time t, for a test per point before the exact force.
  indenter_now_.clear();
  for (const Indenter& ind : options_.indenters)
    indenter_now_.push_back(
        {ind.center + time_ * ind.velocity, kIndenterFilter * ind.radius * ind.radius, ind.radius, ind.stiffness});
  return plan;
}

// Per point of one chunk, in one pass: the new critical stretch, contact with unbonded neighbours,
// indenters at the current time, the ground, gravity and the dynamic spheres; then the half kick, the
// fastest speed and a check for divergence.
void PdSolver::Impl::forceChunk(const ForcePlan& plan, std::size_t chunk) {
  // The ground and the dynamic spheres take a call per point; without them the loop makes none, so the
  // compiler keeps its sums in registers instead of on the stack around the calls.
  if (plan.spin_kick > 0) {
    const std::size_t begin = chunk * kChunk, end = std::min(x_.size(), begin + kChunk);
    gatherPairs(begin, end);
    kickSpins(begin, end, plan.spin_kick);
  }
  if (options_.ground.has_value() || !spheres_.empty() || !options_.obstacles.empty())
    forceLoop<true>(plan, chunk);
  else
    forceLoop<false>(plan, chunk);
}

template <bool Rare> void PdSolver::Impl::forceLoop(const ForcePlan& plan, std::size_t chunk) {
  const std::size_t n = x_.size(), begin = chunk * kChunk, end = std::min(n, begin + kChunk);
  // What the loop reads, as locals: through the members, the compiler would reload each after every
  // store into the arrays written here (they might alias). The lattice groups' reactions (the bond
  // loop's columns) join the rows' here, and both are cleared for the next step once read (cheaper
  // than in the drift, which would fetch them only to overwrite them).
  double* __restrict acc = acc_buf_.data();
  double* __restrict reaction = groups_.row.empty() ? nullptr : reaction_buf_.data();
  const std::uint8_t* __restrict rows = row_point_.empty() ? nullptr : row_point_.data();
  const std::size_t stride = column_stride_;
  double* __restrict s0 = s0_.data();
  Vec3* __restrict acceleration = a_.data();
  Vec3* __restrict velocity = v_.data();
  Vec3* __restrict external_force = f_ext_.data();
  const Vec3* __restrict x = x_.data();
  const Vec3* __restrict x0 = points_.position.data();
  const double* __restrict volume = points_.volume.data();
  const double* __restrict inverse_mass = inverse_mass_.data();
  const bool contact = plan.contact;
  const std::uint32_t* __restrict near_offset = contact ? near_offset_.data() : nullptr;
  const std::uint32_t* __restrict near = contact ? near_.data() : nullptr;
  const double* __restrict near_radius =
      options_.near_contact_radius.empty() ? nullptr : options_.near_contact_radius.data();
  const double* __restrict s00 = s00_.data();
  const double alpha = options_.alpha, reach = options_.contact_reach * points_.spacing;
  const double contact_k = contactStiffness(), shrink = options_.contact_shrink;
  const double dt = plan.dt, kick = plan.kick, reach2 = reach * reach;
  const bool paper = options_.strengthening == Strengthening::Paper, external = hasExternalForces();
  const Vec3 gravity = options_.gravity;
  const bool has_gravity = gravity != Vec3::Zero();
  const double* __restrict mass = mass_.data();
  const std::size_t indenters = indenter_now_.size();
  const IndenterNow* __restrict indenter = indenter_now_.data();
  const Vec3* __restrict friction = pair_friction_.empty() ? nullptr : pair_friction_.data();
  // Accumulated in locals (the chunk's slot could alias the arrays written here), stored at the end.
  double v2max = 0, s0_min = HUGE_VAL, check = 0; // check: 0 while every velocity is finite
  for (std::size_t i = begin; i < end; ++i) {
    double stretch = kNoStretch;
    Vec3 force = Vec3::Zero();
    if (!rows || rows[i]) {
      force = Vec3(acc[4 * i], acc[4 * i + 1], acc[4 * i + 2]), stretch = acc[4 * i + 3];
      acc[4 * i] = acc[4 * i + 1] = acc[4 * i + 2] = 0, acc[4 * i + 3] = kNoStretch;
    }
    if (reaction) {
      force += Vec3(reaction[i], reaction[stride + i], reaction[2 * stride + i]);
      stretch = std::min(stretch, reaction[3 * stride + i]);
      reaction[i] = reaction[stride + i] = reaction[2 * stride + i] = 0, reaction[3 * stride + i] = kNoStretch;
    }
    const double smin = std::isfinite(stretch) ? stretch : 0.0;
    s0[i] = paper ? s00[i] - alpha * std::min(0.0, smin) : s00[i] - alpha * smin;
    if (contact)
      for (std::uint32_t e = near_offset[i]; e < near_offset[i + 1]; ++e) {
        const std::uint32_t j = near[e];
        const Vec3 d = x[i] - x[j];
        const double r2 = d.squaredNorm();
        if (r2 >= reach2) continue; // (beyond any pair's contact distance: no root needed)
        double dij = std::min(shrink * (x0[i] - x0[j]).norm(), reach);
        if (near_radius) dij = std::min(dij, near_radius[i] + near_radius[j]);
        if (r2 >= dij * dij || !(r2 > 0)) continue;
        const double r = std::sqrt(r2);
        force += (contact_k * volume[j] * volume[i] * (dij - r) / r) * d;
      }
    Vec3 fe = Vec3::Zero();
    if (has_gravity) fe = mass[i] * gravity;
    // LAMMPS's fix indent: K (R − r)² V_i away from the centre for r < R (external work).
    for (std::size_t k = 0; k < indenters; ++k) {
      const Vec3 d = x[i] - indenter[k].centre;
      const double r2 = d.squaredNorm();
      if (r2 > indenter[k].reach2) continue;
      const double r = std::sqrt(r2), R = indenter[k].radius;
      if (r < R && r > 0) fe += (indenter[k].stiffness * (R - r) * (R - r) * volume[i] / r) * d;
    }
    if constexpr (Rare) groundAndSphereForces(i, dt, force);
    if (friction) force += friction[i];
    const Vec3 ai = (force + fe) * inverse_mass[i];
    acceleration[i] = ai;
    if (external) external_force[i] = fe; // (zero from the start otherwise)
    Vec3 vi = velocity[i];
    if (kick > 0) vi += kick * ai, velocity[i] = vi;
    v2max = std::max(v2max, vi.squaredNorm());
    s0_min = std::min(s0_min, s0[i]);
    check += (vi.x() - vi.x()) + (vi.y() - vi.y()) + (vi.z() - vi.z());
  }
  ChunkResult& out = chunks_[chunk];
  out.v2max = v2max, out.s0_min = s0_min, out.finite = check == 0;
}

// After the force pass: the smallest s0 anywhere (for the next step's breaking prefilter) and the
// reactions on the dynamic spheres.
void PdSolver::Impl::forcesDone() {
  const std::size_t n = x_.size();
  s0_floor_ = pmb_.critical_stretch;
  if (n) {
    s0_floor_ = HUGE_VAL;
    for (std::size_t c = 0; c < chunks_.size(); ++c) s0_floor_ = std::min(s0_floor_, chunks_[c].s0_min);
  }
  // Reactions on the moving obstacles and the dynamic spheres: summed over points in index order
  // (deterministic).
  for (std::size_t k = 0; k < obstacle_force_.size(); ++k) {
    if (!(options_.obstacles[k].mass > 0)) continue;
    Vec3 total = Vec3::Zero();
    for (std::size_t i = 0; i < n; ++i) total -= obstacle_push_[k * n + i];
    obstacle_force_[k] = total;
  }
  for (std::size_t k = 0; k < spheres_.size(); ++k) {
    Vec3 total = Vec3::Zero();
    for (std::size_t i = 0; i < n; ++i) total -= push_[k * n + i];
    sphere_force_[k] = total;
  }
}

// Point i's forces from the ground (its energy counted apart; with restitution < 1 its loss too) and
// the dynamic spheres (internal to the system, their reactions kept in push_), added to `force`. N;
// dt in s (0: no friction).
void PdSolver::Impl::groundAndSphereForces(std::size_t i, double dt, Vec3& force) {
  if (options_.ground) {
    const double depth = options_.ground->offset + lift_[i] - options_.ground->normal.dot(x_[i]);
    const Vec3& up = options_.ground->normal;
    const double normal_force = groundPressure(i, depth) * points_.volume[i];
    force += normal_force * up;
    if (options_.ground->friction > 0 && normal_force > 0 && dt > 0) {
      const Vec3 slide = v_[i] - up.dot(v_[i]) * up;
      const double speed = slide.norm();
      if (speed > 0) {
        const double f = std::min(options_.ground->friction * normal_force, mass_[i] * speed / dt);
        force -= (f / speed) * slide;
        ground_loss_[i] += f * speed * dt;
      }
    }
  }
  for (std::size_t k = 0; k < options_.obstacles.size(); ++k) {
    const Obstacle& ob = options_.obstacles[k];
    Vec3 n;
    const double depth = obstacleDepth(k, i, n);
    const double normal_force =
        penaltyPressure(obstacleStiffness(k), restitution2(ob.restitution), depth, obstacle_deepest_[k * x_.size() + i],
                        obstacle_loss_[i], points_.volume[i]) *
        points_.volume[i];
    Vec3 push = normal_force * n;
    if (ob.friction > 0 && normal_force > 0 && dt > 0) {
      const Vec3 relative = v_[i] - obstacle_velocity_[k];
      const Vec3 slide = relative - n.dot(relative) * n;
      const double speed = slide.norm();
      if (speed > 0) {
        const double f = std::min(ob.friction * normal_force, mass_[i] * speed / dt);
        push -= (f / speed) * slide;
        obstacle_loss_[i] += f * speed * dt;
      }
    }
    force += push;
    if (ob.mass > 0) obstacle_push_[k * x_.size() + i] = push;
  }
  for (std::size_t k = 0; k < spheres_.size(); ++k) {
    const DynamicSphere& sp = spheres_[k];
    const bool at_surface = !sp.touches.empty() && sp.touches[i];
    const Vec3 d = x_[i] + (at_surface ? sp.touch[i] : Vec3::Zero()) - sp.center;
    const double r = d.norm(), reach = sp.radius + (at_surface ? 0.0 : lift_[i]);
    Vec3 push = Vec3::Zero();
    if (r < reach && r > 0) {
      push = (spherePressure(k, i, reach - r) * points_.volume[i] / r) * d;
      force += push; // internal to the system: not external work
    } else
      sphere_deepest_[k * x_.size() + i] = 0; // apart: the next touch loads afresh
    push_[k * x_.size() + i] = push;
  }
}

// The pairs that are not bonded and lie within 1.35 h + skin at the current positions, both
// directions. Only pairs with an end that has strayed more than `still` from the reference (about a
// common shift) are searched from it: two points that have both strayed less are at least
// complete_within − 2 · still apart, which the caller makes at least reach + skin (still < 0: every
// point is searched from). Any shift keeps that promise; the median displacement, component by
// component, keeps the bulk of a body still whatever a few fast points do (in LAMMPS's example, the
// crater's points shift the box of the displacements by 0.8 h, and about the box's centre every point
// strays, about the median 5 to 300 of 3487).
void PdSolver::Impl::buildContactList(double still) {
  const std::size_t n = x_.size();
  const double h = points_.spacing, radius = (options_.contact_reach + options_.contact_skin) * h,
               r2max = radius * radius;
  // Pairs within complete_within at reference are bonded (the promise buildBonds made): the grid
  // drops them by their reference distance. The rest are looked up in the row.
  const double complete2 = bonds_.complete_within * bonds_.complete_within;
  const detail::PointGrid grid(x_, radius, points_.position);
  auto unbonded = [&](std::uint32_t a, std::uint32_t b) { // a < b
    const auto* first = bonds_.neighbour.data() + bonds_.offset[a];
    const auto* last = bonds_.neighbour.data() + bonds_.offset[a + 1];
    return !std::binary_search(first, last, b);
  };
  std::vector<std::uint32_t> from;
  if (still >= 0) {
    const Vec3 shift = medianDisplacement();
    for (std::size_t i = 0; i < n; ++i)
      if ((x_[i] - points_.position[i] - shift).squaredNorm() > still * still) from.push_back(std::uint32_t(i));
  }
  const bool everyone = !(still >= 0) || from.size() == n;
  std::vector<std::uint8_t> searched;
  if (!everyone) {
    searched.assign(n, 0);
    for (std::uint32_t i : from) searched[i] = 1;
  }
  // Pairs (i, j) found from i, in fixed chunks of the searched points (the rows are sorted at the end,
  // so the result does not depend on how the chunks are scheduled).
  const std::size_t searches = everyone ? n : from.size();
  std::vector<std::vector<std::uint32_t>> found((searches + kChunk - 1) / kChunk);
  forChunks(searches, [&](std::size_t c, std::size_t begin, std::size_t end) {
    for (std::size_t f = begin; f < end; ++f) {
      const std::uint32_t i = everyone ? std::uint32_t(f) : from[f];
      auto keep = [&](std::uint32_t j) {
        if (unbonded(std::min(i, j), std::max(i, j))) found[c].push_back(i), found[c].push_back(j);
      };
      if (everyone) {
        grid.forNearOnceWithin(i, x_[i], r2max, points_.position[i], complete2, keep);
      } else {
        // Each pair once: from its lower end when both strayed, from the one that did otherwise.
        grid.forNearWithin(x_[i], r2max, points_.position[i], complete2, [&](std::uint32_t j) {
          if (j != i && !(searched[j] && j < i)) keep(j);
        });
      }
    }
  });
  // Both directions, each row by increasing neighbour.
  near_offset_.assign(n + 1, 0);
  for (const auto& pairs : found)
    for (std::size_t t = 0; t < pairs.size(); t += 2) ++near_offset_[pairs[t] + 1], ++near_offset_[pairs[t + 1] + 1];
  for (std::size_t i = 0; i < n; ++i) near_offset_[i + 1] += near_offset_[i];
  near_.resize(near_offset_[n]);
  std::vector<std::uint32_t> at(near_offset_.begin(), near_offset_.end() - 1);
  for (const auto& pairs : found)
    for (std::size_t t = 0; t < pairs.size(); t += 2)
      near_[at[pairs[t]]++] = pairs[t + 1], near_[at[pairs[t + 1]]++] = pairs[t];
  forPoints(n, [&](std::size_t i) { std::sort(near_.begin() + near_offset_[i], near_.begin() + near_offset_[i + 1]); });
  // Each listed pair may press with the contact's stiffness (the stable step's bound: restabilise).
  if (options_.step_for_contact_list) {
    near_stiffness_.assign(n, 0.0);
    const double kc = contactStiffness();
    forPoints(n, [&](std::size_t i) {
      double sum = 0;
      for (std::uint32_t e = near_offset_[i]; e < near_offset_[i + 1]; ++e) sum += kc * points_.volume[near_[e]];
      near_stiffness_[i] = sum;
    });
    near_listed_ = true;
  }
  x_listed_ = x_;
  ++contact_lists_;
}

// The median of the displacements from the reference, component by component (m), over every k-th
// point, k such that at least kMedianSample points (all of a smaller body) are taken: the list's search
// only needs a shift that the bulk of the body shares (any shift keeps its promise), and a sample's
// median finds that bulk as well as the whole body's at a fraction of the cost. Order statistics do not
// depend on how they are found, so neither does the result.
Vec3 PdSolver::Impl::medianDisplacement() const {
  const std::size_t n = x_.size();
  if (n == 0) return Vec3::Zero();
  const std::size_t every = std::max<std::size_t>(1, n / kMedianSample), m = (n + every - 1) / every;
  std::vector<double> d(m);
  Vec3 median;
  for (int a = 0; a < 3; ++a) {
    for (std::size_t s = 0; s < m; ++s) d[s] = x_[s * every][a] - points_.position[s * every][a];
    std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(m / 2), d.end());
    median[a] = d[m / 2];
  }
  return median;
}

// How far a set of displacements d_i = x_i − from_i strays from the common shift c: max_i |d_i − c|²,
// with the box of the d_i (any c gives a valid bound, the box's centre the tightest). Min and max do
// not depend on the order, so the result is the same with any thread count. The drift measures the
// same from x_listed_ while it moves the points (drift_listed_); this pass serves the rest.
PdSolver::Impl::Spread PdSolver::Impl::deformation(const std::vector<Vec3>& from, const Vec3& c) const {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, x_.size(), 4096), Spread(),
      [&](const tbb::blocked_range<std::size_t>& range, Spread acc) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) acc.add(x_[i] - from[i], c);
        return acc;
      },
      [](Spread x, const Spread& y) {
        x.merge(y);
        return x;
      });
}

// Pairs outside the bond network need a list only once some could be within reach. Those are at
// least complete_within apart at reference, and |x_i − x_j| >= |X_i − X_j| − |Δ_i − c| − |Δ_j − c|
// for the displacements Δ from the reference and any common c: while twice the largest |Δ_k − c|
// stays under complete_within − reach, none is near and no list is kept (a body at rest, falling or
// flying needs none). That largest distance is measured about the centre of the Δ's box, and between
// measurements bounded by adding each step's largest move (the drift's), so it is measured again only
// once the bound reaches the room. Once a list is needed it is kept (a valid list, if not a needed
// one). It holds every unbonded pair within reach + skin when it was made, searched from the points
// that have strayed enough to be in such a pair (the indenter's crater, a crack's faces), and by the
// same bound, with Δ measured from those positions, it stays valid while twice the largest
// deformation since is at most the skin.
void PdSolver::Impl::refreshContactList() {
  const std::size_t n = x_.size();
  const double skin = options_.contact_skin * points_.spacing, room = contactRoom();
  double still = -1; // every point strays (see buildContactList)
  if (room > 0) {
    if (x_listed_.size() != n) {
      // The bound grows by the largest move, a little more for the rounding of the sum.
      reference_bound_ =
          moved_ready_ ? reference_bound_ + std::sqrt(drift_moved_) * (1 + kBoundRounding) : double(HUGE_VAL);
      if (!(2 * reference_bound_ < room)) {
        const Spread box = deformation(points_.position, reference_centre_);
        reference_centre_ = n ? Vec3(0.5 * (box.lo + box.hi)) : Vec3::Zero();
        reference_bound_ = std::sqrt(deformation(points_.position, reference_centre_).worst) * (1 + kBoundRounding);
      }
      if (2 * reference_bound_ < room) {
        if (!near_.empty() || near_offset_.size() != n + 1) near_.clear(), near_offset_.assign(n + 1, 0);
        return;
      }
    }
    still = 0.5 * (room - skin);
  }
  if (x_listed_.size() == n) {
    const Spread s = listed_ready_ ? drift_listed_ : deformation(x_listed_, predictShift(shift_listed_));
    shift_listed_ = {shift_listed_[1], n ? Vec3(0.5 * (s.lo + s.hi)) : Vec3::Zero()};
    if (2 * std::sqrt(s.worst) <= skin) return;
  }
  buildContactList(still);
  shift_listed_ = {Vec3::Zero(), Vec3::Zero()};
}

// The first half kick and the drift, in one pass that also writes the new positions into the bond
// loop's arrays and measures, for the contact list, the largest move (while there is no list) or how
// far the points have strayed from the list's positions (about the shift predicted for it).
PdSolver::Impl::DriftPlan PdSolver::Impl::driftPlan(double dt) const {
  DriftPlan plan;
  plan.dt = dt;
  const bool contact = unbondedContact();
  plan.listed = contact && x_listed_.size() == x_.size();
  plan.moves = contact && contactRoom() > 0 && !plan.listed; // for the reference bound
  plan.c_listed = predictShift(shift_listed_);
  return plan;
}

void PdSolver::Impl::driftChunk(const DriftPlan& plan, std::size_t chunk) {
  const std::size_t n = x_.size(), begin = chunk * kChunk, end = std::min(n, begin + kChunk);
  // Everything the loop reads, as locals: through the members, the compiler would reload each after
  // every store into the loop's arrays (they might alias).
  double* __restrict v = v_.data()->data();
  double* __restrict x = x_.data()->data();
  const double* __restrict a = a_.data()->data();
  const double* __restrict f = f_ext_.data()->data();
  const double* __restrict lst = plan.listed ? x_listed_.data()->data() : nullptr;
  double* __restrict pt = point_buf_.data();
  const bool with_columns = !groups_.row.empty();
  double* __restrict col = with_columns ? column_buf_.data() : nullptr;
  const std::uint8_t* __restrict rows = row_point_.empty() ? nullptr : row_point_.data();
  const double step = plan.dt, half_step = 0.5 * plan.dt;
  const std::size_t stride = column_stride_;
  const bool with_work = hasExternalForces(), with_moves = plan.moves, with_listed = plan.listed;
  const Vec3 cl = plan.c_listed;
  // Accumulated in locals (the chunk's slot could alias the arrays written here), stored at the end.
  double work = 0, check = 0, moved2 = 0; // check: 0 while every position is finite, NaN otherwise
  Spread from_listed;
  for (std::size_t i = begin; i < end; ++i) {
    const double vx = v[3 * i] + half_step * a[3 * i], vy = v[3 * i + 1] + half_step * a[3 * i + 1],
                 vz = v[3 * i + 2] + half_step * a[3 * i + 2];
    v[3 * i] = vx, v[3 * i + 1] = vy, v[3 * i + 2] = vz;
    const double mx = step * vx, my = step * vy, mz = step * vz;
    const double xx = x[3 * i] + mx, xy = x[3 * i + 1] + my, xz = x[3 * i + 2] + mz;
    x[3 * i] = xx, x[3 * i + 1] = xy, x[3 * i + 2] = xz;
    check += (xx - xx) + (xy - xy) + (xz - xz);
    // External forces' work over the drift (gravity exactly, indenters to first order).
    if (with_work) work += f[3 * i] * mx + f[3 * i + 1] * my + f[3 * i + 2] * mz;
    if (!rows || rows[i]) pt[4 * i] = xx, pt[4 * i + 1] = xy, pt[4 * i + 2] = xz;
    if (with_columns) col[i] = xx, col[stride + i] = xy, col[2 * stride + i] = xz;
    const Vec3 xi(xx, xy, xz);
    if (with_moves) moved2 = std::max(moved2, mx * mx + my * my + mz * mz);
    if (with_listed) from_listed.add(xi - Vec3(lst[3 * i], lst[3 * i + 1], lst[3 * i + 2]), cl);
  }
  ChunkResult& out = chunks_[chunk];
  out.work = work, out.moved2 = moved2, out.listed = from_listed, out.moved_finite = check == 0;
  // Pair friction's first half kick of the spins, from the torques of the step before.
  if (!pair_friction_.empty()) kickSpins(begin, end, half_step);
}

void PdSolver::Impl::driftDone(const DriftPlan& plan) {
  drift_listed_ = Spread();
  drift_moved_ = 0;
  for (const ChunkResult& c : chunks_) {
    external_work_ += c.work;
    drift_moved_ = std::max(drift_moved_, c.moved2);
    drift_listed_.merge(c.listed);
  }
  packed_ = true;
  moved_ready_ = plan.moves;
  listed_ready_ = plan.listed;
}

Status PdSolver::Impl::step(std::size_t n, const std::function<bool(std::size_t, std::size_t)>& progress) {
  if (steps_ == 0) {
    // The reference of the energy balance: the state the caller set up (velocities included).
    double kinetic = 0;
    for (std::size_t i = 0; i < x_.size(); ++i) kinetic += 0.5 * mass_[i] * v_[i].squaredNorm();
    for (const DynamicSphere& sp : spheres_) kinetic += 0.5 * sp.mass * sp.velocity.squaredNorm();
    for (std::size_t k = 0; k < obstacle_velocity_.size(); ++k)
      kinetic += 0.5 * options_.obstacles[k].mass * obstacle_velocity_[k].squaredNorm();
    initial_energy_ = kinetic + elasticEnergy() + contactEnergy() + groundEnergy() + obstacleEnergy() + sphereEnergy();
  }
  double vmax = 0;
  for (const Vec3& v : v_) {
    if (!v.allFinite()) return {ErrorCode::NonFiniteInput, "a velocity is not finite; nothing was stepped"};
    vmax = std::max(vmax, v.norm());
  }
  // Each step is a fixed sequence of stages (see StageTeam): the drift's chunks, the bond loop's
  // phases, the force pass's chunks, and the serial work between them on the calling thread. Every
  // piece writes only its own slots, combined in a fixed order, so the result does not depend on which
  // thread ran what.
  const int members = std::max(1, tbb::this_task_arena::max_concurrency());
  StageTeam team{std::size_t(members)};
  const std::thread::id caller = std::this_thread::get_id();
  const std::size_t chunks = chunks_.size();
  std::atomic<bool> stop{false};
  Status status = Status::ok();
  std::size_t k = 0;
  double dt = 0;
  DriftPlan drift_plan;
  ForcePlan force_plan;
  detail::BondKernel kernel{};
  auto program = [&] {
    StageTeam::Member me(team, std::this_thread::get_id() == caller);
    while (!team.failed()) {
      me.serial([&] {
        if (k == n || (progress && !progress(k, n))) {
          stop = true;
          return;
        }
        dt = stepFor(vmax);
        drift_plan = driftPlan(dt);
      });
      if (stop || team.failed()) break;
      me.parallel(chunks, [&](std::size_t c) { driftChunk(drift_plan, c); });
      me.serial([&] {
        driftDone(drift_plan);
        for (std::size_t s = 0; s < spheres_.size(); ++s) {
          spheres_[s].velocity += (0.5 * dt / spheres_[s].mass) * sphere_force_[s];
          spheres_[s].center += dt * spheres_[s].velocity;
        }
        for (std::size_t k = 0; k < obstacle_force_.size(); ++k) {
          const double m = options_.obstacles[k].mass;
          if (!(m > 0)) continue;
          obstacle_velocity_[k] += (0.5 * dt / m) * obstacle_force_[k];
          obstacle_shift_[k] += dt * obstacle_velocity_[k];
        }
        time_ += dt;
        ++steps_;
        kernel = bondKernel(true);
      });
      // The last phase has one more piece: the force pass's plan, which brings the contact list up to
      // date from the new positions while the segments run (neither touches what the other reads).
      // It is the stage's last piece, so the last member's share holds it.
      for (std::size_t phase = 0; phase < phases_; ++phase) {
        const std::size_t segments = phaseSegments(phase), last = phase + 1 == phases_;
        me.parallel(segments + last, [&](std::size_t q) {
          if (q < segments)
            bondSegment(kernel, phase, q);
          else
            tbb::this_task_arena::isolate([&] { force_plan = forcePlan(dt, 0.5 * dt); });
        });
      }
      if (!pair_friction_.empty()) me.parallel(pair_rows_.size() - 1, [&](std::size_t c) { pairChunk(c, dt); });
      me.serial([&] {
        bondsDone();
        restabilise();
        if (!pair_friction_.empty()) {
          for (double loss : pair_chunk_loss_) pair_friction_loss_ += loss;
          force_plan.spin_kick = 0.5 * dt;
        }
      });
      // The forces, then the second half kick, the fastest speed (for the next step) and a check for
      // divergence, in the same pass.
      me.parallel(chunks, [&](std::size_t c) { forceChunk(force_plan, c); });
      me.serial([&] {
        forcesDone();
        double v2max = 0;
        bool finite = true;
        for (const ChunkResult& c : chunks_)
          v2max = std::max(v2max, c.v2max), finite = finite && c.finite && c.moved_finite;
        for (std::size_t s = 0; s < spheres_.size(); ++s)
          spheres_[s].velocity += (0.5 * dt / spheres_[s].mass) * sphere_force_[s];
        for (std::size_t k = 0; k < obstacle_force_.size(); ++k)
          if (options_.obstacles[k].mass > 0)
            obstacle_velocity_[k] += (0.5 * dt / options_.obstacles[k].mass) * obstacle_force_[k];
        if (!finite) {
          status = {ErrorCode::NonFiniteInput, "the simulation diverged (a position is not finite)"};
          stop = true;
        }
        vmax = std::sqrt(v2max);
        ++k;
      });
      if (stop) break;
    }
  };
  if (members == 1)
    program();
  else
    tbb::parallel_for(
        tbb::blocked_range<int>(0, members, 1),
        [&](const tbb::blocked_range<int>& r) {
          for (int m = r.begin(); m != r.end(); ++m) program();
        },
        tbb::simple_partitioner());
  team.rethrow();
  return status;
}

double PdSolver::Impl::elasticEnergy() const {
  const double c = pmb_.micromodulus;
  std::vector<double> w(x_.size(), 0);
  forPoints(x_.size(), [&](std::size_t i) {
    double sum = 0;
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      if (!bonds_.intact(e)) continue;
      const std::uint32_t j = bonds_.neighbour[e];
      const double r0 = bonds_.length[e], r = (x_[j] - x_[i]).norm();
      const double s = (r * r - r0 * r0) / ((r + r0) * r0);
      sum += 0.5 * c * partialVolume(r0, bonds_.horizon, bonds_.spacing) * bonds_.stiffnessFactor(e) * s * s * r0 *
             points_.volume[i] * points_.volume[j];
    }
    w[i] = sum;
  });
  double total = 0;
  for (double x : w) total += x;
  return total;
}

double PdSolver::Impl::contactEnergy() const {
  if (!options_.contact || !(points_.spacing > 0)) return 0;
  // k V_i V_j (d − r)² / 2 per pair (k = 15 c / δ): the potential whose gradient is the contact force.
  const double reach = options_.contact_reach * points_.spacing, k = contactStiffness();
  const std::vector<double>& radius = options_.near_contact_radius;
  auto pair = [&](std::size_t i, std::size_t j, double r0, bool never_bonded) {
    const double r = (x_[i] - x_[j]).norm();
    double dij = std::min(options_.contact_shrink * r0, reach);
    if (never_bonded && !radius.empty()) dij = std::min(dij, radius[i] + radius[j]);
    return r < dij ? 0.5 * k * points_.volume[i] * points_.volume[j] * (dij - r) * (dij - r) : 0.0;
  };
  double total = 0;
  for (std::size_t i = 0; i < x_.size(); ++i) {
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e)
      if (options_.contact_bonded_pairs || !bonds_.intact(e))
        total += pair(i, bonds_.neighbour[e], bonds_.length[e], false);
    if (i + 1 < near_offset_.size())
      for (std::uint32_t e = near_offset_[i]; e < near_offset_[i + 1]; ++e)
        if (near_[e] > i) total += pair(i, near_[e], (points_.position[i] - points_.position[near_[e]]).norm(), true);
  }
  return total;
}

// The ground's force per unit volume on point i at penetration `depth` (penaltyPressure; the loop's
// energy booked in ground_loss_).
double PdSolver::Impl::groundPressure(std::size_t i, double depth) {
  return penaltyPressure(groundStiffness(), groundRestitution2(), depth, ground_deepest_[i], ground_loss_[i],
                         points_.volume[i]);
}

double signedObstacleDepth(const Obstacle& ob, const SolverOptions& options, std::size_t i, const Vec3& at,
                           Vec3& normal) {
  // The deepest probe.
  Vec3 g;
  double deepest = -HUGE_VAL;
  for (std::uint32_t q = options.probe_offset[i]; q < options.probe_offset[i + 1]; ++q) {
    const double dq = ob.distance(at + options.probes[q], g);
    if (g.squaredNorm() > 0 && -dq > deepest) deepest = -dq, normal = g;
  }
  // The obstacle's corners inside the point's hull: each at the depth to the hull's nearest face,
  // pushing the point against that face's normal.
  if (!options.plane_offset.empty())
    for (const Vec3& c : ob.corners) {
      const Vec3 y = c - at; // the corner relative to the point, in the obstacle's start frame
      double least = HUGE_VAL;
      Vec3 face = Vec3::Zero();
      for (std::uint32_t p = options.plane_offset[i]; p < options.plane_offset[i + 1]; ++p) {
        const Eigen::Vector4d& pl = options.probe_planes[p];
        const double room = pl[3] - pl.head<3>().dot(y);
        if (room < least) least = room, face = pl.head<3>();
      }
      if (least > 0 && least < HUGE_VAL && least > deepest) deepest = least, normal = -face;
    }
  return deepest;
}

double PdSolver::Impl::obstacleDepth(std::size_t k, std::size_t i, Vec3& normal) const {
  const Obstacle& ob = options_.obstacles[k];
  const Vec3 at = x_[i] - obstacle_shift_[k];
  if (ob.is_signed && !options_.probe_offset.empty()) {
    // Once the centre is near enough for any probe to touch.
    Vec3 g;
    const double d = ob.distance(at, g);
    if (!std::isfinite(d) || d > probe_reach_[i]) return -HUGE_VAL;
    return signedObstacleDepth(ob, options_, i, at, normal);
  }
  const double d = ob.distance(at, normal);
  if (!(normal.squaredNorm() > 0) || !std::isfinite(d)) return -HUGE_VAL;
  double reach = lift_[i];
  if (!options_.probe_offset.empty()) {
    reach = 0;
    for (std::uint32_t q = options_.probe_offset[i]; q < options_.probe_offset[i + 1]; ++q)
      reach = std::max(reach, -normal.dot(options_.probes[q]));
  }
  return reach - d;
}

double PdSolver::Impl::obstacleStiffness(std::size_t k) const {
  if (options_.obstacles[k].stiffness > 0) return options_.obstacles[k].stiffness;
  const double h = points_.spacing;
  return contactStiffness() * h * h * h;
}

double PdSolver::Impl::obstacleEnergy() const {
  double total = 0;
  for (std::size_t k = 0; k < options_.obstacles.size(); ++k) {
    const double stiffness = obstacleStiffness(k), e2 = restitution2(options_.obstacles[k].restitution);
    for (std::size_t i = 0; i < x_.size(); ++i) {
      Vec3 n;
      total += penaltyStored(stiffness, e2, obstacleDepth(k, i, n), obstacle_deepest_[k * x_.size() + i]) *
               points_.volume[i];
    }
  }
  return total;
}

double PdSolver::Impl::groundRestitution2() const {
  if (!options_.ground) return 1;
  return restitution2(options_.ground->restitution);
}

double PdSolver::Impl::groundStiffness() const {
  if (!options_.ground) return 0;
  if (options_.ground->stiffness > 0) return options_.ground->stiffness;
  const double h = points_.spacing;
  return contactStiffness() * h * h * h;
}

bool PdSolver::Impl::unbondedContact() const { return options_.contact && points_.spacing > 0 && x_.size() > 1; }

double PdSolver::Impl::contactRoom() const { return bonds_.complete_within - options_.contact_reach * points_.spacing; }

bool PdSolver::Impl::hasExternalForces() const {
  return options_.gravity != Vec3::Zero() || !options_.indenters.empty();
}

double PdSolver::Impl::contactStiffness() const {
  return detail::kContactStiffness * pmb_.micromodulus / bonds_.horizon;
}

double PdSolver::Impl::groundEnergy() const {
  if (!options_.ground) return 0;
  const double k = groundStiffness(), e2 = groundRestitution2();
  double total = 0;
  for (std::size_t i = 0; i < x_.size(); ++i) {
    const double depth = options_.ground->offset + lift_[i] - options_.ground->normal.dot(x_[i]);
    total += penaltyStored(k, e2, depth, ground_deepest_[i]) * points_.volume[i];
  }
  return total;
}

std::vector<std::uint32_t> PdSolver::Impl::fragmentGroups() const {
  std::uint32_t count = 0;
  for (std::uint32_t f : points_.fragment) count = std::max(count, f + 1);
  std::vector<std::uint32_t> parent(count);
  for (std::uint32_t f = 0; f < count; ++f) parent[f] = f;
  auto find = [&](std::uint32_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (std::size_t i = 0; i < x_.size(); ++i)
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      if (!bonds_.intact(e)) continue;
      const std::uint32_t a = find(points_.fragment[i]), b = find(points_.fragment[bonds_.neighbour[e]]);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  for (std::uint32_t f = 0; f < count; ++f) parent[f] = find(f);
  return parent;
}

double PdSolver::Impl::sphereEnergy() const {
  double total = 0;
  for (const DynamicSphere& sp : spheres_)
    for (std::size_t i = 0; i < x_.size(); ++i) {
      const bool at_surface = !sp.touches.empty() && sp.touches[i];
      const double r = (x_[i] + (at_surface ? sp.touch[i] : Vec3::Zero()) - sp.center).norm();
      const double reach = sp.radius + (at_surface ? 0.0 : lift_[i]);
      if (r < reach) total += sphereStored(std::size_t(&sp - spheres_.data()), i, reach - r) * points_.volume[i];
    }
  return total;
}

// Loading, F = K δ² and the work K δ³/3; unloading from δ_max, F = K/e⁴ (δ − δ_r)² with δ_r = (1 − e²)
// δ_max, which meets the loading curve at δ_max and returns K e² δ_max³/3: the loss (1 − e²) K δ³/3 is
// booked as the contact first reaches each depth, so stored + booked is the work done on it.
double PdSolver::Impl::spherePressure(std::size_t k, std::size_t i, double depth) {
  const DynamicSphere& sp = spheres_[k];
  const double e2 = restitution2(sp.restitution);
  if (e2 >= 1) return sp.stiffness * depth * depth;
  double& deepest = sphere_deepest_[k * x_.size() + i];
  if (depth > deepest) {
    sphere_loss_[i] +=
        sp.stiffness * (1 - e2) * (depth * depth * depth - deepest * deepest * deepest) / 3.0 * points_.volume[i];
    deepest = depth;
  }
  const double rest = deepest * (1 - e2), over = depth - rest;
  return over > 0 ? sp.stiffness / (e2 * e2) * over * over : 0.0;
}

double PdSolver::Impl::sphereStored(std::size_t k, std::size_t i, double depth) const {
  const DynamicSphere& sp = spheres_[k];
  const double e2 = restitution2(sp.restitution);
  if (e2 >= 1) return sp.stiffness * depth * depth * depth / 3.0;
  const double deepest = sphere_deepest_[k * x_.size() + i];
  const double over = depth - deepest * (1 - e2);
  return over > 0 && deepest > 0 ? sp.stiffness / (e2 * e2) * over * over * over / 3.0 : 0.0;
}

Vec3 PdSolver::Impl::momentum() const {
  Vec3 p = Vec3::Zero();
  for (std::size_t i = 0; i < x_.size(); ++i) p += mass_[i] * v_[i];
  for (const DynamicSphere& sp : spheres_) p += sp.mass * sp.velocity;
  for (std::size_t k = 0; k < obstacle_velocity_.size(); ++k) p += options_.obstacles[k].mass * obstacle_velocity_[k];
  return p;
}

EnergyAccount PdSolver::Impl::energy() const {
  EnergyAccount e;
  for (std::size_t i = 0; i < x_.size(); ++i) e.kinetic += 0.5 * mass_[i] * v_[i].squaredNorm();
  for (std::size_t i = 0; i < spin_.size(); ++i) e.kinetic += 0.5 * spin_[i].dot(spin_inertia_[i] * spin_[i]);
  e.elastic = elasticEnergy();
  e.contact = contactEnergy() + tangentialEnergy();
  e.ground = groundEnergy() + obstacleEnergy();
  e.impactor = sphereEnergy();
  for (const DynamicSphere& sp : spheres_) e.kinetic += 0.5 * sp.mass * sp.velocity.squaredNorm();
  for (std::size_t k = 0; k < obstacle_velocity_.size(); ++k)
    e.kinetic += 0.5 * options_.obstacles[k].mass * obstacle_velocity_[k].squaredNorm();
  e.released = released_;
  for (double loss : ground_loss_) e.damped += loss;
  for (double loss : obstacle_loss_) e.damped += loss;
  for (double loss : sphere_loss_) e.damped += loss;
  e.damped += pair_friction_loss_;
  e.external_work = external_work_;
  const double now =
      e.kinetic + e.elastic + e.contact + e.ground + e.impactor + e.released + e.damped - e.external_work;
  const double scale = std::max({std::abs(initial_energy_), std::abs(external_work_), e.kinetic + e.elastic,
                                 kBalanceFloor * critical_energy_, 1e-300});
  e.balance_error = std::abs(now - initial_energy_) / scale;
  return e;
}

std::vector<double> PdSolver::Impl::damage() const {
  const std::size_t n = x_.size();
  std::vector<double> intact(n, 0), d(n, 0);
  const double* __restrict volume = points_.volume.data();
  double* __restrict sum = intact.data();
  // By the bond loop's segments and phases, so that segments run at once never add to the same point
  // and every point's sum runs in the same order whatever the thread count.
  auto rows = [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      // The row's own sum in a register (a row never holds i itself), the neighbours' in memory.
      double own = 0;
      const double Vi = volume[i];
      for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
        // Without a branch (which bonds broke is unpredictable): a broken bond adds exactly +0.
        const double m = bonds_.intact(e) ? 1.0 : 0.0;
        const std::uint32_t j = bonds_.neighbour[e];
        own += m * volume[j];
        sum[j] += m * Vi;
      }
      sum[i] += own;
    }
  };
  forSegments([&](std::size_t phase, std::size_t q) {
    const std::size_t g = phases_ * q + phase;
    rows(segment_[g], segment_[g + 1]);
  });
  for (std::size_t i = 0; i < n; ++i) {
    const double total = bonds_.initial_bond_volume[i];
    d[i] = total > 0 ? 1.0 - intact[i] / total : 0.0;
  }
  return d;
}

std::uint64_t PdSolver::Impl::stateHash() const {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const Vec3& v) {
    unsigned char b[sizeof(double) * 3];
    std::memcpy(b, v.data(), sizeof b);
    for (unsigned char c : b) h = (h ^ c) * 1099511628211ull;
  };
  for (const Vec3& p : x_) mix(p);
  for (const Vec3& v : v_) mix(v);
  for (const Vec3& w : spin_) mix(w);
  return h;
}

// The public interface, forwarded to the state.
PdSolver::PdSolver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PdSolver::~PdSolver() = default;
PdSolver::PdSolver(PdSolver&&) noexcept = default;
PdSolver& PdSolver::operator=(PdSolver&&) noexcept = default;
double PdSolver::stableTimeStep() const { return impl_->stable_dt_; }
double PdSolver::timeStep() const { return impl_->timeStep(); }
double PdSolver::time() const { return impl_->time_; }
std::size_t PdSolver::steps() const { return impl_->steps_; }
bool PdSolver::vectorised() const { return impl_->vectorised(); }
double PdSolver::latticeBondFraction() const { return impl_->latticeBondFraction(); }
Status PdSolver::step(std::size_t n, const std::function<bool(std::size_t, std::size_t)>& progress) {
  return impl_->step(n, progress);
}
std::span<const Vec3> PdSolver::positions() const { return impl_->x_; }
std::span<Vec3> PdSolver::velocities() { return impl_->v_; }
std::span<const Vec3> PdSolver::velocities() const { return impl_->v_; }
std::span<const Vec3> PdSolver::referencePositions() const { return impl_->points_.position; }
std::span<const std::uint32_t> PdSolver::fragmentIds() const { return impl_->points_.fragment; }
std::vector<double> PdSolver::damage() const { return impl_->damage(); }
std::size_t PdSolver::brokenBonds() const { return impl_->broken_; }
std::vector<std::uint32_t> PdSolver::fragmentGroups() const { return impl_->fragmentGroups(); }
const BondNetwork& PdSolver::bonds() const { return impl_->bonds_; }
EnergyAccount PdSolver::energy() const { return impl_->energy(); }
std::vector<std::string> PdSolver::warnings() const { return impl_->warnings_; }
std::span<const DynamicSphere> PdSolver::spheres() const { return impl_->spheres_; }
std::span<const Vec3> PdSolver::obstacleShifts() const { return impl_->obstacle_shift_; }
std::span<const Vec3> PdSolver::obstacleVelocities() const { return impl_->obstacle_velocity_; }
Vec3 PdSolver::momentum() const { return impl_->momentum(); }
std::size_t PdSolver::contactListBuilds() const { return impl_->contact_lists_; }
double PdSolver::bondLoopSeconds() const { return impl_->bond_loop_seconds_; }
std::size_t PdSolver::bondLoopUpdates() const { return impl_->bond_loop_updates_; }
std::uint64_t PdSolver::stateHash() const { return impl_->stateHash(); }
std::span<const Vec3> PdSolver::spins() const { return impl_->spin_; }
std::span<const Eigen::Matrix3d> PdSolver::spinInertia() const { return impl_->spin_inertia_; }
Vec3 PdSolver::angularMomentum() const { return impl_->angularMomentum(); }

} // namespace cleave::sim

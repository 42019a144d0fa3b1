// The PMB engine: bonds against a brute-force search, 16 bytes per bond, the energy of a stretched bond,
// breaking at the critical stretch, damage, the stable step, second-order energy conservation of an
// elastic run and bit-identical states with 1 and 2 threads.
#include <cleave/sim/pd_solver.hpp>

#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <stdexcept>
#include <thread>

using namespace cleave;
using namespace cleave::sim;

namespace {

// LAMMPS's examples/peri/in.peri.pmb material: K = 14.9 GPa, δ = 1.5 mm, s00 = 5e-4, ρ = 2200.
PmbConstants lammpsPmb() {
  PmbConstants p;
  p.horizon = 1.5e-3;
  p.micromodulus = 18 * 14.9e9 / (3.14159265358979323846 * std::pow(1.5e-3, 4));
  p.critical_stretch = 5e-4;
  return p;
}

MaterialPoints block(int n, double h) { return latticeInBox(Vec3::Zero(), Vec3::Constant(n * h), h).value(); }

// Two points one spacing apart, bonded, with no spread on s0.
Result<PdSolver> twoPoints(double h) {
  MaterialPoints two;
  two.spacing = h;
  two.position = {Vec3::Zero(), Vec3(h, 0, 0)};
  two.volume = {h * h * h, h * h * h};
  two.fragment = {0, 0};
  BondOptions o;
  o.horizon = 3 * h;
  o.spread = 0;
  return PdSolver::create(two, buildBonds(two, o).value(), lammpsPmb(), 2200);
}

} // namespace

TEST(Bonds, GridSearchFindsExactlyThePairsWithinTheHorizon) {
  const double h = 5e-4;
  const MaterialPoints pts = block(7, h);
  ASSERT_EQ(pts.size(), 343u);
  BondOptions o;
  o.horizon = 3.01 * h;
  auto net = buildBonds(pts, o);
  ASSERT_TRUE(net.isOk());
  std::size_t pairs = 0;
  for (std::uint32_t i = 0; i < pts.size(); ++i) {
    std::vector<std::uint32_t> brute;
    for (std::uint32_t j = i + 1; j < pts.size(); ++j)
      if ((pts.position[j] - pts.position[i]).norm() <= o.horizon) brute.push_back(j);
    const std::vector<std::uint32_t> row(net->neighbour.begin() + net->offset[i],
                                         net->neighbour.begin() + net->offset[i + 1]);
    EXPECT_EQ(row, brute) << i;
    pairs += brute.size();
    // Each bond keeps its reference length.
    for (std::uint32_t e = net->offset[i]; e < net->offset[i + 1]; ++e)
      EXPECT_EQ(net->length[e], (pts.position[net->neighbour[e]] - pts.position[i]).norm());
  }
  EXPECT_EQ(net->bonds(), pairs);
  // The centre point sees every lattice offset of length <= 3 spacings: 122 of them, half of them in
  // its own row, and its bond volume counts all of them.
  int offsets = 0;
  for (int x = -3; x <= 3; ++x)
    for (int y = -3; y <= 3; ++y)
      for (int z = -3; z <= 3; ++z) offsets += (x || y || z) && x * x + y * y + z * z <= 9;
  EXPECT_EQ(offsets, 122);
  const std::uint32_t centre = 3 * 49 + 3 * 7 + 3;
  EXPECT_EQ(net->offset[centre + 1] - net->offset[centre], std::uint32_t(offsets / 2));
  EXPECT_NEAR(net->initial_bond_volume[centre], offsets * h * h * h, 1e-12 * h * h * h);
  EXPECT_DOUBLE_EQ(net->bytesPerBond(), 16.0);
  EXPECT_LE(net->span(), 3u * 49 + 3 * 7 + 3);
  // The s0 draws spread about 1 by ~2%.
  double sum = 0, sq = 0;
  std::size_t n = 0;
  for (std::size_t e = 0; e < net->bonds(); ++e) {
    EXPECT_TRUE(net->intact(e));
    EXPECT_EQ(net->stiffnessFactor(e), 1.0); // no surface correction asked for
    const double scale = net->scale(e);
    sum += scale, sq += scale * scale, ++n;
  }
  const double mean = sum / n, sd = std::sqrt(sq / n - mean * mean);
  EXPECT_NEAR(mean, 1.0, 0.003);
  EXPECT_NEAR(sd, 0.02, 0.003);
}

TEST(PdSolver, ElasticEnergyMatchesThePmbMicropotential) {
  const double h = 5e-4;
  MaterialPoints pts = block(4, h);
  BondOptions o;
  o.horizon = 3 * h;
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200);
  ASSERT_TRUE(solver.isOk());
  // A deformed body stores energy.
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  for (auto& v : solver->velocities()) v = Vec3(g(rng), g(rng), g(rng));
  ASSERT_TRUE(solver->step(1).isOk());
  const double e0 = solver->energy().elastic;
  EXPECT_GT(e0, 0);
  // Energy of two points stretched by s: ½ c λ s² r0 V1 V2 (both directions).
  auto pair = twoPoints(h);
  ASSERT_TRUE(pair.isOk());
  pair->velocities()[1] = Vec3(1e-3 / pair->stableTimeStep() * h * 1e-3, 0, 0);
  ASSERT_TRUE(pair->step(1).isOk());
  const double r = (pair->positions()[1] - pair->positions()[0]).norm();
  const double s = (r - h) / h;
  const double expected = 0.5 * lammpsPmb().micromodulus * s * s * h * std::pow(h, 6);
  EXPECT_NEAR(pair->energy().elastic / expected, 1.0, 1e-9);
}

// A body at rest has only rounding for energy. Its balance error must read as about zero, not as the
// relative error of that rounding (which was 1.0: the scale was the rounding itself).
TEST(PdSolver, BodyAtRestReportsNoBalanceError) {
  MaterialPoints pts = latticeInCylinder(1, 0, 0, 0.005, -0.005, 0, 0.0005).value();
  BondOptions o;
  o.horizon = 0.0015001;
  o.spread = 0;
  SolverOptions so;
  so.time_step = 1e-7;
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), PmbConstants{0.0015001, 1.6863e22, 5e-4}, 2200, so);
  ASSERT_TRUE(solver.isOk());
  ASSERT_TRUE(solver->step(5).isOk());
  const EnergyAccount e = solver->energy();
  // The vector loops' 1/r differs from 1/r0 in the last bits, so the body moves by rounding; where it
  // does not (the scalar loop), there is nothing to test.
  if (!(e.kinetic > 0)) GTEST_SKIP() << "no rounding motion on this machine";
  EXPECT_LT(e.kinetic, 1e-20);
  EXPECT_LT(e.balance_error, 1e-9);
}

TEST(PdSolver, BondsBreakBeyondTheCriticalStretchAndDamageCounts) {
  const double h = 5e-4;
  auto slow = twoPoints(h);
  auto fast = twoPoints(h);
  ASSERT_TRUE(slow.isOk() && fast.isOk());
  // Pull the points apart: 0.5 s0 (holds) and 3 s0 (breaks) over one step.
  const double dt = slow->stableTimeStep();
  slow->velocities()[1] = Vec3(0.5 * 5e-4 * h / dt, 0, 0);
  fast->velocities()[1] = Vec3(3.0 * 5e-4 * h / dt, 0, 0);
  ASSERT_TRUE(slow->step(1).isOk() && fast->step(1).isOk());
  EXPECT_EQ(slow->brokenBonds(), 0u);
  EXPECT_EQ(fast->brokenBonds(), 1u);
  EXPECT_DOUBLE_EQ(fast->damage()[0], 1.0);
  EXPECT_DOUBLE_EQ(slow->damage()[0], 0.0);
  EXPECT_GT(fast->energy().released, 0);
}

TEST(PdSolver, RefusesAStepAboveTheStableOneOrClampsIt) {
  const double h = 5e-4;
  MaterialPoints pts = block(4, h);
  BondOptions o;
  o.horizon = 3 * h;
  auto probe = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200);
  ASSERT_TRUE(probe.isOk());
  SolverOptions big;
  big.time_step = 2 * probe->stableTimeStep();
  auto refused = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, big);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("stable step"), std::string::npos);
  big.clamp_time_step = true;
  auto clamped = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, big);
  ASSERT_TRUE(clamped.isOk());
  EXPECT_DOUBLE_EQ(clamped->timeStep(), clamped->stableTimeStep());
  EXPECT_EQ(clamped->warnings().size(), 1u);
  // Δt ∝ h·sqrt(ρ/K): the stable step of a 4x stiffer material is half as long.
  PmbConstants stiff = lammpsPmb();
  stiff.micromodulus *= 4;
  auto s4 = PdSolver::create(pts, buildBonds(pts, o).value(), stiff, 2200);
  EXPECT_NEAR(s4->stableTimeStep() / probe->stableTimeStep(), 0.5, 1e-12);
  // A contact list without a margin is allowed (rebuilt at every motion); a negative or non-finite
  // one would miss pairs, and is refused.
  for (double skin : {-0.5, std::nan(""), HUGE_VAL}) {
    SolverOptions bad;
    bad.contact_skin = skin;
    auto r = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, bad);
    ASSERT_FALSE(r.isOk()) << skin;
    EXPECT_NE(r.status().message().find("contact skin"), std::string::npos);
  }
  SolverOptions none;
  none.contact_skin = 0;
  EXPECT_TRUE(PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, none).isOk());
}

TEST(PdSolver, ElasticRunConservesEnergyToSecondOrder) {
  // A gentle breathing mode (stretches far below s0: nothing breaks) over the same physical time at
  // two step sizes. Velocity Verlet's energy error is bounded and falls as Δt².
  auto worstError = [](double safety) {
    const double h = 5e-4;
    MaterialPoints pts = block(8, h);
    BondOptions o;
    o.horizon = 3 * h;
    SolverOptions so;
    so.safety = safety;
    auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
    EXPECT_TRUE(solver.isOk());
    const Vec3 c = Vec3::Constant(4 * h);
    auto v = solver->velocities();
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = 0.05 * (solver->referencePositions()[i] - c);
    double worst = 0;
    while (solver->time() < 2e-6) {
      EXPECT_TRUE(solver->step(5).isOk());
      worst = std::max(worst, solver->energy().balance_error);
    }
    EXPECT_EQ(solver->brokenBonds(), 0u);
    EXPECT_GT(solver->energy().elastic, 0);
    return worst;
  };
  const double coarse = worstError(0.7), fine = worstError(0.35);
  std::cout << "worst energy balance error: " << coarse << " at safety 0.7, " << fine << " at 0.35\n";
  EXPECT_LT(fine, 0.01);
  EXPECT_GT(coarse / fine, 2.5); // second order would give 4
}

TEST(PdSolver, BitIdenticalWithOneAndTwoThreadsThroughFracture) {
  auto run = [](int threads, bool vectorise, double friction) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    const double h = 5e-4;
    MaterialPoints pts = block(10, h);
    BondOptions o;
    o.horizon = 3 * h;
    o.seed = 5;
    SolverOptions so;
    so.vectorise = vectorise;
    // Pair friction's row chunks run in parallel too (1,000 points: many chunks of bonds).
    so.pair_friction.coefficient = friction;
    auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
    // One half flies off the other fast enough to tear the bonds between them.
    auto v = solver->velocities();
    for (std::size_t i = 0; i < v.size(); ++i)
      if (solver->referencePositions()[i].x() > 5 * h) v[i] = Vec3(20, 0, 0);
    EXPECT_TRUE(solver->step(60).isOk());
    EXPECT_GT(solver->brokenBonds(), 0u);
    return std::make_pair(solver->stateHash(), solver->brokenBonds());
  };
  for (bool vectorise : {true, false})
    for (double friction : {0.0, 0.5})
      EXPECT_EQ(run(1, vectorise, friction), run(2, vectorise, friction)) << vectorise << " " << friction;
  // The hash sees the spins that pair friction drives: with it, the run differs.
  EXPECT_NE(run(2, true, 0.0).first, run(2, true, 0.5).first);
}

// The same elastic run (every bond intact, random velocities) through the vector and the scalar loop
// agrees to 1e-9, and so does the first step of a tear: the points with position[axis] above `cut`
// leave at 40 s0·h per step along that axis, and exactly the same bonds break in both. Returns the
// vector solver, for more checks.
PdSolver expectLoopsAgree(const MaterialPoints& pts, double horizon, int steps, unsigned seed, int axis, double cut) {
  const double h = pts.spacing;
  BondOptions o;
  o.horizon = horizon;
  auto make = [&](bool vectorise) {
    SolverOptions so;
    so.vectorise = vectorise;
    auto s = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so).value();
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0, 0.05);
    for (auto& v : s.velocities()) v = Vec3(g(rng), g(rng), g(rng));
    return s;
  };
  PdSolver a = make(true), b = make(false);
  EXPECT_EQ(b.latticeBondFraction(), 0.0);
  EXPECT_TRUE(a.step(steps).isOk() && b.step(steps).isOk());
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    worst = std::max(worst, (a.positions()[i] - b.positions()[i]).norm());
    scale = std::max(scale, (a.positions()[i] - pts.position[i]).norm());
  }
  EXPECT_GT(scale, 0);
  EXPECT_LT(worst, 1e-9 * scale);
  EXPECT_NEAR(a.energy().elastic / b.energy().elastic, 1.0, 1e-9);
  auto tear = [&](bool vectorise) {
    PdSolver s = make(vectorise);
    const double dt = s.stableTimeStep();
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (pts.position[i][axis] > cut) s.velocities()[i] = Vec3::Unit(axis) * (40 * 5e-4 * h / dt);
    EXPECT_TRUE(s.step(1).isOk());
    return s.brokenBonds();
  };
  const std::size_t broken = tear(true);
  EXPECT_GT(broken, 0u);
  EXPECT_EQ(broken, tear(false));
  return a;
}

TEST(PdSolver, VectorAndScalarBondLoopsAgree) {
  const double h = 5e-4;
  const PdSolver a = expectLoopsAgree(block(9, h), 3 * h, 50, 7, 2, 8 * h);
  std::cout << "bond loop vectorised on this CPU: " << (a.vectorised() ? "yes" : "no") << "\n";
}

TEST(PdSolver, LatticeGroupsAgreeWithTheScalarLoop) {
  // A 20³ block with δ a little over 3 h, as LAMMPS's example has it (at exactly 3 h, rounding decides
  // which pairs 3 h apart are bonded, and rows differ): many groups of 8 points along z are regular,
  // and the vector loop runs them as lattice groups.
  const double h = 5e-4;
  const PdSolver a = expectLoopsAgree(block(20, h), 3.0002 * h, 30, 3, 0, 10 * h);
  if (!a.vectorised()) GTEST_SKIP() << "no AVX-512 on this CPU: the lattice groups do not run";
  std::cout << "bonds in lattice groups: " << a.latticeBondFraction() << "\n";
  EXPECT_GT(a.latticeBondFraction(), 0.3);
}

TEST(PdSolver, UnbreakableBondsHoldWhenLammpsRuleDrivesS0BelowZero) {
  // A 12³ block expanding uniformly at 20 s00 per step: after a few steps every point's smallest stretch
  // is above s00 / α, so LAMMPS's rule gives s0 = s00 − α s_min < 0. Bonds marked unbreakable must
  // still hold, in the scalar loop, the vector rows and the lattice groups; ordinary ones break.
  const double h = 5e-4;
  const MaterialPoints pts = block(12, h);
  for (const bool unbreakable : {true, false})
    for (const int loop : {0, 1, 2}) {
      BondOptions o;
      o.horizon = 3.0002 * h;
      o.unbreakable_within_fragment = unbreakable;
      SolverOptions so;
      so.strengthening = Strengthening::Lammps;
      so.vectorise = loop > 0;
      so.lattice_groups = loop == 2;
      so.contact = false;
      auto s = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
      ASSERT_TRUE(s.isOk());
      const double rate = 20 * 5e-4 / s->stableTimeStep();
      for (std::size_t i = 0; i < pts.size(); ++i) s->velocities()[i] = rate * pts.position[i];
      ASSERT_TRUE(s->step(5).isOk());
      if (unbreakable) {
        EXPECT_EQ(s->brokenBonds(), 0u) << "loop " << loop;
      } else {
        EXPECT_GT(s->brokenBonds(), s->bonds().bonds() / 2) << "loop " << loop;
      }
      if (loop == 2 && s->vectorised()) {
        EXPECT_GT(s->latticeBondFraction(), 0.5);
      }
    }
}

TEST(PdSolver, BlockBouncingOnTheGroundKeepsItsEnergy) {
  // An unbreakable 6x6x6 block falls 1 m/s onto the ground and bounces, under gravity, for 10,000 steps.
  const double h = 5e-4;
  MaterialPoints pts = block(6, h);
  BondOptions o;
  o.horizon = 3 * h;
  o.unbreakable_within_fragment = true;
  SolverOptions so;
  so.safety = 0.7; // the ground's contact resolution keeps the step short enough
  so.gravity = Vec3(0, 0, -9.81);
  so.ground = Ground{Vec3::UnitZ(), -0.2 * h, 0};
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
  ASSERT_TRUE(solver.isOk());
  for (auto& v : solver->velocities()) v = Vec3(0, 0, -1);
  double worst = 0, lowest = 1, rebound = -1;
  for (int k = 0; k < 100; ++k) {
    ASSERT_TRUE(solver->step(100).isOk());
    worst = std::max(worst, solver->energy().balance_error);
    double vz = 0;
    for (const auto& v : solver->velocities()) vz += v.z();
    rebound = std::max(rebound, vz / double(solver->velocities().size()));
    for (const auto& p : solver->positions()) lowest = std::min(lowest, p.z());
  }
  std::cout << "bounce: worst energy balance error " << worst << ", lowest point " << lowest / h
            << " h, fastest mean upward speed " << rebound << " m/s\n";
  EXPECT_EQ(solver->brokenBonds(), 0u);
  EXPECT_GT(rebound, 0.5);   // it came back up
  EXPECT_GT(lowest, -3 * h); // and did not sink through the ground
  EXPECT_LT(worst, 0.005);   // the 0.5% over 10,000 steps
}

TEST(PdSolver, PairFrictionKeepsASqueezedLightPointFromSquirtingOutAndConservesAngularMomentum) {
  // A light point between two heavy ones that close on it at about 1 m/s each, a little off their
  // line (by 0.3 h), bonded to both with unbreakable bonds: the two compressed bonds push it out
  // sideways. With central forces alone it squirts out faster than anything that hit it (the D1
  // camel's 16.9 m/s shard from a 6.3 m/s drop); with friction between pressed pairs it stays. The
  // set-up has no symmetry, so that a torque the friction failed to balance would show.
  const double h = 1e-3, v = 1;
  struct Run {
    double escape = 0, L0 = 0, L_drift = 0; // escape: the light point's mean speed out of the line, m/s
    EnergyAccount e;
    Vec3 momentum = Vec3::Zero();
  };
  auto run = [&](double mu, Run& out) {
    MaterialPoints pts;
    pts.spacing = h;
    pts.position = {Vec3(0, 0.05 * h, h), Vec3(0.3 * h, 0, 0), Vec3(0.02 * h, -0.1 * h, -h)};
    pts.volume = {8 * h * h * h, 0.5 * h * h * h, 6 * h * h * h};
    pts.fragment = {0, 0, 0};
    BondOptions o;
    o.horizon = 1.5 * h; // the heavy pair, 2 h apart, is not bonded
    o.spread = 0;
    o.unbreakable_within_fragment = true;
    SolverOptions so;
    so.pair_friction.coefficient = mu;
    auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
    ASSERT_TRUE(solver.isOk()) << solver.status().message();
    ASSERT_EQ(solver->bonds().bonds(), 2u);
    solver->velocities()[0] = Vec3(0.1, 0, -v);
    solver->velocities()[2] = Vec3(-0.05, 0.2, v * 8 / 6);
    const Vec3 L0 = solver->angularMomentum();
    out.L0 = L0.norm();
    for (int k = 0; k < 400; ++k) {
      ASSERT_TRUE(solver->step(10).isOk());
      out.L_drift = std::max(out.L_drift, (solver->angularMomentum() - L0).norm());
    }
    // (Its velocity rattles at several m/s between the stiff bonds either way; where it goes is the
    // measure.)
    out.escape = (solver->positions()[1].x() - 0.3 * h) / solver->time();
    out.e = solver->energy();
    out.momentum = solver->momentum();
    if (mu > 0) EXPECT_GT(solver->spins()[1].norm(), 0.0) << "the couple went into the spins";
  };
  Run free_run, held;
  run(0, free_run);
  run(0.4, held);
  std::cout << "squeezed light point: leaves the line at " << free_run.escape << " m/s without friction, "
            << held.escape << " m/s with 0.4 (slip took " << held.e.damped << " J; balance error "
            << held.e.balance_error << "; angular momentum drift " << held.L_drift / held.L0 << " of " << held.L0
            << " kg m2/s)\n";
  EXPECT_GT(free_run.escape, 0.8 * v) << "the check must see the squeeze-out it guards against";
  EXPECT_LT(held.escape, 0.4 * v);
  EXPECT_LT(held.escape, 0.25 * free_run.escape);
  EXPECT_EQ(free_run.e.damped, 0.0);
  EXPECT_LT(held.e.balance_error, 0.01);
  // Friction is internal: the forces are equal and opposite and their couple goes into the spins.
  ASSERT_GT(held.L0, 0.0);
  EXPECT_LT(held.L_drift, 1e-9 * held.L0);
  EXPECT_LT(free_run.L_drift, 1e-9 * free_run.L0);
  const double p0 = (8 * Vec3(0.1, 0, -v) + 6 * Vec3(-0.05, 0.2, v * 8 / 6)).norm() * h * h * h * 2200;
  EXPECT_LT((held.momentum - (8 * Vec3(0.1, 0, -v) + 6 * Vec3(-0.05, 0.2, v * 8 / 6)) * h * h * h * 2200).norm(),
            1e-12 * p0);
}

TEST(PdSolver, FragmentGroupsFollowTheIntactBonds) {
  const double h = 5e-4;
  MaterialPoints pts = block(8, h);
  for (std::size_t i = 0; i < pts.size(); ++i) pts.fragment[i] = pts.position[i].x() > 4 * h ? 1 : 0;
  BondOptions o;
  o.horizon = 3 * h;
  o.unbreakable_within_fragment = true;
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200);
  ASSERT_TRUE(solver.isOk());
  EXPECT_EQ(solver->fragmentGroups(), (std::vector<std::uint32_t>{0, 0}));
  // Pull the halves apart: the bonds between them break, those inside each half cannot.
  auto v = solver->velocities();
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = Vec3(pts.fragment[i] ? 30 : -30, 0, 0);
  ASSERT_TRUE(solver->step(80).isOk());
  EXPECT_EQ(solver->fragmentGroups(), (std::vector<std::uint32_t>{0, 1}));
  const auto damage = solver->damage();
  EXPECT_GT(*std::max_element(damage.begin(), damage.end()), 0.0);
}

TEST(Points, CentroidModeAndVolumetricSampling) {
  const std::vector<Vec3> c = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 2, 0)};
  const std::vector<double> v = {1.0, 2.0, 5.0};
  auto p = pointsAtCentroids(c, v);
  ASSERT_TRUE(p.isOk());
  EXPECT_EQ(p->position, c);
  EXPECT_EQ(p->fragment, (std::vector<std::uint32_t>{0, 1, 2}));
  EXPECT_NEAR(p->spacing, std::cbrt(8.0 / 3.0), 1e-12);
  EXPECT_FALSE(pointsAtCentroids(c, std::vector<double>{1, 0, 1}).isOk());
  // A sphere of radius 1 sampled at h = 0.05, split at x = 0 into two owners: the points' volume is
  // the sphere's to the lattice's accuracy, and each half owns its side.
  mesh::Aabb box;
  box.extend(Vec3::Constant(-1));
  box.extend(Vec3::Constant(1));
  auto s = latticeWhere(
      box, 0.05, [](const Vec3& q) { return q.norm() <= 1; }, [](const Vec3& q) { return q.x() > 0 ? 1u : 0u; });
  ASSERT_TRUE(s.isOk());
  double volume = 0;
  for (std::size_t i = 0; i < s->size(); ++i) {
    volume += s->volume[i];
    EXPECT_EQ(s->fragment[i], s->position[i].x() > 0 ? 1u : 0u);
  }
  EXPECT_NEAR(volume / (4.0 / 3.0 * 3.14159265358979323846), 1.0, 0.01);
}

TEST(PdSolver, DynamicSphereExchangesMomentumWithTheBody) {
  const double h = 5e-4;
  MaterialPoints pts = block(8, h);
  BondOptions o;
  o.horizon = 3 * h;
  SolverOptions so;
  so.safety = 0.5;
  double body_mass = 0;
  for (double v : pts.volume) body_mass += 2200 * v;
  DynamicSphere ball;
  ball.center = Vec3(4 * h, 4 * h, 8 * h + 1.5e-3);
  ball.velocity = Vec3(0, 0, -20);
  ball.radius = 1.5e-3;
  ball.stiffness = 1e17;
  ball.mass = 0.5 * body_mass;
  so.spheres = {ball};
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so);
  ASSERT_TRUE(solver.isOk());
  const Vec3 p0 = solver->momentum();
  ASSERT_TRUE(solver->step(600).isOk());
  const Vec3 p1 = solver->momentum();
  // Nothing outside acts: momentum is conserved to rounding, and the ball has handed some to the body.
  EXPECT_LT((p1 - p0).norm(), 1e-9 * p0.norm());
  EXPECT_GT(solver->spheres()[0].velocity.z(), -20.0 + 1.0);
  double vz = 0;
  for (const auto& v : solver->velocities()) vz += v.z();
  EXPECT_LT(vz, 0); // the body moves down
  const auto e = solver->energy();
  std::cout << "ball: speed " << solver->spheres()[0].velocity.z() << " m/s, broken bonds " << solver->brokenBonds()
            << ", energy balance error " << e.balance_error << "\n";
  EXPECT_LT(e.balance_error, 0.05);
}

// A ball's contact with its restitution e: a free point struck head-on by a ball 10^4 times heavier
// leaves it with e times their approach speed (the point at (1 + e) v, the ball still at about v),
// whatever e, because the unloading branch returns e² of the work that loaded it; the loss is booked
// as damped, so that the energy balances; momentum is kept to rounding. With e = 1 nothing is lost.
TEST(PdSolver, ABallsRestitutionSetsTheSpeedItStrikesAPointOffWith) {
  const double h = 1e-3, v = 5;
  for (const double e : {1.0, 0.9, 0.5}) {
    MaterialPoints pts;
    pts.position = {Vec3::Zero()};
    pts.volume = {h * h * h};
    pts.fragment = {0};
    pts.spacing = h;
    SolverOptions so;
    DynamicSphere ball;
    ball.radius = 2 * h;
    ball.center = Vec3(0, 0, ball.radius + 0.5 * h);
    ball.velocity = Vec3(0, 0, -v);
    ball.stiffness = 1e16;
    ball.mass = 1e4 * 2200 * h * h * h;
    ball.restitution = e;
    so.spheres = {ball};
    BondOptions bo;
    bo.horizon = 3 * h;
    auto solver = PdSolver::create(pts, buildBonds(pts, bo).value(), lammpsPmb(), 2200, so);
    ASSERT_TRUE(solver.isOk()) << solver.status().message();
    const Vec3 p0 = solver->momentum();
    // Until the point is clear of the ball again (they part at (1 + e) v - v = e v).
    for (int chunk = 0; chunk < 400; ++chunk) {
      ASSERT_TRUE(solver->step(50).isOk());
      const Vec3 d = solver->positions()[0] - solver->spheres()[0].center;
      if (d.norm() > ball.radius + h && solver->velocities()[0].z() < -v) break;
    }
    const double point = -solver->velocities()[0].z(), sphere = -solver->spheres()[0].velocity.z();
    const double parting = point - sphere;
    const auto account = solver->energy();
    std::cout << "e " << e << ": point " << point << " m/s, ball " << sphere << " m/s, parting " << parting / v
              << " of the approach; damped " << account.damped << " J, balance error " << account.balance_error << "\n";
    EXPECT_NEAR(parting, e * v, 0.03 * v) << e;
    EXPECT_LT((solver->momentum() - p0).norm(), 1e-9 * p0.norm());
    EXPECT_LT(account.balance_error, 1e-3);
    // The loss, ½ μ (1 − e²) v² for the reduced mass μ.
    const double m = 2200 * h * h * h, mu = m * ball.mass / (m + ball.mass);
    EXPECT_NEAR(account.damped, 0.5 * mu * (1 - e * e) * v * v, 0.05 * 0.5 * mu * v * v) << e;
  }
}

TEST(PdSolver, ContactListIgnoresRigidTranslationButFollowsRelativeMotion) {
  const double h = 5e-4;
  const MaterialPoints pts = block(6, h);
  BondOptions o;
  o.horizon = 3 * h;
  // Flying at 50 m/s for 200 steps: ~100 h of travel and no deformation. Every pair within δ is
  // bonded, so no pair outside the network can come within reach: no list at all.
  auto fly = [&](BondNetwork net) {
    auto s = PdSolver::create(pts, std::move(net), lammpsPmb(), 2200).value();
    for (auto& v : s.velocities()) v = Vec3(50, -20, 10);
    EXPECT_TRUE(s.step(200).isOk());
    return s.contactListBuilds();
  };
  EXPECT_EQ(fly(buildBonds(pts, o).value()), 0u);
  // A network that promises nothing about the pairs it lacks: one list, kept through the flight.
  BondNetwork bare = buildBonds(pts, o).value();
  bare.complete_within = 0;
  EXPECT_EQ(fly(std::move(bare)), 1u);
  // Two halves flying apart, each 2 h in all: a list is made once each has moved 0.825 h (twice that
  // is δ − 1.35 h), and again each time they have moved another half skin: with a skin of 0.5 h at
  // 1.075 h, 1.325 h, 1.575 h and 1.825 h (5 lists), with 1 h at 1.325 h and 1.825 h (3 lists).
  for (const auto& [skin, lists] : {std::pair(0.5, 5u), std::pair(1.0, 3u)}) {
    SolverOptions so;
    so.contact_skin = skin;
    auto parting = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200, so).value();
    for (std::size_t i = 0; i < pts.size(); ++i)
      parting.velocities()[i] = Vec3(pts.position[i].x() > 3 * h ? 50 : -50, 0, 0);
    const std::size_t steps = std::size_t(std::ceil(2 * h / 50 / parting.timeStep()));
    ASSERT_TRUE(parting.step(steps).isOk());
    EXPECT_EQ(parting.contactListBuilds(), lists) << skin;
  }
}

// The contact list is searched only from the points that have strayed from the bulk; every pair that
// touches must still be in it. A small cube (27 points) falls at 100 m/s onto a slab (500) that it is
// not bonded to, so only the cube's points and then the slab's nearest stray: at every check the
// solver's contact energy equals a brute-force sum over all pairs (bonded pairs touch too, as in
// LAMMPS), and some of it comes from pairs outside the bond network.
TEST(PdSolver, ContactListHoldsEveryTouchingPairWhenFewPointsStray) {
  const double h = 5e-4;
  MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(10 * h, 10 * h, 5 * h), h).value();
  const MaterialPoints cube = latticeInBox(Vec3(3 * h, 3 * h, 9 * h), Vec3(6.25 * h, 6.25 * h, 12.25 * h), h).value();
  const std::size_t slab = pts.size();
  for (std::size_t i = 0; i < cube.size(); ++i)
    pts.position.push_back(cube.position[i]), pts.volume.push_back(cube.volume[i]), pts.fragment.push_back(1);
  ASSERT_EQ(slab, 500u);
  ASSERT_EQ(pts.size() - slab, 27u);
  BondOptions o;
  o.horizon = 3 * h;
  auto solver = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200);
  ASSERT_TRUE(solver.isOk());
  for (std::size_t i = slab; i < pts.size(); ++i) solver->velocities()[i] = Vec3(0, 0, -100);
  const BondNetwork& net = solver->bonds();
  const double k = 15 * lammpsPmb().micromodulus / o.horizon, reach = 1.35 * h;
  double unbonded_seen = 0;
  for (int check = 0; check < 40; ++check) {
    ASSERT_TRUE(solver->step(10).isOk());
    const auto x = solver->positions();
    double all = 0, unbonded = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const auto* row = net.neighbour.data() + net.offset[i];
      const auto* row_end = net.neighbour.data() + net.offset[i + 1];
      for (std::size_t j = i + 1; j < pts.size(); ++j) {
        const double d = std::min(0.9 * (pts.position[i] - pts.position[j]).norm(), reach);
        const double r = (x[i] - x[j]).norm();
        if (r >= d) continue;
        const double e = 0.5 * k * pts.volume[i] * pts.volume[j] * (d - r) * (d - r);
        all += e;
        if (!std::binary_search(row, row_end, std::uint32_t(j))) unbonded += e;
      }
    }
    EXPECT_NEAR(solver->energy().contact, all, 1e-9 * all) << "after " << solver->steps() << " steps";
    unbonded_seen = std::max(unbonded_seen, unbonded);
  }
  EXPECT_GT(solver->contactListBuilds(), 1u);
  EXPECT_GT(unbonded_seen, 0);
  std::cout << "cube on slab: " << solver->contactListBuilds() << " contact lists, largest unbonded contact energy "
            << unbonded_seen << " J\n";
}

// step() runs its stages with a team of TBB tasks. The progress callback runs on the calling thread,
// once per step in order, and stops the run when it returns false; solvers stepped side by side
// inside an outer parallel loop (their teams nested in it) finish and match a one-thread run bit for
// bit.
TEST(PdSolver, StepsReportProgressOnTheCallerAndNestInsideParallelLoops) {
  const double h = 5e-4;
  const MaterialPoints pts = block(10, h);
  BondOptions o;
  o.horizon = 3 * h;
  auto make = [&] {
    auto s = PdSolver::create(pts, buildBonds(pts, o).value(), lammpsPmb(), 2200).value();
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (pts.position[i].x() > 5 * h) s.velocities()[i] = Vec3(20, 0, 0);
    return s;
  };
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    PdSolver s = make();
    const auto caller = std::this_thread::get_id();
    std::vector<std::size_t> seen;
    bool on_caller = true;
    ASSERT_TRUE(s.step(40, [&](std::size_t k, std::size_t n) {
                   on_caller = on_caller && std::this_thread::get_id() == caller && n == 40;
                   seen.push_back(k);
                   return k < 25;
                 }).isOk());
    EXPECT_TRUE(on_caller);
    EXPECT_EQ(s.steps(), 25u);
    // A callback that throws ends the run with its exception, on every member, without a hang.
    EXPECT_THROW(s.step(40,
                        [](std::size_t k, std::size_t) -> bool {
                          if (k == 7) throw std::runtime_error("cancelled by a test");
                          return true;
                        }),
                 std::runtime_error);
    EXPECT_EQ(s.steps(), 25u + 7u);
    ASSERT_EQ(seen.size(), 26u);
    for (std::size_t k = 0; k < seen.size(); ++k) EXPECT_EQ(seen[k], k);
  }
  std::uint64_t alone = 0;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    PdSolver s = make();
    ASSERT_TRUE(s.step(60).isOk());
    EXPECT_GT(s.brokenBonds(), 0u);
    alone = s.stateHash();
  }
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
  std::vector<std::uint64_t> hashes(4, 0);
  tbb::parallel_for(std::size_t(0), hashes.size(), [&](std::size_t r) {
    PdSolver s = make();
    if (s.step(60).isOk()) hashes[r] = s.stateHash();
  });
  for (std::uint64_t hash : hashes) EXPECT_EQ(hash, alone);
}

// Where broken pairs repel in their bonds' place (per-fragment mode: contact without bonded contact,
// from the rest distance), a broken pair can be much stiffer than its bond was: the step must shrink
// when the bond breaks, or a light point that then meets its heavy neighbour gains energy from
// nothing (the camel from 5 m: a 1.3 g shard leaving at 5.5 times the contact speed). After the break
// the step is the one the same network gives with that bond broken from the start, and the light
// point rebounds off the heavy one at about the elastic speed.
TEST(PdSolver, TheStepShrinksWhenABondBreaksIntoAStifferContact) {
  const double h = 1e-3;
  MaterialPoints pts;
  pts.spacing = h;
  pts.position = {Vec3(0, 0, 0), Vec3(h, 0, 0)};
  pts.volume = {8 * h * h * h, 0.5 * h * h * h};
  pts.fragment = {0, 1};
  BondOptions o;
  o.horizon = 1.5 * h;
  o.spread = 0;
  SolverOptions so;
  so.contact_shrink = 1.0;
  so.contact_reach = 1.5;
  so.contact_bonded_pairs = false;
  const BondNetwork network = buildBonds(pts, o).value();
  ASSERT_EQ(network.bonds(), 1u);
  BondNetwork cut = network;
  cut.strength[0] = BondNetwork::kBroken;
  const double step_cut = PdSolver::create(pts, cut, lammpsPmb(), 2200, so).value().timeStep();
  auto solver = PdSolver::create(pts, network, lammpsPmb(), 2200, so).value();
  const double step_whole = solver.timeStep();
  EXPECT_LT(step_cut, 0.5 * step_whole); // 15 c / δ against c / h
  // Pulled apart until the bond breaks, stopped, then thrown back at the heavy point.
  solver.velocities()[1] = Vec3(5, 0, 0);
  for (int k = 0; k < 2000 && solver.brokenBonds() == 0; ++k) ASSERT_TRUE(solver.step(1).isOk());
  ASSERT_EQ(solver.brokenBonds(), 1u);
  for (Vec3& v : solver.velocities()) v = Vec3::Zero();
  EXPECT_EQ(solver.timeStep(), step_cut);
  solver.velocities()[1] = Vec3(-2, 0, 0);
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(solver.step(5).isOk());
  EXPECT_GT(solver.velocities()[1].x(), 0.0); // it bounced back
  // The elastic rebound is 1.76 m/s ((8 − 0.5) / 8.5 of 2 m/s). The contact lasts a few steps, which
  // leaves it 1.28 times that; with the step of the unbroken bond it left at 37 m/s.
  EXPECT_LT(solver.velocities()[1].norm(), 1.5 * 2);
  const Vec3 p = solver.momentum();
  EXPECT_NEAR(p.x(), -2 * 0.5 * h * h * h * 2200, 1e-12);
}

// Points of their own materials (MaterialPoints::density, critical_stretch; PairFriction::
// coefficients): given the solver's own values they change nothing, to the bit; the stable step is
// each point's sqrt(2 ρ_i / k_i) whichever density the solver is given as its own; a body of two
// densities conserves its momentum Σ ρ_i V_i v_i; and a block whose upper half has a tenth the s00,
// pulled apart across the middle, breaks its upper bonds first. Mismatched sizes are refused.
TEST(PdSolver, PointsOfTheirOwnMaterialsStepBreakAndConserveAsTheirValuesSay) {
  const double h = 5e-4, rho = 2200;
  const PmbConstants pmb = lammpsPmb();
  BondOptions bo;
  bo.horizon = 2.5 * h; // (no lattice offset lies at it: no bond is in or out by rounding)
  bo.spread = 0;
  auto make = [&](const MaterialPoints& pts, double density, const SolverOptions& so = {}) {
    auto s = PdSolver::create(pts, buildBonds(pts, bo).value(), pmb, density, so);
    EXPECT_TRUE(s.isOk()) << s.status().message();
    return std::move(s).value();
  };
  const MaterialPoints plain = block(6, h);
  const std::size_t n = plain.size();
  auto kicked = [&](PdSolver& s) {
    for (std::size_t i = 0; i < n; ++i) s.velocities()[i] = Vec3(0.3 * std::sin(0.7 * double(i)), 0.1, 0);
    EXPECT_TRUE(s.step(50).isOk());
  };
  // Their own values equal to the solver's: the same run to the bit.
  SolverOptions sticky;
  sticky.pair_friction.coefficient = 0.4;
  PdSolver a = make(plain, rho, sticky);
  MaterialPoints same = plain;
  same.density.assign(n, rho);
  same.critical_stretch.assign(n, pmb.critical_stretch);
  SolverOptions sticky_each = sticky;
  sticky_each.pair_friction.coefficients.assign(n, 0.4);
  PdSolver b = make(same, rho, sticky_each);
  kicked(a), kicked(b);
  EXPECT_EQ(a.stateHash(), b.stateHash());
  // Half the points four times as dense: the light ones set the step, whatever the solver's density.
  MaterialPoints two = plain;
  two.density.resize(n);
  for (std::size_t i = 0; i < n; ++i) two.density[i] = two.position[i].x() < 3 * h ? rho : 4 * rho;
  const double light = make(plain, rho).stableTimeStep();
  EXPECT_NEAR(make(two, rho).stableTimeStep(), light, 1e-12 * light);
  EXPECT_NEAR(make(two, 4 * rho).stableTimeStep(), light, 1e-12 * light);
  EXPECT_NEAR(make(plain, 4 * rho).stableTimeStep(), 2 * light, 1e-12 * light); // (all heavy: twice as long)
  PdSolver mixed = make(two, rho);
  Vec3 p0 = Vec3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    mixed.velocities()[i] = Vec3(0.3 * std::sin(0.7 * double(i)), 0.1, 0);
    p0 += two.density[i] * plain.volume[i] * mixed.velocities()[i];
  }
  EXPECT_LT((mixed.momentum() - p0).norm(), 1e-12 * p0.norm());
  ASSERT_TRUE(mixed.step(200).isOk());
  EXPECT_LT((mixed.momentum() - p0).norm(), 1e-9 * p0.norm());
  // Two halves pulled apart at 5 cm/s: where a tenth of the s00 holds (y above the middle), the bonds
  // across the cut break first.
  MaterialPoints weak = plain;
  weak.critical_stretch.resize(n);
  for (std::size_t i = 0; i < n; ++i)
    weak.critical_stretch[i] = weak.position[i].y() < 3 * h ? pmb.critical_stretch : 0.1 * pmb.critical_stretch;
  PdSolver pulled = make(weak, rho);
  for (std::size_t i = 0; i < n; ++i) pulled.velocities()[i] = Vec3(weak.position[i].x() < 3 * h ? -0.05 : 0.05, 0, 0);
  std::size_t steps = 0;
  for (; pulled.brokenBonds() == 0 && steps < 5000; ++steps) ASSERT_TRUE(pulled.step(1).isOk());
  ASSERT_GT(pulled.brokenBonds(), 0u);
  const BondNetwork& net = pulled.bonds();
  std::size_t weak_broken = 0, strong_broken = 0;
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t e = net.offset[i]; e < net.offset[i + 1]; ++e)
      if (!net.intact(e)) {
        const bool strong = weak.position[i].y() < 3 * h && weak.position[net.neighbour[e]].y() < 3 * h;
        (strong ? strong_broken : weak_broken) += 1;
      }
  EXPECT_GT(weak_broken, 0u);
  EXPECT_EQ(strong_broken, 0u);
  // Sizes that do not match the points, and a density that is not positive, are refused.
  MaterialPoints short_list = plain;
  short_list.density.assign(n - 1, rho);
  EXPECT_FALSE(PdSolver::create(short_list, buildBonds(plain, bo).value(), pmb, rho).isOk());
  MaterialPoints negative = plain;
  negative.critical_stretch.assign(n, -1);
  EXPECT_FALSE(PdSolver::create(negative, buildBonds(plain, bo).value(), pmb, rho).isOk());
  SolverOptions few = sticky;
  few.pair_friction.coefficients.assign(2, 0.4);
  EXPECT_FALSE(PdSolver::create(plain, buildBonds(plain, bo).value(), pmb, rho, few).isOk());
}

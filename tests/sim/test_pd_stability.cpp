// The PMB engine on stiff and extreme cases: K from 1e6 to 1e12 Pa against impact speeds from 0.1 to
// 2000 m/s, a fragment of 1e-6 of its neighbours' volume, 200,000 points, all points on one plane, a
// point with no bonds, and the cases refused up front. Every run: finite state, a bounded energy
// balance error, the automatic step, and (below the move limit) a cost per wave crossing that does
// not depend on K.
#include <cleave/sim/pd_solver.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <iostream>

using namespace cleave;
using namespace cleave::sim;

namespace {

constexpr double kRho = 2500;

bool finite(const PdSolver& s) {
  for (std::size_t i = 0; i < s.positions().size(); ++i)
    if (!s.positions()[i].allFinite() || !s.velocities()[i].allFinite()) return false;
  const EnergyAccount e = s.energy();
  return std::isfinite(e.kinetic + e.elastic + e.contact + e.ground + e.released + e.balance_error);
}

// A material of bulk modulus K (Pa) whose critical stretch is 1e-3 at δ.
PmbConstants material(double K, double horizon) {
  return pmbConstants(K, 9.0 * K * horizon * 1e-6 / 5.0, horizon).value();
}

struct ImpactRun {
  double dt = 0, balance = 0, steps_per_crossing = 0;
  std::size_t steps = 0, broken = 0;
  bool finite = false;
};

// A 6³ block (h = 1 mm) resting on the ground, given speed v into it, for four wave crossings.
ImpactRun impact(double K, double v) {
  const double h = 1e-3;
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3::Constant(6 * h), h).value();
  BondOptions bo;
  bo.horizon = 3 * h;
  bo.surface_correction = true;
  SolverOptions so;
  so.gravity = Vec3(0, 0, -9.81);
  so.ground = Ground{Vec3::UnitZ(), 0.5 * h, 0};
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(K, 3 * h), kRho, so).value();
  for (auto& u : s.velocities()) u = Vec3(0, 0, -v);
  const double crossing = 6 * h / std::sqrt(1.5 * K / kRho);
  ImpactRun r;
  r.dt = s.timeStep();
  while (s.time() < 4 * crossing)
    if (!s.step(1).isOk()) break;
  r.steps = s.steps();
  r.steps_per_crossing = double(s.steps()) / 4.0;
  r.broken = s.brokenBonds();
  r.finite = finite(s);
  r.balance = s.energy().balance_error;
  return r;
}

} // namespace

TEST(PdStability, StiffnessAgainstImpactSpeedMatrix) {
  std::printf("%8s %8s %12s %8s %10s %8s %12s\n", "K (Pa)", "v (m/s)", "dt (s)", "steps", "steps/cross", "broken",
              "balance err");
  for (double K : {1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12}) {
    for (double v : {0.1, 1.0, 10.0, 100.0, 1000.0, 2000.0}) {
      const ImpactRun r = impact(K, v);
      std::printf("%8.0e %8.1f %12.4g %8zu %10.1f %8zu %12.3g\n", K, v, r.dt, r.steps, r.steps_per_crossing, r.broken,
                  r.balance);
      EXPECT_TRUE(r.finite) << K << " " << v;
      EXPECT_LT(r.balance, 0.05) << K << " " << v;
      EXPECT_GT(r.dt, 0);
    }
  }
  // Below the move limit the cost of a wave crossing is the same whatever K.
  const double soft = impact(1e6, 0.1).steps_per_crossing, stiff = impact(1e12, 0.1).steps_per_crossing;
  EXPECT_NEAR(soft / stiff, 1.0, 0.02);
}

TEST(PdStability, TinyFragmentBesideLargeOnes) {
  // The paper's real-time mode: one point per fragment. Two 1-litre fragments and one of 1e-6 litre
  // between them (mass ratio 1e6), all bonded, hitting the ground at 10 m/s.
  const std::vector<Vec3> c = {Vec3(0, 0, 0.06), Vec3(0.1, 0, 0.06), Vec3(0.05, 0, 0.06)};
  const std::vector<double> v = {1e-3, 1e-3, 1e-9};
  const MaterialPoints pts = pointsAtCentroids(c, v).value();
  BondOptions bo;
  bo.horizon = 3 * pts.spacing;
  SolverOptions so;
  so.gravity = Vec3(0, 0, -9.81);
  so.ground = Ground{Vec3::UnitZ(), 0, 0};
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, bo.horizon), kRho, so).value();
  for (auto& u : s.velocities()) u = Vec3(0, 0, -10);
  ASSERT_TRUE(s.step(2000).isOk());
  std::cout << "tiny fragment: automatic step " << s.stableTimeStep() << " s, balance error "
            << s.energy().balance_error << ", broken bonds " << s.brokenBonds() << "\n";
  EXPECT_TRUE(finite(s));
  EXPECT_LT(s.energy().balance_error, 0.05);
}

TEST(PdStability, TwoHundredThousandPoints) {
  const double h = 1e-3;
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3::Constant(59 * h), h).value();
  ASSERT_GE(pts.size(), 200000u);
  BondOptions bo;
  bo.horizon = 3 * h;
  SolverOptions so;
  so.ground = Ground{Vec3::UnitZ(), 0.5 * h, 0};
  so.gravity = Vec3(0, 0, -9.81);
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, 3 * h), kRho, so).value();
  for (auto& u : s.velocities()) u = Vec3(0, 0, -5);
  ASSERT_TRUE(s.step(30).isOk());
  std::cout << pts.size() << " points, " << s.bonds().bonds() << " bonds: balance error " << s.energy().balance_error
            << " after 30 steps of " << s.timeStep() << " s\n";
  EXPECT_TRUE(finite(s));
  EXPECT_LT(s.energy().balance_error, 0.01);
}

TEST(PdStability, AllPointsOnOnePlane) {
  const double h = 1e-3;
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(20 * h, 20 * h, h), h).value();
  for (const Vec3& p : pts.position) ASSERT_EQ(p.z(), pts.position[0].z());
  BondOptions bo;
  bo.horizon = 3 * h;
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, 3 * h), kRho).value();
  // A smooth in-plane breathing and an out-of-plane bump (which the plane resists only to second order).
  const Vec3 centre(10 * h, 10 * h, pts.position[0].z());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Vec3 d = pts.position[i] - centre;
    s.velocities()[i] = 0.05 * d + Vec3(0, 0, 0.01 * std::exp(-d.squaredNorm() / (25 * h * h)));
  }
  ASSERT_TRUE(s.step(300).isOk());
  EXPECT_TRUE(finite(s));
  EXPECT_LT(s.energy().balance_error, 0.01);
}

TEST(PdStability, PointWithNoBondsAndCasesRefusedUpFront) {
  const double h = 1e-3;
  MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3::Constant(5 * h), h).value();
  // One point ten metres away: no bonds. It flies ballistically while the block vibrates.
  pts.position.push_back(Vec3(10, 0, 0));
  pts.volume.push_back(h * h * h);
  pts.fragment.push_back(1);
  BondOptions bo;
  bo.horizon = 3 * h;
  SolverOptions so;
  so.gravity = Vec3(0, 0, -9.81);
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, 3 * h), kRho, so).value();
  const std::size_t lone = pts.size() - 1;
  EXPECT_EQ(s.damage()[lone], 0.0);
  s.velocities()[lone] = Vec3(1, 0, 0);
  ASSERT_TRUE(s.step(500).isOk());
  const double t = s.time();
  const Vec3 expected = Vec3(10 + t, 0, -0.5 * 9.81 * t * t);
  EXPECT_LT((s.positions()[lone] - expected).norm(), 1e-12 + 1e-9 * t);
  EXPECT_TRUE(finite(s));

  // Nothing bounds the step: a lone point with no ground is refused, unless a step is given.
  MaterialPoints one;
  one.spacing = h;
  one.position = {Vec3::Zero()};
  one.volume = {h * h * h};
  one.fragment = {0};
  auto refused = PdSolver::create(one, buildBonds(one, bo).value(), material(40e9, 3 * h), kRho, so);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("nothing limits the time step"), std::string::npos);
  SolverOptions given = so;
  given.time_step = 1e-6;
  EXPECT_TRUE(PdSolver::create(one, buildBonds(one, bo).value(), material(40e9, 3 * h), kRho, given).isOk());
  // A non-finite stiffness or a non-finite velocity is refused before anything runs.
  PmbConstants bad = material(40e9, 3 * h);
  bad.micromodulus = HUGE_VAL;
  EXPECT_FALSE(PdSolver::create(pts, buildBonds(pts, bo).value(), bad, kRho, so).isOk());
  s.velocities()[0] = Vec3(NAN, 0, 0);
  const std::size_t before = s.steps();
  EXPECT_FALSE(s.step(1).isOk());
  EXPECT_EQ(s.steps(), before);
}

// An inelastic ground (restitution e < 1): a point leaves it with e times its approach speed, for a
// light and a heavy point alike, and the energy the contact took is booked (the balance closes).
// A point sliding on the ground under gravity stops after v0² / (2 μ g), its kinetic energy booked as
// damped; without friction it keeps its speed.
TEST(PdStability, GroundFrictionStopsASlidingPointAtTheCoulombDistance) {
  const double v0 = 0.5, g = 9.81;
  for (double mu : {0.0, 0.3, 0.6}) {
    MaterialPoints pts = pointsAtCentroids(std::vector<Vec3>{Vec3(0, 0, 0.01)}, std::vector<double>{1e-6}).value();
    pts.contact_radius = {0.01}; // resting on the ground
    BondOptions bo;
    bo.horizon = 3 * pts.spacing;
    SolverOptions so;
    so.gravity = Vec3(0, 0, -g);
    so.ground = Ground{Vec3::UnitZ(), 0, 0, 0.5, mu};
    PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, bo.horizon), kRho, so).value();
    s.velocities()[0] = Vec3(v0, 0, 0);
    const double stop = mu > 0 ? v0 / (mu * g) : 0.2;
    while (s.time() < 1.2 * stop) ASSERT_TRUE(s.step(64).isOk());
    const EnergyAccount acc = s.energy();
    if (mu > 0) {
      EXPECT_NEAR(s.positions()[0].x(), v0 * v0 / (2 * mu * g), 0.02 * v0 * v0 / (2 * mu * g)) << "mu " << mu;
      EXPECT_LT(std::abs(s.velocities()[0].x()), 1e-3 * v0) << "mu " << mu;
      EXPECT_NEAR(acc.damped, 0.5 * kRho * 1e-6 * v0 * v0, 0.02 * 0.5 * kRho * 1e-6 * v0 * v0) << "mu " << mu;
    } else {
      EXPECT_NEAR(s.velocities()[0].x(), v0, 1e-9);
    }
    EXPECT_LT(acc.balance_error, 0.01) << "mu " << mu;
  }
}

TEST(PdStability, InelasticGroundGivesItsRestitutionWhateverTheMass) {
  for (double volume : {1e-9, 1e-3}) {
    for (double e : {0.15, 0.5}) {
      MaterialPoints pts =
          pointsAtCentroids(std::vector<Vec3>{Vec3(0, 0, 0.0101)}, std::vector<double>{volume}).value();
      pts.contact_radius = {0.01}; // it touches the ground 0.1 mm below it
      BondOptions bo;
      bo.horizon = 3 * pts.spacing;
      SolverOptions so;
      so.ground = Ground{Vec3::UnitZ(), 0, 0, e};
      PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), material(40e9, bo.horizon), kRho, so).value();
      s.velocities()[0] = Vec3(0, 0, -3);
      // Until it is clear of the ground again, rising.
      for (int k = 0; k < 100000 && !(s.positions()[0].z() > 0.0102 && s.velocities()[0].z() > 0); ++k)
        ASSERT_TRUE(s.step(1).isOk());
      EXPECT_NEAR(s.velocities()[0].z(), 3 * e, 0.02 * 3 * e) << "volume " << volume << ", e " << e;
      const EnergyAccount acc = s.energy();
      EXPECT_NEAR(acc.damped, 0.5 * kRho * volume * 9 * (1 - e * e), 0.03 * 0.5 * kRho * volume * 9);
      EXPECT_LT(acc.balance_error, 0.01);
    }
  }
}

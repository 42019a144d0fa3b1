// The PMB engine against continuum physics: a bar carries a pulse at the bar velocity sqrt(E/ρ) with
// E = 1.5 K, and a notched bar pulled apart releases G times the new crack area. Both need the
// surface correction; without it the lattice is 22% slow and the crack 38% too cheap, which the tests
// also check, so that they can tell the two apart.
#include <cleave/sim/pd_solver.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <iostream>

using namespace cleave;
using namespace cleave::sim;

namespace {

constexpr double kPi = 3.14159265358979323846;

// A bar of 480 × n × n points (h = 1 mm, δ = 3h) given a Gaussian velocity pulse along x at its middle:
// the speed of the right-going peak of the mean axial velocity of each cross-section, over the
// time it takes to run a quarter of the bar, relative to sqrt(1.5 K / ρ).
double barWaveSpeed(int n, bool corrected) {
  const int length = 480;
  const double h = 1e-3, K = 40e9, rho = 2500;
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(length * h, n * h, n * h), h).value();
  BondOptions bo;
  bo.horizon = 3 * h;
  bo.surface_correction = corrected;
  const PmbConstants pmb{3 * h, 18 * K / (kPi * std::pow(3 * h, 4)), 1.0}; // nothing breaks
  SolverOptions so;
  so.contact = false;
  so.safety = 0.4;
  PdSolver s = PdSolver::create(pts, buildBonds(pts, bo).value(), pmb, rho, so).value();
  const double x0 = 0.5 * length * h, width = 12 * h, c0 = std::sqrt(1.5 * K / rho);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double u = (pts.position[i].x() - x0) / width;
    s.velocities()[i] = Vec3(1e-3 * std::exp(-u * u), 0, 0);
  }
  auto peak = [&] { // parabola through the largest slice mean right of the middle
    std::vector<double> sum(length, 0), count(length, 0);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const auto k = std::size_t(pts.position[i].x() / h);
      sum[k] += s.velocities()[i].x(), count[k] += 1;
    }
    std::size_t best = length / 2 + 5;
    for (std::size_t k = best; k + 2 < std::size_t(length); ++k)
      if (sum[k] / count[k] > sum[best] / count[best]) best = k;
    const double a = sum[best - 1] / count[best - 1], b = sum[best] / count[best], c = sum[best + 1] / count[best + 1];
    return (double(best) + 0.5 + 0.5 * (a - c) / (a - 2 * b + c)) * h;
  };
  const double quarter = 0.25 * length * h / c0;
  while (s.time() < 0.6 * quarter) EXPECT_TRUE(s.step(1).isOk());
  const double t1 = s.time(), p1 = peak();
  while (s.time() < 1.6 * quarter) EXPECT_TRUE(s.step(1).isOk());
  return (peak() - p1) / (s.time() - t1) / c0;
}

struct Crack {
  double released = 0, expected = 0; // J
};

// A 30 × n × n bar (h = 1 mm, δ = 3h, K = 40 GPa, G = 10 J/m²) with a notch: the bonds across its
// middle plane are cut below y = 2h. Four layers at each end are grips (unbreakable inside) pulled
// apart at ±0.05 m/s (ramped over 20 µs) until they are 0.1 h further apart, far past separation.
Crack notchedBar(int n, bool corrected, double alpha) {
  const int length = 30, notch = 2;
  const double h = 1e-3, K = 40e9, rho = 2500, G = 10, speed = 0.05, ramp = 20e-6;
  MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(length * h, n * h, n * h), h).value();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double x = pts.position[i].x();
    pts.fragment[i] = x < 4 * h ? 1 : x > (length - 4) * h ? 2 : 0;
  }
  BondOptions bo;
  bo.horizon = 3 * h;
  bo.surface_correction = corrected;
  BondNetwork net = buildBonds(pts, bo).value();
  const double middle = 0.5 * length * h;
  for (std::size_t i = 0; i < pts.size(); ++i)
    for (std::uint32_t e = net.offset[i]; e < net.offset[i + 1]; ++e) {
      const std::uint32_t j = net.neighbour[e];
      if (pts.fragment[i] != 0 && pts.fragment[i] == pts.fragment[j]) net.strength[e] = BondNetwork::kUnbreakable;
      const bool across = (pts.position[i].x() - middle) * (pts.position[j].x() - middle) < 0;
      if (across && std::min(pts.position[i].y(), pts.position[j].y()) < notch * h)
        net.strength[e] = BondNetwork::kBroken;
    }
  SolverOptions so;
  so.safety = 0.4;
  so.alpha = alpha;
  PdSolver s = PdSolver::create(pts, net, pmbConstants(K, G, 3 * h).value(), rho, so).value();
  const double stop = 0.5 * ramp + 0.1 * h / (2 * speed);
  while (s.time() < stop) {
    const double v = speed * std::min(1.0, s.time() / ramp);
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (pts.fragment[i] != 0) s.velocities()[i] = Vec3(pts.fragment[i] == 1 ? -v : v, 0, 0);
    EXPECT_TRUE(s.step(1).isOk());
  }
  return {s.energy().released, G * n * (n - notch) * h * h};
}

} // namespace

TEST(PdPhysics, BarCarriesAPulseAtTheBarVelocity) {
  const double corrected = barWaveSpeed(8, true), raw = barWaveSpeed(8, false);
  std::cout << "8 x 8 bar, m = 3: wave speed / sqrt(1.5 K / rho) = " << corrected << " with the surface correction, "
            << raw << " without\n";
  EXPECT_NEAR(corrected, 1.0, 0.03); // the 3%
  EXPECT_LT(raw, 0.85);              // the plain lattice is far too soft: the test can tell
}

TEST(PdPhysics, NotchedBarReleasesGTimesTheNewCrackArea) {
  const Crack corrected = notchedBar(8, true, 0), raw = notchedBar(8, false, 0),
              strengthened = notchedBar(8, true, 0.25);
  const double ratio = corrected.released / corrected.expected;
  std::cout << "notched 8 x 8 bar: released / (G * area) = " << ratio << " with the surface correction, "
            << raw.released / raw.expected << " without, " << strengthened.released / strengthened.expected
            << " with the correction and the paper's compression strengthening (alpha 0.25)\n";
  EXPECT_NEAR(ratio, 1.0, 0.10); // the 10%: the meaning of s0
  EXPECT_LT(raw.released / raw.expected, 0.8);
  // Poisson contraction compresses the lateral bonds, which raises s0 under the paper's rule.
  EXPECT_GT(strengthened.released, corrected.released);
}

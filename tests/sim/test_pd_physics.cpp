// The PMB engine against continuum physics: a bar carries a pulse at the bar velocity sqrt(E/ρ) with
// E = 1.5 K, and a notched bar pulled apart releases G times the new crack area. Both need the
// surface correction; without it the lattice is 22% slow and the crack 38% too cheap, which the tests
// also check, so that they can tell the two apart.
#include <cleave/sim/calibration.hpp>

#include <gtest/gtest.h>

#include <iostream>

using namespace cleave;
using namespace cleave::sim;

namespace {

// The speed of a pulse along a 480 × n × n bar (h = 1 mm, δ = 3h), relative to sqrt(1.5 K / ρ).
double barWaveSpeed(int n, bool corrected) {
  BarWaveOptions o;
  o.cross_cells = n;
  o.surface_correction = corrected;
  auto r = sim::barWaveSpeed(o);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return r ? r->speed_ratio : 0.0;
}

// A notched 30 × n × n bar (h = 1 mm, δ = 3h, K = 40 GPa, G = 10 J/m²) pulled apart.
CrackRelease notchedBar(int n, bool corrected, double alpha) {
  NotchedBarOptions o;
  o.cross_cells = n;
  o.surface_correction = corrected;
  o.alpha = alpha;
  auto r = notchedBarRelease(o);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return r ? r.value() : CrackRelease{};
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
  const CrackRelease corrected = notchedBar(8, true, 0), raw = notchedBar(8, false, 0),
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

// PMB constants against the LAMMPS peri/pmb example (examples/peri/in.peri.pmb).
#include <cleave/sim/material.hpp>

#include <gtest/gtest.h>

#include <cmath>

using namespace cleave;
using namespace cleave::sim;

TEST(Material, PmbConstantsMatchLammpsExample) {
  // in.peri.pmb: K = 14.9 GPa, horizon 1.5 mm, s00 = 5e-4, and pair_coeff's c = 1.6863e22.
  const double K = 14.9e9, delta = 1.5e-3, s00 = 5e-4;
  const double G = fractureEnergyFromStretch(K, s00, delta);
  EXPECT_NEAR(G, 10.0, 0.1); // MISSION.md: G ≈ 10 J/m²
  auto c = pmbConstants(K, G, delta);
  ASSERT_TRUE(c.isOk());
  EXPECT_NEAR(c->micromodulus / 1.6863e22, 1.0, 1e-4);
  EXPECT_NEAR(c->critical_stretch, s00, 1e-12);
}

TEST(Material, PresetsAreValidAndDerivedFromTheirSources) {
  for (const Material& m : materialPresets()) {
    EXPECT_TRUE(validate(m).isOk()) << m.name;
    EXPECT_FALSE(m.source.empty()) << m.name;
  }
  auto glass = materialPreset("glass");
  ASSERT_TRUE(glass.isOk());
  // E = 70 GPa, nu = 0.22: K = E / (3 (1 - 2 nu)) = 41.7 GPa; G = K_Ic² (1 - nu²) / E = 7.65 J/m².
  EXPECT_NEAR(glass->bulk_modulus, 41.67e9, 0.01e9);
  EXPECT_NEAR(glass->fracture_energy, 7.647, 0.001);
  EXPECT_FALSE(materialPreset("cheese").isOk());
}

TEST(Material, ValidationRejectsOutOfRange) {
  Material m = materialPreset("stone").value();
  m.horizon_factor = 7;
  EXPECT_FALSE(validate(m).isOk());
  m.horizon_factor = 3;
  m.density = -1;
  EXPECT_FALSE(validate(m).isOk());
  EXPECT_FALSE(pmbConstants(1e9, std::nan(""), 1e-3).isOk());
  EXPECT_FALSE(pmbConstants(0, 1, 1e-3).isOk());
}

#include <cleave/sim/fragmentation.hpp>

TEST(Fragmentation, GradyCountGrowsWithTheSquareOfTheSpeed) {
  const auto glass = cleave::sim::materialPreset("glass");
  ASSERT_TRUE(glass.isOk());
  auto at = [&](double v) { return cleave::sim::fragmentCount(*glass, v, 1.0, 0.2).value(); };
  const auto slow = at(7), fast = at(14);
  EXPECT_NEAR(fast.raw_count / slow.raw_count, 4.0, 1e-9);
  EXPECT_NEAR(slow.strain_rate, 7.0, 1e-12);
  // s = (√24 K_Ic / (ρ c ε̇))^(2/3) from the preset's K and G (ν = 1/4), recomputed here.
  const double E = 1.5 * glass->bulk_modulus, kic = std::sqrt(glass->fracture_energy * E);
  const double c = std::sqrt(E / glass->density);
  const double s = std::pow(std::sqrt(24.0) * kic / (glass->density * c * 7.0), 2.0 / 3.0);
  EXPECT_NEAR(slow.fragment_size / s, 1.0, 1e-12);
  EXPECT_EQ(slow.count, std::size_t(std::round(0.2 / (s * s * s))));
  // At rest nothing breaks; the clamp holds; bad input is refused.
  EXPECT_EQ(at(0).count, 1u);
  EXPECT_EQ(cleave::sim::fragmentCount(*glass, 1e4, 1.0, 0.2, 500)->count, 500u);
  EXPECT_FALSE(cleave::sim::fragmentCount(*glass, -1, 1.0, 0.2).isOk());
  EXPECT_FALSE(cleave::sim::fragmentCount(*glass, 1, 0.0, 0.2).isOk());
}

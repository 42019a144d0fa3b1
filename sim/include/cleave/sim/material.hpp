/// @file material.hpp
/// @brief Brittle materials and the bond-based PMB constants derived from them (Silling & Askari 2005).
///
/// Micromodulus c = 18 K / (π δ⁴) and critical stretch s0 = sqrt(5 G / (9 K δ)), with K the bulk
/// modulus, G the fracture energy and δ the horizon. (The paper's eq. 13 is garbled; these are the
/// formulas of its source, Levine et al. 2014.)
#pragma once

#include <cleave/mesh/result.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace cleave::sim {

/// Soda-lime glass's handbook values (Shelby, Introduction to Glass Science and Technology): Young's
/// modulus E (Pa), Poisson's ratio ν, fracture toughness K_Ic (Pa·m^0.5) and density (kg/m³).
namespace glass {
inline constexpr double kYoungModulus = 70e9, kPoissonRatio = 0.22, kToughness = 0.75e6, kDensity = 2500;
}

/// Where the default material's numbers come from.
inline constexpr const char* kGlassSource =
    "soda-lime glass: E 70 GPa, nu 0.22, K_Ic 0.75 MPa m^0.5, 2500 kg/m3 (Shelby, Introduction to Glass "
    "Science and Technology)";

/// Bulk properties of a brittle solid. SI units throughout. A default Material is glass, the
/// "glass" preset (K = E / (3 (1 − 2ν)), G = K_Ic² (1 − ν²) / E, plane strain), so that the structs
/// that hold one (sim::EventOptions, Scene, ShatterSettings) are valid as they are.
struct Material {
  std::string name = "glass";
  double bulk_modulus = glass::kYoungModulus / (3.0 * (1.0 - 2.0 * glass::kPoissonRatio)); ///< K, Pa
  double fracture_energy = glass::kToughness * glass::kToughness * (1.0 - glass::kPoissonRatio * glass::kPoissonRatio) /
                           glass::kYoungModulus; ///< G, J/m²
  double density = glass::kDensity;              ///< ρ, kg/m³
  double horizon_factor = 3;                     ///< m in δ = m·h (2 <= m <= 6)
  double stretch_spread = 0.02;                  ///< relative standard deviation of each bond's s0 (paper: 2%)
  double compression_alpha = 0.25;               ///< α in s0' = s0 − α·min(0, s_min) (paper eq. 14)
  /// Coulomb coefficient between fragments pressed together in the per-fragment PD phase
  /// (SolverOptions::pair_friction): sliding glass on glass, about 0.4 (clean and dry; static 0.9).
  double fragment_friction = 0.4;
  std::string source = kGlassSource; ///< where the numbers come from
};

/// The named presets: "glass", "porcelain", "stone", "artistic".
const std::vector<Material>& materialPresets();

/// A preset by name, or InvalidArgument listing the names that exist.
Result<Material> materialPreset(std::string_view name);

/// Checks ranges: positive finite K, G, ρ; 2 <= m <= 6; 0 <= spread < 0.5; alpha >= 0; 0 <= fragment
/// friction <= 2.
Status validate(const Material& material);

/// PMB constants for one horizon.
struct PmbConstants {
  double horizon = 0;          ///< δ, m
  double micromodulus = 0;     ///< c, N/m⁶ (force per volume² per unit stretch)
  double critical_stretch = 0; ///< s0, dimensionless
};

/// c and s0 for bulk modulus K (Pa), fracture energy G (J/m²) and horizon δ (m), all > 0 and finite.
Result<PmbConstants> pmbConstants(double bulk_modulus, double fracture_energy, double horizon);

/// The fracture energy that critical stretch s0 implies: G = 9 K δ s0² / 5 (J/m²). Used to express
/// LAMMPS inputs, which give s0 directly, as a material.
double fractureEnergyFromStretch(double bulk_modulus, double critical_stretch, double horizon);

} // namespace cleave::sim

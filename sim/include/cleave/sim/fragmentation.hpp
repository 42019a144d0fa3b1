/// @file fragmentation.hpp
/// @brief How many pieces an impact makes: Grady's energy-balance fragment size for dynamic
///        fragmentation of brittle solids (D. E. Grady, J. Appl. Phys. 53, 322, 1982).
///
/// Grady balances the local kinetic energy of the expanding material against the fracture energy of
/// the new surfaces and finds a nominal fragment size s = (√24 · K_Ic / (ρ · c · ε̇))^(2/3), with K_Ic
/// the fracture toughness, ρ the density, c = sqrt(E/ρ) the bar wave speed and ε̇ the strain rate. An
/// object of volume V then breaks into N = V / s³ pieces. cleave takes ε̇ = v / L (impact speed over
/// the object's size), and E, K_Ic from the material's K and G for the bond-based solid (ν = 1/4:
/// E = 3K(1 − 2ν) = 1.5 K, K_Ic = sqrt(G·E)). So N grows as v²: more and smaller pieces the faster
/// the impact. Below N = 2 the object does not break.
#pragma once

#include <cleave/sim/material.hpp>

#include <cstddef>

namespace cleave::sim {

struct FragmentEstimate {
  double strain_rate = 0;   ///< ε̇ = v / L, 1/s
  double fragment_size = 0; ///< s, m
  double raw_count = 0;     ///< V / s³ before rounding and clamping
  std::size_t count = 1;    ///< round(raw_count) clamped to [1, max_count]
};

/// Pieces from an impact at `speed` (m/s, >= 0) on an object of size `size` (m, its bounding-box
/// diagonal) and volume `volume` (m³). Precondition: validate(material) passed; size, volume > 0.
/// @return InvalidArgument for non-positive or non-finite size, volume, max_count or negative speed.
Result<FragmentEstimate> fragmentCount(const Material& material, double speed, double size, double volume,
                                       std::size_t max_count = 10000);

} // namespace cleave::sim

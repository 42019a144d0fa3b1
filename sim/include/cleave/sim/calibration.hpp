/// @file calibration.hpp
/// @brief The PMB engine against continuum physics, as measurements a test or a report can call: the
///        speed of a pulse along a bar against the bar velocity sqrt(E/ρ) with E = 1.5 K (Poisson's
///        ratio 1/4, PMB's), and the energy a notched bar releases when pulled apart against G times
///        the new crack area. SI units throughout.
#pragma once

#include <cleave/mesh/result.hpp>

#include <cstddef>

namespace cleave::sim {

/// A bar of length_cells × cross_cells × cross_cells lattice points of spacing h.
struct BarWaveOptions {
  int length_cells = 480;    ///< >= 40
  int cross_cells = 8;       ///< >= 1
  double spacing = 1e-3;     ///< h, m
  double horizon_factor = 3; ///< m: δ = m h
  bool surface_correction = true;
  double bulk_modulus = 40e9; ///< Pa
  double density = 2500;      ///< kg/m³
  double safety = 0.4;        ///< of the stable step
};

struct BarWave {
  double speed_ratio = 0;  ///< measured speed / sqrt(1.5 K / ρ)
  double energy_error = 0; ///< the energy balance error at the end (the integrator's drift)
  double seconds = 0;      ///< wall clock, set-up included
  std::size_t points = 0, bonds = 0, steps = 0;
};

/// A Gaussian velocity pulse (12 h wide, 1 mm/s) along x at the bar's middle; the right-going peak of
/// the cross-sections' mean axial velocity is tracked (a parabola through the largest slice) from 0.6
/// to 1.6 of the time a wave needs to run a quarter of the bar. Nothing breaks; no contact.
/// @return InvalidArgument for sizes out of range or non-positive constants; a solver failure as is.
Result<BarWave> barWaveSpeed(const BarWaveOptions& options);

/// A bar of length_cells × cross_cells² points with a notch: the bonds across its middle plane are cut
/// below y = notch_cells h. Four layers at each end are grips (unbreakable inside), pulled apart at
/// ±speed (ramped over 20 µs) until they are 0.1 h further apart, far past separation.
struct NotchedBarOptions {
  int length_cells = 30; ///< >= 12
  int cross_cells = 8;   ///< > notch_cells
  int notch_cells = 2;   ///< >= 0
  double spacing = 1e-3; ///< h, m
  double horizon_factor = 3;
  bool surface_correction = true;
  double alpha = 0; ///< compression strengthening (the paper's rule)
  double bulk_modulus = 40e9, fracture_energy = 10, density = 2500;
  double speed = 0.05; ///< m/s, each grip
  double safety = 0.4;
};

struct CrackRelease {
  double released = 0; ///< J, the broken bonds' energy
  double expected = 0; ///< J, G × the unnotched cross-section
  double seconds = 0;
  std::size_t points = 0, bonds = 0, steps = 0;
};

/// @return InvalidArgument for sizes out of range; a solver failure as is.
Result<CrackRelease> notchedBarRelease(const NotchedBarOptions& options);

} // namespace cleave::sim

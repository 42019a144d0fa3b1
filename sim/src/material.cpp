#include <cleave/sim/material.hpp>

#include <cmath>
#include <numbers>

namespace cleave::sim {

namespace {

// A preset from the handbook values its source gives: Young's modulus E (Pa), Poisson's ratio nu,
// fracture toughness K_Ic (Pa·m^0.5), density (kg/m³). K = E / (3 (1 − 2 nu)), G = K_Ic² (1 − nu²) / E
// (plane strain).
Material fromHandbook(std::string name, double E, double nu, double KIc, double rho, std::string source) {
  Material m;
  m.name = std::move(name);
  m.bulk_modulus = E / (3.0 * (1.0 - 2.0 * nu));
  m.fracture_energy = KIc * KIc * (1.0 - nu * nu) / E;
  m.density = rho;
  m.source = std::move(source);
  return m;
}

} // namespace

const std::vector<Material>& materialPresets() {
  static const std::vector<Material> presets = [] {
    std::vector<Material> p;
    p.push_back(fromHandbook("glass", glass::kYoungModulus, glass::kPoissonRatio, glass::kToughness, glass::kDensity,
                             kGlassSource));
    p.push_back(fromHandbook("porcelain", 85e9, 0.22, 1.2e6, 2400,
                             "hard porcelain: E 70-100 GPa, nu 0.22, K_Ic 1.0-1.4 MPa m^0.5, 2400 kg/m3 (Carty & "
                             "Senapati, J. Am. Ceram. Soc. 81, 1998)"));
    p.push_back(fromHandbook(
        "stone", 50e9, 0.26, 1.5e6, 2700,
        "granite: E 50 GPa, nu 0.26, K_Ic 1.5 MPa m^0.5, 2700 kg/m3 (Atkinson, Fracture Mechanics of Rock, 1987)"));
    Material artistic;
    artistic.name = "artistic";
    artistic.bulk_modulus = 1e6;
    artistic.fracture_energy = 0.5;
    artistic.density = 1000;
    artistic.source = "soft and brittle, cheap to simulate: chosen for art direction, not measured";
    p.push_back(artistic);
    return p;
  }();
  return presets;
}

Result<Material> materialPreset(std::string_view name) {
  std::string names;
  for (const Material& m : materialPresets()) {
    if (m.name == name) return m;
    names += (names.empty() ? "" : ", ") + m.name;
  }
  return {ErrorCode::InvalidArgument, "unknown material '" + std::string(name) + "' (presets: " + names + ")"};
}

Status validate(const Material& m) {
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  if (!positive(m.bulk_modulus)) return {ErrorCode::InvalidArgument, "bulk modulus must be positive and finite"};
  if (!positive(m.fracture_energy)) return {ErrorCode::InvalidArgument, "fracture energy must be positive and finite"};
  if (!positive(m.density)) return {ErrorCode::InvalidArgument, "density must be positive and finite"};
  if (!(m.horizon_factor >= 2 && m.horizon_factor <= 6))
    return {ErrorCode::InvalidArgument,
            "horizon factor must be between 2 and 6, got " + std::to_string(m.horizon_factor)};
  if (!(m.stretch_spread >= 0 && m.stretch_spread < 0.5))
    return {ErrorCode::InvalidArgument, "stretch spread must be in [0, 0.5)"};
  if (!(m.compression_alpha >= 0 && std::isfinite(m.compression_alpha)))
    return {ErrorCode::InvalidArgument, "compression alpha must be non-negative"};
  if (!(m.fragment_friction >= 0 && m.fragment_friction <= 2))
    return {ErrorCode::InvalidArgument, "fragment friction must be in [0, 2]"};
  return Status::ok();
}

Result<PmbConstants> pmbConstants(double K, double G, double delta) {
  if (!(std::isfinite(K) && K > 0 && std::isfinite(G) && G > 0 && std::isfinite(delta) && delta > 0))
    return {ErrorCode::InvalidArgument, "PMB constants need positive finite K, G and horizon"};
  PmbConstants c;
  c.horizon = delta;
  c.micromodulus = 18.0 * K / (std::numbers::pi * std::pow(delta, 4));
  c.critical_stretch = std::sqrt(5.0 * G / (9.0 * K * delta));
  return c;
}

double fractureEnergyFromStretch(double K, double s0, double delta) { return 9.0 * K * delta * s0 * s0 / 5.0; }

} // namespace cleave::sim

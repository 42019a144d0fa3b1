/// @file pd_job.hpp
/// @brief A peridynamics-only scene (JSON) run end to end: `cleave pd SCENE`.
///
/// Scene keys (SI units), every one checked, unknown ones refused with their JSON path:
/// - `points`: `lattice` "cylinder" (`axis` x|y|z, `center` [a, b] of the two other axes in increasing
///   order, `radius`, `lo`, `hi`), "box" (`min`, `max`) or "sphere" (`center`, `radius`); `spacing` h;
///   optional `point_volume` (default h³).
/// - `material`: either `preset` (glass, porcelain, stone, artistic) with optional `horizon_factor`
///   (δ = m·h), or `micromodulus` (N/m⁶), `horizon` (m) and `critical_stretch`; `density` (kg/m³,
///   defaults to the preset's); optional `alpha` (0.25), `strengthening` ("paper" | "lammps"), `spread`
///   (0.02), `seed`, `surface_correction` (bool; default true with a preset, false with direct
///   constants: see sim::BondOptions::surface_correction).
/// - `indenters`: list of {`center`, `velocity`, `radius`, `stiffness`}.
/// - `gravity` [x, y, z]; `time_step` (0 or absent: automatic); `safety` (0.7); `steps`; `report_every`.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace cleave {

struct PdRunResult {
  std::string report_json; ///< steps, bonds, broken_bonds, wall_seconds, mean_damage [[step, value]], ...
};

/// Reads and checks the scene without running it: every key, the lattice (built, so that a mesh
/// region is read) and the memory budget. The failures are runPdScene's, for the same scenes.
Status checkPdScene(const std::filesystem::path& scene);

/// Runs the scene. Bad scenes fail with InvalidArgument and a message "FILE: /json/path: problem".
Result<PdRunResult> runPdScene(const std::filesystem::path& scene, int threads = 0);

struct LammpsExport {
  std::filesystem::path data, input; ///< DIR/data.cleave and DIR/in.cleave
  std::vector<std::string> warnings; ///< what LAMMPS cannot express (spread, paper's rule, spheres, ground)
};

/// Writes the scene as a LAMMPS problem: a data file (atom_style peri: id type volume density x y z)
/// and an input script (pair peri/pmb with the scene's c, δ, s00, α; `lattice sc h` so that LAMMPS's
/// partial-volume factor uses the scene's spacing; fix nve; a moving fix indent per indenter; fix
/// gravity; damage/atom averaged every report interval). Run: `mpirun -np N lmp -in DIR/in.cleave`
/// from DIR. Both files are written atomically.
Result<LammpsExport> exportLammps(const std::filesystem::path& scene, const std::filesystem::path& dir);

} // namespace cleave

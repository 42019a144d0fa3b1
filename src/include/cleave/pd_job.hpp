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
///   (0.02), `seed`.
/// - `indenters`: list of {`center`, `velocity`, `radius`, `stiffness`}.
/// - `gravity` [x, y, z]; `time_step` (0 or absent: automatic); `safety` (0.7); `steps`; `report_every`.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>
#include <string>

namespace cleave {

struct PdRunResult {
  std::string report_json; ///< steps, bonds, broken_bonds, wall_seconds, mean_damage [[step, value]], ...
};

/// Runs the scene. Bad scenes fail with InvalidArgument and a message "FILE: /json/path: problem".
Result<PdRunResult> runPdScene(const std::filesystem::path& scene, int threads = 0);

} // namespace cleave

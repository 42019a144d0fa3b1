/// @file report.hpp
/// @brief `cleave report`: error against run time, measured. Sweeps over the settings that trade
///        accuracy for time (level-set voxel, piece count, PD lattice spacing, horizon factor and
///        safety factor, per-fragment against volumetric mode), the paper's scenes beside the paper's
///        figures, the peers (LAMMPS's peri/pmb, Blender's Cell Fracture) on the same inputs, and a
///        numerical-stability table of stiff and extreme cases. Each sweep is a CSV file, a plot (PNG
///        and SVG, drawn by gnuplot) of error against seconds, and a section of DIR/report.md with a
///        reading computed from the numbers.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace cleave {

struct ReportOptions {
  /// Smaller sweeps (under 2 minutes on 2 cores; CI runs it). The full report takes under 30.
  bool quick = false;
  std::filesystem::path out_dir = "report";
  /// The source tree, where data/scenes and bench/blender_fracture.py are; empty: the current folder.
  /// CGAL's meshes are found as scenes find them ("cgal:" names; $CLEAVE_CGAL_MESHES or the cache).
  std::filesystem::path source_dir;
  /// Called with a line for each measurement as it finishes.
  std::function<void(const std::string& line)> progress;
};

struct ReportResult {
  std::vector<std::filesystem::path> files; ///< every file written (CSV, .dat, .gp, PNG, SVG), report.md last
  std::vector<std::string> warnings;        ///< a peer or gnuplot that is not installed, a case that failed
  std::string markdown;                     ///< the page
  double seconds = 0;                       ///< wall clock
};

/// Runs every sweep and writes DIR/*.csv, DIR/*.png, DIR/*.svg and DIR/report.md (each file atomically).
/// A peer that is not installed is left out with a warning; without gnuplot the page has tables only.
/// @return IoError when DIR cannot be made or written; NotFound when the scenes are not found.
Result<ReportResult> runReport(const ReportOptions& options);

} // namespace cleave

/// @file process.hpp
/// @brief Child programs through the shell (gnuplot, LAMMPS, Blender, ffmpeg): quoting, whether a
///        program is installed, and a run with its output sent to a file. Internal to the cleave command (src/cli).
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace cleave::process {

/// A shell word: single-quoted, with embedded quotes closed and escaped.
inline std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// Whether `name` is a program on the PATH.
inline bool haveProgram(const std::string& name) {
  return std::system(("command -v " + shellQuote(name) + " >/dev/null 2>&1").c_str()) == 0;
}

/// Runs a shell command with its standard output and error in `log`; the exit status (0: success).
inline int runLogged(const std::string& command, const std::filesystem::path& log) {
  return std::system((command + " >" + shellQuote(log.string()) + " 2>&1").c_str());
}

} // namespace cleave::process

/// @file stage.hpp
/// @brief The record every pipeline stage leaves: whether it ran, its wall time and its error measure.
#pragma once

#include <string>

namespace cleave {

/// One step of a run: whether it ran, what it cost, and how far its result may be off.
struct StageRecord {
  std::string name;
  bool ran = false;
  double seconds = 0;
  /// The stage's error measure, dimensionless (see `error_kind`); negative when it has none.
  double error = -1;
  std::string error_kind; ///< what `error` measures
  std::string summary;    ///< one line: what the stage found and did
};

} // namespace cleave

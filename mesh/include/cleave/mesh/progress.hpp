/// @file progress.hpp
/// @brief One progress-and-cancel callback for every long call: the level set, the shatter, the event,
///        the scene (and the Shatterer, which runs the first two).
#pragma once

#include <atomic>
#include <cstddef>
#include <functional>
#include <mutex>
#include <string_view>

namespace cleave {

/// Called now and then by a long call with the stage it is in ("level set", "shatter", "flight",
/// "peridynamics", "rigid", "render", ...) and how far that stage has come, from 0 (it starts) to 1
/// (it is done). Calls come one at a time, though not always from the calling thread. Returning false
/// cancels: the call stops at its next check and returns ErrorCode::Cancelled; nothing is written.
/// An empty Progress reports nothing and never cancels.
using Progress = std::function<bool(std::string_view stage, double fraction)>;

/// Progress from the workers of a parallel loop of `total` items, mapped onto [from, to] of `stage`:
/// finish() counts an item and reports about every 1% (a worker that finds another reporting goes on
/// without waiting); cancelled() tells the workers to skip their remaining items once the callback has
/// said stop. Each call is safe from any thread.
class ParallelProgress {
public:
  ParallelProgress(const Progress& progress, std::string_view stage, double from, double to, std::size_t total)
      : progress_(progress), stage_(stage), from_(from), to_(to), total_(total ? total : 1),
        step_(total_ / 100 ? total_ / 100 : 1) {}

  bool cancelled() const { return cancelled_.load(std::memory_order_relaxed); }

  void finish() {
    if (!progress_) return;
    const std::size_t done = ++done_;
    if (done % step_ != 0 && done != total_) return;
    std::unique_lock<std::mutex> lock(reporting_, std::try_to_lock);
    if (!lock.owns_lock()) return;
    if (!progress_(stage_, from_ + (to_ - from_) * double(done) / double(total_))) cancelled_ = true;
  }

private:
  const Progress& progress_;
  std::string_view stage_;
  double from_, to_;
  std::size_t total_, step_;
  std::atomic<std::size_t> done_{0};
  std::atomic<bool> cancelled_{false};
  std::mutex reporting_;
};

/// Reports `fraction` of `stage` when `progress` is set; false when it asks to stop.
inline bool reportProgress(const Progress& progress, std::string_view stage, double fraction) {
  return !progress || progress(stage, fraction);
}

} // namespace cleave

#include "video.hpp"

#include "process.hpp"

#include <cstdio>
#include <filesystem>
#include <string>

namespace cleave::cli {

Status encodeWithFfmpeg(const std::filesystem::path& frames, double frames_per_second,
                        const std::filesystem::path& video) {
  if (!process::haveProgram("ffmpeg")) return {ErrorCode::NotFound, "ffmpeg is not installed (apt-get install ffmpeg)"};
  char rate[32];
  std::snprintf(rate, sizeof rate, "%.9g", frames_per_second);
  const std::string cmd = "ffmpeg -y -loglevel error -framerate " + std::string(rate) + " -pattern_type glob -i " +
                          process::shellQuote(frames.string() + "/frame_*.png") +
                          " -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -c:v libx264 -pix_fmt yuv420p -crf 20 " +
                          process::shellQuote(video.string());
  if (process::runLogged(cmd, "/dev/null") != 0) return {ErrorCode::IoError, "ffmpeg could not encode the frames"};
  return Status::ok();
}

} // namespace cleave::cli

/// @file video.hpp
/// @brief The cleave command's video encoder for scenes (SceneRunOptions::encode_video): ffmpeg, run as
///        a child process. Process calls live here, in the application, never in the library.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>

namespace cleave::cli {

/// Encodes `frames`/frame_*.png at `frames_per_second` into `video` as H.264 (yuv420p, CRF 20; odd
/// frame sizes padded to even). NotFound when ffmpeg is not on the PATH, IoError when it fails.
Status encodeWithFfmpeg(const std::filesystem::path& frames, double frames_per_second,
                        const std::filesystem::path& video);

} // namespace cleave::cli

// An output folder that appears complete or not at all. Internal to cleave::cleave.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace cleave::detail {

/// The manifest cleave leaves in every output folder it writes; a folder that holds one is cleave's
/// to replace.
inline constexpr const char* kManifestName = "cleave-manifest.json";
/// How long a run waits for another run writing the same folder before it gives up (seconds).
inline constexpr double kFolderLockWaitSeconds = 600;

/// Writes into a hidden sibling of `target` (".NAME.staging-PID"), then swaps it into place:
/// - begin() takes an exclusive lock on ".NAME.lock" beside the target (waiting for another run that
///   writes the same folder), removes staging folders that dead runs left, and refuses a target that
///   is not a folder, or a folder that holds anything without a cleave manifest (a folder that is not
///   cleave's, such as / or a home folder);
/// - commit() writes the manifest (the command and every file), renames an earlier cleave folder
///   aside, renames the staging folder to the target and removes the earlier one;
/// - without commit, the destructor removes the staging folder: a failed or refused run leaves the
///   target as it was.
class StagedFolder {
public:
  /// Failures (IoError, InvalidArgument) name the folder and the reason.
  static Result<StagedFolder> begin(const std::filesystem::path& target, const std::string& command);
  StagedFolder(StagedFolder&&) noexcept;
  StagedFolder& operator=(StagedFolder&&) noexcept;
  ~StagedFolder();

  /// Where the files go until commit.
  const std::filesystem::path& path() const;
  /// `files` are paths under path(); the manifest names them relative to the folder.
  Status commit(const std::vector<std::filesystem::path>& files);
  /// A path under path() as it will be once committed (under the target).
  std::filesystem::path finalPath(const std::filesystem::path& staged) const;

private:
  struct Impl;
  explicit StagedFolder(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

} // namespace cleave::detail

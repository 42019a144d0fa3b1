#include "staged_folder.hpp"

#include <cleave/mesh/io.hpp>

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <mutex>
#include <thread>

namespace cleave::detail {

namespace fs = std::filesystem;

struct StagedFolder::Impl {
  fs::path target, staging;
  std::string command;
  int lock_fd = -1;
  int slot = -1; // in the signal handler's list
  bool committed = false;
  ~Impl() {
    mesh::keepOnSignal(slot);
    std::error_code ec;
    if (!committed && !staging.empty()) fs::remove_all(staging, ec);
    if (lock_fd >= 0) ::close(lock_fd); // releases the lock
  }
};

namespace {

// ".NAME.staging-PID" folders whose process is gone.
void removeDeadStaging(const fs::path& parent, const std::string& name) {
  std::error_code ec;
  const std::string prefix = "." + name + ".staging-", old_prefix = "." + name + ".old-";
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string n = e.path().filename().string();
    const std::string* p = n.rfind(prefix, 0) == 0 ? &prefix : n.rfind(old_prefix, 0) == 0 ? &old_prefix : nullptr;
    if (!p) continue;
    const long pid = std::strtol(n.c_str() + p->size(), nullptr, 10);
    if (pid > 0 && ::kill(pid_t(pid), 0) != 0 && errno == ESRCH) fs::remove_all(e.path(), ec);
  }
}

} // namespace

StagedFolder::StagedFolder(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
StagedFolder::StagedFolder(StagedFolder&&) noexcept = default;
StagedFolder& StagedFolder::operator=(StagedFolder&&) noexcept = default;
StagedFolder::~StagedFolder() = default;

const fs::path& StagedFolder::path() const { return impl_->staging; }

fs::path StagedFolder::finalPath(const fs::path& staged) const {
  return impl_->target / staged.lexically_relative(impl_->staging);
}

Result<StagedFolder> StagedFolder::begin(const fs::path& target_in, const std::string& command) {
  std::error_code ec;
  fs::path target = fs::absolute(target_in, ec).lexically_normal();
  if (!target.has_filename()) target = target.parent_path(); // "out/" → "out"
  const std::string shown = target_in.string();
  if (target == target.root_path() || target.filename() == "..")
    return {ErrorCode::InvalidArgument, shown + ": not a folder cleave may write into (a root or a parent)"};
  const fs::path parent = target.parent_path();
  const std::string name = target.filename().string();
  fs::create_directories(parent, ec);
  if (ec) return {ErrorCode::IoError, shown + ": cannot create the folder above it: " + ec.message()};
  auto impl = std::make_unique<Impl>();
  impl->target = target;
  impl->command = command;
  const fs::path lock = parent / ("." + name + ".lock");
  impl->lock_fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (impl->lock_fd < 0)
    return {ErrorCode::IoError, shown + ": cannot open its lock " + lock.string() + ": " + std::strerror(errno)};
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(kFolderLockWaitSeconds);
  while (::flock(impl->lock_fd, LOCK_EX | LOCK_NB) != 0) {
    if (errno != EWOULDBLOCK && errno != EINTR)
      return {ErrorCode::IoError, shown + ": cannot lock it: " + std::strerror(errno)};
    if (std::chrono::steady_clock::now() > deadline)
      return {ErrorCode::IoError, shown + ": another cleave run has been writing it for 10 minutes; giving up"};
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  removeDeadStaging(parent, name);
  if (fs::exists(fs::symlink_status(target, ec))) {
    if (!fs::is_directory(target, ec)) return {ErrorCode::InvalidArgument, shown + ": exists and is not a folder"};
    const bool empty = fs::is_empty(target, ec);
    if (!empty && !fs::is_regular_file(target / kManifestName, ec))
      return {ErrorCode::InvalidArgument, shown + ": holds files cleave did not write (no " +
                                              std::string(kManifestName) + "); choose a new or empty folder"};
  }
  impl->staging = parent / ("." + name + ".staging-" + std::to_string(::getpid()));
  fs::remove_all(impl->staging, ec);
  fs::create_directories(impl->staging, ec);
  if (ec) return {ErrorCode::IoError, shown + ": cannot create " + impl->staging.string() + ": " + ec.message()};
  impl->slot = mesh::removeOnSignal(impl->staging);
  return StagedFolder(std::move(impl));
}

Status StagedFolder::commit(const std::vector<fs::path>& files) {
  Impl& s = *impl_;
  const std::string shown = s.target.string();
  nlohmann::json list = nlohmann::json::array();
  for (const fs::path& f : files) list.push_back(f.lexically_relative(s.staging).string());
  const nlohmann::json manifest = {{"generator", "cleave"}, {"command", s.command}, {"files", list}};
  {
    std::ofstream out(s.staging / kManifestName, std::ios::binary);
    out << manifest.dump(1) << "\n";
    out.flush();
    if (!out) return {ErrorCode::IoError, shown + ": cannot write its manifest"};
  }
  std::error_code ec;
  const fs::path old =
      s.target.parent_path() / ("." + s.target.filename().string() + ".old-" + std::to_string(::getpid()));
  const bool had = fs::exists(fs::symlink_status(s.target, ec));
  if (had) {
    fs::remove_all(old, ec);
    fs::rename(s.target, old, ec);
    if (ec) return {ErrorCode::IoError, shown + ": cannot move the earlier run aside: " + ec.message()};
  }
  mesh::keepOnSignal(s.slot); // from here on the staging folder is the target
  s.slot = -1;
  fs::rename(s.staging, s.target, ec);
  if (ec) {
    const std::string why = ec.message();
    if (had) fs::rename(old, s.target, ec); // put the earlier run back
    return {ErrorCode::IoError, shown + ": cannot move the new files into place: " + why};
  }
  s.committed = true;
  if (had) fs::remove_all(old, ec);
  return Status::ok();
}

} // namespace cleave::detail

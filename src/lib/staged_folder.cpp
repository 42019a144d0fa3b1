#include "staged_folder.hpp"

#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <signal.h>
#include <pthread.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>
#include <vector>

namespace cleave::detail {

namespace fs = std::filesystem;

struct StagedFolder::Impl {
  fs::path target, staging;
  std::string command;
  int lock_fd = -1;
  int slot = -1; // in the signal handler's list
  bool committed = false;
  fs::path lock;
  int lock_slot = -1; // the lock file, also removed on a signal
  ~Impl() {
    mesh::keepOnSignal(slot);
    std::error_code ec;
    if (!committed && !staging.empty()) fs::remove_all(staging, ec);
    if (lock_fd >= 0) {
      // Unlinked while held, so that no lock file stays beside the folder; a run waiting on this one
      // then holds a lock on a file that is gone, sees it (begin() compares the inodes) and opens anew.
      ::unlink(lock.c_str());
      mesh::keepOnSignal(lock_slot);
      ::close(lock_fd); // releases the lock
    }
  }
};

namespace {

// ".NAME.staging-PID" folders whose process is gone are removed. A ".NAME.old-PID" is an earlier run
// moved aside by a process that died (SIGKILL or a power cut) before its new folder took its place:
// with no NAME beside it, it goes back; otherwise it is removed.
void removeDeadStaging(const fs::path& parent, const std::string& name) {
  std::error_code ec;
  const std::string prefix = "." + name + ".staging-", old_prefix = "." + name + ".old-";
  std::vector<fs::path> dead_old;
  for (const auto& e : fs::directory_iterator(parent, ec)) {
    const std::string n = e.path().filename().string();
    const bool old = n.rfind(old_prefix, 0) == 0;
    if (!old && n.rfind(prefix, 0) != 0) continue;
    const long pid = std::strtol(n.c_str() + (old ? old_prefix : prefix).size(), nullptr, 10);
    if (!(pid > 0 && ::kill(pid_t(pid), 0) != 0 && errno == ESRCH)) continue;
    if (old)
      dead_old.push_back(e.path());
    else
      fs::remove_all(e.path(), ec);
  }
  for (const fs::path& old : dead_old) {
    if (!fs::exists(fs::symlink_status(parent / name, ec))) fs::rename(old, parent / name, ec);
    if (fs::exists(fs::symlink_status(old, ec))) fs::remove_all(old, ec);
  }
}

// SIGINT, SIGTERM and SIGHUP held back for its lifetime: the two renames of a commit happen both or
// neither, and a signal that came meanwhile is delivered after them.
class HeldSignals {
public:
  HeldSignals() {
    sigset_t held;
    sigemptyset(&held);
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&held, sig);
    ::pthread_sigmask(SIG_BLOCK, &held, &before_);
  }
  ~HeldSignals() { ::pthread_sigmask(SIG_SETMASK, &before_, nullptr); }
  HeldSignals(const HeldSignals&) = delete;
  HeldSignals& operator=(const HeldSignals&) = delete;

private:
  sigset_t before_;
};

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
  impl->lock = lock;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(kFolderLockWaitSeconds);
  for (;;) {
    impl->lock_fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (impl->lock_fd < 0)
      return {ErrorCode::IoError, shown + ": cannot open its lock " + lock.string() + ": " + std::strerror(errno)};
    while (::flock(impl->lock_fd, LOCK_EX | LOCK_NB) != 0) {
      if (errno != EWOULDBLOCK && errno != EINTR) {
        const std::string why = std::strerror(errno);
        ::close(impl->lock_fd);
        impl->lock_fd = -1;
        return {ErrorCode::IoError, shown + ": cannot lock it: " + why};
      }
      if (std::chrono::steady_clock::now() > deadline) {
        ::close(impl->lock_fd);
        impl->lock_fd = -1;
        return {ErrorCode::IoError, shown + ": another cleave run has been writing it for 10 minutes; giving up"};
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    // Held; but the run before may have unlinked the file as it let go. The lock counts only on the
    // file that is at the path now.
    struct stat held = {};
    struct stat named = {};
    if (::fstat(impl->lock_fd, &held) == 0 && ::stat(lock.c_str(), &named) == 0 && held.st_ino == named.st_ino &&
        held.st_dev == named.st_dev)
      break;
    ::close(impl->lock_fd);
    impl->lock_fd = -1;
  }
  impl->lock_slot = mesh::removeOnSignal(lock);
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
  const HeldSignals held;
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

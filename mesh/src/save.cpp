// Mesh writers (OBJ, PLY, STL, GLB) and the atomic file writer they all go through.
#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <algorithm>
#include <atomic>
#include <bit>
#include <charconv>
#include <cctype>
#include <cmath>
#include <iterator>
#include <cstring>
#include <fstream>
#include <ostream>
#include <sstream>
#include <fcntl.h>
#include <unistd.h>
#include <signal.h>
#include <sys/wait.h>

#include <cerrno>
#include <mutex>

namespace cleave::mesh {

static_assert(std::endian::native == std::endian::little, "the binary writers assume a little-endian host");

namespace {

// Temporary files and folders to remove on SIGINT, SIGTERM or SIGHUP. The handler may only call
// async-signal-safe functions: unlink for a file; for a folder `rm -rf` in a child (_Fork, execve and
// waitpid are safe, a directory walk is not). Not fork(): glibc's fork runs its atfork handlers, which
// take malloc's arena locks, and a signal that lands while this thread is inside malloc then deadlocks
// the handler on its own lock (a SIGTERM during a 1,000-piece shatter hung that way in the suite).
// _Fork (glibc 2.34) runs no handler; the child only calls execve.
constexpr int kSignalSlots = 64;
constexpr std::size_t kSignalPath = 4096;
char g_signal_path[kSignalSlots][kSignalPath];
volatile sig_atomic_t g_signal_used[kSignalSlots];

// Set by the first handler to run. `timeout` and shells send a signal to the process and then to its
// group, so a second one can land on another thread while the first handler still runs; it waits
// for the first to end the process instead of writing its line and removing the files again. A
// writer that starts once it is set waits too, so that it creates no folder the handler removed.
std::atomic<bool> g_signal_handling{false};
static_assert(std::atomic<bool>::is_always_lock_free, "the signal handler's flag must be lock-free");
// A folder to remove is renamed to its path plus this, then removed; removal is tried this often.
constexpr char kDoomedSuffix[] = ".removing";
constexpr int kFolderRemovalAttempts = 4;

extern "C" void removeRegisteredAndDie(int sig) {
  if (g_signal_handling.exchange(true))
    for (;;) ::pause();
  // One line saying why the run ends (write(2) is async-signal-safe; stdio is not).
  const char* name = sig == SIGINT ? "SIGINT" : sig == SIGTERM ? "SIGTERM" : sig == SIGHUP ? "SIGHUP" : "a signal";
  const char head[] = "cleave: stopped by ", tail[] = "; its unfinished output is removed\n";
  [[maybe_unused]] ssize_t w = ::write(2, head, sizeof head - 1);
  w = ::write(2, name, std::strlen(name));
  w = ::write(2, tail, sizeof tail - 1);
  for (int k = 0; k < kSignalSlots; ++k) {
    if (!g_signal_used[k]) continue;
    if (::unlink(g_signal_path[k]) == 0 || errno != EISDIR) continue;
    // A folder: the run's other threads may still be writing into it. Renamed first, it takes no
    // new file by its path; then `rm -rf`, quiet.
    static char doomed[kSignalPath + sizeof kDoomedSuffix];
    const char* const path = g_signal_path[k];
    const std::size_t length = std::strlen(path);
    std::memcpy(doomed, path, length);
    std::memcpy(doomed + length, kDoomedSuffix, sizeof kDoomedSuffix);
    // A writer already past its check may create the folder again: removed again while it is there.
    for (int attempt = 0; attempt < kFolderRemovalAttempts && ::access(path, F_OK) == 0; ++attempt) {
      const char* target = ::rename(path, doomed) == 0 ? doomed : path;
      const pid_t child = ::_Fork();
      if (child == 0) {
        if (const int null = ::open("/dev/null", O_WRONLY); null >= 0) ::dup2(null, 2);
        char rm[] = "/bin/rm", flag[] = "-rf";
        char* argv[] = {rm, flag, const_cast<char*>(target), nullptr};
        char* envp[] = {nullptr};
        ::execve(rm, argv, envp);
        ::_exit(127);
      }
      if (child < 0) break;
      int status = 0;
      while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
      }
    }
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

} // namespace

void stopCleanlyOnSignals() {
  static std::once_flag handlers;
  std::call_once(handlers, [] {
    for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
      struct sigaction old {};
      if (::sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_DFL) {
        struct sigaction act {};
        act.sa_handler = removeRegisteredAndDie;
        // The other two wait while one is handled on this thread.
        sigemptyset(&act.sa_mask);
        for (int other : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&act.sa_mask, other);
        ::sigaction(sig, &act, nullptr);
      }
    }
  });
}

int removeOnSignal(const std::filesystem::path& path) {
  stopCleanlyOnSignals();
  static std::mutex m;
  std::lock_guard<std::mutex> lock(m);
  const std::string s = std::filesystem::absolute(path).string();
  if (s.size() >= kSignalPath) return -1;
  for (int k = 0; k < kSignalSlots; ++k)
    if (!g_signal_used[k]) {
      std::memcpy(g_signal_path[k], s.c_str(), s.size() + 1);
      g_signal_used[k] = 1;
      return k;
    }
  return -1;
}

void keepOnSignal(int slot) {
  if (slot >= 0 && slot < kSignalSlots) g_signal_used[slot] = 0;
}

namespace {

// Where a write to `path` lands: a symbolic link followed (through chains of them) to what it names,
// which may not exist yet. IoError for a loop or a chain longer than the system allows.
Result<std::filesystem::path> followLinks(const std::filesystem::path& path) {
  namespace fs = std::filesystem;
  fs::path p = path;
  std::error_code ec;
  for (int hops = 0; fs::is_symlink(fs::symlink_status(p, ec)); ++hops) {
    if (hops == 40) return {ErrorCode::IoError, path.string() + ": too many levels of symbolic links"};
    const fs::path to = fs::read_symlink(p, ec);
    if (ec) return {ErrorCode::IoError, path.string() + ": cannot read the link: " + ec.message()};
    p = to.is_absolute() ? to : p.parent_path() / to;
  }
  return p;
}

// The bytes `write` gives, streamed into a character device or a FIFO that is already open for
// reading (a FIFO with no reader is refused rather than waited on).
Status streamInto(const std::filesystem::path& path, const std::filesystem::path& shown, bool fifo,
                  const std::function<bool(std::ostream&)>& write) {
  std::ostringstream buffer;
  if (!write(buffer) || !buffer) return {ErrorCode::IoError, shown.string() + ": write failed"};
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC | (fifo ? O_NONBLOCK : 0));
  if (fd < 0) {
    const int e = errno;
    return {ErrorCode::IoError,
            shown.string() + (fifo && e == ENXIO ? ": a FIFO that nothing reads; not waiting"
                                                 : ": cannot open: " + std::string(std::strerror(e)))};
  }
  if (fifo) ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  const std::string bytes = std::move(buffer).str();
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "nothing written";
      ::close(fd);
      return {ErrorCode::IoError, shown.string() + ": write failed: " + why};
    }
    done += std::size_t(n);
  }
  if (::close(fd) != 0) return {ErrorCode::IoError, shown.string() + ": write failed: " + std::strerror(errno)};
  return Status::ok();
}

} // namespace

Status writeFileAtomically(const std::filesystem::path& shown, const std::function<bool(std::ostream&)>& write) {
  namespace fs = std::filesystem;
  std::error_code ec;
  auto followed = followLinks(shown);
  if (!followed) return followed.status();
  const fs::path path = followed.value();
  const fs::file_status st = fs::status(path, ec);
  if (fs::exists(st) && !fs::is_regular_file(st)) {
    if (fs::is_character_file(st) || fs::is_fifo(st)) return streamInto(path, shown, fs::is_fifo(st), write);
    return {ErrorCode::IoError, shown.string() + (fs::is_directory(st) ? ": is a folder" : ": is not a regular file") +
                                    "; refusing to replace it"};
  }
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  // The process is ending on a signal: nothing more is written (the handler ends the process).
  while (g_signal_handling.load()) ::pause();
  fs::create_directories(parent, ec);
  if (ec)
    return {ErrorCode::IoError, shown.string() + ": cannot create folder " + parent.string() + ": " + ec.message()};
  static std::atomic<unsigned> counter{0};
  const fs::path tmp = parent / ("." + path.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" +
                                 std::to_string(counter.fetch_add(1)));
  bool ok = false;
  struct Registered {
    int slot;
    ~Registered() { keepOnSignal(slot); }
  } registered{removeOnSignal(tmp)};
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return {ErrorCode::IoError, shown.string() + ": cannot write to folder " + parent.string()};
    ok = write(out);
    out.flush();
    ok = ok && out.good();
  }
  if (!ok) {
    fs::remove(tmp, ec);
    return {ErrorCode::IoError, shown.string() + ": write failed"};
  }
  if (fs::is_regular_file(st)) fs::permissions(tmp, st.permissions(), ec); // the replaced file's mode stays
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message(); // before the clean-up reuses ec
    fs::remove(tmp, ec);
    return {ErrorCode::IoError, shown.string() + ": cannot rename temporary file: " + why};
  }
  return Status::ok();
}

namespace {

template <class T> void putRaw(std::ostream& out, const T& value) {
  out.write(reinterpret_cast<const char*>(&value), sizeof value);
}

// Shortest decimal that reads back to the same double.
void putDouble(std::ostream& out, double x) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  out.write(buf, end - buf);
}

Vec3 unitNormal(const TriangleMesh& mesh, std::size_t t) {
  const Vec3 n = doubleAreaVector(mesh, t);
  const double len = n.norm();
  return len > 0 ? Vec3(n / len) : Vec3::Zero();
}

bool writeObj(const TriangleMesh& mesh, std::ostream& out) {
  out << "# written by cleave: " << mesh.vertexCount() << " vertices, " << mesh.triangleCount() << " triangles\n";
  for (const Vec3& p : mesh.vertices) {
    out << "v ";
    putDouble(out, p.x());
    out << ' ';
    putDouble(out, p.y());
    out << ' ';
    putDouble(out, p.z());
    out << '\n';
  }
  for (const Triangle& t : mesh.triangles) out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
  return true;
}

// assimp's binary PLY reader skips white space after end_header, eating the first data byte when it
// happens to be one (the low byte of the first x). The index of the first of `n` vertices (x of k given
// by `x`) whose x does not begin with such a byte: writers start the vertex list there and renumber the
// faces to match, the same mesh, readable everywhere. 0 when every x starts with white space (nothing
// helps; not seen in practice).
template <class X> std::size_t plyFirstVertex(std::size_t n, const X& x) {
  auto firstByteIsSpace = [&](std::size_t k) {
    unsigned char b[sizeof(double)];
    const double v = x(k);
    std::memcpy(b, &v, sizeof v);
    return b[0] == ' ' || (b[0] >= '\t' && b[0] <= '\r');
  };
  std::size_t first = 0;
  while (first < n && firstByteIsSpace(first)) ++first;
  return first == n ? 0 : first;
}

bool writePly(const TriangleMesh& mesh, std::ostream& out) {
  out << "ply\nformat binary_little_endian 1.0\ncomment written by cleave\n"
      << "element vertex " << mesh.vertexCount() << "\nproperty double x\nproperty double y\nproperty double z\n"
      << "element face " << mesh.triangleCount() << "\nproperty list uchar int vertex_indices\nend_header\n";
  const std::size_t n = mesh.vertexCount();
  const std::size_t first = plyFirstVertex(n, [&](std::size_t v) { return mesh.vertices[v].x(); });
  for (std::size_t k = 0; k < n; ++k)
    for (int c = 0; c < 3; ++c) putRaw(out, mesh.vertices[(first + k) % n][c]);
  for (const Triangle& t : mesh.triangles) {
    putRaw(out, std::uint8_t(3));
    for (std::uint32_t v : t) putRaw(out, static_cast<std::int32_t>((v + n - first) % n));
  }
  return true;
}

bool writeStl(const TriangleMesh& mesh, std::ostream& out) {
  char header[80] = {};
  std::snprintf(header, sizeof header, "binary STL written by cleave");
  out.write(header, sizeof header);
  putRaw(out, static_cast<std::uint32_t>(mesh.triangleCount()));
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    const Vec3 n = unitNormal(mesh, t);
    for (int c = 0; c < 3; ++c) putRaw(out, static_cast<float>(n[c]));
    for (std::uint32_t v : mesh.triangles[t])
      for (int c = 0; c < 3; ++c) putRaw(out, static_cast<float>(mesh.vertices[v][c]));
    putRaw(out, std::uint16_t(0));
  }
  return true;
}

// glTF 2.0 binary: one mesh, one node, positions and area-weighted vertex normals as float32,
// indices as uint32; turned from cleave's z up to glTF's y up.
bool writeGlb(const TriangleMesh& mesh, std::ostream& out) {
  const Eigen::Matrix3d to_gltf = worldToGltf();
  std::vector<Vec3> normals(mesh.vertexCount(), Vec3::Zero());
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    const Vec3 n = to_gltf * doubleAreaVector(mesh, t);
    for (std::uint32_t v : mesh.triangles[t]) normals[v] += n;
  }
  std::string bin;
  auto append = [&bin](const void* data, std::size_t size) { bin.append(static_cast<const char*>(data), size); };
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const Vec3& p : mesh.vertices) {
    const Eigen::Vector3f f = (to_gltf * p).cast<float>();
    lo = lo.cwiseMin(f);
    hi = hi.cwiseMax(f);
    append(f.data(), sizeof(float) * 3);
  }
  const std::size_t normal_offset = bin.size();
  for (Vec3 n : normals) {
    const double len = n.norm();
    const Eigen::Vector3f f = len > 0 ? Eigen::Vector3f((n / len).cast<float>()) : Eigen::Vector3f(0, 0, 1);
    append(f.data(), sizeof(float) * 3);
  }
  const std::size_t index_offset = bin.size();
  for (const Triangle& t : mesh.triangles) append(t.data(), sizeof(std::uint32_t) * 3);
  while (bin.size() % 4) bin.push_back('\0');

  using nlohmann::json;
  const std::size_t nv = mesh.vertexCount();
  json doc = {
      {"asset", {{"version", "2.0"}, {"generator", "cleave"}}},
      {"scene", 0},
      {"scenes", json::array({{{"nodes", {0}}}})},
      {"nodes", json::array({{{"mesh", 0}, {"name", "mesh"}}})},
      {"meshes",
       json::array(
           {{{"primitives",
              json::array({{{"attributes", {{"POSITION", 0}, {"NORMAL", 1}}}, {"indices", 2}, {"mode", 4}}})}}})},
      {"buffers", json::array({{{"byteLength", bin.size()}}})},
      {"bufferViews", json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", normal_offset}, {"target", 34962}},
                                   {{"buffer", 0},
                                    {"byteOffset", normal_offset},
                                    {"byteLength", index_offset - normal_offset},
                                    {"target", 34962}},
                                   {{"buffer", 0},
                                    {"byteOffset", index_offset},
                                    {"byteLength", mesh.triangleCount() * 12},
                                    {"target", 34963}}})},
      {"accessors",
       json::array(
           {{{"bufferView", 0},
             {"componentType", 5126},
             {"count", nv},
             {"type", "VEC3"},
             {"min", {lo.x(), lo.y(), lo.z()}},
             {"max", {hi.x(), hi.y(), hi.z()}}},
            {{"bufferView", 1}, {"componentType", 5126}, {"count", nv}, {"type", "VEC3"}},
            {{"bufferView", 2}, {"componentType", 5125}, {"count", mesh.triangleCount() * 3}, {"type", "SCALAR"}}})},
  };
  return detail::writeGlbContainer(out, doc.dump(), bin);
}

} // namespace

bool detail::writeGlbContainer(std::ostream& out, std::string json, std::string_view bin) {
  while (json.size() % 4) json.push_back(' ');
  std::string padded(bin);
  while (padded.size() % 4) padded.push_back('\0');
  const std::uint32_t total =
      12 + 8 + static_cast<std::uint32_t>(json.size()) + 8 + static_cast<std::uint32_t>(padded.size());
  putRaw(out, std::uint32_t(0x46546C67)); // "glTF"
  putRaw(out, std::uint32_t(2));
  putRaw(out, total);
  putRaw(out, static_cast<std::uint32_t>(json.size()));
  putRaw(out, std::uint32_t(0x4E4F534A)); // "JSON"
  out.write(json.data(), static_cast<std::streamsize>(json.size()));
  putRaw(out, static_cast<std::uint32_t>(padded.size()));
  putRaw(out, std::uint32_t(0x004E4942)); // "BIN\0"
  out.write(padded.data(), static_cast<std::streamsize>(padded.size()));
  return bool(out);
}

namespace {

// A material name OBJ and MTL can carry: no white space, not empty.
std::string mtlName(const std::string& name, std::size_t index) {
  std::string out;
  for (char c : name) out.push_back(std::isspace(static_cast<unsigned char>(c)) || c == '#' ? '_' : c);
  return out.empty() ? "material_" + std::to_string(index) : out;
}

void putFloat(std::ostream& out, float x) {
  char buf[32];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  out.write(buf, end - buf);
}

bool lookMatches(const TriangleMesh& mesh, const FragmentLook& look) {
  const std::size_t n = mesh.triangleCount();
  if ((!look.cap.empty() && look.cap.size() != n) || (!look.cap_uv.empty() && look.cap_uv.size() != n)) return false;
  if (!look.texture_files.empty() && look.texture_files.size() != look.materials.size()) return false;
  if (const CornerAttributes* a = look.corners) {
    if (a->material.size() != n || a->normal.size() != n || (!a->colour.empty() && a->colour.size() != n)) return false;
    for (const auto& set : a->uv)
      if (set.size() != n) return false;
    for (std::uint32_t m : a->material)
      if (m != CornerAttributes::kCapMaterial && m != SurfaceAttributes::kNoMaterial && m >= look.materials.size())
        return false;
  }
  return true;
}

constexpr std::uint32_t kNoMat = SurfaceAttributes::kNoMaterial, kCapMat = CornerAttributes::kCapMaterial;

std::uint32_t materialOf(const FragmentLook& look, std::size_t t) {
  if (t < look.cap.size() && look.cap[t]) return kCapMat;
  return look.corners ? look.corners->material[t] : kNoMat;
}

bool writeMtl(const FragmentLook& look, const std::vector<std::uint32_t>& used, std::ostream& out) {
  out << "# written by cleave\n";
  for (std::uint32_t key : used) {
    if (key == kCapMat) {
      out << "\nnewmtl fracture_surface\nKd " << look.cap_colour[0] << ' ' << look.cap_colour[1] << ' '
          << look.cap_colour[2] << "\nKs 0 0 0\nNs 1\nd 1\nillum 2\n";
      if (!look.cap_texture_file.empty()) out << "map_Kd " << look.cap_texture_file << '\n';
    } else if (key == kNoMat) {
      out << "\nnewmtl outer_surface\nKd " << look.outer_colour[0] << ' ' << look.outer_colour[1] << ' '
          << look.outer_colour[2] << "\nKs 0.1 0.1 0.1\nNs 30\nd 1\nillum 2\n";
    } else {
      const SurfaceMaterial& m = look.materials[key];
      const double r = std::clamp(double(m.roughness), 0.01, 1.0);
      out << "\nnewmtl " << mtlName(m.name, key) << "\nKd ";
      putFloat(out, m.base_colour[0]), out << ' ', putFloat(out, m.base_colour[1]), out << ' ';
      putFloat(out, m.base_colour[2]);
      out << "\nd ";
      putFloat(out, m.base_colour[3]);
      out << "\nNs " << 2.0 / (r * r) - 2.0 << "\nKs 0.1 0.1 0.1\n";
      if (m.emissive[0] > 0 || m.emissive[1] > 0 || m.emissive[2] > 0)
        out << "Ke " << m.emissive[0] << ' ' << m.emissive[1] << ' ' << m.emissive[2] << '\n';
      out << "illum 2\n";
      if (key < look.texture_files.size()) {
        const TextureFiles& f = look.texture_files[key];
        if (!f.base_colour.empty()) out << "map_Kd " << f.base_colour << '\n';
        // Blender's OBJ reader takes map_Bump as the normal map; assimp's reads it as a height map
        // and takes `norm` as the normal map.
        if (!f.normal.empty()) out << "map_Bump " << f.normal << "\nnorm " << f.normal << '\n';
        if (!f.emissive.empty()) out << "map_Ke " << f.emissive << '\n';
      }
    }
  }
  return bool(out);
}

bool writeObjLook(const TriangleMesh& mesh, const Eigen::Matrix3d& to_file, const FragmentLook& look,
                  const std::string& mtl_file, const std::vector<std::uint32_t>& used, std::ostream& out) {
  const CornerAttributes* a = look.corners;
  out << "# written by cleave: " << mesh.vertexCount() << " vertices, " << mesh.triangleCount() << " triangles\n"
      << "mtllib " << mtl_file << '\n';
  for (const Vec3& v : mesh.vertices) {
    const Vec3 p = to_file * v;
    out << "v ";
    putDouble(out, p.x()), out << ' ', putDouble(out, p.y()), out << ' ', putDouble(out, p.z());
    out << '\n';
  }
  // Per corner: a vt and a vn, numbered 3t + c + 1.
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    const bool cap = materialOf(look, t) == kCapMat;
    for (int c = 0; c < 3; ++c) {
      float u = 0, v = 0;
      if (cap && t < look.cap_uv.size())
        u = look.cap_uv[t][2 * c], v = look.cap_uv[t][2 * c + 1];
      else if (!cap && a && !a->uv.empty())
        u = a->uv[0][t][2 * c], v = a->uv[0][t][2 * c + 1];
      out << "vt ";
      putFloat(out, u), out << ' ', putFloat(out, v);
      out << '\n';
    }
  }
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    const bool cap = materialOf(look, t) == kCapMat;
    const Vec3 face = unitNormal(mesh, t);
    for (int c = 0; c < 3; ++c) {
      Vec3 n = face;
      if (!cap && a) {
        const float* g = &a->normal[t][3 * c];
        if (g[0] != 0 || g[1] != 0 || g[2] != 0) n = Vec3(g[0], g[1], g[2]);
      }
      n = to_file * n;
      out << "vn ";
      putFloat(out, float(n.x())), out << ' ', putFloat(out, float(n.y())), out << ' ', putFloat(out, float(n.z()));
      out << '\n';
    }
  }
  for (std::uint32_t key : used) {
    out << "usemtl "
        << (key == kCapMat  ? std::string("fracture_surface")
            : key == kNoMat ? std::string("outer_surface")
                            : mtlName(look.materials[key].name, key))
        << '\n';
    for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
      if (materialOf(look, t) != key) continue;
      out << 'f';
      for (int c = 0; c < 3; ++c) {
        const std::size_t corner = 3 * t + c + 1;
        out << ' ' << mesh.triangles[t][c] + 1 << '/' << corner << '/' << corner;
      }
      out << '\n';
    }
  }
  return bool(out);
}

bool writePlyLook(const TriangleMesh& mesh, const Eigen::Matrix3d& to_file, const FragmentLook& look,
                  std::ostream& out) {
  // Each corner's colour; a vertex is split where its corners' colours differ.
  auto byte = [](double x) { return std::uint8_t(std::lround(std::clamp(x, 0.0, 1.0) * 255.0)); };
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys; // (vertex << 32 | rgba, corner)
  keys.reserve(3 * mesh.triangleCount());
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    const std::uint32_t key = materialOf(look, t);
    for (int c = 0; c < 3; ++c) {
      std::array<double, 4> rgba = {look.outer_colour[0], look.outer_colour[1], look.outer_colour[2], 1.0};
      if (key == kCapMat) {
        rgba = {look.cap_colour[0], look.cap_colour[1], look.cap_colour[2], 1.0};
      } else if (key != kNoMat) {
        const SurfaceMaterial& m = look.materials[key];
        for (int k = 0; k < 4; ++k) rgba[k] = m.base_colour[k];
      }
      if (key != kCapMat && look.corners && !look.corners->colour.empty())
        for (int k = 0; k < 4; ++k) rgba[k] *= look.corners->colour[t][4 * c + k];
      const std::uint32_t packed = std::uint32_t(byte(rgba[0])) | std::uint32_t(byte(rgba[1])) << 8 |
                                   std::uint32_t(byte(rgba[2])) << 16 | std::uint32_t(byte(rgba[3])) << 24;
      keys.push_back({std::uint64_t(mesh.triangles[t][c]) << 32 | packed, std::uint32_t(3 * t + c)});
    }
  }
  std::vector<std::pair<std::uint64_t, std::uint32_t>> sorted = keys;
  std::sort(sorted.begin(), sorted.end());
  std::vector<std::uint32_t> corner_vertex(keys.size());
  std::vector<std::uint64_t> vertices;
  for (std::size_t i = 0; i < sorted.size(); ++i) {
    if (i == 0 || sorted[i].first != sorted[i - 1].first) vertices.push_back(sorted[i].first);
    corner_vertex[sorted[i].second] = std::uint32_t(vertices.size() - 1);
  }
  out << "ply\nformat binary_little_endian 1.0\ncomment written by cleave\n"
      << "element vertex " << vertices.size()
      << "\nproperty double x\nproperty double y\nproperty double z\n"
         "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n"
      << "element face " << mesh.triangleCount() << "\nproperty list uchar int vertex_indices\nend_header\n";
  // As writePly: the first data byte must not be white space (assimp skips it).
  const std::size_t n = vertices.size();
  const std::size_t first =
      plyFirstVertex(n, [&](std::size_t k) { return (to_file * mesh.vertices[vertices[k] >> 32]).x(); });
  for (std::size_t k = 0; k < n; ++k) {
    const std::uint64_t v = vertices[(first + k) % n];
    const Vec3 p = to_file * mesh.vertices[v >> 32];
    for (int c = 0; c < 3; ++c) putRaw(out, p[c]);
    for (int c = 0; c < 4; ++c) putRaw(out, std::uint8_t((v >> (8 * c)) & 0xff));
  }
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) {
    putRaw(out, std::uint8_t(3));
    for (int c = 0; c < 3; ++c) putRaw(out, static_cast<std::int32_t>((corner_vertex[3 * t + c] + n - first) % n));
  }
  return bool(out);
}

} // namespace

Status saveFragment(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format,
                    const FileFrame& frame, const FragmentLook& look) {
  if (format == MeshFormat::Stl || format == MeshFormat::Glb) return saveMesh(mesh, path, format, frame);
  if (mesh.triangles.empty())
    return {ErrorCode::EmptyMesh, path.string() + ": refusing to write a mesh with no triangles"};
  if (!isStructurallyValid(mesh))
    return {ErrorCode::InvalidArgument,
            path.string() + ": the mesh has out-of-range indices or non-finite coordinates"};
  if (!lookMatches(mesh, look))
    return {ErrorCode::InvalidArgument, path.string() + ": the fragment's attributes do not match its mesh"};
  if (3 * mesh.triangleCount() > std::size_t(std::numeric_limits<std::int32_t>::max()))
    return {ErrorCode::InvalidArgument, path.string() + ": too many triangles"};
  const Eigen::Matrix3d to_file = frame.toWorld().transpose();
  if (format == MeshFormat::Ply)
    return writeFileAtomically(path, [&](std::ostream& out) { return writePlyLook(mesh, to_file, look, out); });
  std::vector<std::uint32_t> used;
  for (std::size_t t = 0; t < mesh.triangleCount(); ++t) used.push_back(materialOf(look, t));
  std::sort(used.begin(), used.end());
  used.erase(std::unique(used.begin(), used.end()), used.end());
  std::filesystem::path mtl = path;
  mtl.replace_extension(".mtl");
  if (Status st = writeFileAtomically(mtl, [&](std::ostream& out) { return writeMtl(look, used, out); }); !st)
    return st;
  return writeFileAtomically(
      path, [&](std::ostream& out) { return writeObjLook(mesh, to_file, look, mtl.filename().string(), used, out); });
}

Result<ExportedTextures> exportTextures(std::span<const SurfaceMaterial> materials,
                                        const std::filesystem::path& folder) {
  ExportedTextures out;
  out.files.resize(materials.size());
  std::vector<std::pair<std::string, std::string>> written; // (source, name)
  for (std::size_t i = 0; i < materials.size(); ++i) {
    const SurfaceMaterial& m = materials[i];
    const std::array<std::pair<const TextureRef*, std::string*>, 3> slots = {
        {{&m.base_colour_texture, &out.files[i].base_colour},
         {&m.normal_texture, &out.files[i].normal},
         {&m.emissive_texture, &out.files[i].emissive}}};
    for (std::size_t k = 0; k < slots.size(); ++k) {
      const TextureRef& t = *slots[k].first;
      if (t.empty()) continue;
      std::string source, name;
      std::vector<char> bytes;
      if (!t.file.empty()) {
        source = t.file;
        name = std::filesystem::path(t.file).filename().string();
      } else {
        const char* mime = imageMime(t.bytes);
        if (!mime) continue;
        source = "embedded " + std::to_string(i) + "." + std::to_string(k);
        name = "texture_" + std::to_string(i) + (k ? "_" + std::to_string(k) : std::string()) +
               (std::string(mime) == "image/png" ? ".png" : ".jpg");
        bytes.assign(t.bytes.begin(), t.bytes.end());
      }
      bool done = false;
      for (const auto& [s, n] : written)
        if (s == source) *slots[k].second = n, done = true;
      if (done) continue;
      for (const auto& w : written)
        if (w.second == name) name = "t" + std::to_string(i) + "_" + std::to_string(k) + "_" + name;
      if (!t.file.empty()) {
        std::error_code ec;
        if (!std::filesystem::is_regular_file(t.file, ec)) continue; // a missing texture: the colour stays
        std::ifstream in(t.file, std::ios::binary);
        bytes.assign(std::istreambuf_iterator<char>(in), {});
        if (!in.eof() && in.fail()) return {ErrorCode::IoError, source + ": texture unreadable"};
      }
      if (Status st = writeFileAtomically(folder / name,
                                          [&](std::ostream& o) {
                                            o.write(bytes.data(), std::streamsize(bytes.size()));
                                            return bool(o);
                                          });
          !st)
        return st;
      written.push_back({source, name});
      out.written.push_back(folder / name);
      *slots[k].second = name;
    }
  }
  return out;
}

const char* extensionOf(MeshFormat format) {
  switch (format) {
  case MeshFormat::Ply:
    return ".ply";
  case MeshFormat::Stl:
    return ".stl";
  case MeshFormat::Glb:
    return ".glb";
  case MeshFormat::Obj:
    break;
  }
  return ".obj";
}

Result<MeshFormat> formatFromExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".obj") return MeshFormat::Obj;
  if (ext == ".ply") return MeshFormat::Ply;
  if (ext == ".stl") return MeshFormat::Stl;
  if (ext == ".glb") return MeshFormat::Glb;
  return {ErrorCode::UnsupportedFormat, path + ": cannot write '" + ext + "' (use .obj, .ply, .stl or .glb)"};
}

namespace {

// `mesh` written with its coordinates as they are (glTF's turned to y up by writeGlb).
Status writeAs(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format) {
  if (mesh.triangles.empty())
    return {ErrorCode::EmptyMesh, path.string() + ": refusing to write a mesh with no triangles"};
  if (!isStructurallyValid(mesh))
    return {ErrorCode::InvalidArgument,
            path.string() + ": the mesh has out-of-range indices or non-finite coordinates"};
  if (format == MeshFormat::Ply && mesh.vertexCount() > std::size_t(std::numeric_limits<std::int32_t>::max()))
    return {ErrorCode::InvalidArgument, path.string() + ": too many vertices for PLY int indices"};
  return writeFileAtomically(path, [&](std::ostream& out) {
    switch (format) {
    case MeshFormat::Obj:
      return writeObj(mesh, out);
    case MeshFormat::Ply:
      return writePly(mesh, out);
    case MeshFormat::Stl:
      return writeStl(mesh, out);
    case MeshFormat::Glb:
      return writeGlb(mesh, out);
    }
    return false;
  });
}

} // namespace

Status saveMesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format) {
  return saveMesh(mesh, path, format, conventionalFrame(format));
}

Status saveMesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format, const FileFrame& frame) {
  const Eigen::Matrix3d to_file = frame.toWorld().transpose();
  if (format == MeshFormat::Glb || to_file.isIdentity()) return writeAs(mesh, path, format);
  TriangleMesh turned = mesh;
  for (Vec3& v : turned.vertices) v = to_file * v;
  return writeAs(turned, path, format);
}

Status saveMesh(const TriangleMesh& mesh, const std::string& path) {
  auto format = formatFromExtension(path);
  if (!format) return format.status();
  return saveMesh(mesh, path, format.value());
}

} // namespace cleave::mesh

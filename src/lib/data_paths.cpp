#include "data_paths.hpp"

#include <zlib.h>

#include <filesystem>
#include <algorithm>
#include <array>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <optional>
#include <unistd.h>
#include <vector>

namespace cleave::detail {
namespace fs = std::filesystem;

namespace {

constexpr std::size_t kTarBlock = 512;
/// No member of a corpus is near this; a header claiming more is damage, not data.
constexpr std::uint64_t kMaxMemberBytes = 1ull << 30;

struct GzFile {
  gzFile file = nullptr;
  explicit GzFile(const fs::path& p) : file(gzopen(p.c_str(), "rb")) {}
  ~GzFile() {
    if (file) gzclose(file);
  }
  GzFile(const GzFile&) = delete;
  GzFile& operator=(const GzFile&) = delete;
  /// Reads exactly `n` bytes into `out` (or skips them when out is null); false at a short read.
  bool read(char* out, std::uint64_t n) {
    std::array<char, 1 << 16> scratch;
    while (n > 0) {
      const unsigned chunk = unsigned(std::min<std::uint64_t>(n, scratch.size()));
      const int got = gzread(file, out ? out : scratch.data(), chunk);
      if (got <= 0) return false;
      n -= std::uint64_t(got);
      if (out) out += got;
    }
    return true;
  }
};

/// A tar header's octal number field (NUL or space terminated); nullopt when it is not one.
std::optional<std::uint64_t> octal(const char* field, std::size_t width) {
  std::uint64_t v = 0;
  std::size_t i = 0;
  while (i < width && field[i] == ' ') ++i;
  bool digits = false;
  for (; i < width && field[i] >= '0' && field[i] <= '7'; ++i) {
    if (v > (kMaxMemberBytes << 3)) return std::nullopt;
    v = v * 8 + std::uint64_t(field[i] - '0');
    digits = true;
  }
  for (; i < width; ++i)
    if (field[i] != ' ' && field[i] != '\0') return std::nullopt;
  if (!digits) return std::nullopt;
  return v;
}

/// A header block is valid when its stored checksum matches the sum of its bytes, the checksum field
/// counted as spaces.
bool checksumHolds(const std::array<char, kTarBlock>& h) {
  const auto stored = octal(h.data() + 148, 8);
  if (!stored) return false;
  std::uint64_t sum = 0;
  for (std::size_t i = 0; i < kTarBlock; ++i)
    sum += (i >= 148 && i < 156) ? std::uint64_t(' ') : std::uint64_t(static_cast<unsigned char>(h[i]));
  return sum == *stored;
}

std::string field(const char* p, std::size_t width) { return std::string(p, strnlen(p, width)); }

/// The path a pax extended header ("LEN path=VALUE\n" records) sets, or empty.
std::string paxPath(const std::string& records) {
  std::size_t at = 0;
  while (at < records.size()) {
    const std::size_t space = records.find(' ', at);
    if (space == std::string::npos) break;
    const std::size_t len = std::strtoull(records.c_str() + at, nullptr, 10);
    if (len == 0 || at + len > records.size()) break;
    const std::string rec = records.substr(space + 1, at + len - space - 2); // without the newline
    if (rec.rfind("path=", 0) == 0) return rec.substr(5);
    at += len;
  }
  return {};
}

/// Writes `bytes` to `target` through a temporary sibling and a rename.
Status writeAtomically(const fs::path& target, const std::vector<char>& bytes) {
  static std::atomic<unsigned> counter{0};
  const fs::path tmp = target.parent_path() / ("." + target.filename().string() + ".tmp-" + std::to_string(::getpid()) +
                                               "-" + std::to_string(counter++));
  {
    std::ofstream out(tmp, std::ios::binary);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    out.close();
    if (!out) {
      std::error_code ec;
      fs::remove(tmp, ec);
      return {ErrorCode::IoError, target.string() + ": cannot write the extracted file"};
    }
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    return {ErrorCode::IoError, target.string() + ": cannot rename the extracted file into place"};
  }
  return Status::ok();
}

fs::path cacheFolder() {
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x == '/') return fs::path(x) / "cleave";
  if (const char* h = std::getenv("HOME"); h && *h == '/') return fs::path(h) / ".cache" / "cleave";
  std::error_code ec;
  return fs::temp_directory_path(ec) / ("cleave-cache-" + std::to_string(::getuid()));
}

fs::path cgalTarball() {
  const char* env = std::getenv("CLEAVE_CGAL_TARBALL");
  return env && *env ? fs::path(env) : fs::path(kCgalTarball);
}

Result<fs::path> cgalCacheFolder() {
  const fs::path dir = cacheFolder() / "cgal-meshes";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir, ec))
    return {ErrorCode::IoError, dir.string() + ": cannot make cleave's cache folder for CGAL's meshes"};
  return dir;
}

/// A marker that the whole corpus was extracted into the cache (a single file may be there alone).
constexpr const char* kWholeCorpusMarker = ".complete";

} // namespace

Result<std::size_t> extractFromTarball(const fs::path& tarball, const std::string& member_folder,
                                       const fs::path& destination, const std::string& only) {
  std::error_code ec;
  if (!fs::is_regular_file(tarball, ec))
    return {ErrorCode::NotFound,
            tarball.string() + (fs::exists(tarball, ec) ? ": not a regular file" : ": no such file")};
  GzFile gz(tarball);
  if (!gz.file) return {ErrorCode::NotFound, tarball.string() + ": cannot open"};
  std::size_t written = 0;
  std::string long_name; // from a GNU 'L' or pax 'x' header, for the member that follows
  std::array<char, kTarBlock> h;
  for (;;) {
    // A tar file ends with zero blocks; a stream that stops before them was cut short.
    if (!gz.read(h.data(), kTarBlock))
      return {ErrorCode::ParseError, tarball.string() + ": truncated (no end-of-archive block)"};
    if (std::all_of(h.begin(), h.end(), [](char c) { return c == 0; })) break;
    if (!checksumHolds(h)) return {ErrorCode::ParseError, tarball.string() + ": a damaged tar header"};
    const auto size = octal(h.data() + 124, 12);
    if (!size || *size > kMaxMemberBytes)
      return {ErrorCode::ParseError, tarball.string() + ": a tar header with an unreadable size"};
    const std::uint64_t padded = (*size + kTarBlock - 1) / kTarBlock * kTarBlock;
    const char type = h[156];
    std::string name = field(h.data(), 100);
    if (std::memcmp(h.data() + 257, "ustar", 5) == 0 && h[345] != 0) name = field(h.data() + 345, 155) + "/" + name;
    if (type == 'L' || type == 'x') {
      std::string text(std::size_t(padded), '\0');
      if (!gz.read(text.data(), padded)) return {ErrorCode::ParseError, tarball.string() + ": truncated"};
      text.resize(std::size_t(*size));
      long_name = type == 'L' ? std::string(text.c_str()) : paxPath(text);
      continue;
    }
    if (!long_name.empty()) name = std::move(long_name), long_name.clear();
    const bool regular = type == '0' || type == '\0';
    const bool inside = name.size() > member_folder.size() && name.rfind(member_folder, 0) == 0 &&
                        name.find('/', member_folder.size()) == std::string::npos;
    const std::string base = inside ? name.substr(member_folder.size()) : std::string();
    const bool wanted = regular && inside && base != "." && base != ".." && (only.empty() || base == only);
    if (!wanted) {
      if (!gz.read(nullptr, padded)) return {ErrorCode::ParseError, tarball.string() + ": truncated"};
      continue;
    }
    std::vector<char> bytes(static_cast<std::size_t>(padded));
    if (!gz.read(bytes.data(), padded)) return {ErrorCode::ParseError, tarball.string() + ": truncated in " + name};
    bytes.resize(std::size_t(*size));
    if (Status s = writeAtomically(destination / base, bytes); !s) return s;
    ++written;
    if (!only.empty()) return written;
  }
  if (!only.empty()) return {ErrorCode::NotFound, tarball.string() + ": holds no " + member_folder + only};
  return written;
}

Result<fs::path> cgalMesh(const std::string& name) {
  if (name.empty() || name.find('/') != std::string::npos || name == "." || name == "..")
    return {ErrorCode::InvalidArgument, "cgal:" + name + ": not a file name of CGAL's corpus"};
  if (const char* env = std::getenv("CLEAVE_CGAL_MESHES"); env && *env) return fs::path(env) / name;
  auto dir = cgalCacheFolder();
  if (!dir) return dir.status();
  const fs::path cached = dir.value() / name;
  std::error_code ec;
  if (fs::is_regular_file(cached, ec)) return cached;
  auto n = extractFromTarball(cgalTarball(), kCgalTarballMeshes, dir.value(), name);
  if (!n) {
    const bool missing = n.status().code() == ErrorCode::NotFound;
    return {n.status().code(), "cgal:" + name + ": " + n.status().message() +
                                   (missing ? " (CGAL's corpus comes with Debian's libcgal-demo)" : "")};
  }
  return cached;
}

Result<fs::path> cgalCorpus() {
  if (const char* env = std::getenv("CLEAVE_CGAL_MESHES"); env && *env) return fs::path(env);
  auto dir = cgalCacheFolder();
  if (!dir) return dir.status();
  std::error_code ec;
  if (fs::exists(dir.value() / kWholeCorpusMarker, ec)) return dir;
  auto n = extractFromTarball(cgalTarball(), kCgalTarballMeshes, dir.value(), "");
  if (!n) return {n.status().code(), "CGAL's corpus: " + n.status().message()};
  if (n.value() == 0)
    return {ErrorCode::NotFound, cgalTarball().string() + ": holds no " + std::string(kCgalTarballMeshes)};
  if (Status s = writeAtomically(dir.value() / kWholeCorpusMarker, {}); !s) return s;
  return dir;
}

namespace {

// Little-endian fields of a zip record.
std::uint32_t le16(const unsigned char* p) { return std::uint32_t(p[0]) | std::uint32_t(p[1]) << 8; }
std::uint32_t le32(const unsigned char* p) { return le16(p) | le16(p + 2) << 16; }

// A member name that stays inside its folder: relative, no "..", no empty or "." parts.
bool safeMember(const std::string& name) {
  if (name.empty() || name.front() == '/' || name.find('\\') != std::string::npos) return false;
  std::size_t at = 0;
  while (at <= name.size()) {
    const std::size_t slash = std::min(name.find('/', at), name.size());
    const std::string part = name.substr(at, slash - at);
    if (part == ".." || part == "." || (part.empty() && slash != name.size())) return false;
    at = slash + 1;
  }
  return true;
}

} // namespace

Result<std::size_t> extractFromZip(const fs::path& zip, const std::string& member_folder, const fs::path& destination) {
  std::error_code ec;
  if (!fs::is_regular_file(zip, ec))
    return {ErrorCode::NotFound, zip.string() + (fs::exists(zip, ec) ? ": not a regular file" : ": no such file")};
  std::ifstream in(zip, std::ios::binary);
  if (!in) return {ErrorCode::NotFound, zip.string() + ": cannot open"};
  const Status damaged(ErrorCode::ParseError, zip.string() + ": not a readable zip archive");
  in.seekg(0, std::ios::end);
  const std::uint64_t length = std::uint64_t(in.tellg());
  // The end-of-central-directory record: 22 bytes and a comment of up to 65535, at the very end.
  const std::uint64_t tail_size = std::min<std::uint64_t>(length, 22 + 65535);
  std::vector<unsigned char> tail(tail_size);
  in.seekg(std::streamoff(length - tail_size));
  if (!in.read(reinterpret_cast<char*>(tail.data()), std::streamsize(tail_size))) return damaged;
  std::optional<std::size_t> end;
  for (std::size_t i = tail_size >= 22 ? tail_size - 22 + 1 : 0; i-- > 0;)
    if (le32(&tail[i]) == 0x06054b50u) {
      end = i;
      break;
    }
  if (!end) return damaged;
  const std::uint32_t entries = le16(&tail[*end + 10]), dir_size = le32(&tail[*end + 12]),
                      dir_offset = le32(&tail[*end + 16]);
  if (std::uint64_t(dir_offset) + dir_size > length) return damaged;
  std::vector<unsigned char> dir(dir_size);
  in.seekg(std::streamoff(dir_offset));
  if (!in.read(reinterpret_cast<char*>(dir.data()), std::streamsize(dir_size))) return damaged;
  std::size_t written = 0, at = 0;
  for (std::uint32_t e = 0; e < entries; ++e) {
    if (at + 46 > dir.size() || le32(&dir[at]) != 0x02014b50u) return damaged;
    const unsigned char* h = &dir[at];
    const std::uint32_t method = le16(h + 10), crc = le32(h + 16), packed = le32(h + 20), size = le32(h + 24);
    const std::uint32_t name_len = le16(h + 28), extra_len = le16(h + 30), comment_len = le16(h + 32);
    const std::uint32_t local = le32(h + 42);
    if (at + 46 + name_len > dir.size()) return damaged;
    const std::string name(reinterpret_cast<const char*>(h + 46), name_len);
    at += 46 + name_len + extra_len + comment_len;
    if (name.rfind(member_folder, 0) != 0 || name.back() == '/') continue;
    if (!safeMember(name)) return {ErrorCode::ParseError, zip.string() + ": a member climbs out of its folder"};
    if (packed == 0xffffffffu || size == 0xffffffffu || size > kMaxMemberBytes)
      return {ErrorCode::ParseError, zip.string() + ": " + name + ": too large (zip64) to extract"};
    if (method != 0 && method != 8)
      return {ErrorCode::ParseError, zip.string() + ": " + name + ": compressed by a method other than deflate"};
    unsigned char lh[30];
    in.seekg(std::streamoff(local));
    if (!in.read(reinterpret_cast<char*>(lh), 30) || le32(lh) != 0x04034b50u) return damaged;
    in.seekg(std::streamoff(local + 30 + le16(lh + 26) + le16(lh + 28)));
    std::vector<char> data(packed), bytes(size);
    if (!in.read(data.data(), std::streamsize(packed))) return damaged;
    if (method == 0) {
      if (packed != size) return damaged;
      bytes = std::move(data);
    } else {
      z_stream z{};
      if (inflateInit2(&z, -MAX_WBITS) != Z_OK) return damaged;
      z.next_in = reinterpret_cast<Bytef*>(data.data());
      z.avail_in = packed;
      z.next_out = reinterpret_cast<Bytef*>(bytes.data());
      z.avail_out = size;
      const int done = inflate(&z, Z_FINISH);
      const bool whole = done == Z_STREAM_END && z.total_out == size;
      inflateEnd(&z);
      if (!whole) return {ErrorCode::ParseError, zip.string() + ": " + name + ": does not inflate to its size"};
    }
    if (crc32(0L, reinterpret_cast<const Bytef*>(bytes.data()), uInt(bytes.size())) != crc)
      return {ErrorCode::ParseError, zip.string() + ": " + name + ": its CRC-32 does not match"};
    const fs::path target = destination / name;
    fs::create_directories(target.parent_path(), ec);
    if (Status s = writeAtomically(target, bytes); !s) return s;
    ++written;
  }
  return written;
}

Result<fs::path> sweetHome3dModel(const std::string& spec) {
  const std::size_t slash = spec.find('/');
  const std::string archive = spec.substr(0, slash), member = slash == std::string::npos ? "" : spec.substr(slash + 1);
  if (slash == std::string::npos || archive.empty() || archive == "." || archive == ".." || !safeMember(member) ||
      member.find('/') == std::string::npos)
    return {ErrorCode::InvalidArgument,
            "sweethome3d:" + spec + ": not ARCHIVE.sh3f/FOLDER/MODEL.obj of sweethome3d-furniture"};
  const char* env = std::getenv("CLEAVE_SWEETHOME3D_FURNITURE");
  const fs::path zip = fs::path(env && *env ? env : kSweetHome3dFurniture) / archive;
  const fs::path dir = cacheFolder() / "sweethome3d" / archive;
  const fs::path cached = dir / member;
  const std::string folder = member.substr(0, member.rfind('/') + 1);
  std::error_code ec;
  const fs::path marker = dir / folder / kWholeCorpusMarker;
  if (fs::is_regular_file(cached, ec) && fs::exists(marker, ec)) return cached;
  auto n = extractFromZip(zip, folder, dir);
  if (!n) {
    const bool missing = n.status().code() == ErrorCode::NotFound;
    return {n.status().code(), "sweethome3d:" + spec + ": " + n.status().message() +
                                   (missing ? " (the models come with Debian's sweethome3d-furniture)" : "")};
  }
  if (!fs::is_regular_file(cached, ec))
    return {ErrorCode::NotFound, "sweethome3d:" + spec + ": " + zip.string() + " holds no " + member};
  if (Status s = writeAtomically(marker, {}); !s) return s;
  return cached;
}

fs::path assimpModels() {
  const char* env = std::getenv("CLEAVE_ASSIMP_MODELS");
  return env && *env ? fs::path(env) : fs::path(kAssimpModels);
}

} // namespace cleave::detail

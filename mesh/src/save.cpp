// Mesh writers (OBJ, PLY, STL, GLB) and the atomic file writer they all go through.
#include <cleave/mesh/io.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <bit>
#include <charconv>
#include <cstring>
#include <fstream>
#include <ostream>
#include <unistd.h>

namespace cleave::mesh {

static_assert(std::endian::native == std::endian::little, "the binary writers assume a little-endian host");

Status writeFileAtomically(const std::filesystem::path& path, const std::function<bool(std::ostream&)>& write) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  fs::create_directories(parent, ec);
  if (ec)
    return {ErrorCode::IoError, path.string() + ": cannot create folder " + parent.string() + ": " + ec.message()};
  static std::atomic<unsigned> counter{0};
  const fs::path tmp = parent / ("." + path.filename().string() + ".tmp-" + std::to_string(::getpid()) + "-" +
                                 std::to_string(counter.fetch_add(1)));
  bool ok = false;
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return {ErrorCode::IoError, path.string() + ": cannot write to folder " + parent.string()};
    ok = write(out);
    out.flush();
    ok = ok && out.good();
  }
  if (!ok) {
    fs::remove(tmp, ec);
    return {ErrorCode::IoError, path.string() + ": write failed"};
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message(); // before the clean-up reuses ec
    fs::remove(tmp, ec);
    return {ErrorCode::IoError, path.string() + ": cannot rename temporary file: " + why};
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

bool writePly(const TriangleMesh& mesh, std::ostream& out) {
  out << "ply\nformat binary_little_endian 1.0\ncomment written by cleave\n"
      << "element vertex " << mesh.vertexCount() << "\nproperty double x\nproperty double y\nproperty double z\n"
      << "element face " << mesh.triangleCount() << "\nproperty list uchar int vertex_indices\nend_header\n";
  // assimp's binary PLY reader skips white space after end_header, eating the first data byte when it
  // happens to be one (the low byte of the first x). Start the vertex list at a vertex whose x does not
  // begin with such a byte, and renumber the faces to match: the same mesh, readable everywhere.
  const std::size_t n = mesh.vertexCount();
  auto firstByteIsSpace = [&](std::size_t v) {
    unsigned char b[sizeof(double)];
    const double x = mesh.vertices[v].x();
    std::memcpy(b, &x, sizeof x);
    return b[0] == ' ' || (b[0] >= '\t' && b[0] <= '\r');
  };
  std::size_t first = 0;
  while (first < n && firstByteIsSpace(first)) ++first;
  if (first == n) first = 0; // every x starts with white space: nothing helps (not seen in practice)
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
  return writeGlbContainer(out, doc.dump(), bin);
}

} // namespace

bool writeGlbContainer(std::ostream& out, std::string json, std::string_view bin) {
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

Result<MeshFormat> formatFromExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".obj") return MeshFormat::Obj;
  if (ext == ".ply") return MeshFormat::Ply;
  if (ext == ".stl") return MeshFormat::Stl;
  if (ext == ".glb") return MeshFormat::Glb;
  return {ErrorCode::UnsupportedFormat, path.string() + ": cannot write '" + ext + "' (use .obj, .ply, .stl or .glb)"};
}

Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format) {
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

Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format,
                const FileFrame& frame) {
  const Eigen::Matrix3d to_file = frame.toWorld().transpose();
  if (format == MeshFormat::Glb || to_file.isIdentity()) return saveMesh(mesh, path, format);
  TriangleMesh turned = mesh;
  for (Vec3& v : turned.vertices) v = to_file * v;
  return saveMesh(turned, path, format);
}

Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path) {
  auto format = formatFromExtension(path);
  if (!format) return format.status();
  return saveMesh(mesh, path, format.value());
}

} // namespace cleave::mesh

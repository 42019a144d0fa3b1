// Mesh loading: cleave's OFF reader for .off, assimp for everything else.
#include "polygon.hpp"

#include <cleave/mesh/io.hpp>
#include <cleave/mesh/tolerances.hpp>

#include <assimp/material.h>

#include <assimp/DefaultLogger.hpp>
#include <assimp/Importer.hpp>
#include <assimp/LogStream.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cleave/mesh/detail/internal.hpp>

#include <dlfcn.h>
#include <fcntl.h>
#include <malloc.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <string_view>
#include <system_error>

namespace cleave::mesh {

namespace {

std::string lowerExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

Eigen::Matrix4d toEigen(const aiMatrix4x4& m) {
  Eigen::Matrix4d e;
  e << m.a1, m.a2, m.a3, m.a4, m.b1, m.b2, m.b3, m.b4, m.c1, m.c2, m.c3, m.c4, m.d1, m.d2, m.d3, m.d4;
  return e;
}

// The file's up axis: glTF is y up by specification; assimp's Collada reader turns every file y up
// (from its <up_axis>); an FBX file names its own in the metadata assimp keeps (UpAxis 0, 1, 2 for
// x, y, z, and UpAxisSign). OBJ says nothing, but is y up by convention (conventionalFrame). PLY and
// STL, which say nothing either, are taken as they are.
FileFrame frameOf(const aiScene& scene, const std::string& format) {
  FileFrame f;
  if (format == "obj") {
    f = conventionalFrame(MeshFormat::Obj);
  } else if (format == "gltf" || format == "glb") {
    f.up_axis = 'y', f.from = "gltf", f.metres_per_unit = 1;
  } else if (format == "dae" || format == "zae") {
    f.up_axis = 'y', f.from = "collada", f.metres_per_unit = 1;
  } else if (format == "fbx" && scene.mMetaData) {
    std::int32_t axis = -1, sign = 1;
    if (scene.mMetaData->Get("UpAxis", axis) && axis >= 0 && axis <= 2) {
      scene.mMetaData->Get("UpAxisSign", sign);
      f.up_axis = char('x' + axis), f.up_negative = sign < 0, f.from = "fbx";
    }
    // assimp keeps UnitScaleFactor (centimetres per unit) as a float or a double, by version.
    double unit = 0;
    float unit_f = 0;
    if (!scene.mMetaData->Get("UnitScaleFactor", unit) && scene.mMetaData->Get("UnitScaleFactor", unit_f))
      unit = unit_f;
    if (std::isfinite(unit) && unit > 0) f.metres_per_unit = unit / 100.0;
  }
  return f;
}

// A JSON string literal of `s` (quotes, backslashes and control characters escaped).
std::string jsonString(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char code[8];
      std::snprintf(code, sizeof code, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(c)));
      out += code;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// A node's metadata (glTF's `extras`, FBX's user properties, ...) as JSON text: an object of its
// keys. assimp 5.2 reads a JSON array as a nested table whose every key is the array's own (`parent`)
// or its index: that is an array again. A value that is not finite, or nested deeper than 8, is left
// out.
std::string metadataJson(const aiMetadata& m, int depth, const aiString& parent = aiString()) {
  bool array = depth > 0 && m.mNumProperties > 0;
  for (unsigned i = 0; i < m.mNumProperties && array; ++i)
    array = m.mKeys[i] == parent || m.mKeys[i] == aiString(std::to_string(i));
  std::string out = array ? "[" : "{";
  bool first = true;
  for (unsigned i = 0; i < m.mNumProperties; ++i) {
    const aiMetadataEntry& e = m.mValues[i];
    if (!e.mData) continue; // (a hostile file's entry without its value)
    std::string value;
    char number[40];
    switch (e.mType) {
    case AI_BOOL:
      value = *static_cast<const bool*>(e.mData) ? "true" : "false";
      break;
    case AI_INT32:
      value = std::to_string(*static_cast<const std::int32_t*>(e.mData));
      break;
    case AI_UINT64:
      value = std::to_string(*static_cast<const std::uint64_t*>(e.mData));
      break;
    case AI_FLOAT:
    case AI_DOUBLE: {
      const double x =
          e.mType == AI_FLOAT ? double(*static_cast<const float*>(e.mData)) : *static_cast<const double*>(e.mData);
      if (std::isfinite(x)) std::snprintf(number, sizeof number, "%.17g", x), value = number;
      break;
    }
    case AI_AISTRING:
      value = jsonString(static_cast<const aiString*>(e.mData)->C_Str());
      break;
    case AI_AIVECTOR3D: {
      const aiVector3D& v = *static_cast<const aiVector3D*>(e.mData);
      if (std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z))
        std::snprintf(number, sizeof number, "[%.9g,%.9g,%.9g]", double(v.x), double(v.y), double(v.z)), value = number;
      break;
    }
    case AI_AIMETADATA:
      if (depth < 8) value = metadataJson(*static_cast<const aiMetadata*>(e.mData), depth + 1, m.mKeys[i]);
      break;
    default:
      break;
    }
    if (value.empty()) continue;
    out += first ? "" : ",";
    first = false;
    if (!array) out += jsonString(m.mKeys[i].C_Str()) + ":";
    out += value;
  }
  return out + (array ? "]" : "}");
}

struct AssimpCollector {
  const aiScene* scene;
  const LoadOptions& options;
  LoadedMesh out;
  std::uint32_t next_source = 0;
  std::string error;            ///< empty while all is well
  std::uint32_t mesh_nodes = 0; ///< nodes visited so far that hold a mesh (MeshPart::node_index)
  ErrorCode error_code = ErrorCode::ParseError;
  std::vector<std::array<std::uint32_t, 3>> tris; // scratch, reused for every face
  std::vector<Vec3> corners;
  bool has_normals = false, has_colours = false, has_tangents = false;

  // The scene's materials in glTF's terms; textures named by file (against the model's folder) or
  // embedded ("*N", or a name the scene's textures carry).
  void addMaterials(const std::filesystem::path& folder) {
    for (unsigned i = 0; i < scene->mNumMaterials; ++i) {
      const aiMaterial* mat = scene->mMaterials[i];
      SurfaceMaterial sm;
      aiString name;
      if (mat->Get(AI_MATKEY_NAME, name) == AI_SUCCESS) sm.name = name.C_Str();
      aiColor4D c(0.8f, 0.8f, 0.8f, 1.0f);
      if (mat->Get(AI_MATKEY_BASE_COLOR, c) == AI_SUCCESS || mat->Get(AI_MATKEY_COLOR_DIFFUSE, c) == AI_SUCCESS)
        sm.base_colour = {c.r, c.g, c.b, c.a};
      float opacity = 1;
      if (mat->Get(AI_MATKEY_OPACITY, opacity) == AI_SUCCESS) sm.base_colour[3] = opacity;
      for (float& v : sm.base_colour) v = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 1.0f;
      float metallic = 0, roughness = 0, shininess = 0;
      if (mat->Get(AI_MATKEY_METALLIC_FACTOR, metallic) == AI_SUCCESS && std::isfinite(metallic))
        sm.metallic = std::clamp(metallic, 0.0f, 1.0f);
      if (mat->Get(AI_MATKEY_ROUGHNESS_FACTOR, roughness) == AI_SUCCESS && std::isfinite(roughness))
        sm.roughness = std::clamp(roughness, 0.0f, 1.0f);
      else if (mat->Get(AI_MATKEY_SHININESS, shininess) == AI_SUCCESS && std::isfinite(shininess) && shininess >= 0)
        sm.roughness = std::clamp(std::sqrt(2.0f / (shininess + 2.0f)), 0.0f, 1.0f);
      aiColor3D e(0, 0, 0);
      if (mat->Get(AI_MATKEY_COLOR_EMISSIVE, e) == AI_SUCCESS)
        sm.emissive = {std::clamp(e.r, 0.0f, 1.0f), std::clamp(e.g, 0.0f, 1.0f), std::clamp(e.b, 0.0f, 1.0f)};
      for (float& v : sm.emissive) v = std::isfinite(v) ? v : 0.0f;
      int two = 0;
      if (mat->Get(AI_MATKEY_TWOSIDED, two) == AI_SUCCESS) sm.double_sided = two != 0;
      sm.base_colour_texture = texture(*mat, {aiTextureType_BASE_COLOR, aiTextureType_DIFFUSE}, folder);
      sm.normal_texture = texture(*mat, {aiTextureType_NORMALS}, folder);
      sm.emissive_texture = texture(*mat, {aiTextureType_EMISSIVE}, folder);
      if (out.report.format == "gltf" || out.report.format == "glb") {
        sm.metallic_roughness_texture = texture(*mat, {aiTextureType_UNKNOWN}, folder);
        sm.occlusion_texture = texture(*mat, {aiTextureType_LIGHTMAP}, folder);
      }
      out.attributes.materials.push_back(std::move(sm));
    }
  }

  TextureRef texture(const aiMaterial& mat, std::initializer_list<aiTextureType> types,
                     const std::filesystem::path& folder) {
    TextureRef ref;
    for (aiTextureType type : types) {
      if (mat.GetTextureCount(type) == 0) continue;
      aiString path;
      unsigned uv = 0;
      if (mat.GetTexture(type, 0, &path, nullptr, &uv) != AI_SUCCESS || path.length == 0) continue;
      ref.uv_set = uv < AI_MAX_NUMBER_OF_TEXTURECOORDS ? uv : 0;
      if (const aiTexture* tex = scene->GetEmbeddedTexture(path.C_Str())) {
        if (tex->mHeight == 0 && tex->pcData && tex->mWidth > 0) {
          const auto* p = reinterpret_cast<const std::uint8_t*>(tex->pcData);
          ref.bytes.assign(p, p + tex->mWidth);
          ref.hint = tex->achFormatHint;
        } else if (tex->pcData && tex->mWidth > 0 && tex->mHeight > 0 &&
                   std::uint64_t(tex->mWidth) * tex->mHeight <= (std::uint64_t(1) << 26)) {
          // Raw texels (B, G, R, A bytes each): kept as RGBA rows, named "rgba8" with their size.
          ref.hint = "rgba8:" + std::to_string(tex->mWidth) + "x" + std::to_string(tex->mHeight);
          for (std::size_t k = 0; k < std::size_t(tex->mWidth) * tex->mHeight; ++k) {
            const aiTexel& t = tex->pcData[k];
            ref.bytes.insert(ref.bytes.end(), {t.r, t.g, t.b, t.a});
          }
        }
        if (!ref.bytes.empty()) return ref;
        continue;
      }
      std::string file = path.C_Str();
      std::replace(file.begin(), file.end(), '\\', '/');
      if (file.rfind("file://", 0) == 0) file.erase(0, 7);
      const std::filesystem::path p(file);
      ref.file = (p.is_absolute() ? p : folder / p).lexically_normal();
      return ref;
    }
    return ref;
  }

  void visit(const aiNode* node, const Eigen::Matrix4d& parent, int depth) {
    if (!error.empty() || depth > 256) return; // a cyclic or absurdly deep hierarchy is not a scene
    const Eigen::Matrix4d world = parent * toEigen(node->mTransformation);
    const std::string extras = node->mNumMeshes > 0 && node->mMetaData ? metadataJson(*node->mMetaData, 0) : "";
    for (unsigned k = 0; k < node->mNumMeshes && error.empty(); ++k) {
      if (node->mMeshes[k] >= scene->mNumMeshes) {
        error = "node refers to a missing mesh";
        return;
      }
      addMesh(*scene->mMeshes[node->mMeshes[k]], world, node->mName.C_Str(), extras);
    }
    if (node->mNumMeshes > 0) ++mesh_nodes;
    for (unsigned c = 0; c < node->mNumChildren; ++c) visit(node->mChildren[c], world, depth + 1);
  }

  // One entry per source id in every per-face attribute array: a face of fewer than three corners
  // (a line, a point) keeps its id, so its entry stays zero.
  void addFaceAttributes(const aiMesh& m, const aiFace& face, const Eigen::Matrix3d& normal_turn,
                         const Eigen::Matrix3d& tangent_turn, std::uint32_t base) {
    SurfaceAttributes& a = out.attributes;
    a.corners.emplace_back();
    for (auto& set : a.uv) set.emplace_back();
    a.normal.emplace_back();
    a.colour.emplace_back();
    a.tangent.emplace_back();
    a.material.push_back(m.mMaterialIndex < scene->mNumMaterials ? m.mMaterialIndex : SurfaceAttributes::kNoMaterial);
    if (face.mNumIndices < 3) return;
    for (unsigned c = 0; c < 3; ++c) {
      const unsigned i = face.mIndices[c];
      a.corners.back()[c] = out.mesh.vertices[base + i];
      for (unsigned k = 0; k < a.uv.size(); ++k)
        if (m.mTextureCoords[k]) {
          a.uv[k].back()[2 * c] = m.mTextureCoords[k][i].x;
          a.uv[k].back()[2 * c + 1] = m.mTextureCoords[k][i].y;
        }
      Vec3 n = Vec3::Zero();
      if (m.mNormals) {
        n = normal_turn * Vec3(m.mNormals[i].x, m.mNormals[i].y, m.mNormals[i].z);
        if (!n.allFinite() || !(n.norm() > 1e-12))
          n.setZero();
        else
          n.normalize();
        for (int k = 0; k < 3; ++k) a.normal.back()[3 * c + k] = float(n[k]);
      }
      if (m.mColors[0]) {
        const aiColor4D& col = m.mColors[0][i];
        const float rgba[4] = {col.r, col.g, col.b, col.a};
        for (int k = 0; k < 4; ++k)
          a.colour.back()[4 * c + k] = std::isfinite(rgba[k]) ? std::clamp(rgba[k], 0.0f, 1.0f) : 1.0f;
      } else {
        for (int k = 0; k < 4; ++k) a.colour.back()[4 * c + k] = 1.0f;
      }
      if (m.mTangents && m.mBitangents && n.norm() > 0) {
        Vec3 t = tangent_turn * Vec3(m.mTangents[i].x, m.mTangents[i].y, m.mTangents[i].z);
        const Vec3 b = tangent_turn * Vec3(m.mBitangents[i].x, m.mBitangents[i].y, m.mBitangents[i].z);
        t -= n * n.dot(t); // orthogonal to the normal, as glTF wants it
        if (t.allFinite() && t.norm() > 1e-12 && b.allFinite()) {
          t.normalize();
          for (int k = 0; k < 3; ++k) a.tangent.back()[4 * c + k] = float(t[k]);
          a.tangent.back()[4 * c + 3] = n.cross(t).dot(b) < 0 ? -1.0f : 1.0f;
        }
      }
    }
  }

  void addMesh(const aiMesh& m, const Eigen::Matrix4d& world, const std::string& node_name,
               const std::string& node_extras) {
    TriangleMesh& mesh = out.mesh;
    const Eigen::Matrix3d linear = world.topLeftCorner<3, 3>();
    Eigen::Matrix3d normal_turn = linear.inverse().transpose();
    if (!normal_turn.allFinite()) normal_turn = linear;
    for (unsigned k = 0; k < AI_MAX_NUMBER_OF_TEXTURECOORDS; ++k)
      if (m.mTextureCoords[k] && out.attributes.uv.size() <= k)
        out.attributes.uv.resize(k + 1, std::vector<std::array<float, 6>>(out.attributes.corners.size()));
    has_normals = has_normals || m.mNormals;
    has_colours = has_colours || m.mColors[0];
    has_tangents = has_tangents || (m.mTangents && m.mBitangents);
    const std::uint32_t base = static_cast<std::uint32_t>(mesh.vertices.size());
    const std::uint32_t first_triangle = static_cast<std::uint32_t>(mesh.triangles.size());
    if ((m.mNumVertices > 0 && !m.mVertices) || (m.mNumFaces > 0 && !m.mFaces)) {
      error = "a mesh without its vertex or face arrays";
      return;
    }
    for (unsigned i = 0; i < m.mNumVertices; ++i) {
      const aiVector3D& v = m.mVertices[i];
      const Eigen::Vector4d p = world * Eigen::Vector4d(v.x, v.y, v.z, 1.0);
      Vec3 q = p.head<3>();
      if (p[3] != 1.0 && p[3] != 0.0) q /= p[3];
      if (!q.allFinite()) {
        error = "vertex " + std::to_string(mesh.vertices.size()) + " has a non-finite coordinate";
        error_code = ErrorCode::NonFiniteInput;
        return;
      }
      mesh.vertices.push_back(q);
    }
    for (unsigned f = 0; f < m.mNumFaces; ++f) {
      const aiFace& face = m.mFaces[f];
      ++out.report.faces_read;
      const std::uint32_t source = next_source++;
      if (face.mNumIndices > 0 && !face.mIndices) {
        error = "face " + std::to_string(source) + " has no index array";
        return;
      }
      for (unsigned k = 0; k < std::min(face.mNumIndices, 3u); ++k)
        if (face.mIndices[k] >= m.mNumVertices) {
          error = "face " + std::to_string(source) + " refers to a missing vertex";
          return;
        }
      addFaceAttributes(m, face, normal_turn, linear, base);
      if (face.mNumIndices < 3) {
        ++out.report.non_surface_faces_skipped;
        continue;
      }
      tris.clear();
      corners.clear();
      for (unsigned k = 0; k < face.mNumIndices; ++k) {
        if (face.mIndices[k] >= m.mNumVertices) {
          error = "face " + std::to_string(source) + " refers to a missing vertex";
          return;
        }
        corners.push_back(mesh.vertices[base + face.mIndices[k]]);
      }
      detail::triangulatePolygon(corners, tris); // assimp already triangulated: this is the n == 3 case
      if (face.mNumIndices > 3) ++out.report.polygons_triangulated;
      for (const auto& t : tris) {
        mesh.triangles.push_back({base + face.mIndices[t[0]], base + face.mIndices[t[1]], base + face.mIndices[t[2]]});
        mesh.source.push_back(source);
      }
      if (mesh.triangles.size() > options.max_triangles) {
        error = "too many triangles";
        return;
      }
    }
    std::string name = m.mName.length ? std::string(m.mName.C_Str()) : node_name;
    out.report.parts.push_back({name, first_triangle,
                                static_cast<std::uint32_t>(mesh.triangles.size()) - first_triangle, node_name,
                                mesh_nodes, node_extras});
  }
};

// Collects assimp's warnings and errors, so the load report can say what the reader complained about.
class CollectingStream : public Assimp::LogStream {
public:
  explicit CollectingStream(std::vector<std::string>& out) : out_(out) {}
  void write(const char* message) override {
    std::string m(message);
    // assimp prefixes "Error, T0: " / "Warn,  T0: "; keep only the text.
    if (auto colon = m.find(": "); colon != std::string::npos && colon < 16) m.erase(0, colon + 2);
    while (!m.empty() && (m.back() == '\n' || m.back() == '\r')) m.pop_back();
    if (out_.size() < kMaxNotes && std::find(out_.begin(), out_.end(), m) == out_.end()) out_.push_back(m);
  }
  static constexpr std::size_t kMaxNotes = 20;

private:
  std::vector<std::string>& out_;
};

Result<LoadedMesh> loadWithAssimp(const std::filesystem::path& path, const LoadOptions& options) {
  const std::string name = path.string();
  // assimp's logger is a process-wide singleton.
  static std::mutex logger_mutex;
  std::lock_guard<std::mutex> lock(logger_mutex);
  std::vector<std::string> warnings;
  Assimp::DefaultLogger::create("", Assimp::Logger::NORMAL, 0);
  Assimp::DefaultLogger::get()->attachStream(new CollectingStream(warnings),
                                             Assimp::Logger::Warn | Assimp::Logger::Err);
  struct KillLogger {
    ~KillLogger() { Assimp::DefaultLogger::kill(); }
  } kill_logger;
  Assimp::Importer importer;
  // Points and lines are counted and skipped by the collector, so keep them in the scene.
  const unsigned flags = aiProcess_Triangulate | aiProcess_ValidateDataStructure;
  const aiScene* scene = nullptr;
  bool unvalidated = false;
  try {
    scene = importer.ReadFile(name, flags);
    // assimp 5.2's OBJ reader puts an OBJ file's line and point elements into the faces' mesh without
    // setting their primitive flags, and its own validation then refuses the file. The collector skips
    // faces of fewer than three corners and checks every index itself, so read such a file again
    // without that validation.
    if (!scene && std::string(importer.GetErrorString()).find("mPrimitiveTypes") != std::string::npos) {
      scene = importer.ReadFile(name, aiProcess_Triangulate);
      unvalidated = scene != nullptr;
    }
  } catch (const std::exception& e) {
    return {ErrorCode::ParseError, name + ": " + e.what()};
  }
  if (!scene) {
    std::string why = importer.GetErrorString();
    if (why.empty()) why = "unreadable";
    std::replace(why.begin(), why.end(), '\n', ' ');
    return {ErrorCode::ParseError, name + ": " + why};
  }
  if (!scene->mRootNode || scene->mNumMeshes == 0) return {ErrorCode::EmptyMesh, name + ": the file holds no mesh"};
  AssimpCollector collect{scene, options, {}, 0, {}, 0, ErrorCode::ParseError, {}, {}};
  collect.out.report.reader = "assimp";
  collect.out.report.format = lowerExtension(path);
  if (!collect.out.report.format.empty()) collect.out.report.format.erase(0, 1);
  collect.visit(scene->mRootNode, Eigen::Matrix4d::Identity(), 0);
  if (!collect.error.empty()) return {collect.error_code, name + ": " + collect.error};
  if (options.attributes) collect.addMaterials(path.parent_path());
  LoadedMesh out = std::move(collect.out);
  if (!options.attributes) out.attributes = {};
  if (!collect.has_normals) out.attributes.normal.clear();
  if (!collect.has_colours) out.attributes.colour.clear();
  if (!collect.has_tangents) out.attributes.tangent.clear();
  for (std::string& w : warnings)
    if (!unvalidated || w.find("mPrimitiveTypes") == std::string::npos) out.report.notes.push_back("assimp: " + w);
  if (out.report.non_surface_faces_skipped > 0)
    out.report.notes.push_back(std::to_string(out.report.non_surface_faces_skipped) +
                               " line and point elements dropped; the faces are kept");
  if (out.mesh.triangles.empty())
    return {ErrorCode::EmptyMesh, name + ": no triangles (" + std::to_string(out.report.faces_read) + " faces)"};
  if (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) out.report.notes.push_back("assimp marked the scene incomplete");
  out.report.frame = frameOf(*scene, out.report.format);
  if (out.report.frame.up_axis != 'z' || out.report.frame.up_negative) {
    const Eigen::Matrix3d r = out.report.frame.toWorld();
    for (Vec3& v : out.mesh.vertices) v = r * v;
    out.attributes.transform(Eigen::Affine3d(r));
  }
  if (options.merge_exact_duplicates) out.report.exact_duplicates_merged = detail::mergeExactDuplicates(out.mesh);
  return out;
}

// A plain decimal number: [+-] digits [. digits] [e [+-] digits], with digits on one side of the point.
bool isDecimal(std::string_view t) {
  std::size_t i = 0;
  if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
  std::size_t digits = 0;
  while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  if (i < t.size() && t[i] == '.') {
    ++i;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++digits;
  }
  if (digits == 0) return false;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '+' || t[i] == '-')) ++i;
    std::size_t exp = 0;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) ++i, ++exp;
    if (exp == 0) return false;
  }
  return i == t.size();
}

// assimp 5.2's PLY reader loops forever on a header without end_header: check before handing it over.
// In an ASCII file it also reads what is not a number ("0x41", "-inf") as some index or coordinate and
// drops the face without a word: every token of the body must be a plain decimal number.
Status checkPlyHeader(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string head(64 * 1024, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  const std::size_t end = head.find("end_header");
  if (end == std::string::npos)
    return {ErrorCode::ParseError, path.string() + ": PLY header has no end_header (truncated file?)"};
  // Every row of an element takes at least a byte per property: counts the file cannot hold are
  // refused before assimp allocates for them.
  {
    std::error_code ec;
    const double size = double(std::filesystem::file_size(path, ec));
    std::istringstream header(head.substr(0, end));
    std::string line, element;
    double count = 0, properties = 0, least = 0;
    auto fits = [&] {
      least += count * std::max(properties, 1.0);
      return ec || least <= size;
    };
    auto refused = [&] {
      return Status(ErrorCode::ParseError,
                    path.string() + ": the PLY header claims " + std::to_string(std::uint64_t(count)) + " '" + element +
                        "' rows, more than the file's " + std::to_string(std::uint64_t(size)) + " bytes can hold");
    };
    // Each property's grammar: assimp's reader spins for its whole deadline on a type it does not know
    // ("doubl\xfd"). Lines with other words it takes as comments (Blender 2.47 wrote "Created by
    // Blender3D 247" with no "comment" before it: assimp's Wuson.ply), and so does this check.
    static const std::set<std::string, std::less<>> types = {"char",  "uchar",  "short",   "ushort", "int",   "uint",
                                                             "float", "double", "int8",    "uint8",  "int16", "uint16",
                                                             "int32", "uint32", "float32", "float64"};
    std::size_t number = 0;
    auto bad_line = [&](const std::string& what) {
      return Status(ErrorCode::ParseError, path.string() + ": PLY header line " + std::to_string(number) + ": " + what);
    };
    while (std::getline(header, line)) {
      ++number;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      std::istringstream words(line);
      std::string key;
      words >> key;
      if (key == "property") {
        std::string type, a, b;
        words >> type;
        const bool list = type == "list";
        if (list) words >> a >> b;
        const bool valid = list ? types.count(a) && types.count(b) && words >> type : types.count(type) && words >> a;
        if (!valid) return bad_line("a property is neither 'TYPE NAME' nor 'list TYPE TYPE NAME' with a PLY type");
      }
      if (key == "element") {
        if (!fits()) return refused();
        std::string n;
        words >> element >> n;
        if (!isDecimal(n) || n[0] == '-' || n.find_first_of(".eE") != std::string::npos)
          return {ErrorCode::ParseError, path.string() + ": PLY element '" + element + "' has the count '" + n + "'"};
        count = std::strtod(n.c_str(), nullptr), properties = 0;
      } else if (key == "property") {
        ++properties;
      }
    }
    if (!fits()) return refused();
  }
  if (head.find("format ascii") == std::string::npos || head.find("format ascii") > end) return Status::ok();
  in.clear();
  in.seekg(static_cast<std::streamoff>(end));
  std::string line;
  std::getline(in, line); // the end_header line itself
  std::size_t number = std::size_t(std::count(head.begin(), head.begin() + std::ptrdiff_t(end), '\n')) + 1;
  while (std::getline(in, line)) {
    ++number;
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
      std::size_t j = i;
      while (j < line.size() && !std::isspace(static_cast<unsigned char>(line[j]))) ++j;
      if (j > i && !isDecimal(std::string_view(line).substr(i, j - i)))
        return {ErrorCode::ParseError, path.string() + ": line " + std::to_string(number) + ": '" +
                                           line.substr(i, std::min<std::size_t>(j - i, 40)) +
                                           "' is not a decimal number"};
      i = j;
    }
  }
  return Status::ok();
}

// A binary glTF's header and chunk headers claim sizes that assimp allocates before reading (a 4.7 KB
// file claiming a 2 GiB JSON chunk took 2 GB of memory). Every size is checked against the file's own.
Status checkGlbHeader(const std::filesystem::path& path) {
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  std::ifstream in(path, std::ios::binary);
  std::uint32_t header[3] = {};
  if (ec || !in.read(reinterpret_cast<char*>(header), sizeof header) || header[0] != 0x46546C67u)
    return Status::ok(); // not binary glTF: assimp decides
  const std::string name = path.string();
  if (header[2] > size)
    return {ErrorCode::ParseError, name + ": the glTF header claims " + std::to_string(header[2]) +
                                       " bytes, the file has " + std::to_string(size)};
  std::uintmax_t at = 12;
  while (at + 8 <= header[2]) {
    std::uint32_t chunk[2] = {};
    in.seekg(std::streamoff(at));
    if (!in.read(reinterpret_cast<char*>(chunk), sizeof chunk)) break;
    if (chunk[0] > header[2] - at - 8)
      return {ErrorCode::ParseError, name + ": a glTF chunk claims " + std::to_string(chunk[0]) + " bytes, " +
                                         std::to_string(header[2] - at - 8) + " are left in the file"};
    at += 8 + std::uintmax_t(chunk[0]);
  }
  return Status::ok();
}

// A build instrumented by the sanitizers (and libFuzzer's coverage) runs the reader 10 to 20 times
// slower: its deadline is the same work, not the same wall time (the Collada duck took over 30 s of
// wall time under ASan with four jobs on two cores).
#ifdef CLEAVE_SANITIZED_BUILD
constexpr double kInstrumentedSlowdown = 10;
#else
constexpr double kInstrumentedSlowdown = 1;
#endif

// --- Running assimp in a process of its own ----------------------------------------------------------
// A third-party reader can crash or hang on a hostile file. The helper process writes the result to a
// pipe; the caller enforces a deadline and turns a crash or a timeout into an error.

void putBytes(std::string& buf, const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); }
template <class T> void put(std::string& buf, const T& v) { putBytes(buf, &v, sizeof v); }
void putString(std::string& buf, const std::string& s) {
  put(buf, static_cast<std::uint64_t>(s.size()));
  putBytes(buf, s.data(), s.size());
}

class Reader {
public:
  explicit Reader(const std::string& b) : buf_(b) {}
  template <class T> bool get(T& v) { return bytes(&v, sizeof v); }
  bool bytes(void* p, std::size_t n) {
    if (n > buf_.size() - pos_) return false;
    if (n > 0) std::memcpy(p, buf_.data() + pos_, n); // an empty vector's data() may be null
    pos_ += n;
    return true;
  }
  bool string(std::string& s) {
    std::uint64_t n = 0;
    if (!get(n) || n > buf_.size() - pos_) return false;
    s.assign(buf_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  template <class T> bool vector(std::vector<T>& v) {
    std::uint64_t n = 0;
    if (!get(n) || n > (buf_.size() - pos_) / sizeof(T)) return false;
    v.resize(n);
    return bytes(v.data(), n * sizeof(T));
  }

private:
  const std::string& buf_;
  std::size_t pos_ = 0;
};

std::string serialize(const Result<LoadedMesh>& r) {
  std::string b;
  put(b, static_cast<std::uint8_t>(r.isOk()));
  if (!r.isOk()) {
    put(b, static_cast<std::uint32_t>(r.status().code()));
    putString(b, r.status().message());
    return b;
  }
  const LoadedMesh& m = r.value();
  auto putVec = [&b](const auto& v) {
    put(b, static_cast<std::uint64_t>(v.size()));
    putBytes(b, v.data(), v.size() * sizeof(v[0]));
  };
  putVec(m.mesh.vertices);
  putVec(m.mesh.triangles);
  putVec(m.mesh.source);
  putString(b, m.report.reader);
  putString(b, m.report.format);
  for (std::size_t x : {m.report.faces_read, m.report.polygons_triangulated, m.report.non_surface_faces_skipped,
                        m.report.exact_duplicates_merged})
    put(b, static_cast<std::uint64_t>(x));
  put(b, static_cast<std::uint64_t>(m.report.parts.size()));
  for (const MeshPart& p : m.report.parts) {
    putString(b, p.name);
    put(b, p.first_triangle);
    put(b, p.triangle_count);
    putString(b, p.node);
    put(b, p.node_index);
    putString(b, p.node_extras);
  }
  put(b, m.report.frame.up_axis);
  put(b, static_cast<std::uint8_t>(m.report.frame.up_negative));
  putString(b, m.report.frame.from);
  put(b, m.report.frame.metres_per_unit);
  put(b, static_cast<std::uint64_t>(m.report.notes.size()));
  for (const std::string& n : m.report.notes) putString(b, n);
  const SurfaceAttributes& a = m.attributes;
  putVec(a.corners);
  put(b, static_cast<std::uint64_t>(a.uv.size()));
  for (const auto& set : a.uv) putVec(set);
  putVec(a.normal);
  putVec(a.colour);
  putVec(a.tangent);
  putVec(a.material);
  put(b, static_cast<std::uint64_t>(a.materials.size()));
  for (const SurfaceMaterial& sm : a.materials) {
    putString(b, sm.name);
    putVec(sm.base_colour);
    put(b, sm.metallic);
    put(b, sm.roughness);
    putVec(sm.emissive);
    put(b, static_cast<std::uint8_t>(sm.double_sided));
    for (const TextureRef* t : sm.textures()) {
      putString(b, t->file);
      putVec(t->bytes);
      putString(b, t->hint);
      put(b, t->uv_set);
    }
  }
  return b;
}

Result<LoadedMesh> deserialize(const std::string& b, const std::string& name) {
  Reader in(b);
  const Result<LoadedMesh> corrupt(ErrorCode::ParseError, name + ": reader process returned a corrupt result");
  std::uint8_t ok = 0;
  if (!in.get(ok)) return corrupt;
  if (!ok) {
    std::uint32_t code = 0;
    std::string message;
    if (!in.get(code) || !in.string(message)) return corrupt;
    return {static_cast<ErrorCode>(code), message};
  }
  LoadedMesh m;
  if (!in.vector(m.mesh.vertices) || !in.vector(m.mesh.triangles) || !in.vector(m.mesh.source) ||
      !in.string(m.report.reader) || !in.string(m.report.format))
    return corrupt;
  std::uint64_t counts[4], n = 0;
  for (auto& c : counts)
    if (!in.get(c)) return corrupt;
  m.report.faces_read = counts[0];
  m.report.polygons_triangulated = counts[1];
  m.report.non_surface_faces_skipped = counts[2];
  m.report.exact_duplicates_merged = counts[3];
  if (!in.get(n)) return corrupt;
  for (std::uint64_t i = 0; i < n; ++i) {
    MeshPart p;
    if (!in.string(p.name) || !in.get(p.first_triangle) || !in.get(p.triangle_count) || !in.string(p.node) ||
        !in.get(p.node_index) || !in.string(p.node_extras))
      return corrupt;
    m.report.parts.push_back(std::move(p));
  }
  std::uint8_t negative = 0;
  if (!in.get(m.report.frame.up_axis) || !in.get(negative) || !in.string(m.report.frame.from) ||
      !in.get(m.report.frame.metres_per_unit))
    return corrupt;
  m.report.frame.up_negative = negative != 0;
  if (!in.get(n)) return corrupt;
  for (std::uint64_t i = 0; i < n; ++i) {
    std::string s;
    if (!in.string(s)) return corrupt;
    m.report.notes.push_back(std::move(s));
  }
  SurfaceAttributes& a = m.attributes;
  if (!in.vector(a.corners) || !in.get(n) || n > AI_MAX_NUMBER_OF_TEXTURECOORDS) return corrupt;
  a.uv.resize(n);
  for (auto& set : a.uv)
    if (!in.vector(set)) return corrupt;
  if (!in.vector(a.normal) || !in.vector(a.colour) || !in.vector(a.tangent) || !in.vector(a.material) || !in.get(n) ||
      n > b.size())
    return corrupt;
  a.materials.resize(n);
  for (SurfaceMaterial& sm : a.materials) {
    std::vector<float> base, emissive;
    std::uint8_t two = 0;
    if (!in.string(sm.name) || !in.vector(base) || base.size() != 4 || !in.get(sm.metallic) || !in.get(sm.roughness) ||
        !in.vector(emissive) || emissive.size() != 3 || !in.get(two))
      return corrupt;
    std::copy(base.begin(), base.end(), sm.base_colour.begin());
    std::copy(emissive.begin(), emissive.end(), sm.emissive.begin());
    sm.double_sided = two != 0;
    for (TextureRef* t : sm.textures()) {
      std::string file;
      if (!in.string(file) || !in.vector(t->bytes) || !in.string(t->hint) || !in.get(t->uv_set)) return corrupt;
      t->file = file;
    }
  }
  if (!isStructurallyValid(m.mesh) || !a.valid()) return corrupt;
  return m;
}

// assimp's OBJ reader allocates and clears two 16 MiB buffers per file (its stream cache and its line
// buffer), whatever the file's size: some 8,000 page faults, about 40 ms of a small model's load on a
// 2-core virtual machine. The reader's own process therefore grows its heap once, up front, marks it
// for transparent huge pages and keeps it: the buffers land on it and fault 2 MiB at a time. Where the
// kernel offers no huge pages, the advice is ignored and nothing else changes.
void prepareReaderHeap() {
  constexpr std::size_t kBlock = std::size_t(20) << 20, kHuge = std::size_t(2) << 20;
  // glibc's largest mmap threshold (32 MiB): blocks this size come from the heap, not maps of their
  // own, and freed memory stays in the heap.
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);
  ::mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // Two blocks, side by side at the top of the heap: room for both buffers once freed.
  void* a = std::malloc(kBlock);
  void* b = std::malloc(kBlock);
  if (a && b) {
    const auto lo = std::min(reinterpret_cast<std::uintptr_t>(a), reinterpret_cast<std::uintptr_t>(b));
    const auto hi = std::max(reinterpret_cast<std::uintptr_t>(a), reinterpret_cast<std::uintptr_t>(b)) + kBlock;
    const auto begin = (lo + kHuge - 1) & ~(kHuge - 1), end = hi & ~(kHuge - 1);
    if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
  }
  std::free(b);
  std::free(a);
}

// --- The reader helper --------------------------------------------------------------------------------
// assimp runs in its own process, `cleave-reader` (readerHelperMain), started with posix_spawn: the
// helper is a fresh program, not a fork of the caller. Forking the caller would copy a process that may
// run TBB's (or the host application's) threads, and the child would then allocate and take locks that
// some other thread held at the moment of the fork: it hung on ASan's allocator lock in the sanitizer
// suite. posix_spawn runs nothing in the child before the exec, so it is safe from any thread.

// The helper's argument list: a protocol word (a helper from another build refuses it), the caller's
// pid, the file and the options the reader uses.
constexpr const char* kHelperProtocol = "cleave-reader-1";
constexpr const char* kHelperEnv = "CLEAVE_READER";

// Where the helper lies relative to the library (or, linked statically, the program) that holds this
// code: the build tree is laid out like an installed prefix, so one relative path serves both.
std::vector<std::filesystem::path> helperCandidates() {
  if (const char* given = std::getenv(kHelperEnv); given && *given) return {std::filesystem::path(given)};
  static const std::filesystem::path here = [] {
    Dl_info info{};
    if (::dladdr(reinterpret_cast<const void*>(&detail::readerHelperMain), &info) == 0 || !info.dli_fname)
      return std::filesystem::path();
    std::error_code ec;
    const std::filesystem::path self = std::filesystem::canonical(info.dli_fname, ec);
    return ec ? std::filesystem::path() : self.parent_path();
  }();
  if (here.empty()) return {};
  return {here / CLEAVE_READER_FROM_LIBDIR, here / CLEAVE_READER_FROM_BINDIR};
}

std::optional<std::filesystem::path> findHelper() {
  std::error_code ec; // (the throwing overload would make an unreadable folder an exception)
  for (const std::filesystem::path& p : helperCandidates())
    if (::access(p.c_str(), X_OK) == 0 && std::filesystem::is_regular_file(p, ec)) return p;
  return std::nullopt;
}

// Runs the helper on `path` and reads its result, within the deadline. The helper's standard input and
// error are /dev/null (some readers print complaints of their own: OpenGEX's "nullptr returned by
// creating DDLNode."); what matters comes back through the pipe and assimp's logger.
Result<LoadedMesh> runHelper(const std::filesystem::path& helper, const std::filesystem::path& path,
                             const LoadOptions& options) {
  const std::string name = path.string();
  int fds[2];
  // Close-on-exec, so that a helper another thread spawns at the same time does not hold this pipe open.
  if (::pipe2(fds, O_CLOEXEC) != 0)
    return {ErrorCode::ParseError, name + ": cannot start the reader: pipe: " + std::strerror(errno)};
  posix_spawn_file_actions_t actions;
  posix_spawnattr_t attributes;
  ::posix_spawn_file_actions_init(&actions);
  ::posix_spawnattr_init(&attributes);
  ::posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  ::posix_spawn_file_actions_adddup2(&actions, fds[1], STDOUT_FILENO);
  ::posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  // The caller may block signals or catch them (the CLI's clean-up handlers); the helper starts with
  // none blocked and every one at its default, so SIGINT, SIGTERM and the deadline's SIGKILL end it.
  sigset_t none, all;
  sigemptyset(&none);
  sigfillset(&all);
  ::posix_spawnattr_setsigmask(&attributes, &none);
  ::posix_spawnattr_setsigdefault(&attributes, &all);
  ::posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  const std::string parent = std::to_string(::getpid()), merge = options.merge_exact_duplicates ? "1" : "0",
                    limit = std::to_string(options.max_triangles), attrs = options.attributes ? "1" : "0";
  std::string program = helper.string(), file = name;
  std::vector<char*> argv = {program.data(),
                             const_cast<char*>(kHelperProtocol),
                             const_cast<char*>(parent.c_str()),
                             file.data(),
                             const_cast<char*>(merge.c_str()),
                             const_cast<char*>(limit.c_str()),
                             const_cast<char*>(attrs.c_str()),
                             nullptr};
  pid_t pid = -1;
  const int spawned = ::posix_spawn(&pid, program.c_str(), &actions, &attributes, argv.data(), environ);
  ::posix_spawn_file_actions_destroy(&actions);
  ::posix_spawnattr_destroy(&attributes);
  ::close(fds[1]);
  if (spawned != 0) {
    ::close(fds[0]);
    return {ErrorCode::ParseError, name + ": cannot start the reader " + program + ": " + std::strerror(spawned)};
  }
  std::string bytes;
  const double allowed = options.reader_timeout_seconds * kInstrumentedSlowdown;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(allowed);
  bool timed_out = false;
  char chunk[1 << 16];
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{fds[0], POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t r = ::read(fds[0], chunk, sizeof chunk);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    bytes.append(chunk, static_cast<std::size_t>(r));
  }
  ::close(fds[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) {
    char seconds[32];
    std::snprintf(seconds, sizeof seconds, "%g", allowed);
    return {ErrorCode::ParseError, name + ": the reader did not finish within " + seconds + " s (malformed file?)"};
  }
  if (WIFSIGNALED(status))
    return {ErrorCode::ParseError,
            name + ": the reader crashed on this file (signal " + std::to_string(WTERMSIG(status)) + ")"};
  if (bytes.empty())
    return {ErrorCode::ParseError, name + ": the reader " + program + " gave no result (exit status " +
                                       std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) + ")"};
  return deserialize(bytes, name);
}

Result<LoadedMesh> loadWithAssimpIsolated(const std::filesystem::path& path, const LoadOptions& options) {
  if (const std::optional<std::filesystem::path> helper = findHelper()) return runHelper(*helper, path, options);
  // No helper beside the library (a copied library, a moved program): read here, unguarded, and say so.
  Result<LoadedMesh> read = loadWithAssimp(path, options);
  if (read) {
    std::string looked;
    for (const std::filesystem::path& p : helperCandidates()) looked += (looked.empty() ? "" : ", ") + p.string();
    read->report.notes.push_back("the reader ran in this process, without a deadline: its helper cleave-reader is "
                                 "not at " +
                                 (looked.empty() ? std::string("any known place") : looked) + " (set " + kHelperEnv +
                                 " to its path)");
  }
  return read;
}

// True when the file starts (after blank lines and comments) with an OFF keyword, whatever its name.
bool looksLikeOff(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  for (int i = 0; i < 64 && std::getline(in, line); ++i) {
    const auto start = line.find_first_not_of(" \t\r");
    if (start == std::string::npos || line[start] == '#') continue;
    const auto end = line.find_first_of(" \t\r", start);
    const std::string word = line.substr(start, end == std::string::npos ? std::string::npos : end - start);
    return word.size() >= 3 && word.size() <= 9 && word.ends_with("OFF") &&
           word.find_first_not_of("STCN4nOF") == std::string::npos;
  }
  return false;
}

} // namespace

int detail::readerHelperMain(int argc, char** argv) {
  if (argc != 7 || std::string_view(argv[1]) != kHelperProtocol) {
    std::fprintf(stderr,
                 "cleave-reader: cleave's mesh reader helper, started by libcleave_mesh (protocol %s); "
                 "not a command to run by hand\n",
                 kHelperProtocol);
    return 2;
  }
  // Die with the caller: a reader left spinning on a hostile file must not outlive the program that
  // started it (a caller killed by SIGKILL cannot kill it on its way out).
  ::prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (std::to_string(::getppid()) != argv[2]) return 3; // the caller died before the line above
  LoadOptions options;
  options.isolate_reader = false;
  options.merge_exact_duplicates = std::string_view(argv[4]) == "1";
  options.max_triangles = std::strtoull(argv[5], nullptr, 10);
  options.attributes = std::string_view(argv[6]) == "1";
  prepareReaderHeap();
  std::string bytes;
  try {
    bytes = serialize(loadWithAssimp(argv[3], options));
  } catch (...) {
    bytes = serialize(Result<LoadedMesh>(ErrorCode::ParseError, std::string(argv[3]) + ": the reader failed"));
  }
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(STDOUT_FILENO, bytes.data() + done, bytes.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return 4;
    done += static_cast<std::size_t>(w);
  }
  return 0;
}

Eigen::Matrix3d upToWorld(char axis, bool negative) {
  Eigen::Matrix3d r;
  const double s = negative ? -1 : 1;
  switch (axis) {
  case 'y': // (x, y, z) → (x, −z, y) for +y; (x, z, −y) for −y
    r << 1, 0, 0, 0, 0, -s, 0, s, 0;
    return r;
  case 'x': // (x, y, z) → (−z, y, x) for +x; (z, y, −x) for −x
    r << 0, 0, -s, 0, 1, 0, s, 0, 0;
    return r;
  case 'z': // identity for +z; a half turn about x for −z
    r << 1, 0, 0, 0, s, 0, 0, 0, s;
    return r;
  default:
    return Eigen::Matrix3d::Identity();
  }
}

Eigen::Matrix3d worldToGltf() { return upToWorld('y', false).transpose(); }

Eigen::Matrix3d FileFrame::toWorld() const { return upToWorld(up_axis, up_negative); }

std::string FileFrame::upName() const { return std::string(up_negative ? "-" : "+") + up_axis; }

FileFrame conventionalFrame(MeshFormat format) {
  FileFrame f;
  if (format == MeshFormat::Obj) f.up_axis = 'y', f.from = "obj convention";
  if (format == MeshFormat::Glb) f.up_axis = 'y', f.from = "gltf", f.metres_per_unit = 1;
  return f;
}

Result<FileFrame> parseUp(const std::string& up) {
  if (up.size() != 2 || (up[0] != '+' && up[0] != '-') || up[1] < 'x' || up[1] > 'z')
    return {ErrorCode::InvalidArgument, "up axis '" + up + "' is not one of +x, -x, +y, -y, +z, -z"};
  FileFrame f;
  f.up_axis = up[1], f.up_negative = up[0] == '-', f.from = "given";
  return f;
}

void reorient(LoadedMesh& loaded, const FileFrame& frame) {
  const Eigen::Matrix3d r = frame.toWorld() * loaded.report.frame.toWorld().transpose();
  if (!r.isIdentity()) {
    for (Vec3& v : loaded.mesh.vertices) v = r * v;
    loaded.attributes.transform(Eigen::Affine3d(r));
  }
  const double metres_per_unit = loaded.report.frame.metres_per_unit;
  loaded.report.frame = frame;
  if (loaded.report.frame.metres_per_unit == 0) loaded.report.frame.metres_per_unit = metres_per_unit;
}

LoadedMesh::LoadedMesh() = default;
LoadedMesh::~LoadedMesh() = default;
LoadedMesh::LoadedMesh(const LoadedMesh&) = default;
LoadedMesh::LoadedMesh(LoadedMesh&&) noexcept = default;
LoadedMesh& LoadedMesh::operator=(const LoadedMesh&) = default;
LoadedMesh& LoadedMesh::operator=(LoadedMesh&&) noexcept = default;

Result<LoadedMesh> loadMesh(const std::string& file, const LoadOptions& options) {
  const std::filesystem::path path(file);
  const std::string& name = file;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    if (ec && ec != std::errc::no_such_file_or_directory)
      return {ErrorCode::NotFound, name + ": cannot reach the file: " + ec.message()}; // a link loop, no permission
    return {ErrorCode::NotFound, name + ": no such file"};
  }
  if (std::filesystem::is_directory(path, ec)) return {ErrorCode::NotFound, name + ": is a directory, not a mesh file"};
  // A device (/dev/zero reads without end) or a FIFO (blocks until a writer comes) is refused before
  // it is opened; a symbolic link is followed to what it names.
  if (!std::filesystem::is_regular_file(path, ec))
    return {ErrorCode::NotFound, name + ": not a regular file (a device, FIFO or socket), not a mesh file"};
  if (std::filesystem::file_size(path, ec) == 0 && !ec) return {ErrorCode::EmptyMesh, name + ": empty file"};
  std::optional<FileFrame> given;
  if (!options.up.empty()) {
    auto up = parseUp(options.up);
    if (!up) return {up.status().code(), name + ": " + up.status().message()};
    given = up.value();
  }
  try {
    Result<LoadedMesh> read = [&]() -> Result<LoadedMesh> {
      if (lowerExtension(path) == ".off" || looksLikeOff(path)) {
        std::ifstream in(path, std::ios::binary);
        if (!in) return {ErrorCode::NotFound, name + ": cannot open: " + std::strerror(errno)};
        return readOff(in, name, options);
      }
      if (std::ifstream probe(path, std::ios::binary); !probe)
        return {ErrorCode::NotFound, name + ": cannot open: " + std::strerror(errno)};
      if (lowerExtension(path) == ".ply")
        if (Status s = checkPlyHeader(path); !s) return s;
      if (Status s = checkGlbHeader(path); !s) return s;
      return options.isolate_reader ? loadWithAssimpIsolated(path, options) : loadWithAssimp(path, options);
    }();
    if (read && given) reorient(read.value(), *given);
    if (read) {
      const std::vector<Vec3>& vs = read->mesh.vertices;
      for (std::size_t i = 0; i < vs.size(); ++i)
        if (vs[i].cwiseAbs().maxCoeff() > kMaxCoordinate) {
          char at[96];
          std::snprintf(at, sizeof at, "(%.3g, %.3g, %.3g)", vs[i].x(), vs[i].y(), vs[i].z());
          return {ErrorCode::NonFiniteInput, name + ": vertex " + std::to_string(i) + " lies at " + at +
                                                 ", beyond the +-1e15 that cleave's volumes and inertia can hold; "
                                                 "rescale the file"};
        }
    }
    return read;
  } catch (const std::bad_alloc&) {
    return {ErrorCode::ParseError, name + ": out of memory while reading (corrupt counts?)"};
  }
}

} // namespace cleave::mesh

// Mesh loading: cleave's OFF reader for .off, assimp for everything else.
#include "polygon.hpp"

#include <cleave/mesh/io.hpp>

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <fstream>
#include <system_error>

namespace cleave::mesh {

namespace {

std::string lowerExtension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

Eigen::Matrix4d toEigen(const aiMatrix4x4& m) {
  Eigen::Matrix4d e;
  e << m.a1, m.a2, m.a3, m.a4, m.b1, m.b2, m.b3, m.b4, m.c1, m.c2, m.c3, m.c4, m.d1, m.d2, m.d3, m.d4;
  return e;
}

struct AssimpCollector {
  const aiScene* scene;
  const LoadOptions& options;
  LoadedMesh out;
  std::uint32_t next_source = 0;
  std::string error;

  void visit(const aiNode* node, const Eigen::Matrix4d& parent, int depth) {
    if (!error.empty() || depth > 256) return; // a cyclic or absurdly deep hierarchy is not a scene
    const Eigen::Matrix4d world = parent * toEigen(node->mTransformation);
    for (unsigned k = 0; k < node->mNumMeshes && error.empty(); ++k) {
      if (node->mMeshes[k] >= scene->mNumMeshes) {
        error = "node refers to a missing mesh";
        return;
      }
      addMesh(*scene->mMeshes[node->mMeshes[k]], world, node->mName.C_Str());
    }
    for (unsigned c = 0; c < node->mNumChildren; ++c) visit(node->mChildren[c], world, depth + 1);
  }

  void addMesh(const aiMesh& m, const Eigen::Matrix4d& world, const std::string& node_name) {
    TriangleMesh& mesh = out.mesh;
    const std::uint32_t base = static_cast<std::uint32_t>(mesh.vertices.size());
    const std::uint32_t first_triangle = static_cast<std::uint32_t>(mesh.triangles.size());
    for (unsigned i = 0; i < m.mNumVertices; ++i) {
      const aiVector3D& v = m.mVertices[i];
      const Eigen::Vector4d p = world * Eigen::Vector4d(v.x, v.y, v.z, 1.0);
      Vec3 q = p.head<3>();
      if (p[3] != 1.0 && p[3] != 0.0) q /= p[3];
      if (!q.allFinite()) {
        error = "vertex " + std::to_string(mesh.vertices.size()) + " has a non-finite coordinate";
        return;
      }
      mesh.vertices.push_back(q);
    }
    for (unsigned f = 0; f < m.mNumFaces; ++f) {
      const aiFace& face = m.mFaces[f];
      ++out.report.faces_read;
      const std::uint32_t source = next_source++;
      if (face.mNumIndices < 3) {
        ++out.report.non_surface_faces_skipped;
        continue;
      }
      std::vector<std::array<std::uint32_t, 3>> tris;
      std::vector<Vec3> corners;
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
    out.report.parts.push_back({name, first_triangle, static_cast<std::uint32_t>(mesh.triangles.size()) - first_triangle});
  }
};

Result<LoadedMesh> loadWithAssimp(const std::filesystem::path& path, const LoadOptions& options) {
  const std::string name = path.string();
  Assimp::Importer importer;
  // Points and lines are counted and skipped by the collector, so keep them in the scene.
  const unsigned flags = aiProcess_Triangulate | aiProcess_ValidateDataStructure;
  const aiScene* scene = nullptr;
  try {
    scene = importer.ReadFile(name, flags);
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
  AssimpCollector collect{scene, options, {}, 0, {}};
  collect.out.report.reader = "assimp";
  collect.out.report.format = lowerExtension(path).substr(1);
  collect.visit(scene->mRootNode, Eigen::Matrix4d::Identity(), 0);
  if (!collect.error.empty()) {
    const ErrorCode code = collect.error.find("non-finite") != std::string::npos ? ErrorCode::NonFiniteInput : ErrorCode::ParseError;
    return {code, name + ": " + collect.error};
  }
  LoadedMesh out = std::move(collect.out);
  if (out.mesh.triangles.empty())
    return {ErrorCode::EmptyMesh, name + ": no triangles (" + std::to_string(out.report.faces_read) + " faces)"};
  if (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) out.report.notes.push_back("assimp marked the scene incomplete");
  if (options.merge_exact_duplicates) out.report.exact_duplicates_merged = detail::mergeExactDuplicates(out.mesh);
  return out;
}

} // namespace

Result<LoadedMesh> loadMesh(const std::filesystem::path& path, const LoadOptions& options) {
  const std::string name = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return {ErrorCode::NotFound, name + ": no such file"};
  if (std::filesystem::is_directory(path, ec)) return {ErrorCode::NotFound, name + ": is a directory, not a mesh file"};
  if (std::filesystem::file_size(path, ec) == 0 && !ec) return {ErrorCode::EmptyMesh, name + ": empty file"};
  try {
    if (lowerExtension(path) == ".off") {
      std::ifstream in(path, std::ios::binary);
      if (!in) return {ErrorCode::NotFound, name + ": cannot open"};
      return readOff(in, name, options);
    }
    return loadWithAssimp(path, options);
  } catch (const std::bad_alloc&) {
    return {ErrorCode::ParseError, name + ": out of memory while reading (corrupt counts?)"};
  }
}

} // namespace cleave::mesh

// Shared helpers for cleave's tests: corpus paths, scratch folders, procedural mesh damage.
#pragma once

#include <cleave/mesh/io.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <gtest/gtest.h>

#include <deque>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace cleave::test {

inline std::filesystem::path cgalMesh(const std::string& name) {
  return std::filesystem::path(CLEAVE_CGAL_MESHES) / name;
}
inline std::filesystem::path assimpModels() { return CLEAVE_ASSIMP_MODELS; }

/// A fresh, empty scratch folder for one test, under the running test's own folder: ctest runs the
/// tests of one binary as parallel processes, and two that asked for the same name removed each
/// other's folder (a scene test failed with "cannot create directories: File exists").
inline std::filesystem::path scratch(const std::string& name) {
  std::filesystem::path dir(CLEAVE_TEST_TMP);
  if (const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info())
    dir /= std::string(info->test_suite_name()) + "." + info->name();
  dir /= name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline void writeText(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

inline std::string readText(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

/// Loads a corpus mesh or fails the test.
inline mesh::TriangleMesh loadOrFail(const std::filesystem::path& p) {
  auto r = mesh::loadMesh(p);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return r.isOk() ? std::move(r.value().mesh) : mesh::TriangleMesh{};
}

/// Indices of about `fraction` of the triangles forming one edge-connected patch grown from `seed`.
inline std::vector<std::uint32_t> growPatch(const mesh::TriangleMesh& m, std::uint32_t seed, double fraction) {
  std::vector<std::vector<std::uint32_t>> by_vertex(m.vertexCount());
  for (std::uint32_t t = 0; t < m.triangleCount(); ++t)
    for (std::uint32_t v : m.triangles[t]) by_vertex[v].push_back(t);
  const std::size_t want = static_cast<std::size_t>(fraction * m.triangleCount());
  std::vector<char> taken(m.triangleCount(), 0);
  std::vector<std::uint32_t> out;
  std::deque<std::uint32_t> queue{seed};
  taken[seed] = 1;
  while (!queue.empty() && out.size() < want) {
    const std::uint32_t t = queue.front();
    queue.pop_front();
    out.push_back(t);
    for (std::uint32_t v : m.triangles[t])
      for (std::uint32_t n : by_vertex[v])
        if (!taken[n]) taken[n] = 1, queue.push_back(n);
  }
  return out;
}

// The box [lo, hi] as a closed mesh.
inline mesh::TriangleMesh box(const mesh::Vec3& lo, const mesh::Vec3& hi) {
  mesh::TriangleMesh m = mesh::makeBox(hi - lo);
  for (mesh::Vec3& v : m.vertices) v += 0.5 * (lo + hi);
  return m;
}

// Appends b to a as further parts of one soup (no vertex shared), numbering b's faces after a's.
inline void append(mesh::TriangleMesh& a, const mesh::TriangleMesh& b) {
  const auto base = std::uint32_t(a.vertices.size());
  const auto faces = std::uint32_t(a.triangles.size());
  a.vertices.insert(a.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (std::size_t t = 0; t < b.triangles.size(); ++t) {
    a.triangles.push_back({b.triangles[t][0] + base, b.triangles[t][1] + base, b.triangles[t][2] + base});
    a.source.push_back(faces + std::uint32_t(t));
  }
}

// The box [lo, hi] without its top face (z = hi.z): a bin, open on purpose.
inline mesh::TriangleMesh openBox(const mesh::Vec3& lo, const mesh::Vec3& hi) {
  const mesh::TriangleMesh b = box(lo, hi);
  mesh::TriangleMesh m;
  m.vertices = b.vertices;
  for (std::size_t t = 0; t < b.triangleCount(); ++t) {
    bool top = true;
    for (auto v : b.triangles[t]) top = top && b.vertices[v].z() == hi.z();
    if (top) continue;
    m.triangles.push_back(b.triangles[t]);
    m.source.push_back(std::uint32_t(m.source.size()));
  }
  return m;
}

} // namespace cleave::test

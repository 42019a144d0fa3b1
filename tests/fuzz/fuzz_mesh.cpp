// libFuzzer target: the mesh readers. The first byte picks the format (by file extension); the rest
// is the file. The reader runs in this process, so that the conversion from assimp's scene and
// cleave's own header checks and OFF reader are instrumented and watched by the sanitizers. A loaded
// mesh then goes through the diagnostics and the repair, which every command runs next.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/repair.hpp>

#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

constexpr std::array<const char*, 8> kExtensions = {".off", ".ply", ".stl", ".obj", ".gltf", ".glb", ".dae", ""};

const std::filesystem::path& scratch(std::size_t k) {
  static const std::array<std::filesystem::path, kExtensions.size()> paths = [] {
    std::array<std::filesystem::path, kExtensions.size()> p;
    const std::filesystem::path dir = std::filesystem::temp_directory_path();
    for (std::size_t i = 0; i < p.size(); ++i)
      p[i] = dir / ("cleave-fuzz-" + std::to_string(::getpid()) + "-input" + kExtensions[i]);
    return p;
  }();
  return paths[k];
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::filesystem::path& path = scratch(data[0] % kExtensions.size());
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), std::streamsize(size - 1));
  }
  cleave::mesh::LoadOptions options;
  options.isolate_reader = false;
  options.max_triangles = 1u << 20;
  auto loaded = cleave::mesh::loadMesh(path, options);
  std::filesystem::remove(path);
  if (!loaded) {
    // Every failure names the file, on one line.
    const std::string& m = loaded.status().message();
    if (m.find(path.string()) == std::string::npos || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "a failure without the file's name or on more than one line: %s\n", m.c_str());
      std::abort();
    }
    return 0;
  }
  const cleave::mesh::TriangleMesh& mesh = loaded->mesh;
  for (const cleave::mesh::Vec3& v : mesh.vertices)
    if (!v.allFinite()) {
      std::fprintf(stderr, "a loaded vertex is not finite\n");
      std::abort();
    }
  if (mesh.triangleCount() > 4096) return 0; // keep each input quick: the stages' cost is not the target
  const cleave::mesh::MeshDiagnostics d = cleave::mesh::diagnose(mesh);
  if (!std::isfinite(d.signed_volume) || !std::isfinite(d.surface_area) || !std::isfinite(d.weld_tolerance)) {
    std::fprintf(stderr, "the diagnostics of a loaded mesh are not finite\n");
    std::abort();
  }
  auto repaired = cleave::mesh::repair(mesh);
  if (repaired)
    for (const cleave::mesh::Vec3& v : repaired->mesh.vertices)
      if (!v.allFinite()) {
        std::fprintf(stderr, "a repaired vertex is not finite\n");
        std::abort();
      }
  return 0;
}

// The independent reference for bench/assets.sh: the volume of { p : w(p) > 1/2 } of a mesh file's
// soup as repair leaves it (welded, each part oriented; no solid extraction, no hole fill), by Monte
// Carlo over its bounding box,
// with the exact O(n) winding-number sum (mesh::windingNumber), not the hierarchical one the pipeline
// uses. Prints one JSON line: volume, its standard error, samples, triangles, seconds.
// usage: winding_volume MESH [SAMPLES=6000] [SEED=1]
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>

#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: winding_volume MESH [SAMPLES] [SEED]\n");
    return 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t samples = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 6000;
  const std::uint64_t seed = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1;
  auto loaded = cleave::mesh::loadMesh(argv[1]);
  if (!loaded) {
    std::fprintf(stderr, "winding_volume: %s\n", loaded.status().message().c_str());
    return 1;
  }
  auto repaired = cleave::mesh::repair(loaded->mesh);
  if (!repaired) {
    std::fprintf(stderr, "winding_volume: %s: %s\n", argv[1], repaired.status().message().c_str());
    return 1;
  }
  const cleave::mesh::TriangleMesh& m = repaired->mesh;
  const cleave::mesh::Aabb box = cleave::mesh::referencedBounds(m);
  const cleave::mesh::Vec3 e = box.extent();
  std::mt19937_64 rng(seed);
  std::vector<cleave::mesh::Vec3> points(samples);
  for (auto& p : points) {
    const double x = double(rng() >> 11) * 0x1.0p-53, y = double(rng() >> 11) * 0x1.0p-53,
                 z = double(rng() >> 11) * 0x1.0p-53;
    p = box.min + cleave::mesh::Vec3(x * e.x(), y * e.y(), z * e.z());
  }
  std::vector<char> inside(samples, 0);
  tbb::parallel_for(std::size_t(0), samples,
                    [&](std::size_t i) { inside[i] = cleave::mesh::windingNumber(m, points[i]) > 0.5; });
  std::size_t in = 0;
  for (char c : inside) in += c;
  const double V = e.x() * e.y() * e.z(), f = double(in) / double(samples);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("{\"volume\": %.9g, \"stderr\": %.9g, \"samples\": %zu, \"triangles\": %zu, \"diagonal\": %.9g, "
              "\"seconds\": %.3f}\n",
              V * f, V * std::sqrt(f * (1 - f) / double(samples)), samples, m.triangleCount(), box.diagonal(), seconds);
  return 0;
}

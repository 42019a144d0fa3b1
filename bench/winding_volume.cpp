// The independent reference for bench/assets.sh: the volume of { p : w(p) > 1/2 } of a mesh file's
// soup as repair leaves it (welded, each part oriented; no solid extraction, no hole fill), by Monte
// Carlo with the exact O(n) winding-number sum (mesh::windingNumber), not the hierarchical one the
// pipeline uses. Prints one JSON line: volume, its standard error, samples, triangles, seconds.
//
// The bounding box is cut into a grid of about kCells cells. A cell whose closed box meets no
// triangle's box holds no surface, so w is constant in it and across every face it shares with another
// such cell: each connected region of such cells is inside or outside as a whole, by one exact
// evaluation at one of its cells' centres. Only the cells that triangles' boxes meet (the near ones)
// are sampled, uniformly, so the sampling error is that of the near cells' volume, not of the box's.
// A uniform draw over the whole box had put a bush's volume at 2,378 +- 1,063 and left 62 of the 101
// models of the every-8th corpus sample within "1% or 3 sigma" only by their sigma.
// usage: winding_volume MESH [SAMPLES=6000] [SEED=1]
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

namespace {

using cleave::mesh::Aabb;
using cleave::mesh::TriangleMesh;
using cleave::mesh::Vec3;

// About this many cells in the grid (128^3), each axis at most kMaxCellsPerAxis.
constexpr double kCells = 2097152;
constexpr std::size_t kMaxCellsPerAxis = 1024;

double uniform(std::mt19937_64& rng) { return double(rng() >> 11) * 0x1.0p-53; }

} // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: winding_volume MESH [SAMPLES] [SEED]\n");
    return 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t samples = std::max<std::size_t>(argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 6000, 8);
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
  const TriangleMesh& m = repaired->mesh;
  const Aabb box = cleave::mesh::referencedBounds(m);
  const Vec3 e = box.extent();
  const double cell = std::cbrt(e.x() * e.y() * e.z() / kCells);
  std::array<std::size_t, 3> n{};
  Vec3 size;
  for (int a = 0; a < 3; ++a) {
    n[a] = std::clamp<std::size_t>(cell > 0 ? std::size_t(std::ceil(e[a] / cell)) : 1, 1, kMaxCellsPerAxis);
    size[a] = e[a] / double(n[a]);
  }
  const std::size_t cells = n[0] * n[1] * n[2];
  auto index = [&](std::size_t x, std::size_t y, std::size_t z) { return x + n[0] * (y + n[1] * z); };
  auto centre = [&](std::size_t c) {
    const std::size_t x = c % n[0], y = (c / n[0]) % n[1], z = c / (n[0] * n[1]);
    return Vec3(box.min.x() + (double(x) + 0.5) * size.x(), box.min.y() + (double(y) + 0.5) * size.y(),
                box.min.z() + (double(z) + 0.5) * size.z());
  };
  // Near: every cell a triangle's box meets (grown by a hair, so a triangle on a cell face marks both).
  std::vector<char> near(cells, 0);
  const double hair = 1e-9 * box.diagonal();
  for (const auto& t : m.triangles) {
    Aabb tb;
    for (std::uint32_t v : t) tb.extend(m.vertices[v]);
    std::array<std::size_t, 3> lo{}, hi{};
    for (int a = 0; a < 3; ++a) {
      auto at = [&](double x) {
        const double c = std::floor((x - box.min[a]) / size[a]);
        return std::size_t(std::clamp(c, 0.0, double(n[a] - 1)));
      };
      lo[a] = at(tb.min[a] - hair), hi[a] = at(tb.max[a] + hair);
    }
    // Of the cells in the triangle's box, those its plane passes through (two of the separating axes of
    // a triangle and a box: the boxes', above, and the triangle's normal).
    const Vec3 &p0 = m.vertices[t[0]], normal = (m.vertices[t[1]] - p0).cross(m.vertices[t[2]] - p0);
    const double reach =
        0.5 * (std::abs(normal.x()) * size.x() + std::abs(normal.y()) * size.y() + std::abs(normal.z()) * size.z()) +
        hair * normal.norm();
    for (std::size_t z = lo[2]; z <= hi[2]; ++z)
      for (std::size_t y = lo[1]; y <= hi[1]; ++y)
        for (std::size_t x = lo[0]; x <= hi[0]; ++x) {
          const std::size_t c = index(x, y, z);
          if (!near[c] && std::abs(normal.dot(centre(c) - p0)) <= reach) near[c] = 1;
        }
  }
  // The far cells' connected regions (faces shared), each with the cell it was found from.
  std::vector<std::uint32_t> region(cells, std::uint32_t(-1));
  std::vector<std::size_t> seed_cell, region_cells;
  std::vector<std::size_t> stack;
  for (std::size_t c = 0; c < cells; ++c) {
    if (near[c] || region[c] != std::uint32_t(-1)) continue;
    const std::uint32_t r = std::uint32_t(seed_cell.size());
    seed_cell.push_back(c);
    region_cells.push_back(0);
    stack.assign(1, c);
    region[c] = r;
    while (!stack.empty()) {
      const std::size_t q = stack.back();
      stack.pop_back();
      ++region_cells[r];
      const std::size_t x = q % n[0], y = (q / n[0]) % n[1], z = q / (n[0] * n[1]);
      const std::array<std::array<std::ptrdiff_t, 3>, 6> steps{
          {{-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}, {0, 0, -1}, {0, 0, 1}}};
      for (const auto& d : steps) {
        const std::ptrdiff_t nx = std::ptrdiff_t(x) + d[0], ny = std::ptrdiff_t(y) + d[1],
                             nz = std::ptrdiff_t(z) + d[2];
        if (nx < 0 || ny < 0 || nz < 0 || nx >= std::ptrdiff_t(n[0]) || ny >= std::ptrdiff_t(n[1]) ||
            nz >= std::ptrdiff_t(n[2]))
          continue;
        const std::size_t w = index(std::size_t(nx), std::size_t(ny), std::size_t(nz));
        if (near[w] || region[w] != std::uint32_t(-1)) continue;
        region[w] = r;
        stack.push_back(w);
      }
    }
  }
  // Closed in the edge sense (every directed edge matched by its reverse): w is then an integer, constant
  // off the surface, and each far region takes its seed's. Otherwise w is harmonic off the surface, not
  // constant, and the far cells are sampled too.
  std::vector<std::pair<std::uint32_t, std::uint32_t>> edges, reversed;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) edges.emplace_back(t[k], t[(k + 1) % 3]), reversed.emplace_back(t[(k + 1) % 3], t[k]);
  std::sort(edges.begin(), edges.end());
  std::sort(reversed.begin(), reversed.end());
  const bool closed = edges == reversed;
  // The strata: the near cells, and where the soup is open the far ones too. A fifth of the samples,
  // shared evenly, measures how mixed each stratum is; the rest go by Neyman's allocation, in
  // proportion to the stratum's volume times that spread (a bush's leaves fill 4% of the near cells
  // and nearly none of the far ones, which a share by volume alone would have given 93% of them).
  std::vector<std::size_t> near_cells, far_cells;
  for (std::size_t c = 0; c < cells; ++c) (near[c] ? near_cells : far_cells).push_back(c);
  std::vector<const std::vector<std::size_t>*> strata;
  if (!near_cells.empty()) strata.push_back(&near_cells);
  if (!closed && !far_cells.empty()) strata.push_back(&far_cells);
  std::mt19937_64 rng(seed);
  std::vector<std::size_t> drawn(strata.size(), 0), hits(strata.size(), 0);
  auto sample = [&](const std::vector<std::size_t>& counts) {
    std::vector<Vec3> points;
    std::vector<std::size_t> of;
    for (std::size_t k = 0; k < strata.size(); ++k)
      for (std::size_t i = 0; i < counts[k]; ++i) {
        const std::vector<std::size_t>& from = *strata[k];
        const std::size_t c =
            from[std::min<std::size_t>(std::size_t(uniform(rng) * double(from.size())), from.size() - 1)];
        const Vec3 o = centre(c) - 0.5 * size;
        const double x = uniform(rng), y = uniform(rng), z = uniform(rng);
        points.push_back(o + Vec3(x * size.x(), y * size.y(), z * size.z()));
        of.push_back(k);
      }
    std::vector<char> inside(points.size(), 0);
    tbb::parallel_for(std::size_t(0), points.size(),
                      [&](std::size_t i) { inside[i] = cleave::mesh::windingNumber(m, points[i]) > 0.5; });
    for (std::size_t i = 0; i < points.size(); ++i) ++drawn[of[i]], hits[of[i]] += inside[i];
  };
  const double cell_volume = size.x() * size.y() * size.z();
  if (strata.size() == 1) {
    sample({samples});
  } else if (strata.size() == 2) {
    const std::size_t pilot = samples / 5;
    sample({pilot / 2, pilot - pilot / 2});
    std::vector<double> weight(2);
    for (std::size_t k = 0; k < 2; ++k) {
      const double f = std::clamp((double(hits[k]) + 0.5) / (double(drawn[k]) + 1.0), 0.0, 1.0);
      weight[k] = double(strata[k]->size()) * std::sqrt(f * (1 - f));
    }
    const std::size_t rest = samples - pilot;
    const std::size_t first = std::size_t(std::llround(double(rest) * weight[0] / (weight[0] + weight[1])));
    sample({first, rest - first});
  }
  double volume = 0, variance = 0;
  if (closed) {
    std::vector<Vec3> seeds;
    for (std::size_t c : seed_cell) seeds.push_back(centre(c));
    std::vector<char> inside(seeds.size(), 0);
    tbb::parallel_for(std::size_t(0), seeds.size(),
                      [&](std::size_t i) { inside[i] = cleave::mesh::windingNumber(m, seeds[i]) > 0.5; });
    for (std::size_t r = 0; r < seed_cell.size(); ++r)
      if (inside[r]) volume += double(region_cells[r]) * cell_volume;
  }
  std::size_t sampled = 0;
  for (std::size_t k = 0; k < strata.size(); ++k) {
    sampled += drawn[k];
    if (drawn[k] == 0) continue;
    const double v = double(strata[k]->size()) * cell_volume, f = double(hits[k]) / double(drawn[k]);
    volume += v * f;
    variance += v * v * f * (1 - f) / double(drawn[k]);
  }
  const double near_volume = double(near_cells.size()) * cell_volume;
  const double error = std::sqrt(variance);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("{\"volume\": %.9g, \"stderr\": %.9g, \"samples\": %zu, \"grid\": [%zu, %zu, %zu], "
              "\"near_share\": %.6g, \"closed\": %s, \"far_regions\": %zu, \"triangles\": %zu, \"diagonal\": %.9g, "
              "\"seconds\": %.3f}\n",
              volume, error, sampled, n[0], n[1], n[2],
              cell_volume > 0 ? near_volume / (cell_volume * double(cells)) : 0.0, closed ? "true" : "false",
              seed_cell.size(), m.triangleCount(), box.diagonal(), seconds);
  return 0;
}

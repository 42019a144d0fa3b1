// Voronoi cells on ordinary and degenerate seed sets: the cells tile the box (volumes sum to the box's),
// each holds its seed, neighbours are mutual, and nothing fails on duplicates, grids, planes and lines.
#include <cleave/mesh/voronoi.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace cleave::mesh;

namespace {

Aabb unitBox() {
  Aabb b;
  b.extend(Vec3(0, 0, 0));
  b.extend(Vec3(1, 1, 1));
  return b;
}

void expectTiling(const VoronoiDiagram& d, const std::vector<Vec3>& seeds, const char* what) {
  double sum = 0;
  for (const VoronoiCell& c : d.cells) {
    sum += c.polytope.volume;
    EXPECT_GT(c.polytope.volume, 0) << what;
    // The seed is inside its own cell (seeds in the box only).
    const Vec3& s = d.seeds[c.seed];
    EXPECT_LE(c.polytope.cell.signedDistance(s), 1e-12) << what;
    // Neighbour ids are mutual.
    for (std::size_t p = 0; p < c.neighbours.size(); ++p) {
      const std::int64_t n = c.neighbours[p];
      if (n < 0) continue;
      const auto& other = d.cells[std::size_t(n)].neighbours;
      EXPECT_NE(std::find(other.begin(), other.end(), std::int64_t(c.seed)), other.end()) << what;
    }
  }
  EXPECT_NEAR(sum, 1.0, 1e-12) << what;
  EXPECT_LT(d.volume_error, 1e-12) << what;
  EXPECT_EQ(d.seed_cell.size(), seeds.size()) << what;
}

} // namespace

TEST(Voronoi, RandomSeedsTileTheBox) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> seeds;
  for (int i = 0; i < 500; ++i) seeds.emplace_back(u(rng), u(rng), u(rng));
  auto d = voronoiCells(seeds, unitBox());
  ASSERT_TRUE(d.isOk());
  EXPECT_EQ(d->cells.size(), 500u);
  EXPECT_EQ(d->delaunay_dimension, 3);
  expectTiling(*d, seeds, "random");
}

TEST(Voronoi, DegenerateSeedSets) {
  // A regular grid: every Voronoi vertex is shared by eight cells (cospherical and coplanar seeds).
  std::vector<Vec3> grid;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) grid.emplace_back((i + 0.5) / 4, (j + 0.5) / 4, (k + 0.5) / 4);
  auto g = voronoiCells(grid, unitBox());
  ASSERT_TRUE(g.isOk());
  expectTiling(*g, grid, "grid");
  for (const VoronoiCell& c : g->cells) {
    EXPECT_NEAR(c.polytope.volume, 1.0 / 64, 1e-14);
    EXPECT_EQ(c.polytope.faces.size(), 6u); // cubes: redundant planes have no face
  }
  // Duplicates: merged and counted, and every input seed maps to its cell.
  std::vector<Vec3> dup = {Vec3(0.2, 0.2, 0.2), Vec3(0.8, 0.7, 0.6), Vec3(0.2, 0.2, 0.2), Vec3(0.8, 0.7, 0.6)};
  auto dd = voronoiCells(dup, unitBox());
  ASSERT_TRUE(dd.isOk());
  EXPECT_EQ(dd->duplicate_seeds, 2u);
  EXPECT_EQ(dd->cells.size(), 2u);
  EXPECT_EQ(dd->seed_cell[2], 0u);
  expectTiling(*dd, dup, "duplicates");
  // One seed: the box. Two: one bisector.
  std::vector<Vec3> one = {Vec3(0.3, 0.3, 0.3)};
  auto o = voronoiCells(one, unitBox());
  ASSERT_TRUE(o.isOk());
  EXPECT_NEAR(o->cells[0].polytope.volume, 1.0, 1e-14);
  std::vector<Vec3> two = {Vec3(0.25, 0.5, 0.5), Vec3(0.75, 0.5, 0.5)};
  auto t = voronoiCells(two, unitBox());
  ASSERT_TRUE(t.isOk());
  EXPECT_NEAR(t->cells[0].polytope.volume, 0.5, 1e-14);
  // Collinear and coplanar seeds.
  std::vector<Vec3> line, plane;
  for (int i = 0; i < 7; ++i) line.emplace_back(0.1 + 0.12 * i, 0.5, 0.5);
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) plane.emplace_back(0.1 + 0.2 * i, 0.1 + 0.2 * j, 0.5);
  auto l = voronoiCells(line, unitBox());
  auto p = voronoiCells(plane, unitBox());
  ASSERT_TRUE(l.isOk() && p.isOk());
  EXPECT_EQ(l->delaunay_dimension, 1);
  EXPECT_EQ(p->delaunay_dimension, 2);
  expectTiling(*l, line, "line");
  expectTiling(*p, plane, "plane");
}

TEST(Voronoi, RefusesNoSeedsAndNaN) {
  EXPECT_EQ(voronoiCells({}, unitBox()).status().code(), cleave::ErrorCode::InvalidArgument);
  std::vector<Vec3> bad = {Vec3(0.5, std::nan(""), 0.5)};
  EXPECT_EQ(voronoiCells(bad, unitBox()).status().code(), cleave::ErrorCode::NonFiniteInput);
}

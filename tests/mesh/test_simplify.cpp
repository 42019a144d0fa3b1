// mesh::simplifyClosed against analytic solids: a finely tessellated box keeps its volume and its six
// planes with under 200 of its 3,072 triangles; a fine sphere loses over half of its triangles and
// stays within the bound of the sphere, closed, with its volume; an open or pinched surface comes back
// unchanged, saying why.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/simplify.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>

using namespace cleave;
using mesh::Vec3;

namespace {

// The unit cube [0, 1]³, each face a k × k grid of squares split into two triangles, outward.
mesh::TriangleMesh finelyTessellatedCube(int k) {
  mesh::TriangleMesh m;
  std::map<std::array<int, 3>, std::uint32_t> index;
  auto vertex = [&](int x, int y, int z) {
    const std::array<int, 3> key{x, y, z};
    const auto [it, added] = index.emplace(key, std::uint32_t(m.vertices.size()));
    if (added) m.vertices.emplace_back(double(x) / k, double(y) / k, double(z) / k);
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side)
      for (int i = 0; i < k; ++i)
        for (int j = 0; j < k; ++j) {
          auto at = [&](int a, int b) {
            std::array<int, 3> c{};
            c[axis] = side * k;
            c[(axis + 1) % 3] = a;
            c[(axis + 2) % 3] = b;
            return vertex(c[0], c[1], c[2]);
          };
          std::uint32_t q[4] = {at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
          if (side == 0) std::swap(q[1], q[3]);
          m.triangles.push_back({q[0], q[1], q[2]});
          m.triangles.push_back({q[0], q[2], q[3]});
        }
  m.source.assign(m.triangles.size(), mesh::kUnknownSource);
  return m;
}

void expectClosedManifold(const mesh::TriangleMesh& m) {
  const mesh::EdgeTopology topo = mesh::edgeTopology(m);
  EXPECT_TRUE(topo.closed);
  EXPECT_EQ(topo.nonmanifold_edges, 0u);
  EXPECT_TRUE(mesh::selfIntersections(m, 0.0).empty());
}

} // namespace

TEST(Simplify, AFinelyTessellatedCubeKeepsItsVolumeAndItsPlanes) {
  const mesh::TriangleMesh cube = finelyTessellatedCube(16); // 3,072 triangles
  ASSERT_NEAR(mesh::signedVolume(cube), 1.0, 1e-12);
  mesh::SimplifyReport rep;
  auto s = mesh::simplifyClosed(cube, 1e-3, 1e-9, &rep);
  ASSERT_TRUE(s.isOk()) << s.status().message();
  ASSERT_TRUE(rep.simplified) << rep.why;
  EXPECT_EQ(rep.triangles_before, 3072u);
  EXPECT_EQ(rep.triangles_after, s->triangleCount());
  EXPECT_LT(s->triangleCount(), 200u);
  expectClosedManifold(s.value());
  EXPECT_NEAR(mesh::signedVolume(s.value()), 1.0, 1e-9);
  EXPECT_NEAR(rep.volume_change, mesh::signedVolume(s.value()) - 1.0, 1e-15);
  // Every corner stays on the cube's surface: on one of its planes, inside its box.
  for (const Vec3& p : s->vertices) {
    double off = 1;
    for (int k = 0; k < 3; ++k) off = std::min({off, std::abs(p[k]), std::abs(p[k] - 1)});
    EXPECT_LE(off, 1e-9) << p.transpose();
    EXPECT_TRUE((p.array() >= -1e-9).all() && (p.array() <= 1 + 1e-9).all()) << p.transpose();
  }
  for (std::uint32_t src : s->source) EXPECT_EQ(src, mesh::kUnknownSource);
}

TEST(Simplify, AFineSphereStaysWithinTheBoundOfItsPlanes) {
  const mesh::TriangleMesh sphere = mesh::makeIcosphere(1.0, 5); // 20,480 triangles
  const double volume = mesh::signedVolume(sphere);
  const double error = 5e-3;
  mesh::SimplifyReport rep;
  auto s = mesh::simplifyClosed(sphere, error, 1e-6 * volume, &rep);
  ASSERT_TRUE(s.isOk()) << s.status().message();
  ASSERT_TRUE(rep.simplified) << rep.why;
  EXPECT_LT(s->triangleCount(), sphere.triangleCount() / 2);
  expectClosedManifold(s.value());
  EXPECT_LE(std::abs(mesh::signedVolume(s.value()) - volume), 1e-6 * volume);
  // The input's faces lie within their sagitta of the unit sphere (under 1e-3 at this subdivision);
  // each output corner lies within `error` of the planes it absorbed.
  for (const Vec3& p : s->vertices) EXPECT_NEAR(p.norm(), 1.0, error + 1e-3) << p.transpose();
}

TEST(Simplify, AnOpenOrPinchedSurfaceComesBackUnchangedSayingWhy) {
  mesh::TriangleMesh open = finelyTessellatedCube(4);
  open.triangles.pop_back();
  open.source.pop_back();
  mesh::SimplifyReport rep;
  auto s = mesh::simplifyClosed(open, 1e-3, 1e-3, &rep);
  ASSERT_TRUE(s.isOk());
  EXPECT_FALSE(rep.simplified);
  EXPECT_EQ(rep.why, "not a closed 2-manifold");
  EXPECT_EQ(s->triangles, open.triangles);
  EXPECT_EQ(rep.triangles_after, open.triangleCount());

  // Two cubes sharing one corner: closed in the edge sense, but the halfedge structure cannot hold the
  // pinched corner.
  mesh::TriangleMesh two = finelyTessellatedCube(2);
  const mesh::TriangleMesh other = finelyTessellatedCube(2);
  std::vector<std::uint32_t> map(other.vertexCount());
  for (std::uint32_t v = 0; v < other.vertexCount(); ++v) {
    const Vec3 p = other.vertices[v] + Vec3(1, 1, 1);
    map[v] = std::uint32_t(two.vertices.size());
    for (std::uint32_t w = 0; w < two.vertexCount(); ++w)
      if (two.vertices[w] == p) map[v] = w;
    if (map[v] == two.vertices.size()) two.vertices.push_back(p);
  }
  for (const mesh::Triangle& t : other.triangles) {
    two.triangles.push_back({map[t[0]], map[t[1]], map[t[2]]});
    two.source.push_back(mesh::kUnknownSource);
  }
  auto pinched = mesh::simplifyClosed(two, 1e-3, 1e-3, &rep);
  ASSERT_TRUE(pinched.isOk());
  EXPECT_FALSE(rep.simplified);
  EXPECT_EQ(pinched->triangles, two.triangles);

  EXPECT_FALSE(mesh::simplifyClosed(two, 0.0, 1e-3).isOk());
  EXPECT_FALSE(mesh::simplifyClosed(two, 1e-3, NAN).isOk());
}

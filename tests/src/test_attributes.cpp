// The asset's look through the pipeline: the loader keeps each face's UVs, normals and materials as
// the file gives them; every outer corner of every fragment carries the UVs of the input surface at
// that point (found here without source ids, by searching the input faces); caps carry the fracture
// material; the .glb holds the asset's materials and its textures, reads back through assimp, passes
// the Khronos validator and imports into Blender with its texture in use.
#include <cleave/gltf.hpp>
#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/render.hpp>
#include <cleave/scene.hpp>
#include <nlohmann/json.hpp>
#include <cleave/shatter_job.hpp>

#include "test_support.hpp"

#include <cleave/mesh/primitives.hpp>

#include <assimp/Importer.hpp>
#include <tbb/global_control.h>
#include <stb_image.h>
#include <assimp/scene.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <limits>
#include <map>
#include <set>
#include <unordered_map>

using namespace cleave;

namespace {

// Outer corners lie on the input surface within this many diagonals: repair's weld (1e-6) moves a
// vertex onto a neighbour that far at most.
constexpr double kOnSurface = 2e-6;
// UVs agree to this, relative to their own size (they are stored as 32-bit floats).
constexpr double kUvTolerance = 1e-6;

// The input faces near a point, by a uniform grid over their boxes.
class FaceGrid {
public:
  FaceGrid(const mesh::SurfaceAttributes& a, double cell) : a_(a), cell_(cell) {
    for (std::uint32_t f = 0; f < a.faceCount(); ++f) {
      mesh::Aabb box;
      for (const mesh::Vec3& p : a.corners[f]) box.extend(p);
      const Eigen::Vector3i lo = key(box.min.array() - cell_ * 0.01), hi = key(box.max.array() + cell_ * 0.01);
      for (int x = lo.x(); x <= hi.x(); ++x)
        for (int y = lo.y(); y <= hi.y(); ++y)
          for (int z = lo.z(); z <= hi.z(); ++z) cells_[hash({x, y, z})].push_back(f);
    }
  }
  const std::vector<std::uint32_t>& near(const mesh::Vec3& p) const {
    static const std::vector<std::uint32_t> none;
    auto it = cells_.find(hash(key(p)));
    return it == cells_.end() ? none : it->second;
  }

private:
  Eigen::Vector3i key(const mesh::Vec3& p) const { return (p / cell_).array().floor().cast<int>(); }
  static std::uint64_t hash(const Eigen::Vector3i& k) {
    return (std::uint64_t(std::uint32_t(k.x())) * 73856093u) ^ (std::uint64_t(std::uint32_t(k.y())) * 19349663u) ^
           (std::uint64_t(std::uint32_t(k.z())) * 83492791u);
  }
  const mesh::SurfaceAttributes& a_;
  double cell_;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> cells_;
};

// Barycentrics of p's projection onto the plane of (a, b, c), by the 2 × 2 normal equations; its
// distance to that plane in `distance`. False for a degenerate face.
bool planeBarycentric(const mesh::Vec3& p, const std::array<mesh::Vec3, 3>& t, Eigen::Vector3d& w, double& distance) {
  const mesh::Vec3 e1 = t[1] - t[0], e2 = t[2] - t[0], d = p - t[0];
  const double a = e1.dot(e1), b = e1.dot(e2), c = e2.dot(e2), det = a * c - b * b;
  if (!(det > 1e-20 * a * c)) return false;
  const double u = (c * e1.dot(d) - b * e2.dot(d)) / det, v = (a * e2.dot(d) - b * e1.dot(d)) / det;
  w = {1 - u - v, u, v};
  distance = (p - (t[0] + u * e1 + v * e2)).norm();
  return true;
}

struct Fidelity {
  std::size_t outer_corners = 0, matched = 0, caps = 0, caps_tagged = 0, material_kept = 0, outer_triangles = 0;
  std::size_t filled = 0; // hole-fill triangles, given their nearest face's attributes
  double worst_uv = 0;
};

// Every outer corner's UVs against the input faces that hold the point (any of them: a corner on a
// seam belongs to both sides), and the triangle's material against those faces' materials.
Fidelity checkFidelity(const ShatterJobResult& r, const std::vector<mesh::CornerAttributes>& corners) {
  const mesh::SurfaceAttributes& a = *r.attributes;
  mesh::Aabb box;
  for (const auto& f : a.corners)
    for (const mesh::Vec3& p : f) box.extend(p);
  const double diag = box.diagonal(), tol = kOnSurface * diag;
  FaceGrid grid(a, diag / 64);
  Fidelity out;
  for (std::size_t i = 0; i < r.shatter.fragments.size(); ++i) {
    const mesh::Fragment& fr = r.shatter.fragments[i].fragment;
    const mesh::CornerAttributes& c = corners[i];
    for (std::size_t t = 0; t < fr.mesh.triangleCount(); ++t) {
      if (fr.cap[t]) {
        ++out.caps;
        out.caps_tagged += c.material[t] == mesh::CornerAttributes::kCapMaterial;
        continue;
      }
      // Re-extracted fragments and hole fills are not on the input surface: they take the nearest point's.
      if (r.shatter.fragments[i].method != volume::FragmentMethod::Bsp) continue;
      if (fr.mesh.source[t] == mesh::kHoleFillSource) {
        ++out.filled;
        continue;
      }
      ++out.outer_triangles;
      bool material_seen = false;
      for (int k = 0; k < 3; ++k) {
        const mesh::Vec3& p = fr.mesh.vertices[fr.mesh.triangles[t][k]];
        ++out.outer_corners;
        double best = 1e30;
        for (std::uint32_t f : grid.near(p)) {
          Eigen::Vector3d w;
          double distance = 0;
          if (!planeBarycentric(p, a.corners[f], w, distance) || distance > tol || w.minCoeff() < -1e-6) continue;
          double err = 0;
          for (std::size_t s = 0; s < a.uv.size(); ++s)
            for (int j = 0; j < 2; ++j) {
              const double want = w[0] * a.uv[s][f][j] + w[1] * a.uv[s][f][2 + j] + w[2] * a.uv[s][f][4 + j];
              err = std::max(err, std::abs(want - c.uv[s][t][2 * k + j]) / std::max(1.0, std::abs(want)));
            }
          if (err < best) best = err;
          material_seen = material_seen || a.material[f] == c.material[t];
        }
        if (best <= kUvTolerance)
          ++out.matched;
        else if (best < 1e30)
          out.worst_uv = std::max(out.worst_uv, best);
      }
      out.material_kept += material_seen;
    }
  }
  return out;
}

struct Asset {
  const char* archive; // a sweethome3d-furniture archive, or nullptr for an assimp model
  const char* path;
};

constexpr Asset kTextured[] = {
    {nullptr, "Collada/duck.dae"},
    {nullptr, "glTF2/BoxTextured-glTF/BoxTextured.gltf"},
    {nullptr, "glTF2/BoxTexcoords-glTF/boxTexcoords.gltf"}, // two UV sets; a metallic-roughness map on set 1
    {"BlendSwap-CC-0.sh3f", "blendswap-cc-0/littlePlant/littlePlant.obj"},
    {"BlendSwap-CC-0.sh3f", "blendswap-cc-0/JapaneseLantern/JapaneseLantern.obj"},
    {"KatorLegaz.sh3f", "katorlegaz/red-wine-bottle-01/red-wine-bottle-01.obj"},
    {"Scopia.sh3f", "scopia/casquette/casquette.obj"},
};

std::filesystem::path assetPath(const Asset& m, const std::filesystem::path& dir) {
  if (!m.archive) return test::assimpModels() / m.path;
  const std::filesystem::path obj(m.path);
  const std::string cmd = "unzip -q -o '/usr/share/sweethome3d/furniture/" + std::string(m.archive) + "' '" +
                          obj.parent_path().string() + "/*' -d '" + dir.string() + "'";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  return dir / obj;
}

// The Khronos validator's verdict on a file: {errors, warnings}, or {-1, -1} when it is not installed.
std::pair<int, int> validate(const std::filesystem::path& glb, const std::filesystem::path& dir) {
  const std::filesystem::path validator =
      std::filesystem::path(CLEAVE_BINARY_DIR) / "tools/node_modules/gltf-validator";
  if (!std::filesystem::exists(validator / "package.json") || std::system("command -v node >/dev/null 2>&1") != 0)
    return {-1, -1};
  test::writeText(dir / "validate.js",
                  "const v = require('" + validator.string() +
                      "'); const fs = require('fs');"
                      "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2]))).then(r => {"
                      "console.log(r.issues.numErrors + ' ' + r.issues.numWarnings + ' ' +"
                      "JSON.stringify(r.issues.messages.filter(m => m.severity <= 1).slice(0, 3))); },"
                      "e => console.log('-2 -2 ' + String(e)));");
  const std::string cmd = "node '" + (dir / "validate.js").string() + "' '" + glb.string() + "' > '" +
                          (dir / "validate.txt").string() + "' 2>&1";
  std::system(cmd.c_str());
  const std::string text = test::readText(dir / "validate.txt");
  std::cout << glb.filename().string() << ": validator " << text;
  int errors = -2, warnings = -2;
  std::sscanf(text.c_str(), "%d %d", &errors, &warnings);
  return {errors, warnings};
}

// assimp's Collada duck (one UV set, normals, a TGA-textured material) into `pieces`, seed 1.
Result<ShatterJobResult> shatterDuck(std::size_t pieces) {
  ShatterRequest rq;
  rq.mesh = test::assimpModels() / "Collada/duck.dae";
  rq.pieces = pieces;
  rq.seed = 1;
  return runShatter(rq);
}

} // namespace

// Two input faces meet at a crease (x = 0) with a UV seam there: face 0 maps u = 10 + y, face 1
// u = 20 + y. A sliver pass moved a corner of a piece of face 0 onto face 1 (x = 0.2): it takes face
// 1's UVs at that point, the input's there, not face 0's clamped to the crease. A corner a rounding
// error off its face keeps its own face's.
TEST(Attributes, ACornerMovedOntoTheFaceBesideTakesThatFacesUvs) {
  using mesh::Vec3;
  mesh::SurfaceAttributes table;
  table.corners = {{{Vec3(-1, 0, 0), Vec3(0, 0, 0), Vec3(0, 1, 0)}}, {{Vec3(0, 0, 0), Vec3(1, 0, 0.5), Vec3(0, 1, 0)}}};
  table.uv = {{{10, 0, 10, 0, 11, 0}, {20, 0, 20, 0, 21, 0}}};
  mesh::TriangleMesh m;
  m.vertices = {Vec3(-1, 0, 0), Vec3(0.2, 0.5, 0.1), Vec3(0, 1, 0), Vec3(-0.5, 0.25, 1e-9)};
  m.triangles = {{0, 1, 2}, {0, 3, 2}};
  m.source = {0, 0};
  mesh::AttributeSampler sampler(table);
  const mesh::CornerAttributes c = sampler.sample(m, {});
  EXPECT_NEAR(c.uv[0][0][0], 10.0, 1e-6);  // its own corner
  EXPECT_NEAR(c.uv[0][0][2], 20.5, 1e-5);  // on face 1, at y = 0.5
  EXPECT_NEAR(c.uv[0][0][4], 11.0, 1e-6);  // on the crease: face 0's own corner
  EXPECT_NEAR(c.uv[0][1][2], 10.25, 1e-5); // a rounding error off face 0: its own
  EXPECT_EQ(c.from_face_beside, 1u);
}

// Corners without a source face (a re-extracted fragment's) take the UVs of the nearest input face at
// the closest point. The search runs once per vertex and in parallel: its answers match a brute-force
// search over every face, and are bit for bit the same with one thread and two. The table's UVs are a
// continuous field (u = x + 2y, v = z), so faces tied at a shared edge give the same UVs there.
TEST(Attributes, NearestFaceUvsMatchABruteForceSearchWithOneThreadOrTwo) {
  using mesh::Vec3;
  const mesh::TriangleMesh input = mesh::makeIcosphere(1.0, 2);
  mesh::SurfaceAttributes table;
  auto field = [](const Vec3& p) { return std::array<double, 2>{p.x() + 2 * p.y(), p.z()}; };
  table.uv.resize(1);
  for (const mesh::Triangle& t : input.triangles) {
    std::array<Vec3, 3> c{input.vertices[t[0]], input.vertices[t[1]], input.vertices[t[2]]};
    table.corners.push_back(c);
    std::array<float, 6> uv{};
    for (int k = 0; k < 3; ++k) {
      const auto f = field(c[k]);
      uv[2 * k] = float(f[0]), uv[2 * k + 1] = float(f[1]);
    }
    table.uv[0].push_back(uv);
  }
  // A finer sphere a little off the input: every corner searches.
  mesh::TriangleMesh probe = mesh::makeIcosphere(1.03, 3);
  probe.source.assign(probe.triangles.size(), std::uint32_t(table.faceCount() + 7));
  auto sample = [&](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    mesh::AttributeSampler sampler(table);
    return sampler.sample(probe, {});
  };
  const mesh::CornerAttributes one = sample(1), two = sample(2);
  ASSERT_EQ(one.uv.size(), 1u);
  EXPECT_EQ(one.from_nearest_face, probe.triangleCount());
  EXPECT_EQ(one.uv[0], two.uv[0]);
  EXPECT_EQ(one.max_distance_to_face, two.max_distance_to_face);
  double worst = 0;
  for (std::size_t t = 0; t < probe.triangleCount(); ++t)
    for (int c = 0; c < 3; ++c) {
      const Vec3& p = probe.vertices[probe.triangles[t][c]];
      double best = std::numeric_limits<double>::infinity();
      std::array<double, 2> expected{};
      for (const auto& fc : table.corners) {
        const Eigen::Vector3d w = mesh::closestBarycentric(p, fc[0], fc[1], fc[2]);
        const Vec3 q = w[0] * fc[0] + w[1] * fc[1] + w[2] * fc[2];
        if ((q - p).norm() < best) best = (q - p).norm(), expected = field(q);
      }
      worst = std::max(worst, best);
      EXPECT_NEAR(one.uv[0][t][2 * c], expected[0], 1e-5) << "triangle " << t << " corner " << c;
      EXPECT_NEAR(one.uv[0][t][2 * c + 1], expected[1], 1e-5) << "triangle " << t << " corner " << c;
    }
  EXPECT_NEAR(one.max_distance_to_face, worst, 1e-12);
}

TEST(Attributes, ClosestBarycentricOfCornersEdgesFaceAndDegenerateTriangles) {
  const mesh::Vec3 a(0, 0, 0), b(2, 0, 0), c(0, 2, 0);
  auto near = [](const Eigen::Vector3d& w, const Eigen::Vector3d& want) { return (w - want).norm() < 1e-12; };
  EXPECT_TRUE(near(mesh::closestBarycentric({0.5, 0.5, 3}, a, b, c), {0.5, 0.25, 0.25}));
  EXPECT_TRUE(near(mesh::closestBarycentric({-1, -1, 0}, a, b, c), {1, 0, 0}));
  EXPECT_TRUE(near(mesh::closestBarycentric({5, -1, 0}, a, b, c), {0, 1, 0}));
  EXPECT_TRUE(near(mesh::closestBarycentric({1, -1, 0}, a, b, c), {0.5, 0.5, 0}));
  EXPECT_TRUE(near(mesh::closestBarycentric({2, 2, 0}, a, b, c), {0, 0.5, 0.5}));
  // A needle (all corners on a line) and a point: finite weights summing to one.
  for (const auto& w :
       {mesh::closestBarycentric({1, 1, 0}, a, b, mesh::Vec3(1, 0, 0)), mesh::closestBarycentric({1, 1, 0}, a, a, a)}) {
    EXPECT_TRUE(w.allFinite());
    EXPECT_NEAR(w.sum(), 1.0, 1e-12);
    EXPECT_GE(w.minCoeff(), 0.0);
  }
}

TEST(Loader, AnObjKeepsItsUvsNormalsAndMaterials) {
  const auto dir = test::scratch("obj_attributes");
  Image texel;
  texel.width = 2, texel.height = 2, texel.rgb = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255};
  ASSERT_TRUE(writePng(texel, dir / "wood.png").isOk());
  test::writeText(dir / "two.mtl", "newmtl plain\nKd 0.2 0.4 0.6\nd 0.5\nNs 98\n"
                                   "newmtl wood\nKd 1 1 1\nmap_Kd wood.png\n");
  test::writeText(dir / "two.obj", "mtllib two.mtl\n"
                                   "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n"
                                   "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.25 0.75\n"
                                   "vn 0 0 -1\nvn 0 -1 0\n"
                                   "usemtl plain\nf 1/1/1 4/4/1 3/3/1 2/2/1\n"
                                   "usemtl wood\nf 1/5/2 2/2/2 5/3/2\n");
  // Read as written (z up), so the corners below are the file's; OBJ's own convention is y up.
  mesh::LoadOptions as_written;
  as_written.up = "+z";
  auto r = mesh::loadMesh(dir / "two.obj", as_written);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_EQ(r->report.frame.from, "given");
  const mesh::SurfaceAttributes& a = r->attributes;
  ASSERT_TRUE(a.valid());
  ASSERT_EQ(a.faceCount(), 3u); // the quad as two triangles, then the triangle
  ASSERT_EQ(a.uv.size(), 1u);
  ASSERT_EQ(a.normal.size(), 3u);
  ASSERT_EQ(a.materials.size(), 3u); // assimp adds its default material
  // Every corner's UV and normal is the one its OBJ corner names.
  const std::map<std::array<double, 3>, std::array<float, 2>> quad_uv = {
      {{0, 0, 0}, {0, 0}}, {{1, 0, 0}, {1, 0}}, {{1, 1, 0}, {1, 1}}, {{0, 1, 0}, {0, 1}}};
  for (std::uint32_t f = 0; f < 2; ++f)
    for (int c = 0; c < 3; ++c) {
      const mesh::Vec3& p = a.corners[f][c];
      const auto want = quad_uv.at({p.x(), p.y(), p.z()});
      EXPECT_EQ(a.uv[0][f][2 * c], want[0]);
      EXPECT_EQ(a.uv[0][f][2 * c + 1], want[1]);
      EXPECT_EQ(a.normal[f][3 * c + 2], -1.0f);
    }
  for (int c = 0; c < 3; ++c) {
    const mesh::Vec3& p = a.corners[2][c];
    const std::array<float, 2> want = p.z() == 1   ? std::array<float, 2>{1, 1}
                                      : p.x() == 1 ? std::array<float, 2>{1, 0}
                                                   : std::array<float, 2>{0.25f, 0.75f};
    EXPECT_EQ(a.uv[0][2][2 * c], want[0]);
    EXPECT_EQ(a.uv[0][2][2 * c + 1], want[1]);
    EXPECT_EQ(a.normal[2][3 * c + 1], -1.0f);
  }
  const mesh::SurfaceMaterial& plain = a.materials[a.material[0]];
  const mesh::SurfaceMaterial& wood = a.materials[a.material[2]];
  EXPECT_EQ(plain.name, "plain");
  EXPECT_FLOAT_EQ(plain.base_colour[2], 0.6f);
  EXPECT_FLOAT_EQ(plain.base_colour[3], 0.5f);
  EXPECT_NEAR(plain.roughness, std::sqrt(2.0 / 100.0), 1e-6);
  EXPECT_TRUE(plain.base_colour_texture.empty());
  EXPECT_EQ(wood.name, "wood");
  EXPECT_EQ(wood.base_colour_texture.file, (dir / "wood.png").lexically_normal());
  EXPECT_NE(mesh::describe(a).find("1 UV set"), std::string::npos) << mesh::describe(a);
  // By OBJ's convention the file is y up: the corner (0, 0, 1) lands at (0, −1, 0) in cleave's z-up
  // world, and the quad's normal (0, 0, −1) turns with it to (0, 1, 0).
  auto turned = mesh::loadMesh(dir / "two.obj");
  ASSERT_TRUE(turned.isOk()) << turned.status().message();
  EXPECT_EQ(turned->report.frame.from, "obj convention");
  EXPECT_EQ(turned->report.frame.upName(), "+y");
  ASSERT_EQ(turned->mesh.vertices.size(), r->mesh.vertices.size());
  for (std::size_t v = 0; v < r->mesh.vertices.size(); ++v) {
    const mesh::Vec3 p = r->mesh.vertices[v], q = turned->mesh.vertices[v];
    EXPECT_TRUE(q == mesh::Vec3(p.x(), -p.z(), p.y())) << v;
  }
  EXPECT_FLOAT_EQ(turned->attributes.normal[0][1], 1.0f);
  EXPECT_FLOAT_EQ(turned->attributes.normal[0][2], 0.0f);
  // A caller's axis that names none is refused with the file's name.
  mesh::LoadOptions wrong;
  wrong.up = "y";
  auto refused = mesh::loadMesh(dir / "two.obj", wrong);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("two.obj"), std::string::npos);
  // Off, the loader keeps positions only.
  mesh::LoadOptions bare;
  bare.attributes = false;
  auto positions = mesh::loadMesh(dir / "two.obj", bare);
  ASSERT_TRUE(positions.isOk());
  EXPECT_FALSE(positions->attributes.any());
  EXPECT_EQ(positions->mesh.triangleCount(), r->mesh.triangleCount());
}

// The UV fidelity on the duck, BoxTextured and four textured furniture models: every outer
// corner's UVs are the input's at that point within 1e-6, caps carry the fracture material and outer
// triangles keep their own. The .glb embeds the textures, reads back through assimp and passes the
// validator with no error and no warning.
TEST(Attributes, ShatteredAssetsKeepTheirUvsMaterialsAndTextures) {
  const auto dir = test::scratch("fidelity");
  for (const Asset& m : kTextured) {
    const std::filesystem::path file = assetPath(m, dir);
    const std::string name = file.stem().string();
    ShatterRequest rq;
    rq.mesh = file;
    rq.pieces = 20;
    rq.seed = 1;
    auto r = runShatter(rq);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    ASSERT_TRUE(r->attributes && r->attributes->valid()) << name;
    ASSERT_FALSE(r->attributes->uv.empty()) << name;
    const std::vector<mesh::CornerAttributes> corners = sampleAttributes(r->shatter, *r->attributes);
    ASSERT_EQ(corners.size(), r->shatter.fragments.size());
    const Fidelity fid = checkFidelity(*r, corners);
    std::cout << name << ": " << r->shatter.fragments.size() << " fragments; UVs right at " << fid.matched << " of "
              << fid.outer_corners << " outer corners (worst miss " << fid.worst_uv << "); " << fid.caps_tagged
              << " of " << fid.caps << " caps tagged; material kept on " << fid.material_kept << " of "
              << fid.outer_triangles << " outer triangles (" << fid.filled << " hole-fill triangles apart)\n";
    EXPECT_GT(fid.outer_corners, 0u) << name;
    EXPECT_EQ(fid.matched, fid.outer_corners) << name;
    EXPECT_EQ(fid.caps_tagged, fid.caps) << name;
    EXPECT_EQ(fid.material_kept, fid.outer_triangles) << name;

    GltfOptions go;
    go.materials = r->attributes->materials;
    std::vector<std::string> warnings;
    go.warnings = &warnings;
    const auto glb = dir / (name + ".glb");
    ASSERT_TRUE(writeGlb(gltfFragments(r->shatter, corners), {}, glb, go).isOk()) << name;
    EXPECT_TRUE(warnings.empty()) << name << ": " << warnings.front();
    Assimp::Importer importer;
    const aiScene* scene = importer.ReadFile(glb.string(), 0);
    ASSERT_NE(scene, nullptr) << importer.GetErrorString();
    std::set<std::string> read_materials, asset_materials, textured;
    for (unsigned k = 0; k < scene->mNumMaterials; ++k) read_materials.insert(scene->mMaterials[k]->GetName().C_Str());
    for (const auto& c : corners)
      for (std::uint32_t mi : c.material)
        if (mi < r->attributes->materials.size()) {
          const mesh::SurfaceMaterial& sm = r->attributes->materials[mi];
          asset_materials.insert(sm.name);
          if (!sm.base_colour_texture.empty()) textured.insert(sm.base_colour_texture.file);
        }
    EXPECT_TRUE(read_materials.count("fracture surface")) << name;
    for (const std::string& s : asset_materials) EXPECT_TRUE(read_materials.count(s)) << name << ": " << s;
    // Each texture the fragments use once, and the fracture normal map.
    EXPECT_EQ(scene->mNumTextures, textured.size() + 1) << name;
    std::size_t with_uv = 0, meshes = scene->mNumMeshes;
    for (unsigned k = 0; k < scene->mNumMeshes; ++k) with_uv += scene->mMeshes[k]->HasTextureCoords(0);
    EXPECT_EQ(with_uv, meshes) << name;
    const auto [errors, warns] = validate(glb, dir);
    if (errors != -1) {
      EXPECT_EQ(errors, 0) << name;
      EXPECT_EQ(warns, 0) << name;
    }
  }
}

// Blender imports the shattered duck with its own material and texture on every fragment, beside the
// fracture material, and a UV layer. Skips without blender.
TEST(Attributes, BlenderShowsTheDucksTextureOnEveryFragment) {
  if (std::system("command -v blender >/dev/null 2>&1") != 0) GTEST_SKIP() << "blender is not installed";
  const auto dir = test::scratch("blender_duck");
  auto r = shatterDuck(12);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  const auto corners = sampleAttributes(r->shatter, *r->attributes);
  GltfOptions go;
  go.materials = r->attributes->materials;
  ASSERT_TRUE(writeGlb(gltfFragments(r->shatter, corners), {}, dir / "duck.glb", go).isOk());
  // Per fragment: its materials, UV layers and the images its materials' base colours read.
  const std::string script =
      "import bpy, numpy\n"
      "numpy.bool = bool\n"
      "bpy.ops.import_scene.gltf(filepath='" +
      (dir / "duck.glb").string() +
      "')\n"
      "out = open('" +
      (dir / "fragments.txt").string() +
      "', 'w')\n"
      "for o in bpy.data.objects:\n"
      "    if o.type != 'MESH' or not o.name.startswith('fragment'): continue\n"
      "    images = []\n"
      "    for m in o.data.materials:\n"
      "        bsdf = m.node_tree.nodes.get('Principled BSDF')\n"
      "        link = bsdf.inputs['Base Color'].links if bsdf else []\n"
      "        if link and link[0].from_node.type == 'TEX_IMAGE' and link[0].from_node.image:\n"
      "            img = link[0].from_node.image\n"
      "            images.append('%dx%d' % (img.size[0], img.size[1]))\n"
      "    out.write('%s|%s|%d|%s\\n' % (o.name, ','.join(m.name for m in o.data.materials), len(o.data.uv_layers),"
      " ','.join(images)))\n"
      "out.close()\n";
  test::writeText(dir / "import.py", script);
  const std::string cmd = "blender -b --factory-startup --python '" + (dir / "import.py").string() + "' > '" +
                          (dir / "blender.log").string() + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << test::readText(dir / "blender.log");
  std::istringstream lines(test::readText(dir / "fragments.txt"));
  std::string line;
  std::size_t fragments = 0, textured = 0;
  while (std::getline(lines, line)) {
    ++fragments;
    EXPECT_NE(line.find("|blinn3,fracture surface|"), std::string::npos) << line;
    EXPECT_EQ(line.find("|0|"), std::string::npos) << line; // a UV layer
    textured += line.find("512x512") != std::string::npos;  // duckCM.tga is 512 x 512
  }
  EXPECT_EQ(fragments, r->shatter.fragments.size()) << test::readText(dir / "blender.log");
  EXPECT_EQ(textured, fragments);
}

// Fragment files as a user opens them: the OBJ's MTL names the asset's material with its texture
// copied beside it and the fracture material, every OBJ has UVs, and assimp reads the same triangles
// back; the PLY has per-vertex colours, the caps' the fracture colour.
TEST(Attributes, FragmentFilesCarryMaterialsUvsAndColours) {
  const auto dir = test::scratch("files");
  for (const mesh::MeshFormat format : {mesh::MeshFormat::Obj, mesh::MeshFormat::Ply}) {
    ShatterRequest rq;
    rq.mesh = test::assimpModels() / "Collada/duck.dae";
    rq.pieces = 8;
    rq.seed = 3;
    rq.format = format;
    rq.out_dir = dir / (format == mesh::MeshFormat::Obj ? "obj" : "ply");
    auto r = runShatter(rq);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    ASSERT_EQ(r->files.size(), r->shatter.fragments.size());
    if (format == mesh::MeshFormat::Obj) EXPECT_TRUE(std::filesystem::exists(rq.out_dir / "duckCM.tga"));
    for (std::size_t i = 0; i < r->files.size(); ++i) {
      const mesh::Fragment& fr = r->shatter.fragments[i].fragment;
      Assimp::Importer importer;
      const aiScene* scene = importer.ReadFile(r->files[i].string(), 0);
      ASSERT_NE(scene, nullptr) << importer.GetErrorString();
      std::size_t faces = 0, caps = 0;
      for (std::size_t t = 0; t < fr.cap.size(); ++t) caps += fr.cap[t];
      if (format == mesh::MeshFormat::Obj) {
        std::map<std::string, std::size_t> faces_of;
        for (unsigned k = 0; k < scene->mNumMeshes; ++k) {
          const aiMesh* m = scene->mMeshes[k];
          faces += m->mNumFaces;
          EXPECT_TRUE(m->HasTextureCoords(0)) << r->files[i];
          faces_of[scene->mMaterials[m->mMaterialIndex]->GetName().C_Str()] += m->mNumFaces;
        }
        EXPECT_EQ(faces_of["fracture_surface"], caps) << r->files[i];
        EXPECT_EQ(faces_of["blinn3"], fr.mesh.triangleCount() - caps) << r->files[i];
        bool textured = false;
        for (unsigned k = 0; k < scene->mNumMaterials; ++k) {
          aiString tex;
          if (scene->mMaterials[k]->GetTexture(aiTextureType_DIFFUSE, 0, &tex) == AI_SUCCESS)
            textured = textured || std::string(tex.C_Str()) == "duckCM.tga";
        }
        EXPECT_TRUE(textured) << r->files[i];
      } else {
        ASSERT_EQ(scene->mNumMeshes, 1u);
        const aiMesh* m = scene->mMeshes[0];
        faces = m->mNumFaces;
        ASSERT_TRUE(m->HasVertexColors(0)) << r->files[i];
        // The caps' corners carry the fracture colour (0.92, 0.91, 0.87), the duck's others not.
        const mesh::FragmentLook look;
        std::size_t cap_coloured = 0;
        for (unsigned v = 0; v < m->mNumVertices; ++v)
          cap_coloured += std::abs(m->mColors[0][v].r - look.cap_colour[0]) < 0.003 &&
                          std::abs(m->mColors[0][v].b - look.cap_colour[2]) < 0.003;
        EXPECT_GT(cap_coloured, 0u);
        EXPECT_LT(cap_coloured, m->mNumVertices);
      }
      EXPECT_EQ(faces, fr.mesh.triangleCount()) << r->files[i];
    }
  }
}

namespace {

// Hue histogram (12 bins of 30°) of the saturated pixels of an RGB(A) buffer, normalised to sum 1;
// `skip` says which pixels are not the object's.
std::array<double, 12> hueHistogram(const std::uint8_t* px, std::size_t count, int channels,
                                    const std::function<bool(const std::uint8_t*)>& skip) {
  std::array<double, 12> h{};
  double total = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint8_t* p = px + i * channels;
    if (skip(p)) continue;
    const double r = p[0] / 255.0, g = p[1] / 255.0, b = p[2] / 255.0;
    const double mx = std::max({r, g, b}), mn = std::min({r, g, b});
    if (mx <= 0 || (mx - mn) / mx < 0.25 || mx < 0.15) continue; // grey, white, black: no hue
    double hue = 0;
    if (mx == r)
      hue = std::fmod((g - b) / (mx - mn) + 6, 6.0);
    else if (mx == g)
      hue = (b - r) / (mx - mn) + 2;
    else
      hue = (r - g) / (mx - mn) + 4;
    h[std::min(11, int(hue * 2))] += 1;
    total += 1;
  }
  if (total > 0)
    for (double& v : h) v /= total;
  return h;
}

double intersection(const std::array<double, 12>& a, const std::array<double, 12>& b) {
  double s = 0;
  for (int k = 0; k < 12; ++k) s += std::min(a[k], b[k]);
  return s;
}

} // namespace

// The picture check: cleave's own renderer draws the shattered duck in its texture. The hue
// histogram of the duck's pixels matches the texture's, and a render without the attributes (the flat
// celadon of before) does not.
TEST(Attributes, TheRenderedDuckWearsItsTexture) {
  auto r = shatterDuck(12);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  RenderOptions o;
  o.width = 480, o.height = 270, o.ground = false;
  std::vector<std::string> warnings;
  auto textured = renderFragments(r->shatter, 0.2, o, r->attributes.get(), &warnings);
  if (!textured && textured.status().code() == ErrorCode::IoError) GTEST_SKIP() << textured.status().message();
  ASSERT_TRUE(textured.isOk()) << textured.status().message();
  EXPECT_TRUE(warnings.empty()) << warnings.front();
  auto flat = renderFragments(r->shatter, 0.2, o);
  ASSERT_TRUE(flat.isOk()) << flat.status().message();
  // The clear colour (0.86, 0.89, 0.93) is the background.
  auto background = [](const std::uint8_t* p) {
    return std::abs(p[0] - 219) + std::abs(p[1] - 227) + std::abs(p[2] - 237) < 12;
  };
  int w = 0, h = 0, channels = 0;
  std::unique_ptr<stbi_uc, void (*)(void*)> tex(
      stbi_load((test::assimpModels() / "Collada/duckCM.tga").c_str(), &w, &h, &channels, 3), stbi_image_free);
  ASSERT_TRUE(tex);
  const auto want = hueHistogram(tex.get(), std::size_t(w) * h, 3, [](const std::uint8_t*) { return false; });
  const auto got = hueHistogram(textured->rgb.data(), textured->rgb.size() / 3, 3, background);
  const auto before = hueHistogram(flat->rgb.data(), flat->rgb.size() / 3, 3, background);
  std::cout << "hue histogram intersection with the texture: textured render " << intersection(got, want)
            << ", flat render " << intersection(before, want) << "\n";
  EXPECT_GT(intersection(got, want), 0.6);
  EXPECT_LT(intersection(before, want), 0.2);
}

// The fracture surface's own texture (--interior-texture, object.interior_texture): embedded in the
// .glb as the fracture material's base colour, named by the OBJ files' MTL and copied beside them, and
// drawn on the caps by the renderer.
TEST(Attributes, AnInteriorTextureReachesEveryOutput) {
  const auto dir = test::scratch("interior");
  Image red;
  red.width = 4, red.height = 4;
  for (int k = 0; k < 16; ++k) red.rgb.insert(red.rgb.end(), {200, 30, 20});
  ASSERT_TRUE(writePng(red, dir / "red.png").isOk());
  ShatterRequest rq;
  rq.mesh = test::cgalMesh("cube.off");
  rq.pieces = 6;
  rq.interior_texture = dir / "red.png";
  rq.out_dir = dir / "obj";
  auto r = runShatter(rq);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_TRUE(std::filesystem::exists(rq.out_dir / "red.png"));
  EXPECT_NE(test::readText(rq.out_dir / "fragment_0000.mtl").find("map_Kd red.png"), std::string::npos);
  GltfOptions go;
  go.cap_texture = rq.interior_texture;
  ASSERT_TRUE(writeGlb(gltfFragments(r->shatter), {}, dir / "cube.glb", go).isOk());
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile((dir / "cube.glb").string(), 0);
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  EXPECT_EQ(scene->mNumTextures, 2u); // the normal map and the interior texture
  bool fracture_textured = false;
  for (unsigned k = 0; k < scene->mNumMaterials; ++k)
    if (std::string(scene->mMaterials[k]->GetName().C_Str()) == "fracture surface")
      fracture_textured = scene->mMaterials[k]->GetTextureCount(aiTextureType_BASE_COLOR) +
                              scene->mMaterials[k]->GetTextureCount(aiTextureType_DIFFUSE) >
                          0;
  EXPECT_TRUE(fracture_textured);
  RenderOptions o;
  o.width = 320, o.height = 180, o.ground = false;
  auto plain = renderFragments(r->shatter, 0.4, o);
  if (!plain && plain.status().code() == ErrorCode::IoError) GTEST_SKIP() << plain.status().message();
  ASSERT_TRUE(plain.isOk());
  o.cap_texture = rq.interior_texture;
  std::vector<std::string> warnings;
  auto textured = renderFragments(r->shatter, 0.4, o, nullptr, &warnings);
  ASSERT_TRUE(textured.isOk());
  EXPECT_TRUE(warnings.empty());
  auto reddish = [](const Image& img) {
    std::size_t n = 0;
    for (std::size_t i = 0; i < img.rgb.size(); i += 3)
      n += img.rgb[i] > img.rgb[i + 1] + 60 && img.rgb[i] > img.rgb[i + 2] + 60;
    return n;
  };
  std::cout << "red pixels: " << reddish(*plain) << " plain, " << reddish(*textured) << " with the texture\n";
  EXPECT_EQ(reddish(*plain), 0u);
  EXPECT_GT(reddish(*textured), std::size_t(o.width * o.height / 50));
}

namespace {

// A 1 m cube in OBJ, each face with its own UVs, one textured material with a normal map and an
// emission map (the MTL's `norm` and `map_Ke`).
void writeMappedCube(const std::filesystem::path& dir) {
  Image texel;
  texel.width = 2, texel.height = 2, texel.rgb = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255};
  ASSERT_TRUE(writePng(texel, dir / "wood.png").isOk());
  texel.rgb = {128, 128, 255, 128, 128, 255, 128, 128, 255, 128, 128, 255};
  ASSERT_TRUE(writePng(texel, dir / "bumps.png").isOk());
  texel.rgb = {255, 200, 0, 255, 200, 0, 255, 200, 0, 255, 200, 0};
  ASSERT_TRUE(writePng(texel, dir / "glow.png").isOk());
  test::writeText(dir / "cube.mtl", "newmtl wood\nKd 1 1 1\nmap_Kd wood.png\nnorm bumps.png\nmap_Ke glow.png\n");
  test::writeText(dir / "cube.obj", "mtllib cube.mtl\n"
                                    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                                    "usemtl wood\n"
                                    "f 1/1 4/2 3/3 2/4\nf 5/1 6/2 7/3 8/4\nf 1/1 2/2 6/3 5/4\n"
                                    "f 2/1 3/2 7/3 6/4\nf 3/1 4/2 8/3 7/4\nf 4/1 1/2 5/3 8/4\n");
}

// The name of the texture of `type` on the material called `name` in an assimp scene, or "".
std::string textureOf(const aiScene& scene, const std::string& name, aiTextureType type) {
  for (unsigned k = 0; k < scene.mNumMaterials; ++k) {
    if (scene.mMaterials[k]->GetName().C_Str() != name) continue;
    aiString tex;
    if (scene.mMaterials[k]->GetTexture(type, 0, &tex) == AI_SUCCESS) return tex.C_Str();
  }
  return "";
}

} // namespace

// A material's normal map and emission map are read, copied beside the OBJ fragments and named by
// their MTL: map_Bump (Blender's reading) and norm (assimp's), and map_Ke; assimp reads them back.
TEST(Attributes, NormalAndEmissionMapsReachTheFragmentsMtl) {
  const auto dir = test::scratch("mapped");
  writeMappedCube(dir);
  auto loaded = mesh::loadMesh(dir / "cube.obj");
  ASSERT_TRUE(loaded.isOk()) << loaded.status().message();
  const mesh::SurfaceMaterial* wood = nullptr;
  for (const auto& m : loaded->attributes.materials)
    if (m.name == "wood") wood = &m;
  ASSERT_NE(wood, nullptr);
  EXPECT_EQ(wood->normal_texture.file, (dir / "bumps.png").lexically_normal());
  EXPECT_EQ(wood->emissive_texture.file, (dir / "glow.png").lexically_normal());

  ShatterRequest rq;
  rq.mesh = dir / "cube.obj";
  rq.pieces = 5;
  rq.seed = 2;
  rq.out_dir = dir / "out";
  auto r = runShatter(rq);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  ASSERT_EQ(r->files.size(), r->shatter.fragments.size());
  for (const char* tex : {"wood.png", "bumps.png", "glow.png"})
    EXPECT_EQ(test::readText(rq.out_dir / tex), test::readText(dir / tex)) << tex;
  for (const auto& file : r->files) {
    const std::string mtl = test::readText(std::filesystem::path(file).replace_extension(".mtl"));
    EXPECT_NE(mtl.find("map_Kd wood.png\n"), std::string::npos) << mtl;
    EXPECT_NE(mtl.find("map_Bump bumps.png\n"), std::string::npos) << mtl;
    EXPECT_NE(mtl.find("norm bumps.png\n"), std::string::npos) << mtl;
    EXPECT_NE(mtl.find("map_Ke glow.png\n"), std::string::npos) << mtl;
    Assimp::Importer importer;
    const aiScene* scene = importer.ReadFile(file.string(), 0);
    ASSERT_NE(scene, nullptr) << importer.GetErrorString();
    EXPECT_EQ(textureOf(*scene, "wood", aiTextureType_DIFFUSE), "wood.png");
    EXPECT_EQ(textureOf(*scene, "wood", aiTextureType_NORMALS), "bumps.png");
    EXPECT_EQ(textureOf(*scene, "wood", aiTextureType_EMISSIVE), "glow.png");
    EXPECT_EQ(textureOf(*scene, "fracture_surface", aiTextureType_NORMALS), "");
  }
}

// A scene's fragment files (outputs.fragments) keep the asset's look, as the shatter command's do,
// at the fragments' final poses: the duck's UVs, its material and texture beside the files, the
// fracture material on the caps, and the asset's normals turned with each fragment.
TEST(Attributes, SceneFragmentFilesKeepTheLookAtTheirFinalPoses) {
  const auto dir = test::scratch("scene_look");
  nlohmann::json j = {
      {"object",
       {{"mesh", (test::assimpModels() / "Collada/duck.dae").string()}, {"size", 0.3}, {"rotation", {0, 40, 0}}}},
      {"material", {{"preset", "glass"}}},
      {"seeding", {{"count", 8}}},
      {"ground", {{"restitution", 0.15}, {"friction", 0.6}}},
      {"drop_height", 2},
      {"duration", 1.5},
      {"outputs", {{"fragments", "obj"}, {"gltf", false}, {"frames", false}}}};
  auto scene = parseScene(j.dump(), dir / "s.json");
  ASSERT_TRUE(scene.isOk()) << scene.status().message();
  SceneRunOptions o;
  o.out_dir = dir / "out";
  auto r = runScene(scene.value(), o);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  const std::filesystem::path folder = o.out_dir / "fragments";
  EXPECT_TRUE(std::filesystem::exists(folder / "duckCM.tga"));
  std::size_t outer_faces = 0, normals_agree = 0, turned = 0;
  for (std::size_t f = 0; f < r->fragments.size(); ++f) {
    char name[64];
    std::snprintf(name, sizeof name, "fragment_%04zu.obj", f);
    const auto& src = r->shatter.fragments[f];
    const Eigen::Matrix3d rot = r->fragments[f].final_rotation.normalized().toRotationMatrix();
    turned += Eigen::AngleAxisd(rot).angle() > 0.2;
    mesh::Aabb want;
    for (const mesh::Vec3& v : src.fragment.mesh.vertices)
      want.extend(rot * (v - src.mass.centroid) + r->fragments[f].final_position);
    // Read as a user's tool reads it: OBJ is y up, so cleave's loader turns it back to z up.
    auto back = mesh::loadMesh(folder / name);
    ASSERT_TRUE(back.isOk()) << back.status().message();
    mesh::Aabb got;
    for (const mesh::Vec3& v : back->mesh.vertices) got.extend(v);
    EXPECT_LT((got.min - want.min).norm(), 1e-5) << name; // assimp reads floats
    EXPECT_LT((got.max - want.max).norm(), 1e-5) << name;
    Assimp::Importer importer;
    const aiScene* s = importer.ReadFile((folder / name).string(), 0);
    ASSERT_NE(s, nullptr) << importer.GetErrorString();
    EXPECT_EQ(textureOf(*s, "blinn3", aiTextureType_DIFFUSE), "duckCM.tga") << name;
    std::size_t caps = 0, faces_capped = 0;
    for (auto c : src.fragment.cap) caps += c;
    for (unsigned k = 0; k < s->mNumMeshes; ++k) {
      const aiMesh* m = s->mMeshes[k];
      const std::string mat = s->mMaterials[m->mMaterialIndex]->GetName().C_Str();
      if (mat == "fracture_surface") {
        faces_capped += m->mNumFaces;
        continue;
      }
      ASSERT_TRUE(m->HasTextureCoords(0)) << name;
      ASSERT_TRUE(m->HasNormals()) << name;
      // The file's own normals against its faces' turn, both in the file's frame.
      for (unsigned t = 0; t < m->mNumFaces; ++t) {
        const aiFace& face = m->mFaces[t];
        if (face.mNumIndices != 3) continue;
        const aiVector3D a = m->mVertices[face.mIndices[0]], b = m->mVertices[face.mIndices[1]],
                         c = m->mVertices[face.mIndices[2]];
        const aiVector3D n = (b - a) ^ (c - a);
        if (n.Length() == 0) continue;
        aiVector3D sum = m->mNormals[face.mIndices[0]] + m->mNormals[face.mIndices[1]] + m->mNormals[face.mIndices[2]];
        ++outer_faces;
        normals_agree += (sum * n) > 0.7f * sum.Length() * n.Length();
      }
    }
    EXPECT_EQ(faces_capped, caps) << name;
  }
  std::cout << r->fragments.size() << " fragments, " << turned << " turned by over 0.2 rad; " << normals_agree << " of "
            << outer_faces << " outer faces have normals within 45 degrees of their own\n";
  EXPECT_GT(turned, 0u);
  EXPECT_GT(normals_agree, 0.9 * outer_faces);
}

namespace {

// The JSON chunk of a binary glTF.
nlohmann::json glbJson(const std::filesystem::path& glb) {
  const std::string bytes = test::readText(glb);
  if (bytes.size() < 20) return nullptr;
  std::uint32_t length = 0;
  std::memcpy(&length, bytes.data() + 12, 4);
  return nlohmann::json::parse(bytes.substr(20, length));
}

} // namespace

// glTF's own maps go through: assimp's BoxTexcoords has a metallic-roughness map on its second UV set,
// which the .glb names with texCoord 1 beside a TEXCOORD_1; an occlusion map is written as one.
TEST(Attributes, MetallicRoughnessAndOcclusionMapsReachTheGlb) {
  const auto dir = test::scratch("mr");
  ShatterRequest rq;
  rq.mesh = test::assimpModels() / "glTF2/BoxTexcoords-glTF/boxTexcoords.gltf";
  rq.pieces = 6;
  rq.seed = 1;
  auto r = runShatter(rq);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  ASSERT_EQ(r->attributes->uv.size(), 2u);
  const mesh::SurfaceMaterial* box = nullptr;
  for (const auto& m : r->attributes->materials)
    if (m.name == "Material") box = &m;
  ASSERT_NE(box, nullptr);
  ASSERT_FALSE(box->metallic_roughness_texture.empty());
  EXPECT_EQ(box->metallic_roughness_texture.uv_set, 1u);
  EXPECT_TRUE(box->occlusion_texture.empty());
  // The same material with an occlusion map (the file has none), to see the writer name it.
  std::vector<mesh::SurfaceMaterial> materials = r->attributes->materials;
  for (auto& m : materials)
    if (m.name == "Material") m.occlusion_texture = m.base_colour_texture;
  const std::vector<mesh::CornerAttributes> corners = sampleAttributes(r->shatter, *r->attributes);
  GltfOptions go;
  go.materials = materials;
  const auto glb = dir / "box.glb";
  ASSERT_TRUE(writeGlb(gltfFragments(r->shatter, corners), {}, glb, go).isOk());
  const nlohmann::json j = glbJson(glb);
  ASSERT_TRUE(j.is_object());
  int material = -1;
  for (std::size_t k = 0; k < j["materials"].size(); ++k)
    if (j["materials"][k].value("name", "") == "Material") material = int(k);
  ASSERT_GE(material, 0);
  const nlohmann::json& m = j["materials"][material];
  ASSERT_TRUE(m["pbrMetallicRoughness"].contains("metallicRoughnessTexture")) << m.dump();
  EXPECT_EQ(m["pbrMetallicRoughness"]["metallicRoughnessTexture"]["texCoord"], 1);
  ASSERT_TRUE(m.contains("occlusionTexture")) << m.dump();
  EXPECT_EQ(m["occlusionTexture"]["texCoord"], 0);
  std::size_t primitives = 0;
  for (const auto& mesh_json : j["meshes"])
    for (const auto& p : mesh_json["primitives"])
      if (p.value("material", -1) == material) {
        ++primitives;
        EXPECT_TRUE(p["attributes"].contains("TEXCOORD_1")) << p.dump();
      }
  EXPECT_GT(primitives, 0u);
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(glb.string(), 0);
  ASSERT_NE(scene, nullptr) << importer.GetErrorString();
  bool mr = false;
  for (unsigned k = 0; k < scene->mNumMaterials; ++k)
    mr = mr || scene->mMaterials[k]->GetTextureCount(aiTextureType_UNKNOWN) > 0;
  EXPECT_TRUE(mr);
  const auto [errors, warns] = validate(glb, dir);
  if (errors != -1) {
    EXPECT_EQ(errors, 0);
    EXPECT_EQ(warns, 0);
  }
}

// Mesh in and out: OFF dialects, assimp formats, writers read back by assimp, atomic writes.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>

#include "test_support.hpp"

#include <nlohmann/json.hpp>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace cleave;
using namespace cleave::mesh;

namespace {

Result<LoadedMesh> offFromText(const std::string& text) {
  std::istringstream in(text);
  return readOff(in, "test.off");
}

} // namespace

TEST(OffReader, CountsOnTheHeaderLineCommentsAndColours) {
  auto r = offFromText("COFF 4 4 6 # a tetrahedron\n"
                       "# comment line\n\n"
                       "0 0 0 255 0 0 255\n1 0 0 255 0 0 255\n0 1 0 0 255 0 255\n0 0 1 0 0 255 255\n"
                       "3 0 2 1 10 20 30\n3 0 1 3\n3 0 3 2\n3 1 2 3 # last face\n");
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_EQ(r->mesh.vertexCount(), 4u);
  EXPECT_EQ(r->mesh.triangleCount(), 4u);
  EXPECT_NEAR(signedVolume(r->mesh), 1.0 / 6.0, 1e-15);
  EXPECT_EQ(r->report.reader, "cleave-off");
}

TEST(OffReader, NoffHomogeneousAndCountsOnTheirOwnLine) {
  auto noff = offFromText("NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n");
  ASSERT_TRUE(noff.isOk()) << noff.status().message();
  EXPECT_EQ(noff->mesh.triangleCount(), 1u);
  auto four = offFromText("4OFF\n3 1 0\n0 0 0 1\n2 0 0 2\n0 4 0 4\n3 0 1 2\n");
  ASSERT_TRUE(four.isOk()) << four.status().message();
  EXPECT_DOUBLE_EQ(four->mesh.vertices[1].x(), 1.0);
  EXPECT_DOUBLE_EQ(four->mesh.vertices[2].y(), 1.0);
}

TEST(OffReader, ConcavePolygonIsEarClippedWithItsArea) {
  // An L-shaped hexagon of area 3: a fan from corner 0 would leave the notch and overlap.
  auto r = offFromText("OFF\n6 1 0\n0 0 0\n2 0 0\n2 1 0\n1 1 0\n1 2 0\n0 2 0\n6 0 1 2 3 4 5\n");
  ASSERT_TRUE(r.isOk());
  EXPECT_EQ(r->mesh.triangleCount(), 4u);
  EXPECT_EQ(r->report.polygons_triangulated, 1u);
  double area = 0;
  for (std::size_t t = 0; t < r->mesh.triangleCount(); ++t) {
    const Vec3 n = doubleAreaVector(r->mesh, t);
    EXPECT_GT(n.z(), 0) << "triangle " << t << " lost the polygon's winding";
    area += 0.5 * n.norm();
  }
  EXPECT_NEAR(area, 3.0, 1e-12);
  for (std::uint32_t s : r->mesh.source) EXPECT_EQ(s, 0u);
}

TEST(OffReader, BadInputGivesOneLineErrorsNamingTheFile) {
  const std::pair<const char*, ErrorCode> cases[] = {
      {"OFF\n4 1 0\n0 0 0\n1 0 0\n", ErrorCode::ParseError},                       // truncated vertices
      {"OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", ErrorCode::ParseError},       // truncated faces
      {"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", ErrorCode::ParseError},       // index out of range
      {"OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n", ErrorCode::NonFiniteInput}, // NaN
      {"OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", ErrorCode::ParseError},       // not a number
      {"OFF\n99999999999 99999999999 0\n0 0 0\n", ErrorCode::ParseError},          // hostile counts
      {"OFF BINARY\n", ErrorCode::ParseError},
      {"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", ErrorCode::EmptyMesh}, // only a line
      {"", ErrorCode::EmptyMesh},
  };
  for (const auto& [text, code] : cases) {
    auto r = offFromText(text);
    ASSERT_FALSE(r.isOk()) << text;
    EXPECT_EQ(r.status().code(), code) << text << " -> " << r.status().message();
    EXPECT_EQ(r.status().message().rfind("test.off", 0), 0u) << r.status().message();
    EXPECT_EQ(r.status().message().find('\n'), std::string::npos);
  }
}

TEST(OffReader, CgalOffStandardHeaders) {
  // cactus.off and dino.off: COFF with RGBA per vertex, counts on the second line.
  for (const auto& [name, nv, nf] : {std::tuple{"cactus.off", 620u, 1236u}, std::tuple{"dino.off", 3916u, 7828u}}) {
    auto r = loadMesh(test::cgalMesh(name));
    ASSERT_TRUE(r.isOk()) << r.status().message();
    EXPECT_EQ(r->mesh.vertexCount(), nv) << name;
    EXPECT_EQ(r->mesh.triangleCount(), nf) << name;
  }
}

namespace {

// A glTF file whose nodes (`nodes`, JSON) instance one triangle, (0,0,0) (1,0,0) (0,1,0), held in a
// base64 buffer; `roots` lists the scene's nodes.
std::string oneTriangleGltf(const std::string& roots, const std::string& nodes) {
  const float tri[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  static const char* tbl = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* bytes = reinterpret_cast<const unsigned char*>(tri);
  std::string b64;
  for (std::size_t i = 0; i < sizeof tri; i += 3) {
    const unsigned v = bytes[i] << 16 | bytes[i + 1] << 8 | bytes[i + 2];
    for (int k = 3; k >= 0; --k) b64 += tbl[(v >> (6 * k)) & 63];
  }
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":)" + roots + R"(}],"nodes":)" + nodes +
         R"(,"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
         R"("buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,)" +
         b64 +
         R"("}],"bufferViews":[{"buffer":0,"byteLength":36}],)"
         R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}]})";
}

} // namespace

TEST(Loader, AssimpSceneNodesWithTransformsApplied) {
  // A glTF scene with two nodes instancing one triangle: one translated by (10, 0, 0), one scaled by 2.
  const auto dir = test::scratch("gltf_nodes");
  test::writeText(dir / "nodes.gltf",
                  oneTriangleGltf(R"([0,1])", R"([{"mesh":0,"translation":[10,0,0]},{"mesh":0,"scale":[2,2,2]}])"));
  auto r = loadMesh(dir / "nodes.gltf");
  ASSERT_TRUE(r.isOk()) << r.status().message();
  ASSERT_EQ(r->mesh.triangleCount(), 2u);
  // glTF is y up: the file's y is cleave's z (and its z cleave's -y).
  EXPECT_EQ(r->report.frame.up_axis, 'y');
  const Aabb box = referencedBounds(r->mesh);
  EXPECT_DOUBLE_EQ(box.max.x(), 11.0);
  EXPECT_DOUBLE_EQ(box.max.z(), 2.0);
  EXPECT_DOUBLE_EQ(box.max.y(), 0.0);
  EXPECT_EQ(r->report.parts.size(), 2u);
  EXPECT_EQ(r->mesh.source[0], 0u);
  EXPECT_EQ(r->mesh.source[1], 1u);
}

// Each part names the node that places it, its place among the nodes that hold meshes, and the
// node's metadata (glTF's extras) as JSON, through the reader process and without it alike.
TEST(Loader, PartsNameTheirNodesAndCarryTheirExtras) {
  const auto dir = test::scratch("gltf_node_extras");
  // Node 0 (no mesh) holds "Vase" and an unnamed node; "Table" comes last.
  test::writeText(
      dir / "extras.gltf",
      oneTriangleGltf(
          R"([0,3])",
          R"([{"name":"Group","children":[1,2]},)"
          R"({"name":"Vase","mesh":0,"translation":[0,5,0],"extras":{"cleave_velocity":[1.5,0,-2],"note":"a \"blue\" vase","n":7}},)"
          R"({"mesh":0,"translation":[3,0,0]},)"
          R"({"name":"Table","mesh":0,"extras":{"cleave_static":true,"cleave_friction":0.25}}])"));
  for (const bool isolate : {true, false}) {
    LoadOptions o;
    o.isolate_reader = isolate;
    auto r = loadMesh(dir / "extras.gltf", o);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    ASSERT_EQ(r->report.parts.size(), 3u) << isolate;
    const MeshPart &vase = r->report.parts[0], &unnamed = r->report.parts[1], &table = r->report.parts[2];
    EXPECT_EQ(vase.node, "Vase");
    EXPECT_EQ(unnamed.node, "nodes[2]"); // assimp names an unnamed glTF node by its place in the file
    EXPECT_EQ(table.node, "Table");
    EXPECT_EQ(vase.node_index, 0u);
    EXPECT_EQ(unnamed.node_index, 1u);
    EXPECT_EQ(table.node_index, 2u);
    // The node's triangle is where its translation puts it (y up: the file's y is cleave's z).
    EXPECT_DOUBLE_EQ(r->mesh.vertices[r->mesh.triangles[vase.first_triangle][0]].z(), 5.0);
    const auto extras = nlohmann::json::parse(vase.node_extras);
    ASSERT_TRUE(extras.is_object()) << vase.node_extras;
    EXPECT_EQ(extras["cleave_velocity"], nlohmann::json({1.5, 0, -2})) << vase.node_extras;
    EXPECT_EQ(extras["note"], "a \"blue\" vase");
    EXPECT_EQ(extras["n"], 7);
    const auto table_extras = nlohmann::json::parse(table.node_extras);
    EXPECT_TRUE(table_extras["cleave_static"] == true || table_extras["cleave_static"] == 1) << table.node_extras;
    EXPECT_DOUBLE_EQ(table_extras["cleave_friction"].get<double>(), 0.25);
    EXPECT_TRUE(unnamed.node_extras.empty() || nlohmann::json::parse(unnamed.node_extras).empty())
        << unnamed.node_extras;
  }
}

TEST(Loader, ColladaDuckAndStlWithHole) {
  auto duck = loadMesh(test::assimpModels() / "Collada" / "duck.dae");
  ASSERT_TRUE(duck.isOk()) << duck.status().message();
  EXPECT_GT(duck->mesh.triangleCount(), 4000u);
  EXPECT_GT(duck->report.exact_duplicates_merged, 0u) << "Collada splits vertices by UV; positions must merge";
  auto sphere = loadMesh(test::assimpModels() / "STL" / "sphereWithHole.stl");
  ASSERT_TRUE(sphere.isOk()) << sphere.status().message();
  const MeshDiagnostics d = diagnose(sphere->mesh);
  EXPECT_FALSE(d.closed);
  EXPECT_GT(d.boundary_edges, 0u);
}

TEST(Loader, ColladaStandsOnItsUpAxis) {
  // The duck is authored y up (<up_axis>Y_UP</up_axis>): it stands along cleave's z, its height (z)
  // the file's y extent. The same file saying Z_UP stands as its numbers are.
  const auto dir = test::scratch("collada_up");
  std::string text = test::readText(test::assimpModels() / "Collada" / "duck.dae");
  const std::string tag = "<up_axis>Y_UP</up_axis>";
  const std::size_t at = text.find(tag);
  ASSERT_NE(at, std::string::npos);
  test::writeText(dir / "duck_y.dae", text);
  text.replace(at, tag.size(), "<up_axis>Z_UP</up_axis>");
  test::writeText(dir / "duck_z.dae", text);
  auto y = loadMesh(dir / "duck_y.dae"), z = loadMesh(dir / "duck_z.dae");
  ASSERT_TRUE(y.isOk()) << y.status().message();
  ASSERT_TRUE(z.isOk()) << z.status().message();
  EXPECT_EQ(y->report.frame.up_axis, 'y');
  EXPECT_EQ(y->report.frame.from, "collada");
  ASSERT_EQ(y->mesh.vertexCount(), z->mesh.vertexCount());
  // assimp turns the Z_UP file y up and the loader turns it back: its numbers as written. The Y_UP
  // file's (x, y, z) is cleave's (x, -z, y).
  double worst = 0;
  for (std::size_t v = 0; v < y->mesh.vertexCount(); ++v) {
    const Vec3 raw = z->mesh.vertices[v];
    worst = std::max(worst, (y->mesh.vertices[v] - Vec3(raw.x(), -raw.z(), raw.y())).norm());
  }
  EXPECT_LT(worst, 1e-6);
  // The duck stands: taller (z) than it is deep (y).
  const Aabb box = referencedBounds(y->mesh);
  EXPECT_GT(box.extent().z(), box.extent().y());
  // Formats that say nothing about axes are taken as they are.
  auto stl = loadMesh(test::assimpModels() / "STL" / "sphereWithHole.stl");
  ASSERT_TRUE(stl.isOk());
  EXPECT_EQ(stl->report.frame.from, "none");
  EXPECT_TRUE(stl->report.frame.toWorld().isIdentity());
}

TEST(Loader, UpAxesTurnToZ) {
  for (char axis : {'x', 'y', 'z'})
    for (bool negative : {false, true}) {
      const Eigen::Matrix3d r = upToWorld(axis, negative);
      Vec3 up = Vec3::Zero();
      up[axis - 'x'] = negative ? -1 : 1;
      EXPECT_LT((r * up - Vec3::UnitZ()).norm(), 1e-15) << axis << negative;
      EXPECT_NEAR(r.determinant(), 1.0, 1e-15) << axis << negative; // a rotation, not a mirror
    }
  EXPECT_LT((worldToGltf() * Vec3::UnitZ() - Vec3::UnitY()).norm(), 1e-15);
}

TEST(Loader, DevicesAndFifosAreRefusedWithoutReading) {
  // /dev/zero read without end (2 GB in 10 s) and a FIFO blocked forever: both are refused, by name,
  // before anything is opened. A symbolic link to a mesh is followed.
  const auto dir = test::scratch("not_regular");
  auto zero = loadMesh("/dev/zero");
  EXPECT_EQ(zero.status().code(), ErrorCode::NotFound);
  EXPECT_NE(zero.status().message().find("/dev/zero: not a regular file"), std::string::npos)
      << zero.status().message();
  const std::string fifo = (dir / "f.off").string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  auto blocked = loadMesh(fifo);
  EXPECT_EQ(blocked.status().code(), ErrorCode::NotFound);
  EXPECT_NE(blocked.status().message().find("not a regular file"), std::string::npos) << blocked.status().message();
  std::filesystem::create_symlink(test::cgalMesh("cube.off"), dir / "link.off");
  EXPECT_TRUE(loadMesh(dir / "link.off").isOk());
}

TEST(Loader, MissingAndEmptyFiles) {
  const auto dir = test::scratch("missing");
  auto none = loadMesh(dir / "nope.obj");
  EXPECT_EQ(none.status().code(), ErrorCode::NotFound);
  test::writeText(dir / "empty.stl", "");
  EXPECT_EQ(loadMesh(dir / "empty.stl").status().code(), ErrorCode::EmptyMesh);
  EXPECT_EQ(loadMesh(dir).status().code(), ErrorCode::NotFound);
}

class RoundTrip : public ::testing::TestWithParam<const char*> {};

TEST_P(RoundTrip, WrittenFileReadsBackThroughAssimp) {
  TriangleMesh sphere = makeIcosphere(0.7, 3);
  for (Vec3& v : sphere.vertices) v += Vec3(0.1, 0.2, 0.3); // off the axes, so that a turn would show
  const auto dir = test::scratch(std::string("roundtrip_") + GetParam());
  const auto file = dir / (std::string("sphere.") + GetParam());
  ASSERT_TRUE(saveMesh(sphere, file).isOk());
  // Read back through assimp, not through cleave's writer's assumptions.
  auto back = loadMesh(file);
  ASSERT_TRUE(back.isOk()) << back.status().message();
  EXPECT_EQ(back->report.reader, "assimp");
  EXPECT_EQ(back->mesh.triangleCount(), sphere.triangleCount());
  EXPECT_EQ(back->mesh.vertexCount(), sphere.vertexCount()); // STL is a soup: positions merge back
  // assimp 5.2 keeps coordinates as 32-bit floats, whatever precision the file has.
  EXPECT_NEAR(signedVolume(back->mesh), signedVolume(sphere), 1e-6);
  EXPECT_TRUE(diagnose(back->mesh).closed);
  // Where it was: a .glb is written y up and read back z up.
  const Aabb written = referencedBounds(sphere), read = referencedBounds(back->mesh);
  EXPECT_LT((written.min - read.min).norm() + (written.max - read.max).norm(), 1e-6);
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos) << "temporary file left behind";
}

INSTANTIATE_TEST_SUITE_P(Formats, RoundTrip, ::testing::Values("obj", "ply", "stl", "glb"));

TEST(AtomicWrite, FailedWriteLeavesTheOldFileAndNoTemporary) {
  const auto dir = test::scratch("atomic");
  const auto file = dir / "keep.obj";
  test::writeText(file, "original");
  auto s = writeFileAtomically(file, [](std::ostream& out) {
    out << "half a file";
    return false; // the writer gives up midway
  });
  EXPECT_FALSE(s.isOk());
  EXPECT_EQ(test::readText(file), "original");
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1u);
}

TEST(AtomicWrite, RefusesBadTargets) {
  const auto dir = test::scratch("atomic_bad");
  const TriangleMesh box = makeBox(Vec3(1, 1, 1));
  EXPECT_EQ(saveMesh(box, dir / "box.xyz").code(), ErrorCode::UnsupportedFormat);
  EXPECT_EQ(saveMesh(TriangleMesh{}, dir / "empty.obj").code(), ErrorCode::EmptyMesh);
  test::writeText(dir / "file", "x");
  EXPECT_EQ(saveMesh(box, dir / "file" / "box.obj").code(), ErrorCode::IoError); // parent is a file
  TriangleMesh bad = box;
  bad.vertices[0].x() = std::nan("");
  EXPECT_EQ(saveMesh(bad, dir / "nan.obj").code(), ErrorCode::InvalidArgument);
  EXPECT_FALSE(std::filesystem::exists(dir / "nan.obj"));
  // A target that is a folder is refused before anything is written, and no temporary file stays.
  std::filesystem::create_directories(dir / "taken.obj" / "inside");
  const Status taken = saveMesh(box, dir / "taken.obj");
  EXPECT_EQ(taken.code(), ErrorCode::IoError);
  EXPECT_NE(taken.message().find("taken.obj: is a folder; refusing to replace it"), std::string::npos)
      << taken.message();
  // A failure gives the system's reason, never that of the clean-up after it.
  const Status under_file = saveMesh(box, dir / "file" / "box.obj");
  EXPECT_EQ(under_file.message().find("Success"), std::string::npos) << under_file.message();
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
}

TEST(Regressions, DataFolderFiles) {
  const std::filesystem::path data = std::filesystem::path(CLEAVE_SOURCE_DIR) / "data" / "regressions";
  auto hexagon = loadMesh(data / "concave-hexagon.off");
  ASSERT_TRUE(hexagon.isOk()) << hexagon.status().message();
  EXPECT_EQ(hexagon->mesh.triangleCount(), 4u);
  // bench/fuzz.sh's first finding: a property type mangled to "doubl\xfd" kept assimp's PLY reader
  // busy until the isolated reader's 30 s deadline; the header check refuses it at once, by line.
  auto mangled = loadMesh(data / "fuzz-ply-unknown-property-type.ply");
  ASSERT_FALSE(mangled.isOk());
  EXPECT_EQ(mangled.status().code(), ErrorCode::ParseError);
  EXPECT_NE(mangled.status().message().find("PLY header line 4: a property is neither"), std::string::npos)
      << mangled.status().message();
  auto ply = loadMesh(data / "ply-without-end-header.ply"); // would hang inside assimp
  ASSERT_FALSE(ply.isOk());
  EXPECT_EQ(ply.status().code(), ErrorCode::ParseError);
  // With the pre-check bypassed (no extension), the isolated reader's deadline still ends it.
  const auto dir = test::scratch("hang");
  std::filesystem::copy_file(data / "ply-without-end-header.ply", dir / "noext");
  LoadOptions quick;
  quick.reader_timeout_seconds = 5;
  auto hung = loadMesh(dir / "noext", quick);
  EXPECT_FALSE(hung.isOk());
}

// The isolated reader is a program of its own (cleave-reader), started with posix_spawn, not a fork of
// the caller: a fork copies a process whose other threads may hold the allocator's or any other lock,
// and the child then hangs on it (the sanitizer suite's Collada duck, under TBB's busy workers). Here
// four threads allocate and free without pause while the duck is read twenty times.
TEST(Loader, IsolatedReaderIsAProgramOfItsOwnAndSafeBesideBusyThreads) {
  std::atomic<bool> stop{false};
  std::vector<std::thread> busy;
  for (int t = 0; t < 4; ++t)
    busy.emplace_back([&stop] {
      std::vector<std::unique_ptr<std::string>> held(64);
      for (std::size_t i = 0; !stop.load(std::memory_order_relaxed); ++i)
        held[i % held.size()] = std::make_unique<std::string>(100 + i % 4000, 'x');
    });
  const std::filesystem::path duck = test::assimpModels() / "Collada" / "duck.dae";
  std::size_t first = 0;
  for (int i = 0; i < 20; ++i) {
    auto r = loadMesh(duck);
    ASSERT_TRUE(r.isOk()) << i << ": " << r.status().message();
    if (i == 0) first = r->mesh.triangleCount();
    EXPECT_EQ(r->mesh.triangleCount(), first) << i;
    for (const std::string& note : r->report.notes)
      EXPECT_EQ(note.find("ran in this process"), std::string::npos) << note; // the helper was found
  }
  stop = true;
  for (std::thread& t : busy) t.join();
  EXPECT_GT(first, 4000u);
  // The helper runs assimp: a file on which assimp 5.2 crashes (a fuzzer's finding) becomes an error.
  const std::filesystem::path segv =
      std::filesystem::path(CLEAVE_SOURCE_DIR) / "data" / "regressions" / "fuzz-assimp-ply-segv.ply";
  // Renamed without its extension, so that cleave's own PLY header check leaves it to assimp.
  const auto dir = test::scratch("helper_crash");
  std::filesystem::copy_file(segv, dir / "noext");
  auto crashed = loadMesh(dir / "noext");
  ASSERT_FALSE(crashed.isOk());
  EXPECT_EQ(crashed.status().code(), ErrorCode::ParseError);
  EXPECT_EQ(crashed.status().message().rfind((dir / "noext").string(), 0), 0u) << crashed.status().message();
}

// Where the helper is not where the library expects it (CLEAVE_READER names another place), the file
// is read in the caller's process, and the report says so; a helper that gives no result is an error
// that names it; the program it names is what reads the file; the helper run by hand says what it is
// and exits 2.
TEST(Loader, WithoutItsHelperTheReaderRunsInProcessAndSaysSo) {
  const auto dir = test::scratch("no_helper");
  test::writeText(dir / "tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n");
  ASSERT_EQ(::setenv("CLEAVE_READER", (dir / "missing").c_str(), 1), 0);
  auto here = loadMesh(dir / "tri.obj");
  ASSERT_TRUE(here.isOk()) << here.status().message();
  EXPECT_EQ(here->mesh.triangleCount(), 4u);
  bool said = false;
  for (const std::string& note : here->report.notes)
    said = said || (note.find("ran in this process") != std::string::npos &&
                    note.find((dir / "missing").string()) != std::string::npos);
  EXPECT_TRUE(said) << "no note names the missing helper";
  ASSERT_EQ(::setenv("CLEAVE_READER", "/bin/false", 1), 0);
  auto none = loadMesh(dir / "tri.obj");
  ASSERT_FALSE(none.isOk());
  EXPECT_NE(none.status().message().find("/bin/false gave no result (exit status 1)"), std::string::npos)
      << none.status().message();
  // The reader is the program CLEAVE_READER names, started afresh: a wrapper that logs its arguments
  // and then becomes the real helper reads the file.
  const std::filesystem::path helper = CLEAVE_READER_BIN;
  ASSERT_TRUE(std::filesystem::exists(helper)) << helper;
  test::writeText(dir / "wrapper.sh", "#!/bin/sh\necho \"$@\" > '" + (dir / "args").string() + "'\nexec '" +
                                          helper.string() + "' \"$@\"\n");
  std::filesystem::permissions(dir / "wrapper.sh", std::filesystem::perms::owner_all);
  ASSERT_EQ(::setenv("CLEAVE_READER", (dir / "wrapper.sh").c_str(), 1), 0);
  auto wrapped = loadMesh(dir / "tri.obj");
  ASSERT_TRUE(wrapped.isOk()) << wrapped.status().message();
  EXPECT_EQ(wrapped->mesh.triangleCount(), 4u);
  std::ifstream args(dir / "args");
  std::string logged;
  std::getline(args, logged);
  EXPECT_EQ(logged.rfind("cleave-reader-1 " + std::to_string(::getpid()) + " " + (dir / "tri.obj").string(), 0), 0u)
      << logged;
  ASSERT_EQ(::unsetenv("CLEAVE_READER"), 0);
  EXPECT_EQ(WEXITSTATUS(std::system((helper.string() + " 2>/dev/null").c_str())), 2);
  auto back = loadMesh(dir / "tri.obj");
  ASSERT_TRUE(back.isOk()) << back.status().message();
  for (const std::string& note : back->report.notes)
    EXPECT_EQ(note.find("ran in this process"), std::string::npos) << note;
}

// The clean-up handler removes a registered folder with `rm -rf` in a child process. A signal that
// lands while the thread it runs on is inside malloc must not hang it: glibc's fork() takes malloc's
// locks for its atfork handlers, and the handler then waited on its own thread's lock forever (a
// SIGTERM during a 1,000-piece shatter hung so in the suite). Here a child process registers a
// folder, three threads allocate and free without pause, and SIGTERM arrives: twenty times, each
// must end by SIGTERM within 10 s with the folder gone.
TEST(AtomicWrite, ASignalThatLandsInsideMallocStillRemovesTheFolderAndEnds) {
  const auto dir = test::scratch("signal_in_malloc");
  for (int round = 0; round < 20; ++round) {
    const std::filesystem::path folder = dir / ("staging" + std::to_string(round));
    std::filesystem::create_directories(folder / "inner");
    test::writeText(folder / "inner" / "f.txt", "x");
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      removeOnSignal(folder);
      auto churn = [] {
        std::vector<void*> held(64, nullptr);
        for (std::size_t i = 0;; ++i) {
          std::free(held[i % held.size()]);
          held[i % held.size()] = std::malloc(16 + (i * 7919) % 4000);
        }
      };
      std::thread a(churn), b(churn);
      churn();
    }
    ::usleep(20000 + 3000 * round);
    ::kill(child, SIGTERM);
    int status = 0;
    bool ended = false;
    for (int wait = 0; wait < 1000 && !ended; ++wait) {
      ended = ::waitpid(child, &status, WNOHANG) == child;
      if (!ended) ::usleep(10000);
    }
    if (!ended) {
      ::kill(child, SIGKILL);
      ::waitpid(child, &status, 0);
    }
    ASSERT_TRUE(ended) << "round " << round << ": the handler hung";
    EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM) << "round " << round << ": status " << status;
    EXPECT_FALSE(std::filesystem::exists(folder)) << "round " << round;
  }
}

TEST(Loader, NonFiniteCoordinateThroughAssimp) {
  const auto dir = test::scratch("nan_obj");
  test::writeText(dir / "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
  auto r = loadMesh(dir / "nan.obj");
  ASSERT_FALSE(r.isOk());
  EXPECT_EQ(r.status().code(), ErrorCode::NonFiniteInput) << r.status().message();
}

// assimp's binary PLY reader eats a first data byte that looks like white space; the writer starts the
// vertex list where that cannot happen, and the mesh reads back exactly.
TEST(Writer, BinaryPlyWhoseFirstByteWouldBeWhiteSpaceReadsBack) {
  for (unsigned char low : {'\n', '\r', ' ', '\t'}) {
    TriangleMesh m = makeBox(Vec3(1, 2, 3));
    double x = m.vertices[0].x();
    unsigned char bytes[sizeof x];
    std::memcpy(bytes, &x, sizeof x);
    bytes[0] = low;
    std::memcpy(&x, bytes, sizeof x);
    m.vertices[0].x() = x; // moves the corner by a few ulps
    const auto path = test::scratch("ply_whitespace") / "box.ply";
    ASSERT_TRUE(saveMesh(m, path).isOk());
    auto back = loadMesh(path);
    ASSERT_TRUE(back.isOk()) << int(low) << ": " << back.status().message();
    EXPECT_EQ(back->mesh.triangleCount(), m.triangleCount());
    EXPECT_NEAR(signedVolume(back->mesh), signedVolume(m), 1e-12) << int(low);
  }
}

// Issue 28's lying header: a 4.7 KB .glb whose JSON chunk claims 2 GiB took 2 GB of memory inside
// assimp. The sizes are checked against the file's before anything is read.
TEST(Loader, ALyingGlbHeaderIsRefusedBeforeAllocating) {
  const auto dir = test::scratch("lying_glb");
  std::string body;
  auto put32 = [&body](std::uint32_t v) { body.append(reinterpret_cast<const char*>(&v), 4); };
  put32(0x80000000u);
  put32(0x4E4F534Au); // "JSON"
  body += std::string("{\"asset\":{\"version\":\"2.0\"}}   ") + std::string(4600, '\0');
  std::string file = "glTF";
  const std::uint32_t version = 2, total = std::uint32_t(12 + body.size());
  file.append(reinterpret_cast<const char*>(&version), 4).append(reinterpret_cast<const char*>(&total), 4) += body;
  test::writeText(dir / "lying.glb", file);
  auto r = loadMesh(dir / "lying.glb");
  ASSERT_FALSE(r.isOk());
  EXPECT_EQ(r.status().code(), ErrorCode::ParseError);
  EXPECT_NE(r.status().message().find("lying.glb"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("claims 2147483648 bytes"), std::string::npos) << r.status().message();
  // A header longer than the file is refused the same way; an honest .glb still loads.
  std::string longer = file;
  const std::uint32_t claimed = 1u << 30;
  longer.replace(8, 4, reinterpret_cast<const char*>(&claimed), 4);
  test::writeText(dir / "longer.glb", longer);
  auto l = loadMesh(dir / "longer.glb");
  ASSERT_FALSE(l.isOk());
  EXPECT_NE(l.status().message().find("the file has"), std::string::npos) << l.status().message();
  EXPECT_TRUE(loadMesh(test::assimpModels() / "glTF2/BoxTextured-glTF-Binary/BoxTextured.glb").isOk());
}

// Issue 28, W8: what a reader would drop without a word is either counted in a note or refused.
// OFF faces with fewer than 3 corners are dropped with a note; an ASCII PLY token that is not a plain
// decimal number ("0x41", "-inf", which assimp read as some index and dropped the face) and element
// counts the file cannot hold (2^31 vertices in 300 bytes: std::bad_alloc before) are refused by line.
TEST(Loader, DroppedFacesAreCountedAndUnreadableNumbersRefused) {
  const auto dir = test::scratch("dropped");
  test::writeText(dir / "deg.off", "OFF\n8 8 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n"
                                   "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n4 3 0 4 7\n0\n2 1 2\n");
  auto off = loadMesh(dir / "deg.off");
  ASSERT_TRUE(off.isOk()) << off.status().message();
  EXPECT_EQ(off->report.non_surface_faces_skipped, 2u);
  ASSERT_FALSE(off->report.notes.empty());
  EXPECT_NE(off->report.notes.back().find("2 faces with fewer than 3 corners dropped"), std::string::npos)
      << off->report.notes.back();
  const std::string header = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
                             "property float z\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n";
  const std::string vertices = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n";
  const std::string faces = "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n";
  test::writeText(dir / "good.ply", header + vertices + faces + "4 3 0 4 7\n");
  auto good = loadMesh(dir / "good.ply");
  ASSERT_TRUE(good.isOk()) << good.status().message();
  EXPECT_EQ(good->mesh.triangleCount(), 12u);
  for (const char* bad : {"0x41", "-inf", "nan", "1e", "--3"}) {
    test::writeText(dir / "bad.ply", header + vertices + faces + "4 3 0 4 " + bad + "\n");
    auto r = loadMesh(dir / "bad.ply");
    ASSERT_FALSE(r.isOk()) << bad;
    EXPECT_EQ(r.status().code(), ErrorCode::ParseError) << bad;
    EXPECT_NE(r.status().message().find("bad.ply: line 23: '" + std::string(bad) + "' is not a decimal number"),
              std::string::npos)
        << r.status().message();
  }
  std::string huge = header;
  huge.replace(huge.find("vertex 8"), 8, "vertex 2147483647");
  test::writeText(dir / "huge.ply", huge + vertices + faces + "4 3 0 4 7\n");
  auto h = loadMesh(dir / "huge.ply");
  ASSERT_FALSE(h.isOk());
  EXPECT_NE(h.status().message().find("claims 2147483647 'vertex' rows"), std::string::npos) << h.status().message();
}

// Issue 28, W7: a finite coordinate too large for the volumes and inertia built from it (1e308, a cube
// of side 1e110) is refused by the loader, naming the vertex, instead of printing inf and NaN later.
TEST(Loader, CoordinatesBeyondWhatVolumesCanHoldAreRefused) {
  const auto dir = test::scratch("huge_coordinates");
  const std::string faces = "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n4 3 0 4 7\n";
  test::writeText(dir / "far.off", "OFF\n8 6 0\n0 0 0\n1e308 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n" + faces);
  auto r = loadMesh(dir / "far.off");
  ASSERT_FALSE(r.isOk());
  EXPECT_EQ(r.status().code(), ErrorCode::NonFiniteInput);
  EXPECT_NE(r.status().message().find("far.off: vertex 1 lies at (1e+308, 0, 0)"), std::string::npos)
      << r.status().message();
  test::writeText(dir / "edge.off", "OFF\n8 6 0\n0 0 0\n1e15 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n" + faces);
  EXPECT_TRUE(loadMesh(dir / "edge.off").isOk()); // the bound itself is taken
}

// Issue 28, W1: a write never replaces what is not a regular file. A symbolic link is followed and
// its target replaced; a FIFO being read and a character device are written into; a FIFO that nothing
// reads is refused at once; a folder is refused.
TEST(Writer, SpecialFilesAreWrittenIntoOrRefusedNeverReplaced) {
  namespace fs = std::filesystem;
  const auto dir = test::scratch("special");
  auto text = [](const std::string& t) {
    return [t](std::ostream& o) {
      o << t;
      return true;
    };
  };
  test::writeText(dir / "real.json", "old");
  fs::create_symlink("real.json", dir / "link.json");
  fs::create_symlink("chain.json", dir / "chain2.json");
  fs::create_symlink("link.json", dir / "chain.json");
  ASSERT_TRUE(writeFileAtomically(dir / "chain2.json", text("new")).isOk());
  EXPECT_TRUE(fs::is_symlink(dir / "link.json"));
  EXPECT_TRUE(fs::is_symlink(dir / "chain2.json"));
  EXPECT_EQ(test::readText(dir / "real.json"), "new");
  fs::create_symlink("loop-b", dir / "loop-a");
  fs::create_symlink("loop-a", dir / "loop-b");
  const Status loop = writeFileAtomically(dir / "loop-a", text("x"));
  ASSERT_FALSE(loop.isOk());
  EXPECT_NE(loop.message().find("too many levels of symbolic links"), std::string::npos) << loop.message();
  // A FIFO with a reader gets the bytes; without one it is refused, not waited on.
  const fs::path fifo = dir / "pipe";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const Status lonely = writeFileAtomically(fifo, text("x"));
  ASSERT_FALSE(lonely.isOk());
  EXPECT_NE(lonely.message().find("a FIFO that nothing reads"), std::string::npos) << lonely.message();
  const std::string reader = "cat '" + fifo.string() + "' > '" + (dir / "read.txt").string() + "' &";
  ASSERT_EQ(std::system(reader.c_str()), 0);
  Status fed = Status(ErrorCode::IoError, "not tried");
  for (int tries = 0; tries < 200 && !fed.isOk(); ++tries) { // until cat has the FIFO open
    fed = writeFileAtomically(fifo, text("through the pipe"));
    if (!fed.isOk()) ::usleep(10000);
  }
  ASSERT_TRUE(fed.isOk()) << fed.message();
  EXPECT_TRUE(fs::is_fifo(fifo));
  for (int tries = 0; tries < 200 && test::readText(dir / "read.txt").empty(); ++tries) ::usleep(10000);
  EXPECT_EQ(test::readText(dir / "read.txt"), "through the pipe");
  // A private character device like /dev/null (root only; skipped otherwise), and /dev/full's error.
  const fs::path null_device = dir / "null";
  if (::mknod(null_device.c_str(), S_IFCHR | 0666, ::makedev(1, 3)) == 0) {
    EXPECT_TRUE(writeFileAtomically(null_device, text("gone")).isOk());
    EXPECT_TRUE(fs::is_character_file(null_device));
    const fs::path full_device = dir / "full";
    ASSERT_EQ(::mknod(full_device.c_str(), S_IFCHR | 0666, ::makedev(1, 7)), 0);
    const Status full = writeFileAtomically(full_device, text("no room"));
    EXPECT_FALSE(full.isOk());
    EXPECT_NE(full.message().find("No space left"), std::string::npos) << full.message();
    EXPECT_TRUE(fs::is_character_file(full_device));
  } else {
    std::cout << "mknod not permitted: the character-device part is skipped\n";
  }
  fs::create_directories(dir / "folder.json");
  const Status folder = writeFileAtomically(dir / "folder.json", text("x"));
  ASSERT_FALSE(folder.isOk());
  EXPECT_NE(folder.message().find("is a folder"), std::string::npos) << folder.message();
  EXPECT_TRUE(fs::is_directory(dir / "folder.json"));
}

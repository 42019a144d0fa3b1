// Every mesh of the two Debian corpora loads or fails with a clean error; diagnostics and repair never
// crash or produce NaN; closed meshes' volumes match CGAL's own reader and PMP::volume.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>

#include "test_support.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/measure.h>
#include <CGAL/Polygon_mesh_processing/triangulate_faces.h>
#include <CGAL/Surface_mesh.h>

#include <cmath>
#include <filesystem>

using namespace cleave;
using namespace cleave::mesh;
namespace fs = std::filesystem;

namespace {

std::vector<fs::path> filesUnder(const fs::path& root) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

bool finiteDiagnostics(const MeshDiagnostics& d) {
  return std::isfinite(d.signed_volume) && std::isfinite(d.surface_area) &&
         (d.triangles == 0 || d.bounds.min.allFinite());
}

void checkLoadsOrFailsCleanly(const fs::path& file, std::size_t& loaded, std::size_t& refused) {
  auto r = loadMesh(file);
  if (!r.isOk()) {
    ++refused;
    const std::string& msg = r.status().message();
    EXPECT_EQ(msg.rfind(file.string(), 0), 0u) << "error does not name the file: " << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "error is not one line: " << msg;
    return;
  }
  ++loaded;
  const TriangleMesh& m = r->mesh;
  ASSERT_TRUE(isStructurallyValid(m)) << file;
  // Self-intersections are covered on the CGAL corpus; here the point is that nothing crashes.
  DiagnoseOptions fast;
  fast.check_self_intersections = m.triangleCount() < 20000;
  EXPECT_TRUE(finiteDiagnostics(diagnose(m, fast))) << file;
  auto fixed = repair(m);
  ASSERT_TRUE(fixed.isOk()) << file << ": " << fixed.status().message();
  EXPECT_TRUE(isStructurallyValid(fixed->mesh)) << file;
  EXPECT_TRUE(finiteDiagnostics(diagnose(fixed->mesh, fast))) << file;
}

} // namespace

TEST(Corpus, EveryAssimpModelLoadsOrFailsCleanly) {
  std::size_t loaded = 0, refused = 0;
  for (const fs::path& file : filesUnder(test::assimpModels())) checkLoadsOrFailsCleanly(file, loaded, refused);
  std::cout << "assimp corpus: " << loaded << " loaded, " << refused << " refused with an error\n";
  EXPECT_GT(loaded, 300u); // the package ships several hundred readable models
}

TEST(Corpus, EveryCgalMeshLoadsOrFailsCleanly) {
  std::size_t loaded = 0, refused = 0;
  for (const fs::path& file : filesUnder(CLEAVE_CGAL_MESHES)) checkLoadsOrFailsCleanly(file, loaded, refused);
  std::cout << "CGAL corpus: " << loaded << " loaded, " << refused << " refused with an error\n";
  EXPECT_GE(loaded, 140u);
}

TEST(Corpus, InvalidFilesAreRefusedOrLoadedWithAWarning) {
  // Most files in invalid/ hold no usable geometry and must be refused. malformed2.obj is a sound cube
  // whose material does not exist: cleave keeps the cube and says what assimp complained about.
  for (const fs::path& file : filesUnder(test::assimpModels() / "invalid")) {
    if (file.extension() == ".txt") continue;
    auto r = loadMesh(file);
    if (file.filename() == "malformed2.obj") {
      ASSERT_TRUE(r.isOk()) << r.status().message();
      EXPECT_FALSE(r->report.notes.empty()) << "the reader's complaints must reach the report";
      EXPECT_EQ(r->mesh.triangleCount(), 10u);
    } else {
      EXPECT_FALSE(r.isOk()) << file << " should not load";
    }
  }
}

TEST(Corpus, ClosedMeshVolumesMatchCgal) {
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  using SurfaceMesh = CGAL::Surface_mesh<K::Point_3>;
  std::size_t compared = 0;
  for (const fs::path& file : filesUnder(CLEAVE_CGAL_MESHES)) {
    if (file.extension() != ".off") continue;
    auto r = loadMesh(file);
    if (!r.isOk()) continue;
    DiagnoseOptions quick;
    quick.check_self_intersections = false;
    const MeshDiagnostics d = diagnose(r->mesh, quick);
    if (!d.closed || !d.oriented || d.degenerate_triangles || d.duplicate_vertices) continue;
    // Polygons split along other diagonals enclose other volumes: compare all-triangle files only.
    if (r->report.polygons_triangulated) continue;
    SurfaceMesh sm;
    if (!CGAL::IO::read_polygon_mesh(file.string(), sm) || sm.number_of_faces() == 0) continue;
    if (!CGAL::is_triangle_mesh(sm)) CGAL::Polygon_mesh_processing::triangulate_faces(sm);
    if (!CGAL::is_closed(sm)) continue;
    const double reference = CGAL::Polygon_mesh_processing::volume(sm);
    EXPECT_NEAR(d.signed_volume, reference, 1e-9 * std::max(1e-12, std::abs(reference)) + 1e-12) << file;
    ++compared;
  }
  std::cout << "compared " << compared << " closed meshes against CGAL\n";
  EXPECT_GE(compared, 20u);
  // The named closed meshes must be among them.
  for (const char* name : {"bunny00.off", "armadillo.off", "elephant.off", "camel.off", "cow.off", "bull.off"}) {
    const MeshDiagnostics d = diagnose(test::loadOrFail(test::cgalMesh(name)), DiagnoseOptions{false});
    EXPECT_TRUE(d.closed) << name;
    EXPECT_GT(d.signed_volume, 0) << name;
  }
}

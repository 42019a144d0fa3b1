// The shatter pipeline end to end (cleave::runShatter, the library behind `cleave shatter`) over the
// real corpora: every mesh with an interior shatters into closed 2-manifolds with no non-manifold edge,
// whose volumes add up to the level set's; outputs are byte-identical with 1 and 2 threads.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/shatter_job.hpp>

#include "test_support.hpp"

#include <nlohmann/json.hpp>
#include <tbb/global_control.h>

#include <filesystem>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>
#include <map>
#include <set>

using namespace cleave;

namespace {

std::vector<std::filesystem::path> corpus() {
  std::vector<std::filesystem::path> out;
  for (const auto& e : std::filesystem::directory_iterator(CLEAVE_CGAL_MESHES))
    if (e.is_regular_file()) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  for (const char* m : {"Collada/duck.dae", "OBJ/WusonOBJ.obj", "STL/Wuson.stl", "STL/sphereWithHole.stl"})
    out.push_back(std::filesystem::path(CLEAVE_ASSIMP_MODELS) / m);
  return out;
}

} // namespace

TEST(ShatterJob, EveryMeshWithAnInteriorGivesClosedManifoldFragments) {
  std::size_t shattered = 0, refused = 0, within_1 = 0, within_5 = 0, extracted = 0, matched = 0;
  std::size_t triangles = 0, degenerate = 0, degenerate_ls = 0;
  double worst = 0;
  std::string worst_name;
  for (const auto& path : corpus()) {
    ShatterRequest rq;
    rq.mesh = path;
    rq.pieces = 16;
    auto r = runShatter(rq);
    if (!r) {
      // Refusals are one line naming the file: unreadable files and surfaces without an interior.
      const std::string& msg = r.status().message();
      EXPECT_NE(msg.find(path.filename().string()), std::string::npos) << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos);
      ++refused;
      continue;
    }
    ++shattered;
    const auto& rep = r->shatter.report;
    EXPECT_EQ(rep.lost_cells, 0u) << path;
    EXPECT_GT(r->shatter.fragments.size(), 0u) << path;
    // A cell's re-extracted piece may fall apart into several solids: their volumes together hold the
    // cell's level-set volume.
    // Cells re-extracted whole (a cell that kept some clipped solids exact beside re-extracted ones
    // holds its level-set volume only with them).
    std::map<std::uint32_t, std::pair<double, double>> cells;
    std::set<std::uint32_t> mixed;
    for (const auto& f : r->shatter.fragments)
      if (f.method == volume::FragmentMethod::LevelSet) {
        cells[f.cell].first += f.volume;
        cells[f.cell].second = f.level_set_volume;
      } else {
        mixed.insert(f.cell);
      }
    for (const auto& [cell, v] : cells) {
      if (mixed.count(cell)) continue;
      ++extracted;
      matched += std::abs(v.first / v.second - 1) <= 1e-3;
    }
    for (const auto& f : r->shatter.fragments) {
      const mesh::MeshDiagnostics d = mesh::diagnose(f.fragment.mesh, {false});
      EXPECT_TRUE(d.closed && d.oriented) << path << " cell " << f.cell;
      EXPECT_EQ(d.nonmanifold_edges, 0u) << path << " cell " << f.cell;
      triangles += f.fragment.mesh.triangleCount();
      degenerate += d.degenerate_triangles;
      if (f.method == volume::FragmentMethod::LevelSet) degenerate_ls += d.degenerate_triangles;
      if (d.degenerate_triangles)
        std::cout << path.filename().string() << " cell " << f.cell << ": " << d.degenerate_triangles
                  << " degenerate triangles\n";
      EXPECT_GT(f.volume, 0) << path << " cell " << f.cell;
      for (const auto& p : f.fragment.mesh.vertices) ASSERT_TRUE(p.allFinite());
    }
    const double err = std::abs(rep.volume_sum / rep.level_set_volume - 1);
    within_1 += err <= 0.01;
    within_5 += err <= 0.05;
    if (err > worst) worst = err, worst_name = path.filename().string();
    if (err > 0.005)
      std::cout << path.filename().string() << ": volume sum off the level set by " << 100 * err << "%\n";
    EXPECT_LE(err, 0.01) << path;
  }
  std::cout << shattered << " meshes shattered, " << refused << " refused; volume sum within 1% of the level set on "
            << within_1 << ", within 5% on " << within_5 << "; worst " << worst_name << " at " << 100 * worst << "%; "
            << matched << " of " << extracted << " re-extracted fragments hold their cell's level-set volume to 0.1%\n";
  std::cout << degenerate << " degenerate triangles (height under 1e-6 of the fragment's diagonal) of " << triangles
            << ", " << degenerate_ls << " of them in re-extracted fragments\n";
  // None (213 before slivers were removed; 4 before a fragment held to the level set only, or
  // re-extracted, could move 1e-6 of its volume to lose one).
  EXPECT_EQ(degenerate, 0u);
  EXPECT_GE(shattered, 60u);
  // Every one (121 of 127 before re-extraction matched the level set's volume, 125 before fragments
  // holding hole fills were held to a tighter tolerance and boeing's level set was rebuilt finer);
  // the worst is camel.off at 0.46%.
  EXPECT_EQ(within_1, shattered);
  // 166 of 181 here (199 of 215 before cells kept some solids exact); the others need more than a
  // voxel of offset, or stop improving.
  EXPECT_GE(double(matched), 0.9 * double(extracted));
}

TEST(ShatterJob, OutputFilesAreByteIdenticalWithOneAndTwoThreads) {
  auto run = [](int threads, const std::filesystem::path& dir) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    ShatterRequest rq;
    rq.mesh = test::cgalMesh("bunny00.off");
    rq.pieces = 50;
    rq.seed = 9;
    rq.out_dir = dir;
    rq.format = mesh::MeshFormat::Ply;
    auto r = runShatter(rq);
    EXPECT_TRUE(r.isOk()) << r.status().message();
    return r->files;
  };
  const auto one = run(1, test::scratch("shatter_1thread"));
  const auto two = run(2, test::scratch("shatter_2threads"));
  ASSERT_EQ(one.size(), two.size());
  ASSERT_GT(one.size(), 10u);
  for (std::size_t i = 0; i < one.size(); ++i) EXPECT_EQ(test::readText(one[i]), test::readText(two[i])) << one[i];
}

namespace {
// The level-set stage of a shatter: its error and its note.
std::pair<double, std::string> levelSetStage(const ShatterRequest& rq) {
  auto r = runShatter(rq);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  if (r)
    for (const StageRecord& s : r->stages)
      if (s.name == "levelset") return std::make_pair(s.error, s.summary);
  ADD_FAILURE() << "no levelset stage";
  return std::make_pair(-1.0, std::string());
}
} // namespace

TEST(ShatterJob, ALevelSetOffAClosedSurfacesVolumeIsBuiltOnceMoreAtTwiceTheResolution) {
  auto levelset = [](const char* name, int resolution) {
    ShatterRequest rq;
    rq.mesh = test::cgalMesh(name);
    rq.pieces = 16;
    rq.resolution = resolution;
    return levelSetStage(rq);
  };
  // boeing.off's thin wings: 1.07% too much volume at 128 voxels per diagonal, under 0.1% at 256.
  const auto [given, given_note] = levelset("boeing.off", 128);
  EXPECT_GT(given, 0.005) << given_note;
  EXPECT_EQ(given_note.find("built again"), std::string::npos);
  const auto [chosen, chosen_note] = levelset("boeing.off", 0);
  EXPECT_LT(chosen, 0.005) << chosen_note;
  EXPECT_NE(chosen_note.find("built again at 256"), std::string::npos) << chosen_note;
  // A level set right the first time is built once (the bunny: 0.09% at 128).
  const auto [bunny, bunny_note] = levelset("bunny00.off", 0);
  EXPECT_LT(bunny, 0.005);
  EXPECT_EQ(bunny_note.find("built again"), std::string::npos) << bunny_note;
}

TEST(ShatterJob, ASolidUnderOneAndAHalfVoxelsThickAt128IsBuiltAt256StraightAway) {
  // Mean thickness 2V/A in voxels of 128 per diagonal: a 1.5% slab is 1.3, a 5% one 4.4.
  auto levelset = [](double thickness) {
    ShatterRequest rq;
    rq.mesh = "slab";
    rq.object = mesh::makeBox(mesh::Vec3(1, 1, thickness));
    rq.pieces = 8;
    return levelSetStage(rq);
  };
  const auto [thin, thin_note] = levelset(0.015);
  EXPECT_NE(thin_note.find("built at 256 voxels per diagonal: 1.3"), std::string::npos) << thin_note;
  EXPECT_EQ(thin_note.find("built again"), std::string::npos) << thin_note;
  EXPECT_LT(thin, 0.005) << thin_note;
  const auto [thick, thick_note] = levelset(0.05);
  EXPECT_EQ(thick_note.find("built at 256"), std::string::npos) << thick_note;
  EXPECT_EQ(thick_note.find("built again"), std::string::npos) << thick_note;
  EXPECT_LT(thick, 0.005) << thick_note;
}

TEST(ShatterJob, ImpactSpeedSetsThePieceCountAndFragmentsReadBack) {
  auto pieces = [](double speed) {
    ShatterRequest rq;
    rq.mesh = test::cgalMesh("elephant.off");
    rq.impact_point = mesh::Vec3(0, 0, 0);
    rq.impact_speed = speed;
    auto r = runShatter(rq);
    EXPECT_TRUE(r.isOk()) << r.status().message();
    return nlohmann::json::parse(r->report_json)["pieces_requested"].get<std::size_t>();
  };
  const std::size_t slow = pieces(20), fast = pieces(40);
  EXPECT_GT(fast, slow);
  // Grady: N ∝ v² (before rounding and the clamp).
  EXPECT_NEAR(double(fast) / double(slow), 4.0, 0.5);
  // Files written by the job load back through a real reader with the volumes the report gives.
  ShatterRequest rq;
  rq.mesh = test::cgalMesh("elephant.off");
  rq.pieces = 12;
  rq.out_dir = test::scratch("shatter_readback");
  rq.format = mesh::MeshFormat::Stl;
  auto r = runShatter(rq);
  ASSERT_TRUE(r.isOk());
  const auto report = nlohmann::json::parse(r->report_json);
  ASSERT_EQ(r->files.size(), report["fragments"].size());
  for (std::size_t i = 0; i < r->files.size(); ++i) {
    const mesh::TriangleMesh back = test::loadOrFail(r->files[i]);
    const double v = report["fragments"][i]["volume"].get<double>();
    EXPECT_NEAR(mesh::signedVolume(back) / v, 1.0, 1e-5) << r->files[i]; // STL stores floats
  }
}

// A shatter that lost part of the object is refused, naming the file, and writes nothing: with a
// spread of 1e-200 every seed falls on one point and the cells come out empty (the run used to exit 0
// with no fragment and a volume sum of 0 against 8).
TEST(ShatterJob, FragmentsThatLoseTheObjectAreRefused) {
  ShatterRequest rq;
  rq.mesh = test::cgalMesh("cube.off");
  rq.pieces = 50;
  rq.impact_point = mesh::Vec3(0, 0, 0);
  rq.sigma_relative = 1e-200;
  rq.out_dir = test::scratch("shatter_lost");
  auto r = runShatter(rq);
  ASSERT_FALSE(r.isOk());
  const std::string& msg = r.status().message();
  EXPECT_NE(msg.find("cube.off"), std::string::npos) << msg;
  EXPECT_NE(msg.find("the fragments hold"), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  EXPECT_TRUE(std::filesystem::is_empty(rq.out_dir));
  // With a spread that leaves the seeds apart the same request holds the cube's volume.
  rq.sigma_relative = 0.25;
  auto ok = runShatter(rq);
  ASSERT_TRUE(ok.isOk()) << ok.status().message();
  EXPECT_GT(ok->files.size(), 1u);
}

// Issue 28's U1 and U6: a half-millimetre cube (a voxel of 3.4e-6, under what OpenVDB's transforms
// take: "Non-zero scale values required" before) and a 2-unit cube at 1e8 (refused as 2^30 voxels from
// the origin, then Voronoi volumes 5e5 off) shatter into exact fragments that hold their volume. The far
// cube is computed moved to the origin and back exactly: the object comes back bit for bit.
TEST(ShatterJob, TinyAndFarObjectsShatterExactly) {
  for (const double size : {5e-4, 2.0}) {
    const bool far = size == 2.0;
    mesh::TriangleMesh box = mesh::makeBox(mesh::Vec3::Constant(size));
    const mesh::Vec3 offset = far ? mesh::Vec3(1e8 + 1, 1e8, -1e8) : mesh::Vec3::Zero();
    for (mesh::Vec3& v : box.vertices) v += offset;
    ShatterRequest rq;
    rq.mesh = far ? "far-cube" : "tiny-cube";
    rq.object = box;
    rq.pieces = 12;
    rq.seed = 3;
    auto r = runShatter(rq);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    EXPECT_EQ(r->shift.isZero(), !far);
    const double volume = size * size * size;
    double sum = 0;
    std::size_t exact = 0;
    mesh::Aabb all;
    for (const auto& f : r->shatter.fragments) {
      sum += f.volume;
      exact += f.method == volume::FragmentMethod::Bsp;
      for (const mesh::Vec3& v : f.fragment.mesh.vertices) all.extend(v);
      const mesh::Aabb b = mesh::referencedBounds(f.fragment.mesh);
      EXPECT_TRUE((f.mass.centroid.array() >= b.min.array()).all() && (f.mass.centroid.array() <= b.max.array()).all());
    }
    EXPECT_GE(r->shatter.fragments.size(), 8u) << rq.mesh;
    EXPECT_EQ(exact, r->shatter.fragments.size()) << rq.mesh;
    EXPECT_NEAR(sum, volume, 1e-9 * volume) << rq.mesh;
    const mesh::Aabb input = mesh::referencedBounds(box);
    // The fragments fill the box to the rounding of the clip's new corners.
    EXPECT_LT((all.min - input.min).cwiseAbs().maxCoeff(), 1e-12 * size) << rq.mesh;
    EXPECT_LT((all.max - input.max).cwiseAbs().maxCoeff(), 1e-12 * size) << rq.mesh;
    const mesh::Aabb object = mesh::referencedBounds(r->object);
    EXPECT_TRUE(object.min == input.min && object.max == input.max) << rq.mesh;
  }
}

namespace {

// The fragment files in a folder (the manifest and copied textures apart), and their volume sum as
// cleave's own reader sees it.
std::pair<std::size_t, double> folderFragments(const std::filesystem::path& dir) {
  std::size_t n = 0;
  double volume = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".obj") continue;
    ++n;
    auto m = mesh::loadMesh(e.path());
    EXPECT_TRUE(m.isOk()) << m.status().message();
    if (m.isOk()) volume += mesh::diagnose(m->mesh, {false}).signed_volume;
  }
  return {n, volume};
}

bool anyStaging(const std::filesystem::path& parent) {
  for (const auto& e : std::filesystem::directory_iterator(parent))
    if (e.path().filename().string().find(".staging-") != std::string::npos) return true;
  return false;
}

} // namespace

// Issue 28's W3, W4 and W6: an output folder is complete or untouched. A second run replaces the
// first's files whole (no stale fragments); a run that fails leaves the earlier run as it was; a folder
// cleave did not write is refused and kept; two runs into one folder leave one run's files.
TEST(ShatterJob, AnOutputFolderIsReplacedWholeOrNotAtAll) {
  const auto parent = test::scratch("staged");
  ShatterRequest rq;
  rq.mesh = test::cgalMesh("cube.off");
  rq.out_dir = parent / "out";
  rq.pieces = 10;
  ASSERT_TRUE(runShatter(rq).isOk());
  EXPECT_TRUE(std::filesystem::exists(rq.out_dir / "cleave-manifest.json"));
  rq.pieces = 3;
  auto second = runShatter(rq);
  ASSERT_TRUE(second.isOk()) << second.status().message();
  const auto [n, volume] = folderFragments(rq.out_dir);
  EXPECT_EQ(n, second->files.size());
  EXPECT_NEAR(volume, 8.0, 1e-9); // CGAL's cube.off is 2 × 2 × 2
  // A run that fails (W2's lost volume) leaves the earlier run's files.
  ShatterRequest lost = rq;
  lost.pieces = 50;
  lost.impact_point = mesh::Vec3(0, 0, 0);
  lost.sigma_relative = 1e-200;
  ASSERT_FALSE(runShatter(lost).isOk());
  EXPECT_EQ(folderFragments(rq.out_dir).first, second->files.size());
  EXPECT_FALSE(anyStaging(parent));
  // A folder that holds someone else's files is refused, by name, and left alone.
  const auto foreign = parent / "thesis";
  std::filesystem::create_directories(foreign);
  test::writeText(foreign / "chapter1.tex", "\\chapter{One}\n");
  ShatterRequest other = rq;
  other.out_dir = foreign;
  auto refused = runShatter(other);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("thesis"), std::string::npos) << refused.status().message();
  EXPECT_NE(refused.status().message().find("did not write"), std::string::npos) << refused.status().message();
  EXPECT_EQ(test::readText(foreign / "chapter1.tex"), "\\chapter{One}\n");
  EXPECT_FALSE(anyStaging(parent));
  // Two runs at once into one folder: one waits for the other; the folder holds one run's files.
  ShatterRequest a = rq, b = rq;
  a.pieces = 7, b.pieces = 5;
  Result<ShatterJobResult> ra(ErrorCode::InvalidArgument, ""), rb(ErrorCode::InvalidArgument, "");
  std::thread ta([&] { ra = runShatter(a); }), tb([&] { rb = runShatter(b); });
  ta.join();
  tb.join();
  ASSERT_TRUE(ra.isOk() && rb.isOk());
  const auto [count, sum] = folderFragments(rq.out_dir);
  EXPECT_TRUE(count == ra->files.size() || count == rb->files.size()) << count;
  EXPECT_NEAR(sum, 8.0, 1e-9);
  EXPECT_FALSE(anyStaging(parent));
  // No lock file stays beside the folder.
  EXPECT_FALSE(std::filesystem::exists(parent / ".out.lock"));
  // A run killed (SIGKILL, a power cut) between moving the earlier run aside and moving its own into
  // place leaves ".out.old-PID": the next run puts it back before it starts, so that one that fails
  // leaves the earlier run where it was.
  const pid_t dead = ::fork();
  if (dead == 0) ::_exit(0);
  ASSERT_GT(dead, 0);
  ASSERT_EQ(::waitpid(dead, nullptr, 0), dead);
  const auto aside = parent / (".out.old-" + std::to_string(dead));
  std::filesystem::rename(rq.out_dir, aside);
  ASSERT_FALSE(runShatter(lost).isOk());
  EXPECT_FALSE(std::filesystem::exists(aside));
  EXPECT_EQ(folderFragments(rq.out_dir).first, count);
}

// Issue 28's no-hang rule, found by bench/mutate.py: assimp's duck with a stretch of its positions
// repeated (data/regressions/tangled-duck.dae) is a soup of 4,212 triangles in 65,191 crossing pairs.
// Its exact arrangement had not finished in 120 s; past kMaxPairsPerTriangle the soup's level set
// defines the solid, and the job ends with closed fragments that hold it.
TEST(ShatterJob, ASoupTooTangledForTheArrangementDefinesItsSolid) {
  ShatterRequest rq;
  rq.mesh = std::filesystem::path(CLEAVE_SOURCE_DIR) / "data" / "regressions" / "tangled-duck.dae";
  rq.pieces = 4;
  rq.seed = 1;
  auto r = runShatter(rq);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  const auto report = nlohmann::json::parse(r->report_json);
  EXPECT_GT(report["solid"]["intersecting_pairs"].get<double>(), 10.0 * 4212);
  bool noted = false;
  for (const auto& s : report["stages"])
    noted = noted ||
            (s["name"] == "solid" && s["note"].get<std::string>().find("no exact arrangement") != std::string::npos);
  EXPECT_TRUE(noted);
  double sum = 0;
  for (const auto& f : r->shatter.fragments) {
    const mesh::MeshDiagnostics d = mesh::diagnose(f.fragment.mesh, {false});
    EXPECT_TRUE(d.closed && d.oriented && d.nonmanifold_edges == 0) << "cell " << f.cell;
    sum += f.volume;
  }
  EXPECT_GE(r->shatter.fragments.size(), 4u);
  EXPECT_NEAR(sum / r->shatter.report.level_set_volume, 1.0, 0.01);
}

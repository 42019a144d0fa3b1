// The cleave command line, run as a separate process: exit codes, one-line errors, JSON read back.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/render.hpp>

#include "test_support.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <cstdlib>
#include <unistd.h>
#include <chrono>
#include <thread>
#include <csignal>
#include <optional>
#include <regex>
#include <sys/wait.h>

using namespace cleave;
namespace fs = std::filesystem;

namespace {

struct CliRun {
  int exit_code = -1;
  std::string out, err;
};

CliRun cleaveCli(const std::string& args, const fs::path& dir) {
  const fs::path out = dir / "stdout.txt", err = dir / "stderr.txt";
  const std::string cmd =
      std::string("'") + CLEAVE_BIN + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  CliRun r;
  if (WIFEXITED(status))
    r.exit_code = WEXITSTATUS(status);
  else
    r.exit_code = 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0); // a crash
  r.out = test::readText(out);
  r.err = test::readText(err);
  return r;
}

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

} // namespace

TEST(Cli, InfoJsonHasTheRequiredKeysAndMatchesTheLibrary) {
  const fs::path dir = test::scratch("cli_info");
  const fs::path mesh = test::cgalMesh("elephant-with-holes.off");
  const CliRun r = cleaveCli("info " + quoted(mesh) + " --json " + quoted(dir / "info.json"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::readText(dir / "info.json"));
  for (const char* key : {"vertices", "triangles", "components", "boundary_edges", "nonmanifold_edges", "closed",
                          "self_intersecting", "volume", "stages"})
    EXPECT_TRUE(j.contains(key)) << key;
  const mesh::MeshDiagnostics d = mesh::diagnose(test::loadOrFail(mesh));
  EXPECT_EQ(j["triangles"].get<std::size_t>(), d.triangles);
  EXPECT_EQ(j["boundary_edges"].get<std::size_t>(), d.boundary_edges);
  EXPECT_EQ(j["closed"].get<bool>(), false);
  EXPECT_DOUBLE_EQ(j["volume"].get<double>(), d.signed_volume);
  EXPECT_NE(r.out.find("boundary edges"), std::string::npos) << "human-readable text expected on stdout";
}

TEST(Cli, InfoRepairWritesARepairedMesh) {
  const fs::path dir = test::scratch("cli_repair");
  const CliRun r =
      cleaveCli("info " + quoted(test::cgalMesh("head.off")) + " --out " + quoted(dir / "head.ply") + " --json -", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_LT(j["volume"].get<double>(), 0);
  EXPECT_GT(j["repaired"]["volume"].get<double>(), 0);
  EXPECT_GT(j["repair"]["triangles_flipped"].get<std::size_t>(), 0u);
  auto back = mesh::loadMesh(dir / "head.ply");
  ASSERT_TRUE(back.isOk()) << back.status().message();
  EXPECT_GT(mesh::diagnose(back->mesh).signed_volume, 0);
}

// The repaired copy stays in the file's own frame: the y-up duck written as PLY (a format without an
// axis) is y up, as it was in the Collada file, while cleave's world has it z up.
TEST(Cli, InfoOutKeepsTheFilesFrame) {
  const fs::path dir = test::scratch("cli_frame");
  const fs::path duck = test::assimpModels() / "Collada" / "duck.dae";
  const CliRun r = cleaveCli("info " + quoted(duck) + " --out " + quoted(dir / "duck.ply"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto world = mesh::loadMesh(duck), copy = mesh::loadMesh(dir / "duck.ply");
  ASSERT_TRUE(world.isOk() && copy.isOk());
  const mesh::Aabb w = mesh::referencedBounds(world->mesh), c = mesh::referencedBounds(copy->mesh);
  EXPECT_NEAR(c.extent().y(), w.extent().z(), 1e-5);
  EXPECT_NEAR(c.extent().z(), w.extent().y(), 1e-5);
  EXPECT_GT(std::abs(w.extent().z() - w.extent().y()), 1e-2); // the check can tell the two apart
}

// An OBJ is y up by convention; --file-up says otherwise. Either way the fragment files come back in
// the file's own coordinates: read as written, they fill the input's box.
TEST(Cli, ShatterFileUpTurnsAnObjAndItsFragmentsGoBack) {
  const fs::path dir = test::scratch("cli_file_up");
  const fs::path obj = test::assimpModels() / "OBJ" / "WusonOBJ.obj";
  mesh::LoadOptions as_written;
  as_written.up = "+z";
  auto raw = mesh::loadMesh(obj, as_written);
  ASSERT_TRUE(raw.isOk()) << raw.status().message();
  const mesh::Aabb input = mesh::referencedBounds(raw->mesh);
  std::optional<mesh::Aabb> first;
  for (const char* up : {"", "+z", "-x"}) {
    const fs::path out = dir / (std::string("out") + up);
    const std::string flag = *up ? std::string(" --file-up ") + up : std::string();
    const CliRun r = cleaveCli("shatter " + quoted(obj) + " --pieces 6 --seed 1" + flag + " --out " + quoted(out) +
                                   " --json " + quoted(dir / "r.json"),
                               dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(test::readText(dir / "r.json"));
    EXPECT_EQ(j["frame"]["up"], *up ? std::string(up) : std::string("+y"));
    EXPECT_EQ(j["frame"]["from"], *up ? "given" : "obj convention");
    mesh::Aabb files;
    std::size_t count = 0;
    for (const auto& e : fs::directory_iterator(out)) {
      if (e.path().extension() != ".obj") continue;
      auto f = mesh::loadMesh(e.path(), as_written);
      ASSERT_TRUE(f.isOk()) << f.status().message();
      for (const mesh::Vec3& v : f->mesh.vertices) files.extend(v);
      ++count;
    }
    EXPECT_EQ(count, j["fragments"].size());
    // Inside the input's box (Wuson's solid stops short of its box's top), and the same box for every
    // frame: turned back, a wrong turn would swap or mirror the extents.
    const double tol = 1e-3 * input.diagonal();
    EXPECT_LT((files.min - input.min).cwiseAbs().maxCoeff(), tol) << up;
    EXPECT_TRUE((files.max.array() <= input.max.array() + tol).all()) << up;
    EXPECT_GT(files.extent().minCoeff(), 0.5 * input.extent().minCoeff()) << up;
    if (!first) first = files;
    EXPECT_LT((files.max - first->max).cwiseAbs().maxCoeff(), tol) << up;
  }
  const CliRun bad = cleaveCli("shatter " + quoted(obj) + " --file-up y", dir);
  EXPECT_EQ(bad.exit_code, 2);
}

TEST(Cli, InvalidCorpusFilesGiveAOneLineErrorAndNonZeroExit) {
  const fs::path dir = test::scratch("cli_invalid");
  std::size_t tried = 0;
  for (const auto& e : fs::directory_iterator(test::assimpModels() / "invalid")) {
    if (e.path().extension() == ".txt") continue;
    const CliRun r = cleaveCli("info " + quoted(e.path()), dir);
    EXPECT_NE(r.err.find(e.path().string()), std::string::npos) << "the message must name the file: " << r.err;
    if (e.path().filename() == "malformed2.obj") {
      // A sound cube with a missing material: loaded, with assimp's complaints as warnings.
      EXPECT_EQ(r.exit_code, 0) << r.err;
      EXPECT_NE(r.err.find("warning"), std::string::npos) << r.err;
      continue;
    }
    EXPECT_EQ(r.exit_code, 1) << e.path() << ": " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    ++tried;
  }
  EXPECT_GE(tried, 10u);
}

TEST(Cli, TruncatedAndGarbageFiles) {
  const fs::path dir = test::scratch("cli_garbage");
  const std::string bunny = test::readText(test::cgalMesh("bunny00.off"));
  test::writeText(dir / "half-bunny.off", bunny.substr(0, bunny.size() / 2));
  std::mt19937 rng(3);
  std::string noise(4096, '\0');
  for (char& c : noise) c = static_cast<char>(rng());
  for (const char* ext : {".obj", ".stl", ".ply", ".glb", ".dae", ".fbx", ".off"})
    test::writeText(dir / (std::string("noise") + ext), noise);
  test::writeText(dir / "header-only.ply", "ply\nformat ascii 1.0\nelement vertex 3\n");
  test::writeText(dir / "header-only.stl", "solid x\n");
  // A binary STL claiming a million triangles but holding one.
  std::string stl(80, ' ');
  const std::uint32_t count = 1000000;
  stl.append(reinterpret_cast<const char*>(&count), 4);
  stl.append(50, '\0');
  test::writeText(dir / "lying.stl", stl);
  std::size_t tried = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.path().extension() == ".txt") continue;
    const CliRun r = cleaveCli("info " + quoted(e.path()), dir);
    EXPECT_EQ(r.exit_code, 1) << e.path() << " exit " << r.exit_code << ": " << r.out << r.err;
    EXPECT_NE(r.err.find(e.path().string()), std::string::npos) << r.err;
    ++tried;
  }
  EXPECT_GE(tried, 10u);
}

// Every file kept in data/regressions (hostile inputs and the fuzzers' findings, bench/fuzz.sh) goes
// through the two commands a user runs first: no crash, an exit code the README lists, one line naming
// the file for a failure, and no number that is not finite in a report.
TEST(Cli, EveryRegressionFileIsReadOrRefusedInOneLine) {
  const fs::path data = fs::path(CLEAVE_SOURCE_DIR) / "data" / "regressions";
  std::size_t tried = 0;
  for (const auto& e : fs::recursive_directory_iterator(data)) {
    if (!e.is_regular_file()) continue;
    const fs::path dir = test::scratch("cli_regressions") / std::to_string(tried);
    fs::create_directories(dir);
    std::vector<std::string> commands;
    if (e.path().extension() == ".json") {
      // A scene (fuzz_scene's findings): run, with a folder it must not leave half-written.
      commands.push_back("run " + quoted(e.path()) + " --quiet --out " + quoted(dir / "out"));
    } else {
      commands.push_back("info " + quoted(e.path()) + " --json -");
      // The shatter of the large ones is covered by their own tests (the tangled duck's takes 20 s).
      if (e.file_size() < 65536)
        commands.push_back("shatter " + quoted(e.path()) + " --pieces 4 --seed 1 --json - --out " +
                           quoted(dir / "out"));
    }
    for (const std::string& c : commands) {
      const CliRun r = cleaveCli(c, dir);
      ASSERT_GE(r.exit_code, 0) << c;
      EXPECT_LE(r.exit_code, 2) << c << ": " << r.err;
      if (r.exit_code != 0) {
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << c << ": " << r.err;
        EXPECT_NE(r.err.find(e.path().string()), std::string::npos) << c << ": " << r.err;
        EXPECT_FALSE(fs::exists(dir / "out")) << c << ": a refused run left its folder";
      } else if (e.path().extension() != ".json") {
        EXPECT_TRUE(nlohmann::json::accept(r.out)) << c;
        // As a JSON token or inside a summary's text ("inf GiB").
        static const std::regex non_finite(R"(\b(nan|NaN|inf|Infinity)\b)");
        EXPECT_FALSE(std::regex_search(r.out, non_finite)) << c << ": " << r.out.substr(0, 2000);
      }
    }
    ++tried;
  }
  EXPECT_GE(tried, 3u);
}

// Issue 28's W5: a signal during the stages ends the run in one line naming it, by the signal (exit
// status 130 in a shell), with no partial folder, no staging folder and no lock left, and an earlier
// run in the folder as it was.
TEST(Cli, ASignalLeavesNoPartialOutputAndSaysWhy) {
  const fs::path dir = test::scratch("cli_signal");
  const fs::path out = dir / "out";
  const CliRun first =
      cleaveCli("shatter " + quoted(test::cgalMesh("cube.off")) + " --pieces 3 --out " + quoted(out), dir);
  ASSERT_EQ(first.exit_code, 0) << first.err;
  const std::string manifest = test::readText(out / "cleave-manifest.json");
  ASSERT_FALSE(manifest.empty());
  for (int sig : {SIGINT, SIGTERM}) {
    // 1,000 pieces of the 75k-triangle bunny take over a second before anything is written.
    const std::string cmd = "exec '" + std::string(CLEAVE_BIN) + "' shatter " + quoted(test::cgalMesh("bunny00.off")) +
                            " --pieces 1000 --out " + quoted(out) + " 2>" + quoted(dir / "signal-stderr.txt");
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    // Twice, as `timeout` sends it (to the process, then to its group): the second lands on another
    // thread while the first handler runs, and must add no second line.
    ::kill(pid, sig);
    ::kill(pid, sig);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before the signal came, exit " << WEXITSTATUS(status);
    EXPECT_EQ(WTERMSIG(status), sig);
    const std::string err = test::readText(dir / "signal-stderr.txt");
    EXPECT_NE(err.find(sig == SIGINT ? "stopped by SIGINT" : "stopped by SIGTERM"), std::string::npos) << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
    EXPECT_EQ(test::readText(out / "cleave-manifest.json"), manifest) << "the earlier run changed";
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string name = e.path().filename().string();
      EXPECT_TRUE(name == "out" || name.ends_with(".txt")) << "left beside the folder: " << name;
    }
  }
}

// A file name with a newline in it stays on the error's one line, escaped.
TEST(Cli, AFileNameWithANewlineIsQuotedOnOneLine) {
  const fs::path dir = test::scratch("cli_newline");
  const fs::path odd = dir / "two\nlines.obj";
  test::writeText(odd, ""); // refused: an empty file
  const CliRun r = cleaveCli("info " + quoted(odd), dir);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("two\\nlines.obj"), std::string::npos) << r.err;
}

TEST(Cli, UsageErrorsExitTwoAndWriteNothing) {
  const fs::path dir = test::scratch("cli_usage");
  EXPECT_EQ(cleaveCli("", dir).exit_code, 2);
  const CliRun unknown = cleaveCli("frobnicate", dir);
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.err.find("unknown command 'frobnicate' (one of info, "), std::string::npos) << unknown.err;
  EXPECT_EQ(cleaveCli("info", dir).exit_code, 2);
  const CliRun bad_out =
      cleaveCli("info " + quoted(test::cgalMesh("cube.off")) + " --out " + quoted(dir / "cube.xyz"), dir);
  EXPECT_EQ(bad_out.exit_code, 1);
  EXPECT_NE(bad_out.err.find("cube.xyz"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "cube.xyz"));
}

// NaN and the infinities are refused by name, as usage errors (CLI11's own checks let NaN through, and
// --sigma nan, --drop nan and --voxel-size nan used to be ignored or taken); so are an unknown
// material and a PD scene that is not JSON.
TEST(Cli, NonFiniteNumbersAndUnknownNamesAreUsageErrors) {
  const fs::path dir = test::scratch("cli_nan");
  const std::string cube = quoted(test::cgalMesh("cube.off"));
  for (const std::string& args :
       std::vector<std::string>{"levelset " + cube + " --voxel-size nan", "shatter " + cube + " --drop nan",
                                "shatter " + cube + " --sigma nan", "shatter " + cube + " --impact 1,0,0 --speed inf",
                                "shatter " + cube + " --sigma -1", "shatter " + cube + " --shell -inf",
                                std::string("render x.glb --out x.png --explode nan")}) {
    const CliRun r = cleaveCli(args, dir);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
    EXPECT_TRUE(r.err.find("finite") != std::string::npos || r.err.find("positive") != std::string::npos)
        << args << "\n"
        << r.err;
    EXPECT_LT(r.err.size(), 200u) << args << "\n" << r.err; // no 309-digit bound
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << "\n" << r.err;
  }
  const CliRun jelly = cleaveCli("shatter " + cube + " --material jelly", dir);
  EXPECT_EQ(jelly.exit_code, 2) << jelly.err;
  EXPECT_NE(jelly.err.find("jelly"), std::string::npos) << jelly.err;
  // One line, as every error: CLI11's "Run with --help" second line is folded into it.
  EXPECT_EQ(std::count(jelly.err.begin(), jelly.err.end(), '\n'), 1) << jelly.err;
  EXPECT_NE(jelly.err.find("(--help lists the options)"), std::string::npos) << jelly.err;
  test::writeText(dir / "not.json", "OFF\n");
  const CliRun pd = cleaveCli("pd " + quoted(dir / "not.json"), dir);
  EXPECT_EQ(pd.exit_code, 2) << pd.err;
  EXPECT_NE(pd.err.find("not.json"), std::string::npos) << pd.err;
}

TEST(Cli, DemoRunsTheDefaultSceneWithEveryOutput) {
  const fs::path dir = test::scratch("cli_demo");
  const CliRun r = cleaveCli("demo --out " + quoted(dir / "out"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("peridynamics"), std::string::npos) << r.out;
  const auto report = nlohmann::json::parse(test::readText(dir / "out" / "report.json"));
  ASSERT_GT(report["fragments"].size(), 10u);
  for (const auto& s : report["stages"]) EXPECT_TRUE(s["ran"].get<bool>()) << s["name"];
  EXPECT_GT(report["seconds_per_frame"].get<double>(), 0);
  // A frame of the sequence reads back at 640x360 and is not one flat colour.
  auto png = readPng(dir / "out" / "frames" / "frame_00120.png");
  ASSERT_TRUE(png.isOk()) << png.status().message();
  EXPECT_EQ(png->width, 640);
  EXPECT_EQ(png->height, 360);
  const auto [lo, hi] = std::minmax_element(png->rgb.begin(), png->rgb.end());
  EXPECT_GT(int(*hi) - int(*lo), 100);
  // The animated glTF of all fragments reads back with as many triangles as the fragment files.
  std::size_t triangles = 0;
  for (std::size_t f = 0; f < report["fragments"].size(); ++f) {
    char name[64];
    std::snprintf(name, sizeof name, "fragment_%04zu.obj", f);
    auto m = mesh::loadMesh(dir / "out" / "fragments" / name);
    ASSERT_TRUE(m.isOk()) << m.status().message();
    triangles += m->mesh.triangleCount();
  }
  auto scene = mesh::loadMesh(dir / "out" / "event.glb");
  ASSERT_TRUE(scene.isOk()) << scene.status().message();
  EXPECT_EQ(scene->mesh.triangleCount(), triangles);
  // A bad scene: exit code 2, one line naming the JSON path, nothing written.
  {
    std::ofstream(dir / "bad.json")
        << R"({"object": {"primitive": "box"}, "impactors": [{"radius": -1, "mass": 1, "position": [1, 0, 0]}]})";
    const CliRun bad = cleaveCli("run " + quoted(dir / "bad.json") + " --out " + quoted(dir / "bad-out"), dir);
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("/impactors/0/radius: must be positive"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(dir / "bad-out"));
  }
  // cleave render draws that file again, at another size; a missing file is named.
  const CliRun again = cleaveCli("render " + quoted(dir / "out" / "event.glb") + " --out " + quoted(dir / "again.png") +
                                     " --up z --size 320 --explode 0.3",
                                 dir);
  ASSERT_EQ(again.exit_code, 0) << again.err;
  auto small = readPng(dir / "again.png");
  ASSERT_TRUE(small.isOk());
  EXPECT_EQ(small->width, 320);
  EXPECT_EQ(small->height, 180);
  const CliRun missing = cleaveCli("render " + quoted(dir / "none.glb") + " --out " + quoted(dir / "x.png"), dir);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("none.glb"), std::string::npos) << missing.err;
  // A truncated file (the first half of the scene) is refused by name, and no image is written.
  const std::string whole = test::readText(dir / "out" / "event.glb");
  test::writeText(dir / "half.glb", whole.substr(0, whole.size() / 2));
  const CliRun half = cleaveCli("render " + quoted(dir / "half.glb") + " --out " + quoted(dir / "x.png"), dir);
  EXPECT_EQ(half.exit_code, 1);
  EXPECT_NE(half.err.find("half.glb"), std::string::npos) << half.err;
  EXPECT_FALSE(fs::exists(dir / "x.png"));
}

TEST(Cli, LevelSetReportsVolumeAgainstTheMesh) {
  const fs::path dir = test::scratch("cli_levelset");
  const CliRun r = cleaveCli("levelset " + quoted(test::cgalMesh("cow.off")) + " --resolution 128 --out " +
                                 quoted(dir / "cow.vdb") + " --json " + quoted(dir / "cow.json"),
                             dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::readText(dir / "cow.json"));
  for (const char* key :
       {"voxel_size", "volume", "seconds", "active_voxels", "relative_difference", "seconds_per_step"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_LT(std::abs(j["relative_difference"].get<double>()), 0.01);
  EXPECT_GT(fs::file_size(dir / "cow.vdb"), 1000u);
  EXPECT_EQ(
      cleaveCli("levelset " + quoted(test::cgalMesh("cow.off")) + " --resolution 64 --voxel-size 0.1", dir).exit_code,
      2);
  const CliRun missing = cleaveCli("levelset " + quoted(dir / "none.off"), dir);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("none.off"), std::string::npos);
}

TEST(Cli, ShatterWritesFragmentsAndTheReport) {
  const fs::path dir = test::scratch("cli_shatter");
  const CliRun r = cleaveCli("shatter " + quoted(test::cgalMesh("elephant.off")) + " --pieces 12 --seed 3 --out " +
                                 quoted(dir / "pieces") + " --format obj --json " + quoted(dir / "report.json"),
                             dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::readText(dir / "report.json"));
  for (const char* key : {"fragments", "volume_sum", "volume_reference", "timings", "stages", "fallbacks"})
    EXPECT_TRUE(j.contains(key)) << key;
  for (const char* key : {"levelset", "seeds", "voronoi", "bsp", "clip", "validate"})
    EXPECT_TRUE(j["timings"].contains(key)) << key;
  for (const auto& s : j["stages"]) {
    EXPECT_TRUE(s.contains("error")) << s.dump();
    EXPECT_GE(s["seconds"].get<double>(), 0);
  }
  // One solid per fragment: 12 cells, and a cell that cut separate bits (legs, the trunk) gives one
  // fragment for each.
  ASSERT_EQ(j["fragments"].size(), j["cells_with_material"].get<std::size_t>() - j["cells_split"].get<std::size_t>() +
                                       j["split_solids"].get<std::size_t>());
  ASSERT_GE(j["fragments"].size(), 12u);
  double sum = 0;
  for (const auto& f : j["fragments"]) {
    for (const char* key : {"file", "volume", "mass", "centroid", "triangles", "closed", "method"})
      EXPECT_TRUE(f.contains(key)) << key;
    EXPECT_TRUE(f["closed"].get<bool>());
    const auto back = mesh::loadMesh(dir / "pieces" / f["file"].get<std::string>());
    ASSERT_TRUE(back.isOk()) << back.status().message();
    EXPECT_EQ(back->mesh.triangleCount(), f["triangles"].get<std::size_t>());
    sum += f["volume"].get<double>();
  }
  EXPECT_NEAR(sum, j["volume_sum"].get<double>(), 1e-12 * sum);
  EXPECT_NEAR(j["volume_sum"].get<double>() / j["volume_reference"]["divergence"].get<double>(), 1.0, 1e-9);
  // Bad input: one line naming the file, exit 1, nothing written. Bad usage: exit 2.
  const CliRun open = cleaveCli("shatter " + quoted(test::cgalMesh("plane.off")) + " --out " + quoted(dir / "no"), dir);
  EXPECT_EQ(open.exit_code, 1);
  EXPECT_NE(open.err.find("plane.off: no interior"), std::string::npos) << open.err;
  EXPECT_FALSE(fs::exists(dir / "no"));
  EXPECT_EQ(cleaveCli("shatter " + quoted(test::cgalMesh("cow.off")) + " --pieces 0", dir).exit_code, 2);
  EXPECT_EQ(cleaveCli("shatter " + quoted(test::cgalMesh("cow.off")) + " --impact 1,2", dir).exit_code, 2);
  const CliRun missing = cleaveCli("shatter " + quoted(dir / "none.obj"), dir);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("none.obj"), std::string::npos);
  // A drop from 10 m: the piece count comes from the impact speed (Grady's law) and is reported.
  const CliRun drop = cleaveCli("shatter " + quoted(test::cgalMesh("cow.off")) + " --drop 10 --up y --json -", dir);
  ASSERT_EQ(drop.exit_code, 0) << drop.err;
  const auto d = nlohmann::json::parse(drop.out);
  EXPECT_NEAR(d["impact"]["normal_speed"].get<double>(), std::sqrt(2 * 9.81 * 10), 1e-9);
  EXPECT_FALSE(d["count_law"].is_null());
}

TEST(Cli, PdRunsASceneAndNamesTheJsonPathOfEveryProblem) {
  const fs::path dir = test::scratch("cli_pd");
  auto scene = nlohmann::json::parse(test::readText(fs::path(CLEAVE_SOURCE_DIR) / "data/scenes/lammps-peri-pmb.json"));
  scene["steps"] = 200;
  test::writeText(dir / "short.json", scene.dump());
  const CliRun r = cleaveCli("pd " + quoted(dir / "short.json") + " --json " + quoted(dir / "pd.json"), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(test::readText(dir / "pd.json"));
  for (const char* key : {"steps", "bonds", "broken_bonds", "wall_seconds", "mean_damage", "energy", "time_step"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["points"].get<int>(), 3487);
  EXPECT_EQ(j["steps"].get<int>(), 200);
  ASSERT_EQ(j["mean_damage"].size(), 2u);
  EXPECT_EQ(j["mean_damage"][1][0].get<int>(), 200);
  EXPECT_GT(j["mean_damage"][1][1].get<double>(), j["mean_damage"][0][1].get<double>());
  EXPECT_DOUBLE_EQ(j["bytes_per_bond"].get<double>(), 16.0);
  // Every bad scene: exit 2, one line with the JSON path.
  auto expectRefused = [&](nlohmann::json bad, const std::string& path) {
    test::writeText(dir / "bad.json", bad.dump());
    const CliRun b = cleaveCli("pd " + quoted(dir / "bad.json"), dir);
    EXPECT_EQ(b.exit_code, 2) << path;
    EXPECT_NE(b.err.find("bad.json: " + path), std::string::npos) << b.err;
    EXPECT_EQ(std::count(b.err.begin(), b.err.end(), '\n'), 1) << b.err;
  };
  auto unknown = scene;
  unknown["material"]["colour"] = "red";
  expectRefused(unknown, "/material/colour: unknown key");
  auto radius = scene;
  radius["indenters"][0]["radius"] = -1;
  expectRefused(radius, "/indenters/0/radius: must be positive");
  auto type = scene;
  type["steps"] = "many";
  expectRefused(type, "/steps: must be a number");
  auto fraction = scene; // was taken as 10
  fraction["steps"] = 10.5;
  expectRefused(fraction, "/steps: must be a whole number");
  auto rocket = scene; // was accepted, where `run` caps speeds at 100 km/s
  rocket["indenters"][0]["velocity"] = {0, 0, -1e300};
  expectRefused(rocket, "/indenters/0/velocity: faster than 100 km/s");
  auto huge = scene;
  huge["points"]["spacing"] = 2e-5; // 49 million points at m = 9: about 1,100 GiB of bonds
  huge["material"]["horizon"] = 1.8e-4;
  expectRefused(huge, "/points: ");
  auto planet = scene; // 1e27 points: refused from the box alone, before anything is allocated
  planet["points"] = {{"lattice", "box"}, {"min", {0, 0, 0}}, {"max", {1e6, 1e6, 1e6}}, {"spacing", 1e-3}};
  expectRefused(planet, "/points: about 1e+27 points");
  auto bigmesh = scene;
  bigmesh["points"] = {{"lattice", "mesh"}, {"mesh", "cgal:bunny00.off"}, {"scale", 1000.0}, {"spacing", 1e-3}};
  expectRefused(bigmesh, "/points/mesh: ");
  auto nomesh = scene;
  nomesh["points"] = {{"lattice", "mesh"}, {"mesh", "no-such-mesh.off"}, {"spacing", 5e-4}};
  expectRefused(nomesh, "/points/mesh: ");
  auto pieces = scene;
  pieces["points"] = {{"lattice", "mesh"}, {"mesh", "cgal:bunny00.off"}, {"spacing", 5e-4}, {"pieces", 2.5}};
  expectRefused(pieces, "/points/pieces: must be 1 to 100000");
  auto step = scene;
  step["time_step"] = 1e-6; // far above the stable step
  test::writeText(dir / "fast.json", step.dump());
  const CliRun f = cleaveCli("pd " + quoted(dir / "fast.json"), dir);
  EXPECT_EQ(f.exit_code, 2);
  EXPECT_NE(f.err.find("stable step"), std::string::npos) << f.err;
  const CliRun missing = cleaveCli("pd " + quoted(dir / "none.json"), dir);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("none.json"), std::string::npos);
  // export-lammps writes the data file and the input script; a bad scene writes nothing.
  const CliRun ex = cleaveCli("export-lammps " + quoted(dir / "short.json") + " --out " + quoted(dir / "lmp"), dir);
  ASSERT_EQ(ex.exit_code, 0) << ex.err;
  EXPECT_NE(test::readText(dir / "lmp" / "in.cleave").find("pair_style peri/pmb"), std::string::npos);
  EXPECT_NE(test::readText(dir / "lmp" / "data.cleave").find("3487 atoms"), std::string::npos);
  EXPECT_EQ(cleaveCli("export-lammps " + quoted(dir / "bad.json") + " --out " + quoted(dir / "lmp-bad"), dir).exit_code,
            2);
  EXPECT_FALSE(fs::exists(dir / "lmp-bad"));
}

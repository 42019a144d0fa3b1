// The cleave command-line tool.
//
// Exit codes: 0 success, 1 bad input (the file named in the one-line error), 2 bad usage.
#include <algorithm>
#include <cleave/gltf.hpp>
#include <cleave/inspect.hpp>
#include <cleave/pd_job.hpp>
#include <cleave/render.hpp>
#include "report.hpp"
#include "video.hpp"
#include <cleave/scene.hpp>
#include <cleave/shatter_job.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/text.hpp>
#include <cleave/volume/level_set.hpp>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <tbb/global_control.h>

#include <cmath>
#include <cstdlib>
#include <optional>
#include <filesystem>
#include <iostream>
#include <unistd.h>

namespace {

constexpr int kExitBadInput = 1;
constexpr int kExitUsage = 2;

// A number given on the command line: finite, and above `low` (or at least it, unless `strict`).
// CLI11's PositiveNumber and NonNegativeNumber let NaN through (every comparison with it is false)
// and quote their bound with 309 digits; these refuse NaN and the infinities by name, and say the
// bound in words. A failure is a usage error (exit 2).
CLI::Validator finiteNumber(double low, bool strict, const char* what) {
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        char* end = nullptr;
        const double x = std::strtod(text.c_str(), &end);
        if (text.empty() || end == text.c_str() || *end != '\0') return "'" + text + "' is not a number";
        if (!std::isfinite(x)) return "must be a finite number, not '" + text + "'";
        if (strict ? !(x > low) : !(x >= low)) return std::string("must be ") + what + ", not '" + text + "'";
        return {};
      },
      what);
}
const CLI::Validator kPositive = finiteNumber(0, true, "positive");
const CLI::Validator kNonNegative = finiteNumber(0, false, "zero or more");

int fail(const std::string& message, int code = kExitBadInput) {
  // One line whatever the message quotes (a file name or a key with a newline in it).
  std::cerr << "cleave: " << cleave::printableLine(message) << "\n";
  return code;
}

cleave::Status writeText(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::cout << text << "\n";
    return cleave::Status::ok();
  }
  return cleave::mesh::writeFileAtomically(path, [&](std::ostream& out) {
    out << text << "\n";
    return true;
  });
}

// Parses "x,y,z" (or n comma-separated numbers) into `out`.
bool parseNumbers(const std::string& text, std::size_t n, std::vector<double>& out) {
  out.clear();
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string part = text.substr(start, comma - start);
    char* end = nullptr;
    const double v = std::strtod(part.c_str(), &end);
    if (part.empty() || end != part.c_str() + part.size() || !std::isfinite(v)) return false;
    out.push_back(v);
    start = comma + 1;
  }
  return out.size() == n;
}

// A progress bar on standard error, for a terminal only, for stages that have run over a second.
class ProgressBar {
public:
  explicit ProgressBar(bool enabled) : enabled_(enabled && isatty(2)) {}
  ~ProgressBar() { finish(); }
  void operator()(const std::string& stage, double fraction) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (stage != stage_) {
      finish();
      stage_ = stage, start_ = now;
    }
    if (now - start_ < std::chrono::seconds(1) || now - drawn_ < std::chrono::milliseconds(100)) return;
    drawn_ = now;
    const int filled = int(std::clamp(fraction, 0.0, 1.0) * 30);
    std::fprintf(stderr, "\r%-14s [%s%s] %3d%%", stage.c_str(), std::string(filled, '#').c_str(),
                 std::string(30 - filled, ' ').c_str(), int(fraction * 100));
    shown_ = true;
  }
  void finish() {
    if (shown_) std::fprintf(stderr, "\n");
    shown_ = false;
  }

private:
  bool enabled_;
  bool shown_ = false;
  std::string stage_;
  std::chrono::steady_clock::time_point start_{}, drawn_{};
};

// What `--render` asks of a shatter: one PNG of the fragments, pulled apart to show the fracture faces.
struct FrameRequest {
  std::string glb; // all fragments in one glTF binary, with outer and fracture materials
  std::string png;
  double explode = 0.3;
  bool normal_map = true;
  int width = 1280, height = 720;
};

int runShatterCommand(cleave::ShatterRequest rq, const std::string& json, bool quiet, const FrameRequest& frame = {}) {
  ProgressBar bar(!quiet && json != "-");
  rq.progress = [&](std::string_view stage, double f) {
    bar(std::string(stage), f);
    return true;
  };
  auto r = cleave::runShatter(rq);
  bar.finish();
  if (!r) return fail(r.status().message());
  if (!frame.glb.empty()) {
    // The asset's UVs, normals, colours and materials at every fragment corner.
    const std::vector<cleave::mesh::CornerAttributes> corners = cleave::sampleAttributes(r->shatter, *r->attributes);
    const std::vector<cleave::GltfFragment> parts = cleave::gltfFragments(r->shatter, corners);
    cleave::GltfOptions go;
    go.materials = r->attributes->materials;
    go.cap_colour = rq.interior_colour;
    go.cap_texture = rq.interior_texture;
    std::vector<std::string> warnings;
    go.warnings = &warnings;
    if (auto s = cleave::writeGlb(parts, {}, frame.glb, go); !s) return fail(s.message());
    for (const std::string& w : warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
    if (!quiet && json != "-")
      std::cout << "wrote " << frame.glb << " (" << parts.size() << " fragment nodes; "
                << cleave::mesh::describe(*r->attributes) << ")\n";
  }
  if (!frame.png.empty()) {
    cleave::RenderOptions ro;
    ro.width = frame.width, ro.height = frame.height, ro.normal_map = frame.normal_map, ro.up = rq.up;
    ro.cap_colour = rq.interior_colour;
    ro.cap_texture = rq.interior_texture;
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<std::string> warnings;
    auto img = cleave::renderFragments(r->shatter, frame.explode, ro, r->attributes.get(), &warnings);
    for (const std::string& w : warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
    if (!img) return fail(frame.png + ": " + img.status().message());
    if (auto s = cleave::writePng(*img, frame.png); !s) return fail(s.message());
    if (!quiet && json != "-")
      std::cout << "rendered " << frame.png << " (" << frame.width << "x" << frame.height << ", "
                << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << " s)\n";
  }
  for (const std::string& w : r->warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
  if (!json.empty())
    if (auto s = writeText(json, r->report_json); !s) return fail(s.message());
  if (!quiet && json != "-") {
    const auto j = nlohmann::json::parse(r->report_json);
    std::cout << rq.mesh.string() << ": " << j["fragments"].size() << " fragments (" << j["fallbacks"]
              << " from the level set) in " << j["cells"] << " cells, " << j["empty_cells"] << " empty\n";
    for (const auto& st : j["stages"])
      std::cout << "  " << st["name"].get<std::string>() << ": " << st["seconds"].get<double>() << " s, error "
                << st["error"].dump() << " - " << st["note"].get<std::string>() << "\n";
    std::cout << "  volume sum " << j["volume_sum"] << ", level set " << j["volume_reference"]["level_set"]
              << ", divergence " << j["volume_reference"]["divergence"] << "\n";
    if (!rq.out_dir.empty()) std::cout << "wrote " << r->files.size() << " files to " << rq.out_dir.string() << "\n";
  }
  return 0;
}

int runInfo(const std::string& path, const std::string& json, bool repair, const std::string& out, bool skip_si) {
  cleave::InspectOptions options;
  options.repair = repair || !out.empty();
  options.self_intersections = !skip_si;
  auto inspection = cleave::inspectMesh(path, options);
  if (!inspection) return fail(inspection.status().message());
  for (const std::string& note : inspection->load.notes)
    std::cerr << "cleave: warning: " << cleave::printableLine(path + ": " + note) << "\n";
  if (!json.empty()) {
    if (auto s = writeText(json, cleave::inspectionJson(inspection.value())); !s) return fail(s.message());
  }
  if (json != "-") std::cout << cleave::inspectionText(inspection.value());
  if (!out.empty()) {
    // The copy goes back into the file's own frame.
    auto format = cleave::mesh::formatFromExtension(out);
    if (!format) return fail(format.status().message());
    if (auto s = cleave::mesh::saveMesh(inspection->mesh, out, *format, inspection->load.frame); !s)
      return fail(s.message());
    if (json != "-") std::cout << "wrote " << out << "\n";
  }
  return 0;
}

// Stage 2 on its own: mesh -> level set, its volume against the mesh's, seconds per step.
int runLevelSet(const std::string& path, double voxel_size, int resolution, const std::string& out,
                const std::string& json, bool no_repair) {
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
  const auto t_all = Clock::now();
  auto t = Clock::now();
  auto loaded = cleave::mesh::loadMesh(path);
  if (!loaded) return fail(loaded.status().message());
  const double t_load = seconds(t);
  for (const std::string& note : loaded->report.notes)
    std::cerr << "cleave: warning: " << cleave::printableLine(path + ": " + note) << "\n";
  cleave::mesh::DiagnoseOptions quick;
  quick.check_self_intersections = false;
  const cleave::mesh::MeshDiagnostics d = cleave::mesh::diagnose(loaded->mesh, quick);
  // The winding number trusts orientation: repair (weld, orient) first unless asked not to.
  t = Clock::now();
  cleave::mesh::TriangleMesh input = std::move(loaded->mesh);
  std::size_t flipped = 0;
  if (!no_repair) {
    auto repaired = cleave::mesh::repair(input);
    if (!repaired) return fail(path + ": " + repaired.status().message());
    flipped = repaired->report.triangles_flipped;
    input = std::move(repaired->mesh);
  }
  const double t_repair = seconds(t);
  cleave::volume::LevelSetOptions options;
  options.voxel_size = voxel_size;
  if (resolution > 0) options.resolution = resolution;
  t = Clock::now();
  auto level_set = cleave::volume::LevelSet::fromMesh(input, options);
  if (!level_set) return fail(path + ": " + level_set.status().message());
  const double t_build = seconds(t);
  t = Clock::now();
  const double volume = level_set->volume();
  const double t_volume = seconds(t);
  double t_write = 0;
  if (!out.empty()) {
    t = Clock::now();
    if (auto s = level_set->write(out); !s) return fail(s.message());
    t_write = seconds(t);
  }
  const auto& r = level_set->report();
  nlohmann::json j = {{"file", path},
                      {"voxel_size", r.voxel_size},
                      {"active_voxels", r.active_voxels},
                      {"band_voxels_signed", r.band_voxels_signed},
                      {"tiles_signed", r.tiles_signed},
                      {"refined_evaluations", r.refined_evaluations},
                      {"boundary_edges", r.boundary_edges},
                      {"boundary_leaves", r.boundary_leaves},
                      {"voxels_carried", r.voxels_carried},
                      {"estimated_bytes", r.estimated_bytes},
                      {"volume", volume},
                      {"mesh_closed", d.closed && d.oriented},
                      {"repaired", !no_repair},
                      {"triangles_flipped_by_repair", flipped},
                      {"mesh_volume", d.signed_volume},
                      {"seconds", seconds(t_all)},
                      {"seconds_per_step",
                       {{"load", t_load},
                        {"repair", t_repair},
                        {"band", r.seconds_band},
                        {"winding_tree", r.seconds_winding_tree},
                        {"sign", r.seconds_sign},
                        {"build_total", t_build},
                        {"volume", t_volume},
                        {"write", t_write}}}};
  // The error measure: the level set's volume against the divergence volume, where that is exact
  // (closed; after repair, orientation no longer matters).
  const double mesh_volume = no_repair ? d.signed_volume : cleave::mesh::signedVolume(input);
  j["mesh_volume"] = mesh_volume;
  if (d.closed && (d.oriented || !no_repair) && mesh_volume > 0)
    j["relative_difference"] = (volume - mesh_volume) / mesh_volume;
  else
    j["relative_difference"] = nullptr;
  if (!json.empty())
    if (auto s = writeText(json, j.dump(2)); !s) return fail(s.message());
  if (json != "-") {
    std::cout << path << "\n  voxel size      " << r.voxel_size << "\n  active voxels   " << r.active_voxels
              << "\n  level-set volume " << volume << "\n  mesh volume     " << mesh_volume
              << (j["relative_difference"].is_null() ? " (mesh not closed: not a reference)" : "") << "\n";
    if (!j["relative_difference"].is_null())
      std::cout << "  difference      " << 100.0 * j["relative_difference"].get<double>() << " %\n";
    if (r.boundary_edges > 0)
      std::cout << "  open surface    " << r.boundary_edges
                << " boundary edges; inside is where the winding number exceeds 1/2 (" << r.boundary_leaves
                << " leaves near them, where it changes fastest)\n";
    std::cout << "  seconds         load " << t_load << ", band " << r.seconds_band << ", winding tree "
              << r.seconds_winding_tree << ", sign " << r.seconds_sign << ", volume " << t_volume << "\n";
    if (!out.empty()) std::cout << "wrote " << out << "\n";
  }
  return 0;
}

// `cleave run SCENE` and `cleave demo` (the built-in scene).
int runSceneCommand(const std::string& scene_path, bool builtin, const std::string& out_dir, bool quiet, bool json) {
  auto scene =
      builtin ? cleave::parseScene(cleave::defaultSceneJson(), "built-in scene") : cleave::loadScene(scene_path);
  if (!scene) {
    const auto code = scene.status().code();
    return fail(scene.status().message(),
                code == cleave::ErrorCode::InvalidArgument || code == cleave::ErrorCode::ParseError ? kExitUsage
                                                                                                    : kExitBadInput);
  }
  ProgressBar bar(!quiet && !json);
  cleave::SceneRunOptions options;
  options.out_dir = out_dir;
  options.encode_video = cleave::cli::encodeWithFfmpeg;
  options.progress = [&](std::string_view stage, double f) {
    bar(std::string(stage), f);
    return true;
  };
  auto result = cleave::runScene(*scene, options);
  bar.finish();
  if (!result) {
    const auto code = result.status().code();
    return fail(result.status().message(), code == cleave::ErrorCode::InvalidArgument ? kExitUsage : kExitBadInput);
  }
  if (json) {
    std::cout << result->report_json << "\n";
    return 0;
  }
  for (const auto& w : result->warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
  if (quiet) return 0;
  std::printf("%-13s %-4s %9s %11s  %s\n", "stage", "ran", "seconds", "error", "what it found and did");
  for (const auto& st : result->stages) {
    char err[32] = "-";
    if (st.error >= 0) std::snprintf(err, sizeof err, "%.3g", st.error);
    std::printf("%-13s %-4s %9.4f %11s  %s\n", st.name.c_str(), st.ran ? "yes" : "no", st.seconds, err,
                st.summary.c_str());
  }
  std::size_t pieces = result->fragments.size();
  if (result->event) pieces = result->event->clusters;
  std::printf("%zu fragments in %zu pieces; %.4f s per frame (simulation), %.2f s in all\n", result->fragments.size(),
              pieces, result->seconds_per_frame, result->total_seconds);
  if (result->event)
    for (const auto& sw : result->event->switches)
      std::printf("%s at %.4f s: momentum error %.2e, energy error %.2e (vibration %.3g J, stored %.3g J dropped)\n",
                  sw.name.c_str(), sw.time, sw.momentum_error, sw.energy_error, sw.vibration, sw.stored);
  if (!out_dir.empty())
    std::printf("wrote %zu files in %s (report.json last)\n", result->files.size(), out_dir.c_str());
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  cleave::mesh::stopCleanlyOnSignals();
  CLI::App app{"cleave: brittle fracture of real triangle meshes"};
  app.require_subcommand(1);

  std::string info_mesh, info_json, info_out;
  bool info_repair = false, info_no_si = false;
  CLI::App* info = app.add_subcommand("info", "Diagnose a mesh (and optionally repair it)");
  info->add_option("MESH", info_mesh, "mesh file (any format assimp reads, and OFF)")->required();
  info->add_option("--json", info_json, "write the diagnosis as JSON to this file ('-' for standard output)");
  info->add_flag("--repair", info_repair, "repair the mesh and diagnose it again");
  info->add_option("--out", info_out, "write the repaired mesh here (.obj .ply .stl .glb); implies --repair");
  info->add_flag("--no-self-intersections", info_no_si, "skip the self-intersection search");

  std::string ls_mesh, ls_out, ls_json;
  double ls_voxel = 0;
  int ls_resolution = 0;
  CLI::App* ls = app.add_subcommand("levelset", "Convert a mesh to an OpenVDB level set signed by winding number");
  ls->add_option("MESH", ls_mesh, "mesh file")->required();
  auto* voxel_opt = ls->add_option("--voxel-size", ls_voxel, "voxel edge in mesh units")->check(kPositive);
  ls->add_option("--resolution", ls_resolution, "voxels along the bounding-box diagonal (default 256)")
      ->check(CLI::Range(8, 4096))
      ->excludes(voxel_opt);
  ls->add_option("--out", ls_out, "write the grid to this .vdb file");
  ls->add_option("--json", ls_json, "write the report as JSON to this file ('-' for standard output)");
  bool ls_no_repair = false;
  ls->add_flag("--no-repair", ls_no_repair, "use the mesh as loaded (the winding number then trusts its orientation)");

  cleave::ShatterRequest sh;
  std::string sh_mesh, sh_json, sh_impact, sh_impactor, sh_velocity, sh_format = "obj", sh_up = "z", sh_out;
  double sh_drop = -1;
  bool sh_no_repair = false, sh_quiet = false;
  int sh_threads = 0;
  CLI::App* shc = app.add_subcommand("shatter", "Fracture a mesh into validated, closed fragments");
  shc->add_option("MESH", sh_mesh, "mesh file")->required();
  auto* pieces_opt =
      shc->add_option("--pieces", sh.pieces, "number of seeds (default: from the impact speed, else 100)")
          ->check(CLI::Range(1, 100000));
  auto* impact_opt = shc->add_option("--impact", sh_impact, "impact point X,Y,Z (seeds cluster around it)");
  shc->add_option("--speed", sh.impact_speed, "normal impact speed at --impact, m/s")->check(kNonNegative);
  auto* impactor_opt =
      shc->add_option("--impactor", sh_impactor, "impacting sphere X,Y,Z,R: its first contact is the impact")
          ->excludes(impact_opt);
  shc->add_option("--velocity", sh_velocity, "the impactor's velocity VX,VY,VZ (m/s)");
  shc->add_option("--drop", sh_drop, "drop height (m): the lowest point hits the ground first")
      ->check(kNonNegative)
      ->excludes(impact_opt)
      ->excludes(impactor_opt);
  shc->add_option("--up", sh_up, "up axis for --drop: x, y or z")->check(CLI::IsMember({"x", "y", "z"}));
  shc->add_option("--file-up", sh.file_up,
                  "the input file's up axis where its format says nothing or says wrong (OBJ is taken as +y, "
                  "PLY, STL and OFF as +z): +x, -x, +y, -y, +z or -z")
      ->check(CLI::IsMember({"+x", "-x", "+y", "-y", "+z", "-z"}));
  std::vector<std::string> presets;
  for (const cleave::sim::Material& m : cleave::sim::materialPresets()) presets.push_back(m.name);
  shc->add_option("--material", sh.material, "material preset: glass, porcelain, stone, artistic")
      ->check(CLI::IsMember(presets))
      ->capture_default_str();
  shc->add_option("--seed", sh.seed, "random seed")->capture_default_str();
  shc->add_option("--sigma", sh.sigma_relative, "seed spread around the impact / the diagonal")
      ->check(kPositive)
      ->capture_default_str();
  shc->add_flag("--uniform", sh.uniform, "uniform seeds even with an impact point");
  shc->add_option("--shell", sh.shell,
                  "give open sheets and single-sided parts this thickness (mesh units) before shattering")
      ->check(kPositive);
  shc->add_option("--resolution", sh.resolution,
                  "level-set voxels along the diagonal (default 128 for a closed mesh, 256 for an open one)")
      ->check(CLI::Range(16, 4096));
  shc->add_option("--out", sh_out, "write one file per fragment into this folder");
  shc->add_option("--format", sh_format, "fragment file format")->check(CLI::IsMember({"obj", "ply", "stl", "glb"}));
  shc->add_option("--json", sh_json, "write the report as JSON to this file ('-' for standard output)");
  shc->add_flag("--no-repair", sh_no_repair, "use the mesh as loaded");
  shc->add_flag("--quiet", sh_quiet, "print nothing but errors and warnings");
  shc->add_option("--threads", sh_threads, "worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  std::string sh_interior;
  shc->add_option("--interior-color", sh_interior,
                  "R,G,B in [0, 1]: the fracture surface's colour in --glb and the fragment files");
  shc->add_option("--interior-texture", sh.interior_texture,
                  "an image for the fracture surface, mapped by the caps' planar UVs (--glb, fragment files, --render)")
      ->check(CLI::ExistingFile);
  FrameRequest sh_frame;
  shc->add_option("--glb", sh_frame.glb, "write all fragments into one .glb, fracture faces normal-mapped");
  shc->add_option("--render", sh_frame.png, "render the fragments to this PNG (OSMesa, no display needed)");
  shc->add_option("--explode", sh_frame.explode, "for --render: move each fragment out by this x its offset")
      ->check(kNonNegative)
      ->capture_default_str();
  shc->add_option("--size", sh_frame.width, "for --render: image width (height = 9/16 of it)")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  bool sh_flat = false;
  shc->add_flag("--no-normal-map", sh_flat, "for --render: flat fracture faces");
  (void)pieces_opt;

  std::string pd_scene, pd_json;
  int pd_threads = 0;
  CLI::App* pdc =
      app.add_subcommand("pd", "Run a peridynamics-only scene (JSON), e.g. data/scenes/lammps-peri-pmb.json");
  pdc->add_option("SCENE", pd_scene, "scene file")->required();
  pdc->add_option("--threads", pd_threads, "worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  pdc->add_option("--json", pd_json, "write the report as JSON to this file ('-' for standard output)");

  std::string ex_scene, ex_out;
  CLI::App* exc =
      app.add_subcommand("export-lammps", "Write a peridynamics scene as a LAMMPS data file and input script");
  exc->add_option("SCENE", ex_scene, "scene file")->required();
  exc->add_option("--out", ex_out, "output folder (data.cleave, in.cleave)")->required();

  std::string rn_in, rn_out, rn_up = "z";
  double rn_explode = 0;
  int rn_width = 1280;
  bool rn_flat = false;
  CLI::App* rnc = app.add_subcommand("render", "Render a stored result (.glb from --glb or the demo) again");
  rnc->add_option("FILE", rn_in, "the .glb (or any file assimp reads)")->required();
  rnc->add_option("--out", rn_out, "PNG to write")->required();
  rnc->add_option("--size", rn_width, "image width (height = 9/16 of it)")
      ->check(CLI::Range(16, 8192))
      ->capture_default_str();
  rnc->add_option("--explode", rn_explode, "move each node out by this x its offset")
      ->check(kNonNegative)
      ->capture_default_str();
  rnc->add_option("--up", rn_up, "up axis: x, y or z")->check(CLI::IsMember({"x", "y", "z"}))->capture_default_str();
  rnc->add_flag("--no-normal-map", rn_flat, "flat fracture faces");

  std::string demo_out = "demo-out";
  bool demo_quiet = false, demo_json = false;
  CLI::App* demo = app.add_subcommand("demo", "Run the built-in scene: the glass bunny dropped from 10 m, all outputs");
  demo->add_option("--out", demo_out, "output folder")->capture_default_str();
  demo->add_flag("--quiet", demo_quiet, "print nothing but errors and warnings");
  demo->add_flag("--json", demo_json, "print the report as JSON");

  std::string run_scene, run_out;
  bool run_quiet = false, run_json = false;
  CLI::App* runc = app.add_subcommand("run", "Run a fracture scene (JSON): shatter, simulate, render, export, report");
  runc->add_option("SCENE", run_scene, "scene file (see README: Scenes)")->required();
  runc->add_option("--out", run_out, "output folder (none: write nothing)");
  runc->add_flag("--quiet", run_quiet, "print nothing but errors and warnings");
  runc->add_flag("--json", run_json, "print the report as JSON");

  std::string report_out = "report", report_source;
  bool report_quick = false, report_quiet = false;
  CLI::App* repc = app.add_subcommand(
      "report",
      "Measure error against run time (sweeps, the paper's scenes, LAMMPS and Blender): CSV, plots, report.md");
  repc->add_flag("--quick", report_quick, "the short form (under 2 minutes on 2 cores; CI runs it)");
  repc->add_option("--out", report_out, "output folder")->capture_default_str();
  repc->add_option("--source", report_source, "the source tree with data/scenes (default: the current folder)");
  repc->add_flag("--quiet", report_quiet, "print nothing but warnings and the page's path");

  // An unknown first word is named (CLI11 would say "A subcommand is required").
  if (argc > 1 && argv[1][0] != '-') {
    std::string known;
    bool found = false;
    for (const CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) {
      found = found || sub->get_name() == argv[1];
      known += (known.empty() ? "" : ", ") + sub->get_name();
    }
    if (!found) return fail(std::string("unknown command '") + argv[1] + "' (one of " + known + ")", kExitUsage);
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e); // --help-all and the like
    // One line, as every other error (CLI11 adds "Run with --help" on a second).
    return fail(std::string(e.what()) + " (--help lists the options)", kExitUsage);
  }
  try {
    if (*info) return runInfo(info_mesh, info_json, info_repair, info_out, info_no_si);
    if (*demo) return runSceneCommand("", true, demo_out, demo_quiet, demo_json);
    if (*repc) {
      cleave::ReportOptions ro;
      ro.quick = report_quick;
      ro.out_dir = report_out;
      ro.source_dir = report_source;
      if (!report_quiet) ro.progress = [](const std::string& line) { std::cout << line << std::endl; };
      auto r = cleave::runReport(ro);
      if (!r) return fail(r.status().message(), kExitBadInput);
      for (const auto& w : r->warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
      std::cout << "wrote " << (std::filesystem::path(report_out) / "report.md").string() << " and "
                << r->files.size() - 1 << " other files in " << r->seconds << " s\n";
      return 0;
    }
    if (*runc) return runSceneCommand(run_scene, false, run_out, run_quiet, run_json);
    if (*rnc) {
      cleave::RenderOptions ro;
      ro.width = rn_width, ro.height = std::max(9, rn_width * 9 / 16), ro.normal_map = !rn_flat;
      ro.up = cleave::mesh::Vec3::Unit(rn_up == "x" ? 0 : rn_up == "y" ? 1 : 2);
      auto img = cleave::renderFile(rn_in, rn_explode, ro);
      if (!img) return fail(img.status().message());
      if (auto st = cleave::writePng(*img, rn_out); !st) return fail(st.message());
      std::cout << "rendered " << rn_in << " to " << rn_out << "\n";
      return 0;
    }
    if (*ls) return runLevelSet(ls_mesh, ls_voxel, ls_resolution, ls_out, ls_json, ls_no_repair);
    if (*exc) {
      auto r = cleave::exportLammps(ex_scene, ex_out);
      if (!r)
        return fail(r.status().message(),
                    r.status().code() == cleave::ErrorCode::InvalidArgument ? kExitUsage : kExitBadInput);
      for (const auto& w : r->warnings) std::cerr << "cleave: warning: " << cleave::printableLine(w) << "\n";
      std::cout << "wrote " << r->data.string() << " and " << r->input.string() << "\nrun: cd " << ex_out
                << " && mpirun -np 2 lmp -in in.cleave\n";
      return 0;
    }
    if (*pdc) {
      auto r = cleave::runPdScene(pd_scene, pd_threads);
      // A scene that is not valid JSON, or not a valid scene, is a usage error, as for `run`.
      if (!r)
        return fail(r.status().message(), r.status().code() == cleave::ErrorCode::InvalidArgument ||
                                                  r.status().code() == cleave::ErrorCode::ParseError
                                              ? kExitUsage
                                              : kExitBadInput);
      if (!pd_json.empty())
        if (auto s = writeText(pd_json, r->report_json); !s) return fail(s.message());
      if (pd_json != "-") {
        const auto j = nlohmann::json::parse(r->report_json);
        std::cout << pd_scene << ": " << j["points"] << " points, " << j["bonds"] << " bonds (" << j["bytes_per_bond"]
                  << " bytes each), " << j["steps"] << " steps of " << j["time_step"] << " s (stable "
                  << j["stable_time_step"] << " s)\n  broken bonds " << j["broken_bonds"] << ", wall "
                  << j["wall_seconds"] << " s, " << j["bond_updates_per_second"]
                  << " bond updates/s (the bond loop alone: " << j["bond_loop_updates_per_second"]
                  << "), energy balance error " << j["energy"]["balance_error"] << "\n  mean damage";
        for (const auto& d : j["mean_damage"]) std::cout << " " << d[0] << ":" << d[1];
        std::cout << "\n";
      }
      return 0;
    }
    if (*shc) {
      std::vector<double> v;
      sh.mesh = sh_mesh;
      sh.out_dir = sh_out;
      sh.repair = !sh_no_repair;
      if (!sh_impact.empty()) {
        if (!parseNumbers(sh_impact, 3, v)) return fail("--impact wants X,Y,Z, got '" + sh_impact + "'", kExitUsage);
        sh.impact_point = cleave::mesh::Vec3(v[0], v[1], v[2]);
      }
      if (!sh_impactor.empty()) {
        if (!parseNumbers(sh_impactor, 4, v) || !(v[3] > 0))
          return fail("--impactor wants X,Y,Z,R with R > 0, got '" + sh_impactor + "'", kExitUsage);
        cleave::ShatterRequest::Impactor im;
        im.center = cleave::mesh::Vec3(v[0], v[1], v[2]);
        im.radius = v[3];
        if (!parseNumbers(sh_velocity, 3, v)) return fail("--impactor needs --velocity VX,VY,VZ", kExitUsage);
        im.velocity = cleave::mesh::Vec3(v[0], v[1], v[2]);
        sh.impactor = im;
      }
      if (!sh_interior.empty()) {
        if (!parseNumbers(sh_interior, 3, v) || *std::min_element(v.begin(), v.end()) < 0 ||
            *std::max_element(v.begin(), v.end()) > 1)
          return fail("--interior-color wants R,G,B each in [0, 1], got '" + sh_interior + "'", kExitUsage);
        sh.interior_colour = {float(v[0]), float(v[1]), float(v[2])};
      }
      if (sh_drop >= 0) sh.drop_height = sh_drop;
      sh.up = cleave::mesh::Vec3::Unit(sh_up == "x" ? 0 : sh_up == "y" ? 1 : 2);
      sh.format = sh_format == "ply"   ? cleave::mesh::MeshFormat::Ply
                  : sh_format == "stl" ? cleave::mesh::MeshFormat::Stl
                  : sh_format == "glb" ? cleave::mesh::MeshFormat::Glb
                                       : cleave::mesh::MeshFormat::Obj;
      std::optional<tbb::global_control> threads;
      if (sh_threads > 0) threads.emplace(tbb::global_control::max_allowed_parallelism, std::size_t(sh_threads));
      sh_frame.normal_map = !sh_flat;
      sh_frame.height = std::max(9, sh_frame.width * 9 / 16);
      return runShatterCommand(sh, sh_json, sh_quiet, sh_frame);
    }
  } catch (const std::bad_alloc&) {
    // Whatever ran out names its input: the subcommand's file.
    const std::string input = *info   ? info_mesh
                              : *shc  ? sh_mesh
                              : *runc ? run_scene
                              : *pdc  ? pd_scene
                              : *ls   ? ls_mesh
                              : *rnc  ? rn_in
                                      : std::string();
    return fail((input.empty() ? std::string() : input + ": ") +
                "out of memory (the machine's or the process's limit)");
  } catch (const std::exception& e) {
    return fail(std::string("internal error: ") + e.what());
  }
  return kExitUsage;
}

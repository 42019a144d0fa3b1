// The cleave command-line tool.
//
// Exit codes: 0 success, 1 bad input (the file named in the one-line error), 2 bad usage.
#include <cleave/inspect.hpp>
#include <cleave/mesh/io.hpp>

#include <CLI/CLI.hpp>

#include <cstdlib>
#include <filesystem>
#include <iostream>

#ifndef CLEAVE_CGAL_MESHES
#define CLEAVE_CGAL_MESHES ""
#endif

namespace {

constexpr int kExitBadInput = 1;
constexpr int kExitUsage = 2;

int fail(const std::string& message, int code = kExitBadInput) {
  std::cerr << "cleave: " << message << "\n";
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

int runInfo(const std::string& path, const std::string& json, bool repair, const std::string& out, bool skip_si) {
  cleave::InspectOptions options;
  options.repair = repair || !out.empty();
  options.self_intersections = !skip_si;
  auto inspection = cleave::inspectMesh(path, options);
  if (!inspection) return fail(inspection.status().message());
  for (const std::string& note : inspection->load.notes)
    std::cerr << "cleave: warning: " << path << ": " << note << "\n";
  if (!json.empty()) {
    if (auto s = writeText(json, cleave::inspectionJson(inspection.value())); !s) return fail(s.message());
  }
  if (json != "-") std::cout << cleave::inspectionText(inspection.value());
  if (!out.empty()) {
    if (auto s = cleave::mesh::saveMesh(inspection->mesh, out); !s) return fail(s.message());
    if (json != "-") std::cout << "wrote " << out << "\n";
  }
  return 0;
}

// The demo: what cleave does so far, on real meshes from the corpus. Diagnose and repair the default
// scene's object (the bunny) and two messy meshes (an inverted head, an elephant with holes), write the
// repaired meshes and one JSON report.
int runDemo(const std::string& out_dir) {
  const char* env = std::getenv("CLEAVE_CGAL_MESHES");
  const std::filesystem::path corpus = env && *env ? env : CLEAVE_CGAL_MESHES;
  const char* names[] = {"bunny00", "head", "elephant-with-holes"};
  std::string report = "[";
  for (const char* name : names) {
    const std::filesystem::path in = corpus / (std::string(name) + ".off");
    cleave::InspectOptions options;
    options.repair = true;
    options.density = 2500.0; // glass, kg/m³
    auto inspection = cleave::inspectMesh(in.string(), options);
    if (!inspection) return fail(inspection.status().message() + " (install libcgal-demo, or set CLEAVE_CGAL_MESHES)");
    std::cout << cleave::inspectionText(inspection.value()) << "\n";
    for (const char* ext : {".glb", ".obj"}) {
      const std::filesystem::path file = std::filesystem::path(out_dir) / (std::string(name) + "-repaired" + ext);
      if (auto s = cleave::mesh::saveMesh(inspection->mesh, file); !s) return fail(s.message());
      std::cout << "wrote " << file.string() << "\n";
    }
    report += (report.size() > 1 ? "," : "") + cleave::inspectionJson(inspection.value());
  }
  report += "]";
  const std::string report_path = (std::filesystem::path(out_dir) / "report.json").string();
  if (auto s = writeText(report_path, report); !s) return fail(s.message());
  std::cout << "wrote " << report_path << "\n";
  return 0;
}

} // namespace

int main(int argc, char** argv) {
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

  std::string demo_out = "demo-out";
  CLI::App* demo = app.add_subcommand("demo", "Run the built-in demonstration on real corpus meshes");
  demo->add_option("--out", demo_out, "output folder")->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return kExitUsage;
  }
  try {
    if (*info) return runInfo(info_mesh, info_json, info_repair, info_out, info_no_si);
    if (*demo) return runDemo(demo_out);
  } catch (const std::exception& e) {
    return fail(std::string("internal error: ") + e.what());
  }
  return kExitUsage;
}

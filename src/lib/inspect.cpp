#include <cleave/inspect.hpp>

#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <cmath>
#include <sstream>

namespace cleave {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string diagnosisLine(const mesh::MeshDiagnostics& d) {
  std::ostringstream s;
  s << d.vertices << " vertices, " << d.triangles << " triangles, " << d.components << " components, "
    << (d.closed ? "closed" : "open") << ", " << (d.oriented ? "oriented" : "inconsistently oriented");
  if (d.self_intersection_checked) s << ", " << (d.self_intersecting ? "self-intersecting" : "no self-intersections");
  return s.str();
}

nlohmann::json diagnosticsJson(const mesh::MeshDiagnostics& d) {
  return {
      {"vertices", d.vertices},
      {"triangles", d.triangles},
      {"unreferenced_vertices", d.unreferenced_vertices},
      {"components", d.components},
      {"boundary_edges", d.boundary_edges},
      {"nonmanifold_edges", d.nonmanifold_edges},
      {"nonmanifold_vertices", d.nonmanifold_vertices},
      {"inconsistent_edges", d.inconsistent_edges},
      {"degenerate_triangles", d.degenerate_triangles},
      {"duplicate_triangles", d.duplicate_triangles},
      {"duplicate_vertices", d.duplicate_vertices},
      {"self_intersection_checked", d.self_intersection_checked},
      {"self_intersecting", d.self_intersecting},
      {"self_intersecting_pairs", d.self_intersecting_pairs},
      {"closed", d.closed},
      {"oriented", d.oriented},
      {"volume", d.signed_volume},
      {"surface_area", d.surface_area},
      {"bounds", d.bounds.empty() ? nlohmann::json(nullptr)
                                  : nlohmann::json{{"min", {d.bounds.min.x(), d.bounds.min.y(), d.bounds.min.z()}},
                                                   {"max", {d.bounds.max.x(), d.bounds.max.y(), d.bounds.max.z()}}}},
      {"weld_tolerance", d.weld_tolerance},
  };
}

} // namespace

Result<Inspection> inspectMesh(const std::string& path, const InspectOptions& options) {
  Inspection out;
  out.path = path;
  auto start = Clock::now();
  auto loaded = mesh::loadMesh(path);
  if (!loaded) return loaded.status();
  out.load = std::move(loaded->report);
  out.mesh = std::move(loaded->mesh);
  out.attributes = std::move(loaded->attributes);
  out.stages.push_back(
      {"load", true, secondsSince(start), -1, "",
       out.load.reader + " read " + std::to_string(out.load.faces_read) + " faces; " + mesh::describe(out.attributes)});

  mesh::DiagnoseOptions diag;
  diag.check_self_intersections = options.self_intersections;
  start = Clock::now();
  out.diagnostics = mesh::diagnose(out.mesh, diag);
  out.stages.push_back({"diagnose", true, secondsSince(start), -1, "", diagnosisLine(out.diagnostics)});

  if (options.repair) {
    start = Clock::now();
    auto repaired = mesh::repair(out.mesh, options.repair_options);
    if (!repaired) return repaired.status();
    out.repair = repaired->report;
    out.mesh = std::move(repaired->mesh);
    // Error measure: how far repair moved any vertex, relative to the object's size.
    const double diagonal = out.diagnostics.bounds.diagonal();
    std::string summary =
        out.repair->changed() ? std::to_string(out.repair->actions.size()) + " kinds of change" : "nothing to repair";
    out.stages.push_back({"repair", true, secondsSince(start),
                          diagonal > 0 ? out.repair->max_vertex_shift / diagonal : 0,
                          "largest vertex move / bounding-box diagonal", summary});
    start = Clock::now();
    out.repaired = mesh::diagnose(out.mesh, diag);
    out.stages.push_back({"diagnose_repaired", true, secondsSince(start), -1, "", diagnosisLine(*out.repaired)});
  } else {
    out.stages.push_back({"repair", false, 0, -1, "", "not requested"});
  }

  const mesh::MeshDiagnostics& final_diag = out.repaired ? *out.repaired : out.diagnostics;
  start = Clock::now();
  if (!final_diag.closed) {
    out.mass_skipped_reason = "the mesh is not closed (" + std::to_string(final_diag.boundary_edges) + " boundary, " +
                              std::to_string(final_diag.nonmanifold_edges) + " non-manifold edges)";
  } else if (!final_diag.oriented) {
    out.mass_skipped_reason = "the mesh is not consistently oriented";
  } else {
    auto mass = mesh::massProperties(out.mesh, options.density);
    if (mass)
      out.mass = mass.value();
    else
      out.mass_skipped_reason = mass.status().message();
  }
  if (out.mass) {
    // Error measure: disagreement between the divergence volume summed about two different origins,
    // which is rounding only when the surface is closed.
    const double v2 = mesh::signedVolumeAbout(out.mesh, final_diag.bounds.max + final_diag.bounds.extent());
    out.stages.push_back(
        {"mass_properties", true, secondsSince(start), std::abs(v2 - out.mass->volume) / out.mass->volume,
         "relative volume change when summed about a far origin", "volume " + std::to_string(out.mass->volume)});
  } else {
    out.stages.push_back({"mass_properties", false, 0, -1, "", out.mass_skipped_reason});
  }
  return out;
}

std::string inspectionJson(const Inspection& in, int indent) {
  nlohmann::json j = diagnosticsJson(in.diagnostics);
  j["file"] = in.path;
  j["load"] = {{"reader", in.load.reader},
               {"format", in.load.format},
               {"faces_read", in.load.faces_read},
               {"polygons_triangulated", in.load.polygons_triangulated},
               {"non_surface_faces_skipped", in.load.non_surface_faces_skipped},
               {"exact_duplicates_merged", in.load.exact_duplicates_merged},
               {"parts", in.load.parts.size()},
               {"up", in.load.frame.upName()},
               {"up_from", in.load.frame.from},
               {"metres_per_unit", in.load.frame.metres_per_unit > 0 ? nlohmann::json(in.load.frame.metres_per_unit)
                                                                     : nlohmann::json(nullptr)},
               {"notes", in.load.notes}};
  {
    const mesh::SurfaceAttributes& a = in.attributes;
    nlohmann::json materials = nlohmann::json::array();
    for (const mesh::SurfaceMaterial& m : a.materials) {
      const mesh::TextureRef& t = m.base_colour_texture;
      std::error_code ec;
      nlohmann::json texture = nullptr;
      if (!t.empty())
        texture = {{"file", t.file.empty() ? nlohmann::json(nullptr) : nlohmann::json(t.file)},
                   {"embedded", t.file.empty()},
                   {"found", t.file.empty() || std::filesystem::is_regular_file(t.file, ec)},
                   {"uv_set", t.uv_set}};
      materials.push_back({{"name", m.name},
                           {"base_colour", m.base_colour},
                           {"metallic", m.metallic},
                           {"roughness", m.roughness},
                           {"base_colour_texture", texture},
                           {"normal_texture", !m.normal_texture.empty()},
                           {"metallic_roughness_texture", !m.metallic_roughness_texture.empty()},
                           {"occlusion_texture", !m.occlusion_texture.empty()}});
    }
    j["attributes"] = {{"uv_sets", a.uv.size()},
                       {"normals", !a.normal.empty()},
                       {"vertex_colours", !a.colour.empty()},
                       {"tangents", !a.tangent.empty()},
                       {"materials", materials}};
  }
  if (in.repair) {
    const mesh::RepairReport& r = *in.repair;
    j["repair"] = {{"vertices_welded", r.vertices_welded},
                   {"max_vertex_shift", r.max_vertex_shift},
                   {"weld_tolerance", r.weld_tolerance},
                   {"collapsed_triangles_dropped", r.collapsed_triangles_dropped},
                   {"degenerate_triangles_dropped", r.degenerate_triangles_dropped},
                   {"tjunction_splits", r.tjunction_splits},
                   {"duplicate_triangles_dropped", r.duplicate_triangles_dropped},
                   {"triangles_flipped", r.triangles_flipped},
                   {"patches", r.components},
                   {"patches_inverted", r.components_inverted},
                   {"patches_nested", r.components_nested},
                   {"orientation_conflicts", r.orientation_conflicts},
                   {"unreferenced_vertices_dropped", r.unreferenced_vertices_dropped},
                   {"actions", r.actions}};
    j["repaired"] = diagnosticsJson(*in.repaired);
  }
  if (in.mass) {
    const auto& m = *in.mass;
    nlohmann::json inertia = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) inertia.push_back({m.inertia(r, 0), m.inertia(r, 1), m.inertia(r, 2)});
    j["mass_properties"] = {{"volume", m.volume},
                            {"mass", m.mass},
                            {"centroid", {m.centroid.x(), m.centroid.y(), m.centroid.z()}},
                            {"inertia", inertia}};
  } else {
    j["mass_properties"] = nullptr;
    j["mass_properties_skipped"] = in.mass_skipped_reason;
  }
  nlohmann::json stages = nlohmann::json::array();
  for (const StageRecord& s : in.stages) {
    nlohmann::json e = {{"name", s.name}, {"ran", s.ran}, {"seconds", s.seconds}, {"summary", s.summary}};
    e["error"] = s.error >= 0 ? nlohmann::json(s.error) : nlohmann::json(nullptr);
    if (!s.error_kind.empty()) e["error_kind"] = s.error_kind;
    stages.push_back(e);
  }
  j["stages"] = stages;
  return j.dump(indent);
}

std::string inspectionText(const Inspection& in) {
  std::ostringstream s;
  auto block = [&s](const char* title, const mesh::MeshDiagnostics& d) {
    s << title << "\n";
    s << "  vertices              " << d.vertices
      << (d.unreferenced_vertices ? " (" + std::to_string(d.unreferenced_vertices) + " unreferenced)" : "") << "\n";
    s << "  triangles             " << d.triangles << "\n";
    s << "  components            " << d.components << "\n";
    s << "  closed                " << (d.closed ? "yes" : "no") << "\n";
    s << "  boundary edges        " << d.boundary_edges << "\n";
    s << "  non-manifold edges    " << d.nonmanifold_edges << "\n";
    s << "  non-manifold vertices " << d.nonmanifold_vertices << "\n";
    s << "  inconsistent edges    " << d.inconsistent_edges << "\n";
    s << "  degenerate triangles  " << d.degenerate_triangles << "\n";
    s << "  duplicate triangles   " << d.duplicate_triangles << "\n";
    s << "  duplicate vertices    " << d.duplicate_vertices << " (within " << d.weld_tolerance << ")\n";
    s << "  self-intersections    "
      << (d.self_intersection_checked ? std::to_string(d.self_intersecting_pairs) + " pairs" : "not checked") << "\n";
    s << "  signed volume         " << d.signed_volume << (d.closed ? "" : " (open mesh: indicative only)") << "\n";
    s << "  surface area          " << d.surface_area << "\n";
    if (d.bounds.empty())
      s << "  bounds                none (no vertices)\n";
    else
      s << "  bounds                [" << d.bounds.min.transpose() << "] .. [" << d.bounds.max.transpose() << "]\n";
  };
  s << in.path << "  (" << in.load.reader << ", " << in.load.faces_read << " faces";
  if (in.load.polygons_triangulated) s << ", " << in.load.polygons_triangulated << " polygons triangulated";
  if (in.load.non_surface_faces_skipped) s << ", " << in.load.non_surface_faces_skipped << " points/lines skipped";
  if (in.load.exact_duplicates_merged) s << ", " << in.load.exact_duplicates_merged << " coincident vertices merged";
  s << ")\n";
  for (const std::string& n : in.load.notes) s << "  note: " << n << "\n";
  block("as loaded", in.diagnostics);
  if (in.repair) {
    s << "repair\n";
    if (in.repair->actions.empty()) s << "  nothing to repair\n";
    for (const std::string& a : in.repair->actions) s << "  " << a << "\n";
    block("after repair", *in.repaired);
  }
  if (in.mass) {
    s << "mass properties (density " << in.mass->mass / in.mass->volume << ")\n";
    s << "  volume   " << in.mass->volume << "\n  mass     " << in.mass->mass << "\n  centroid "
      << in.mass->centroid.transpose() << "\n";
    s << "  inertia  [" << in.mass->inertia.row(0) << "; " << in.mass->inertia.row(1) << "; " << in.mass->inertia.row(2)
      << "]\n";
  } else {
    s << "mass properties: skipped, " << in.mass_skipped_reason << "\n";
  }
  s << "stages\n";
  for (const StageRecord& st : in.stages) {
    s << "  " << st.name << ": " << (st.ran ? "ran" : "skipped") << ", " << st.seconds << " s";
    if (st.error >= 0) s << ", error " << st.error << " (" << st.error_kind << ")";
    s << " - " << st.summary << "\n";
  }
  return s.str();
}

} // namespace cleave

#include <cleave/mesh/files.hpp>
#include <cleave/gltf.hpp>
#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/render.hpp>
#include <cleave/scene.hpp>
#include <cleave/shatter_job.hpp>
#include <cleave/sim/bonds.hpp>

#include "fragment_files.hpp"
#include "scene_common.hpp"
#include "staged_folder.hpp"

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace cleave {

namespace {

using nlohmann::json;
using namespace scene_detail;
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
json vec(const mesh::Vec3& v) { return {v.x(), v.y(), v.z()}; }
json number(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

// Budgets a scene must stay within, checked before anything runs.
constexpr double kMaxFrames = 1e5;     // output frames (duration × frame rate)
constexpr double kMaxRigidSteps = 2e6; // rigid steps at 240 Hz (about 2.3 hours of scene)
// Bodies (pieces and impactors) times rigid steps at 240 Hz, as the seeds asked for bound them. On 2
// cores the bunny's rigid phase over 3 s took 1.1 s for 500 seeds and 6.2 s for 2,000 (2.2 million),
// a rain of 800 balls 8.9 s (0.6 million): this bounds it at about a minute. 5,000 seeds over 5.5 s
// ask for 6.6 million.
constexpr double kMaxRigidBodySteps = 4e6;
constexpr double kMaxPieces = 1e5;
constexpr double kMaxPoints = 5e6;                // volumetric PD points
constexpr double kMaxSpeed = 1e5;                 // m/s
constexpr double kMaxSpin = 1e5;                  // rad/s
constexpr double kMaxGravity = 1e4;               // m/s²
constexpr double kMaxDistance = 1e6;              // m
constexpr double kMinSize = 1e-4, kMaxSize = 1e4; // m, the object's largest extent

// `out` becomes fragment f's mesh at `pose`: its centroid at pose.position, turned by pose.rotation
// since time 0.
void posed(const volume::ShatterFragment& f, const sim::Pose& pose, mesh::TriangleMesh& out) {
  out = f.fragment.mesh;
  for (mesh::Vec3& v : out.vertices) v = pose.rotation * (v - f.mass.centroid) + pose.position;
}

// Empty when `pieces` and `impactors` stepped as rigid bodies for `duration` seconds fit the budget;
// otherwise why not, in words.
std::string rigidBudget(const Scene& s, std::size_t pieces) {
  // Nothing to collide with (no ground, impactor, static object or second body): no rigid phase.
  if (!s.motion || (!s.ground && s.impactors.empty() && s.statics.empty() && s.breakables.empty())) return "";
  const std::size_t impactors = s.impactors.size();
  const double duration = s.duration;
  const double body_steps = double(pieces + impactors) * std::ceil(duration * 240);
  if (body_steps <= kMaxRigidBodySteps) return "";
  char text[240];
  std::snprintf(text, sizeof text,
                "%zu pieces and %zu impactors over %.4g s are up to %.3g million rigid body-steps, over the "
                "budget of %.3g million: ask for fewer pieces or impactors, or a shorter duration",
                pieces, impactors, duration, body_steps / 1e6, kMaxRigidBodySteps / 1e6);
  return text;
}

// A point is inside an object where the object's winding number about it exceeds this (1 inside, 0.5
// on its surface: an object resting on another touches it).
constexpr double kInsideWinding = 0.75;

// Whether `inner` starts inside `outer`: its box's centre or one of up to 64 of its vertices, evenly
// spaced in its list, where outer's winding number exceeds `winding`.
bool probedInside(const mesh::TriangleMesh& outer, const mesh::TriangleMesh& inner, double winding) {
  std::vector<mesh::Vec3> probes = {mesh::vertexBounds(inner).center()};
  const std::size_t every = std::max<std::size_t>(1, inner.vertices.size() / 64);
  for (std::size_t v = 0; v < inner.vertices.size(); v += every) probes.push_back(inner.vertices[v]);
  for (const mesh::Vec3& p : probes)
    if (mesh::windingNumber(outer, p) > winding) return true;
  return false;
}

// Whether the boxes of two meshes are apart (some axis separates them), m.
double boxGap(const mesh::TriangleMesh& a, const mesh::TriangleMesh& b) {
  const mesh::Aabb x = mesh::vertexBounds(a), y = mesh::vertexBounds(b);
  double gap = 0;
  for (int k = 0; k < 3; ++k) gap = std::max({gap, x.min[k] - y.max[k], y.min[k] - x.max[k]});
  return gap;
}

// Appends `from`'s vertices and triangles (with their source ids) to `into`.
void appendMesh(mesh::TriangleMesh& into, const mesh::TriangleMesh& from) {
  const auto base = std::uint32_t(into.vertices.size());
  into.vertices.insert(into.vertices.end(), from.vertices.begin(), from.vertices.end());
  for (mesh::Triangle tri : from.triangles) {
    for (std::uint32_t& v : tri) v += base;
    into.triangles.push_back(tri);
  }
  into.source.insert(into.source.end(), from.source.begin(), from.source.end());
}

// The report of several shatters as one: counts and times summed, the worst errors the worst.
void addReport(volume::ShatterReport& into, const volume::ShatterReport& r) {
  for (auto [a, b] : {std::pair{&into.seeds, &r.seeds},
                      {&into.cells, &r.cells},
                      {&into.cells_with_material, &r.cells_with_material},
                      {&into.empty_cells, &r.empty_cells},
                      {&into.lost_cells, &r.lost_cells},
                      {&into.fallbacks, &r.fallbacks},
                      {&into.duplicate_seeds, &r.duplicate_seeds},
                      {&into.clipped_triangles, &r.clipped_triangles},
                      {&into.cap_triangles, &r.cap_triangles},
                      {&into.drift_extractions, &r.drift_extractions},
                      {&into.mixed_cells, &r.mixed_cells},
                      {&into.mixed_filled, &r.mixed_filled},
                      {&into.mixed_own_grids, &r.mixed_own_grids},
                      {&into.cells_split, &r.cells_split},
                      {&into.split_solids, &r.split_solids},
                      {&into.slivers_found, &r.slivers_found},
                      {&into.slivers_left, &r.slivers_left},
                      {&into.sliver_flips, &r.sliver_flips},
                      {&into.sliver_collapses, &r.sliver_collapses},
                      {&into.mesher_triangles, &r.mesher_triangles},
                      {&into.extracted_triangles, &r.extracted_triangles}})
    *a += *b;
  for (auto [a, b] : {std::pair{&into.seconds_voronoi, &r.seconds_voronoi},
                      {&into.seconds_bsp, &r.seconds_bsp},
                      {&into.seconds_clip, &r.seconds_clip},
                      {&into.seconds_validate, &r.seconds_validate},
                      {&into.volume_sum, &r.volume_sum},
                      {&into.level_set_volume, &r.level_set_volume}})
    *a += *b;
  into.voronoi_volume_error = std::max(into.voronoi_volume_error, r.voronoi_volume_error);
  into.worst_validation = std::max(into.worst_validation, r.worst_validation);
  into.worst_relative_validation = std::max(into.worst_relative_validation, r.worst_relative_validation);
  into.notes.insert(into.notes.end(), r.notes.begin(), r.notes.end());
}

} // namespace

std::string defaultSceneJson() {
  return R"({
  "description": "The default scene: CGAL's bunny, 30 cm tall, glass, dropped from 10 m onto the ground",
  "object": {"mesh": "cgal:bunny00.off", "size": 0.3, "rotation": [90, 0, 0]},
  "material": {"preset": "glass"},
  "ground": {"height": 0, "friction": 0.6, "restitution": 0.15},
  "drop_height": 10,
  "seeding": {"count": 26, "seed": 1},
  "pd": {"mode": "fragment"},
  "duration": 3,
  "frame_rate": 60,
  "outputs": {"fragments": "obj", "gltf": true, "frames": true, "frame_width": 640, "frame_every": 1, "mp4": true}
})";
}

namespace {

// The keys the object and a static object share (what it is and where it goes), read into `out`
// (Scene or SceneStatic); relative paths are anchored at the scene file `name`.
template <class T>
void parseShape(Reader& r, const json& jo, const std::string& op, const std::filesystem::path& name, T& out) {
  if (jo.contains("mesh") == jo.contains("primitive")) return r.fail(op, "needs exactly one of mesh and primitive");
  if (jo.contains("mesh")) {
    const std::string spec = r.text(jo, op, "mesh", {});
    if (r.failed()) return;
    auto where = meshPath(spec, name);
    if (!where) r.fail(op + "/mesh", where.status().message());
    if (where) out.mesh = where.value();
    std::error_code ec;
    if (where && !std::filesystem::is_regular_file(out.mesh, ec)) {
      std::error_code exists_ec;
      if (ec && ec != std::errc::no_such_file_or_directory) // a loop of links, no permission
        r.fail(op + "/mesh", "cannot reach " + out.mesh.string() + ": " + ec.message());
      else if (std::filesystem::exists(out.mesh, exists_ec))
        r.fail(op + "/mesh", "not a regular file (a folder, device, FIFO or socket): " + out.mesh.string());
      else
        r.fail(op + "/mesh", "no such file: " + out.mesh.string());
    }
    out.size = jo.contains("size") ? r.positive(jo, op, "size") : 0.0;
    out.scale = r.positive(jo, op, "scale", 1.0);
    out.up = r.text(jo, op, "up", {"+x", "-x", "+y", "-y", "+z", "-z"}, std::string());
  } else {
    out.primitive = r.text(jo, op, "primitive", {"box", "sphere", "cylinder"});
    if (out.primitive == "box") {
      out.box_size = r.vec(jo, op, "dimensions", mesh::Vec3::Constant(0.2));
    } else {
      out.radius = r.positive(jo, op, "radius", 0.1);
      if (out.primitive == "cylinder") out.height = r.positive(jo, op, "height", 0.2);
    }
  }
  out.rotation_degrees = r.vec(jo, op, "rotation", mesh::Vec3::Zero());
  out.position = r.vec(jo, op, "position", mesh::Vec3::Zero());
}

} // namespace

Result<Scene> parseScene(const std::string& text, const std::filesystem::path& name) {
  const std::string file = name.string();
  auto parsed = parseJson(text, file);
  if (!parsed) return parsed.status();
  const json j = std::move(parsed).value();
  Reader r(file);
  auto bad = [&]() -> Status { return {ErrorCode::InvalidArgument, r.error()}; };
  r.allow(j, "",
          {"description", "object", "objects", "material", "ground", "impactors", "drop_height", "velocity", "gravity",
           "seeding", "pd", "duration", "frame_rate", "outputs"});
  if (r.failed()) return bad();
  Scene s;
  s.file = name;
  if (j.contains("description")) {
    if (!j["description"].is_string())
      r.fail("/description", "must be a string");
    else
      s.description = j["description"].get<std::string>();
  }
  // Objects: `object`, or the one entry of `objects` that is not static; the rest are static.
  if (!j.contains("object") && !j.contains("objects")) r.fail("/object", "missing");
  if (r.failed()) return bad();
  const json* breakable = nullptr;
  std::string op = "/object"; // where the object was given
  if (j.contains("object")) breakable = &j["object"];
  if (j.contains("objects")) {
    const json& jl = j["objects"];
    if (!jl.is_array()) r.fail("/objects", "must be a list");
    for (std::size_t k = 0; !r.failed() && k < jl.size(); ++k) {
      const std::string p = "/objects/" + std::to_string(k);
      if (!jl[k].is_object()) {
        r.fail(p, "must be an object");
        break;
      }
      if (!r.flag(jl[k], p, "static", false)) {
        if (!breakable) {
          breakable = &jl[k];
          op = p;
          continue;
        }
        // A further object that breaks: the scene is a world of bodies.
        SceneBreakable b;
        b.json_path = p;
        r.allow(jl[k], p,
                {"mesh", "primitive", "dimensions", "radius", "height", "size", "scale", "rotation", "position", "up",
                 "static", "shell", "velocity", "angular_velocity"});
        if (r.failed()) break;
        parseShape(r, jl[k], p, name, b);
        if (jl[k].contains("shell")) b.shell = r.positive(jl[k], p, "shell");
        b.velocity = r.vec(jl[k], p, "velocity", mesh::Vec3::Zero());
        b.angular_velocity = r.vec(jl[k], p, "angular_velocity", mesh::Vec3::Zero());
        s.breakables.push_back(std::move(b));
        continue;
      }
      SceneStatic st;
      st.json_path = p;
      r.allow(jl[k], p,
              {"mesh", "primitive", "dimensions", "radius", "height", "size", "scale", "rotation", "position", "up",
               "static", "friction", "restitution", "color"});
      if (r.failed()) break;
      parseShape(r, jl[k], p, name, st);
      st.friction = r.number(jl[k], p, "friction", st.friction);
      st.restitution = r.number(jl[k], p, "restitution", st.restitution);
      if (jl[k].contains("color")) {
        const mesh::Vec3 c = r.vec(jl[k], p, "color", mesh::Vec3::Zero());
        st.colour = {float(c.x()), float(c.y()), float(c.z())};
      }
      s.statics.push_back(std::move(st));
    }
    if (!r.failed() && !breakable) r.fail("/objects", "every entry is static: there is no object to break");
  }
  if (r.failed()) return bad();
  s.object_path = op;
  const json& jo = *breakable;
  r.allow(jo, op,
          {"mesh", "primitive", "dimensions", "radius", "height", "size", "scale", "rotation", "position", "shell",
           "up", "interior_color", "interior_texture", "velocity", "angular_velocity",
           op == "/object" ? "" : "static"});
  if (r.failed()) return bad();
  parseShape(r, jo, op, name, s);
  // Its motion here, or (the older form) the scene's `velocity`; not both.
  if (jo.contains("velocity") && j.contains("velocity"))
    r.fail(op + "/velocity", "given here and as /velocity: give it once");
  const json& motion = jo.contains("velocity") ? jo : j;
  s.velocity = r.vec(motion, jo.contains("velocity") ? op : "", "velocity", mesh::Vec3::Zero());
  s.angular_velocity = r.vec(jo, op, "angular_velocity", mesh::Vec3::Zero());
  if (jo.contains("shell")) s.shell = r.positive(jo, op, "shell");
  if (jo.contains("interior_color")) {
    const mesh::Vec3 c = r.vec(jo, op, "interior_color", mesh::Vec3::Zero());
    s.interior_colour = {float(c.x()), float(c.y()), float(c.z())};
  }
  if (jo.contains("interior_texture")) {
    auto where = meshPath(r.text(jo, op, "interior_texture", {}), name);
    if (!where) r.fail(op + "/interior_texture", where.status().message());
    if (where) s.interior_texture = where.value();
    std::error_code ec;
    if (!r.failed() && !std::filesystem::is_regular_file(s.interior_texture, ec))
      r.fail(op + "/interior_texture", "no such file: " + s.interior_texture.string());
  }
  if (r.failed()) return bad();

  // Material: a preset, with any of its values overridden.
  const json jm = j.contains("material") ? j["material"] : json::object();
  r.allow(jm, "/material",
          {"preset", "density", "bulk_modulus", "fracture_energy", "horizon_factor", "spread", "alpha", "friction"});
  if (r.failed()) return bad();
  {
    auto m = sim::materialPreset(r.text(jm, "/material", "preset", {}, std::string("glass")));
    if (r.failed()) return bad();
    if (!m) r.fail("/material/preset", m.status().message()); // the name as given, escaped to one line
    if (r.failed()) return bad();
    s.material = m.value();
    s.material.density = r.positive(jm, "/material", "density", s.material.density);
    s.material.bulk_modulus = r.positive(jm, "/material", "bulk_modulus", s.material.bulk_modulus);
    s.material.fracture_energy = r.positive(jm, "/material", "fracture_energy", s.material.fracture_energy);
    s.material.horizon_factor = r.positive(jm, "/material", "horizon_factor", s.material.horizon_factor);
    s.material.stretch_spread = r.number(jm, "/material", "spread", s.material.stretch_spread);
    s.material.compression_alpha = r.number(jm, "/material", "alpha", s.material.compression_alpha);
    s.material.fragment_friction = r.number(jm, "/material", "friction", s.material.fragment_friction);
    if (r.failed()) return bad();
  }
  // Ground and impactors.
  if (j.contains("ground") && !j["ground"].is_null()) {
    const json& jg = j["ground"];
    r.allow(jg, "/ground", {"height", "friction", "restitution"});
    sim::EventGround g;
    g.height = r.number(jg, "/ground", "height", 0.0);
    g.friction = r.number(jg, "/ground", "friction", 0.5);
    g.restitution = r.number(jg, "/ground", "restitution", 0.2);
    s.ground = g;
  }
  if (j.contains("impactors")) {
    const json& ji = j["impactors"];
    if (!ji.is_array()) r.fail("/impactors", "must be a list");
    for (std::size_t k = 0; !r.failed() && k < ji.size(); ++k) {
      const std::string p = "/impactors/" + std::to_string(k);
      r.allow(ji[k], p,
              {"radius", "mass", "position", "velocity", "restitution", "mesh", "primitive", "dimensions", "height",
               "size", "scale", "rotation", "up"});
      if (r.failed()) break;
      sim::EventImpactor b;
      SceneStatic shape; // a ball's stays empty
      shape.json_path = p;
      const bool thrown = ji[k].contains("mesh") || ji[k].contains("primitive");
      if (thrown) {
        parseShape(r, ji[k], p, name, shape);
        b.position = shape.position;
      } else {
        b.radius = r.positive(ji[k], p, "radius");
      }
      s.impactor_shapes.resize(k);
      s.impactor_shapes.push_back(std::move(shape));
      b.mass = r.positive(ji[k], p, "mass");
      if (!thrown) b.position = r.vec(ji[k], p, "position");
      b.velocity = r.vec(ji[k], p, "velocity", mesh::Vec3::Zero());
      b.restitution = r.number(ji[k], p, "restitution", b.restitution);
      s.impactors.push_back(b);
    }
  }
  if (j.contains("drop_height")) {
    s.drop_height = r.number(j, "", "drop_height");
  }
  s.gravity = r.vec(j, "", "gravity", s.gravity);
  if (r.failed()) return bad();

  // Seeding and PD.
  const json js = j.contains("seeding") ? j["seeding"] : json::object();
  r.allow(js, "/seeding", {"count", "seed", "sigma", "uniform", "max"});
  if (js.contains("count"))
    s.pieces =
        std::size_t(r.whole(js, "/seeding", "count", 1, kMaxPieces, {}, "must be a whole number from 1 to 100000"));
  s.seed = std::uint64_t(r.whole(js, "/seeding", "seed", 0, 9.007e15, 1.0, "must be a whole number >= 0"));
  s.sigma_relative = r.positive(js, "/seeding", "sigma", 0.25);
  s.uniform = r.flag(js, "/seeding", "uniform", false);
  s.max_pieces =
      std::size_t(r.whole(js, "/seeding", "max", 1, kMaxPieces, 10000.0, "must be a whole number from 1 to 100000"));
  const json jp = j.contains("pd") ? j["pd"] : json::object();
  r.allow(jp, "/pd", {"mode", "spacing", "points", "refracture_speed", "strike_speed"});
  const std::string mode = r.text(jp, "/pd", "mode", {"fragment", "volumetric", "none"}, std::string("fragment"));
  s.mode = mode == "volumetric" ? sim::PdMode::Volumetric : sim::PdMode::PerFragment;
  s.pd = mode != "none";
  s.spacing = jp.contains("spacing") ? r.positive(jp, "/pd", "spacing") : 0.0;
  s.refracture_speed = r.number(jp, "/pd", "refracture_speed", 0.0);
  s.strike_speed = r.number(jp, "/pd", "strike_speed", s.strike_speed);
  s.points =
      std::size_t(r.whole(jp, "/pd", "points", 100, kMaxPoints, 20000.0, "must be a whole number from 100 to 5000000"));
  if (r.failed()) return bad();

  // Time (its budgets: validate).
  s.duration = r.positive(j, "", "duration", 3.0);
  s.frame_rate = r.positive(j, "", "frame_rate", 60.0);
  if (r.failed()) return bad();

  // Outputs.
  const json ju = j.contains("outputs") ? j["outputs"] : json::object();
  r.allow(ju, "/outputs",
          {"fragments", "gltf", "frames", "frame_width", "frame_every", "motion", "camera", "obj_sequence", "mp4",
           "shadows", "normal_map", "supersample"});
  if (ju.contains("fragments")) {
    const json& f = ju["fragments"];
    if (f.is_boolean() && !f.get<bool>())
      s.fragment_format.reset();
    else {
      const std::string fmt = r.text(ju, "/outputs", "fragments", {"obj", "ply", "stl", "glb"});
      s.fragment_format = fmt == "ply"   ? mesh::MeshFormat::Ply
                          : fmt == "stl" ? mesh::MeshFormat::Stl
                          : fmt == "glb" ? mesh::MeshFormat::Glb
                                         : mesh::MeshFormat::Obj;
    }
  }
  s.gltf = r.flag(ju, "/outputs", "gltf", true);
  s.frames = r.flag(ju, "/outputs", "frames", false);
  s.motion = r.flag(ju, "/outputs", "motion", true);
  s.frame_width =
      int(r.whole(ju, "/outputs", "frame_width", 16, 8192, 640.0, "must be a whole number from 16 to 8192"));
  s.frame_every = int(r.whole(ju, "/outputs", "frame_every", 1, 1e5, 1.0, "must be a whole number >= 1"));
  s.obj_sequence = r.flag(ju, "/outputs", "obj_sequence", false);
  s.mp4 = r.flag(ju, "/outputs", "mp4", false);
  s.shadows = r.flag(ju, "/outputs", "shadows", true);
  s.normal_map = r.flag(ju, "/outputs", "normal_map", true);
  s.supersample = int(r.whole(ju, "/outputs", "supersample", 1, 4, 1.0, "must be a whole number from 1 to 4"));
  if (ju.contains("camera")) {
    const json& jc = ju["camera"];
    r.allow(jc, "/outputs/camera", {"eye", "target", "fov"});
    Scene::View v;
    v.eye = r.vec(jc, "/outputs/camera", "eye");
    v.target = r.vec(jc, "/outputs/camera", "target");
    v.fov_degrees = r.number(jc, "/outputs/camera", "fov", 35.0);
    s.camera = v;
  }
  if (r.failed()) return bad();
  // Every value's range and the budgets, as for a scene made in code.
  if (Status valid = validate(s); !valid) return valid;
  return s;
}

namespace {

// Whether impactor k is a thrown mesh or primitive (Scene::impactor_shapes), not a ball.
bool thrownImpactor(const Scene& s, std::size_t k) {
  return k < s.impactor_shapes.size() && !(s.impactor_shapes[k].mesh.empty() && s.impactor_shapes[k].primitive.empty());
}

// Whether the scene is a world of bodies (sim::EventOptions::bodies): further objects that break, or
// an object that spins from the start (the flight in closed form does not turn).
bool isWorld(const Scene& s) { return !s.breakables.empty() || s.angular_velocity.squaredNorm() > 0; }

// The ranges of what parseShape reads, for the object or a static object at `op`.
template <class T> void validateShape(Reader& r, const T& s, const std::string& op) {
  auto finite = [](const mesh::Vec3& v) { return v.allFinite(); };
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  if (s.mesh.empty() == s.primitive.empty()) r.fail(op, "needs exactly one of mesh and primitive");
  if (!s.primitive.empty()) {
    if (s.primitive != "box" && s.primitive != "sphere" && s.primitive != "cylinder")
      r.fail(op + "/primitive", "must be one of box, sphere, cylinder");
    if (s.primitive == "box" && !(finite(s.box_size) && s.box_size.minCoeff() > 0))
      r.fail(op + "/dimensions", "must be positive");
    if (s.primitive != "box" && !positive(s.radius)) r.fail(op + "/radius", "must be positive");
    if (s.primitive == "cylinder" && !positive(s.height)) r.fail(op + "/height", "must be positive");
  } else {
    if (!(s.size == 0 || positive(s.size))) r.fail(op + "/size", "must be positive");
    if (!positive(s.scale)) r.fail(op + "/scale", "must be positive");
    if (!s.up.empty() && s.up != "+x" && s.up != "-x" && s.up != "+y" && s.up != "-y" && s.up != "+z" && s.up != "-z")
      r.fail(op + "/up", "must be one of +x, -x, +y, -y, +z, -z");
  }
  if (!finite(s.rotation_degrees)) r.fail(op + "/rotation", "must be finite");
  if (!finite(s.position))
    r.fail(op + "/position", "must be finite");
  else if (s.position.norm() > kMaxDistance)
    r.fail(op + "/position", "farther than 1000 km");
}

} // namespace

Status validate(const Scene& s) {
  const std::string file = s.file.empty() ? std::string("scene") : s.file.string();
  Reader r(file);
  auto finite = [](const mesh::Vec3& v) { return v.allFinite(); };
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  // A vector no longer than `most`, or the problem.
  auto within = [&](const std::string& path, const mesh::Vec3& v, double most, const char* beyond) {
    if (!finite(v))
      r.fail(path, "must be finite");
    else if (v.norm() > most)
      r.fail(path, beyond);
  };
  // The object and the static objects.
  validateShape(r, s, s.object_path);
  const std::string& op = s.object_path;
  if (!(s.shell == 0 || positive(s.shell))) r.fail(op + "/shell", "must be positive");
  for (float c : s.interior_colour)
    if (!(c >= 0 && c <= 1)) r.fail(op + "/interior_color", "each of R, G, B must be in [0, 1]");
  for (std::size_t k = 0; k < s.statics.size(); ++k) {
    const SceneStatic& st = s.statics[k];
    const std::string p = st.json_path.empty() ? "/objects/" + std::to_string(k) : st.json_path;
    validateShape(r, st, p);
    if (!(st.friction >= 0 && st.friction <= 10)) r.fail(p + "/friction", "must be in [0, 10]");
    if (!(st.restitution >= 0 && st.restitution <= 1)) r.fail(p + "/restitution", "must be in [0, 1]");
    for (float c : st.colour)
      if (!(c >= 0 && c <= 1)) r.fail(p + "/color", "each of R, G, B must be in [0, 1]");
  }
  if (r.failed()) return {ErrorCode::InvalidArgument, r.error()};
  if (auto v = sim::validate(s.material); !v) r.fail("/material", v.message());
  // Ground, impactors, motion.
  if (s.ground) {
    if (!(s.ground->friction >= 0 && s.ground->friction <= 10)) r.fail("/ground/friction", "must be in [0, 10]");
    if (!(s.ground->restitution >= 0 && s.ground->restitution <= 1)) r.fail("/ground/restitution", "must be in [0, 1]");
    if (!std::isfinite(s.ground->height))
      r.fail("/ground/height", "must be finite");
    else if (std::abs(s.ground->height) > kMaxDistance)
      r.fail("/ground/height", "farther than 1000 km");
  }
  for (std::size_t k = 0; k < s.impactors.size(); ++k) {
    const std::string p = "/impactors/" + std::to_string(k);
    const sim::EventImpactor& b = s.impactors[k];
    const bool thrown = thrownImpactor(s, k);
    if (thrown) validateShape(r, s.impactor_shapes[k], p);
    if (!thrown && !positive(b.radius)) r.fail(p + "/radius", "must be positive");
    if (!positive(b.mass)) r.fail(p + "/mass", "must be positive");
    if (!(b.restitution >= 0 && b.restitution <= 1)) r.fail(p + "/restitution", "must be in [0, 1]");
    within(p + "/velocity", b.velocity, kMaxSpeed, "faster than 100 km/s");
    within(p + "/position", b.position, kMaxDistance, "farther than 1000 km");
  }
  if (s.drop_height) {
    if (!(*s.drop_height >= 0)) r.fail("/drop_height", "must be zero or more");
    if (!s.ground) r.fail("/drop_height", "needs a ground");
    if (!(*s.drop_height <= kMaxDistance)) r.fail("/drop_height", "higher than 1000 km");
  }
  within(s.object_path == "/object" ? "/velocity" : s.object_path + "/velocity", s.velocity, kMaxSpeed,
         "faster than 100 km/s");
  within(s.object_path + "/angular_velocity", s.angular_velocity, kMaxSpin, "faster than 100,000 rad/s");
  // A world of bodies: further objects that break, or an object that spins from the start.
  for (const SceneBreakable& b : s.breakables) {
    validateShape(r, b, b.json_path);
    if (!(b.shell == 0 || positive(b.shell))) r.fail(b.json_path + "/shell", "must be positive");
    within(b.json_path + "/velocity", b.velocity, kMaxSpeed, "faster than 100 km/s");
    within(b.json_path + "/angular_velocity", b.angular_velocity, kMaxSpin, "faster than 100,000 rad/s");
  }
  if (!(positive(s.strike_speed) && s.strike_speed <= kMaxSpeed)) r.fail("/pd/strike_speed", "must be positive (m/s)");
  if (isWorld(s)) {
    const std::string what = s.breakables.empty() ? s.object_path + "/angular_velocity: an object that spins"
                                                  : s.breakables.front().json_path + ": several objects that break";
    if (s.pd && s.mode == sim::PdMode::Volumetric)
      r.fail("/pd/mode", "volumetric, but " + what + " need one point per fragment (mode fragment)");
    for (std::size_t k = 0; k < s.impactors.size(); ++k)
      if (thrownImpactor(s, k))
        r.fail("/impactors/" + std::to_string(k),
               "a thrown mesh, but " + what + " (a world of bodies) meet balls only for now");
  }
  within("/gravity", s.gravity, kMaxGravity, "stronger than 10,000 m/s^2");
  // Seeding and PD.
  if (!(double(s.pieces) <= kMaxPieces)) r.fail("/seeding/count", "must be a whole number from 1 to 100000");
  if (!(s.max_pieces >= 1 && double(s.max_pieces) <= kMaxPieces))
    r.fail("/seeding/max", "must be a whole number from 1 to 100000");
  if (!positive(s.sigma_relative)) r.fail("/seeding/sigma", "must be positive");
  if (!(s.spacing == 0 || positive(s.spacing))) r.fail("/pd/spacing", "must be positive");
  if (!(s.refracture_speed >= 0 && s.refracture_speed <= kMaxSpeed))
    r.fail("/pd/refracture_speed", "must be zero or more");
  if (s.refracture_speed > 0 && s.mode == sim::PdMode::Volumetric)
    r.fail("/pd/refracture_speed", "needs one point per fragment (mode fragment)");
  // The point count matters only where it sets the volumetric lattice.
  if (s.pd && s.mode == sim::PdMode::Volumetric && s.spacing == 0 &&
      !(s.points >= 100 && double(s.points) <= kMaxPoints))
    r.fail("/pd/points", "must be a whole number from 100 to 5000000");
  // Time, with its budgets.
  if (!positive(s.duration)) r.fail("/duration", "must be positive");
  if (!positive(s.frame_rate)) r.fail("/frame_rate", "must be positive");
  if (!r.failed() && s.frame_rate > 1000) r.fail("/frame_rate", "must be at most 1000");
  if (!r.failed() && s.duration * s.frame_rate > kMaxFrames)
    r.fail("/duration",
           "needs " + std::to_string(std::llround(s.duration * s.frame_rate)) + " frames, over the budget of 100000");
  if (!r.failed() && s.duration * 240 > kMaxRigidSteps)
    r.fail("/duration",
           "needs " + std::to_string(std::llround(s.duration * 240)) + " rigid steps, over the budget of 2000000");
  // Outputs.
  if (!(s.frame_width >= 16 && s.frame_width <= 8192))
    r.fail("/outputs/frame_width", "must be a whole number from 16 to 8192");
  if (!(s.frame_every >= 1)) r.fail("/outputs/frame_every", "must be a whole number >= 1");
  if (!(s.supersample >= 1 && s.supersample <= 4)) r.fail("/outputs/supersample", "must be a whole number from 1 to 4");
  if (s.mp4 && !s.frames) r.fail("/outputs/mp4", "needs frames: true");
  if (s.camera) {
    const Scene::View& v = *s.camera;
    if (!(v.fov_degrees >= 5 && v.fov_degrees <= 150)) r.fail("/outputs/camera/fov", "must be from 5 to 150 degrees");
    if (!(finite(v.eye) && finite(v.target))) r.fail("/outputs/camera", "the eye and the target must be finite");
    if (!r.failed() && !((v.eye - v.target).norm() > 0))
      r.fail("/outputs/camera", "the eye and the target are the same point");
    if (!r.failed() && (v.target - v.eye).normalized().cross(mesh::Vec3::UnitZ()).norm() < 1e-6)
      r.fail("/outputs/camera", "looks straight up or down: the view has no up direction");
  }
  if (!s.motion && (s.gltf || s.frames || s.obj_sequence))
    r.fail("/outputs/motion", "false, but gltf, frames or obj_sequence need the motion");
  // The rigid phase's budget, for the pieces asked for, of every object that breaks (a count from the
  // impact speed is checked once the shatter has made it).
  if (const std::string why = rigidBudget(s, s.pieces * (1 + s.breakables.size())); !why.empty())
    r.fail(s.pieces > 0 ? "/seeding/count" : "/impactors", why);
  if (r.failed()) return {ErrorCode::InvalidArgument, r.error()};
  return Status::ok();
}

Result<Scene> loadScene(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {ErrorCode::NotFound, path.string() + ": cannot open the scene"};
  std::stringstream text;
  text << in.rdbuf();
  return parseScene(text.str(), path);
}

namespace {

// Scales, turns and moves a shape's mesh into the scene, in metres (`drop_height` above the ground at
// `ground_height`, when given); `placed` is that map (the attributes follow it).
Result<mesh::TriangleMesh> placeObject(const SceneShape& s, mesh::TriangleMesh m, double metres_per_unit,
                                       std::vector<std::string>& notes, Eigen::Affine3d& placed,
                                       std::optional<double> drop_height = {}, double ground_height = 0) {
  mesh::Placement p;
  // Primitives are made in metres already; a file that names its unit (FBX, glTF, Collada) is turned
  // into metres before `scale` applies.
  const double unit = metres_per_unit > 0 ? metres_per_unit : 1.0;
  if (!s.mesh.empty()) {
    p.size = s.size;
    p.scale = s.scale * unit;
    if (!(s.size > 0) && unit != 1.0) notes.push_back("the file's unit is " + std::to_string(unit) + " m");
  }
  p.rotation_degrees = s.rotation_degrees;
  p.position = s.position;
  if (drop_height) {
    p.drop_height = drop_height;
    p.ground_height = ground_height;
  }
  auto done = mesh::place(std::move(m), p);
  if (!done) return done.status();
  for (std::string& n : done->notes) notes.push_back(std::move(n));
  placed = done->transform;
  return std::move(done->mesh);
}

// The primitive that `s` names, in metres: a box, an icosphere or a cylinder.
mesh::TriangleMesh makePrimitive(const SceneShape& s) {
  if (s.primitive == "box") return mesh::makeBox(s.box_size);
  if (s.primitive == "sphere") return mesh::makeIcosphere(s.radius, 4);
  return mesh::makeCylinder(s.radius, s.height, 64);
}

// A shape loaded (or made) and placed in the scene, in metres, with its surface attributes placed
// the same way (empty for a primitive).
struct PlacedShape {
  mesh::TriangleMesh mesh;
  std::shared_ptr<mesh::SurfaceAttributes> attributes = std::make_shared<mesh::SurfaceAttributes>();
  std::vector<std::string> notes;    // what loading and placing chose (the file's axes, its unit)
  std::vector<std::string> warnings; // what the reader found, each naming the file
};
// A placement's failure is prefixed with `placing` ("FILE: " for the object; the reader's own
// failures name the mesh file).
// `cache` (optional) keeps every file read, so that a scene of many copies of one model (a shelf of
// glasses) reads it once; the reader's notes are told the first time only.
using MeshCache = std::map<std::filesystem::path, mesh::LoadedMesh>;
Result<PlacedShape> loadShape(const SceneShape& st, const std::string& placing = {},
                              std::optional<double> drop_height = {}, double ground_height = 0,
                              MeshCache* cache = nullptr) {
  PlacedShape out;
  mesh::TriangleMesh raw;
  double metres_per_unit = 0;
  if (!st.mesh.empty()) {
    Result<mesh::LoadedMesh> loaded = Status(ErrorCode::NotFound, st.mesh.string());
    const auto known = cache ? cache->find(st.mesh) : MeshCache::iterator();
    if (cache && known != cache->end()) {
      loaded = known->second;
    } else {
      loaded = mesh::loadMesh(st.mesh);
      if (!loaded) return loaded.status();
      for (const std::string& n : loaded->report.notes) out.warnings.push_back(st.mesh.string() + ": " + n);
      if (cache) cache->emplace(st.mesh, loaded.value());
    }
    const mesh::FileFrame own = loaded->report.frame;
    if (!st.up.empty()) {
      // The scene knows better than the file: undo the loader's turn, then turn from the given axis.
      auto given = mesh::parseUp(st.up);
      if (!given) return given.status();
      mesh::reorient(loaded.value(), given.value());
      out.notes.push_back("up axis " + st.up + " (the scene's; the file's " + own.upName() + ", from " + own.from +
                          ", overridden)");
    } else if (own.from != "none") {
      out.notes.push_back("up axis " + own.upName() + " (" + own.from + ")");
    }
    raw = std::move(loaded->mesh);
    *out.attributes = std::move(loaded->attributes);
    out.notes.push_back(mesh::describe(*out.attributes));
    metres_per_unit = loaded->report.frame.metres_per_unit;
  } else {
    raw = makePrimitive(st);
  }
  Eigen::Affine3d placement = Eigen::Affine3d::Identity();
  auto placed = placeObject(st, std::move(raw), metres_per_unit, out.notes, placement, drop_height, ground_height);
  if (!placed) return Status(placed.status().code(), placing + placed.status().message());
  out.attributes->transform(placement);
  out.mesh = std::move(placed).value();
  return out;
}

// A static object loaded (or made) and placed in the scene, in metres; `notes` gets what loading found.
Result<mesh::TriangleMesh> loadStatic(const SceneStatic& st, std::vector<std::string>& notes) {
  auto made = loadShape(st);
  if (!made) return made.status();
  for (std::string& n : made->warnings) notes.push_back(std::move(n));
  return std::move(made->mesh);
}

// The default camera's direction, from what it looks at towards the eye: in front, to the right and
// a little above.
const mesh::Vec3 kCameraDirection = mesh::Vec3(0.55, -0.75, 0.38).normalized();
// The box of the pieces fills at most 1 / kCameraMargin of the picture's width and height.
constexpr double kCameraMargin = 1.2;
// The pieces the camera keeps in view: those holding at least this share of the object's mass (and
// the largest). A crumb thrown far, or the ball flying on after it struck, would otherwise pull the
// camera back until the object is a few pixels (a bunny struck at 10 m/s shrank to a twentieth).
constexpr double kCameraPieceShare = 0.02;
// The default camera of every frame: it follows the event, the fall included. At frame k it looks at
// the centre of the box the framed pieces fill (each centroid padded by that piece's reach from it)
// from kCameraDirection, far enough that the box's corners fit the picture with kCameraMargin to
// spare, at least `nearest` away, and never nearer than it stood the frame before (it backs away as
// the pieces scatter and does not zoom back in). The poses are continuous in time, and so is the
// camera.
std::vector<Camera> followingCameras(const sim::EventResult& ev, const std::vector<double>& reach,
                                     const std::vector<std::uint8_t>& framed, double fov_degrees, double aspect,
                                     double nearest) {
  const std::size_t nf = ev.frames.size();
  std::vector<mesh::Aabb> boxes(nf);
  for (std::size_t k = 0; k < nf; ++k)
    for (std::size_t f = 0; f < ev.frames[k].size() && f < reach.size(); ++f) {
      if (!framed[f]) continue;
      boxes[k].extend(ev.frames[k][f].position - mesh::Vec3::Constant(reach[f]));
      boxes[k].extend(ev.frames[k][f].position + mesh::Vec3::Constant(reach[f]));
    }
  const mesh::Vec3 forward = -kCameraDirection;
  const mesh::Vec3 right = forward.cross(mesh::Vec3::UnitZ()).normalized(), up = right.cross(forward);
  const double tv = std::tan(0.5 * fov_degrees * M_PI / 180.0) / kCameraMargin, th = tv * aspect;
  std::vector<Camera> out(nf);
  double distance = nearest;
  for (std::size_t k = 0; k < nf; ++k) {
    const mesh::Vec3 target = boxes[k].center();
    // A corner at q from the target is in view from distance d when |q·right| <= (d + q·forward) th
    // and |q·up| <= (d + q·forward) tv.
    for (int c = 0; c < 8; ++c) {
      const mesh::Aabb& b = boxes[k];
      const mesh::Vec3 corner((c & 1 ? b.max : b.min).x(), (c & 2 ? b.max : b.min).y(), (c & 4 ? b.max : b.min).z());
      const mesh::Vec3 q = corner - target;
      distance =
          std::max({distance, std::abs(q.dot(right)) / th - q.dot(forward), std::abs(q.dot(up)) / tv - q.dot(forward)});
    }
    out[k] = Camera{target + distance * kCameraDirection, target, fov_degrees};
  }
  return out;
}

// The lattice spacing that gives about `target` points in a solid of volume V.
double spacingFor(double volume, std::size_t target) { return std::cbrt(volume / double(target)); }

} // namespace

namespace {
Result<SceneResult> runSceneHere(const Scene& s, const SceneRunOptions& ro) {
  // A scene made in code is held to what a scene file is.
  if (Status valid = validate(s); !valid) return valid;
  const std::string file = s.file.empty() ? std::string("scene") : s.file.string();
  auto named = [&](const Status& st) { return Status(st.code(), file + ": " + st.message()); };
  auto progress = [&](std::string_view stage, double f) { return reportProgress(ro.progress, stage, f); };
  const Status cancelled(ErrorCode::Cancelled, file + ": cancelled");
  SceneResult out;
  const auto t_all = Clock::now();
  auto record = [&](StageRecord st) { out.stages.push_back(std::move(st)); };
  // The output folder, refused or locked before any work; written under a hidden sibling and swapped
  // into place once report.json is written.
  std::optional<detail::StagedFolder> staged;
  if (!ro.out_dir.empty()) {
    auto begun = detail::StagedFolder::begin(ro.out_dir, "run " + file);
    if (!begun) return begun.status();
    staged.emplace(std::move(begun).value());
  }
  const std::filesystem::path out_dir = staged ? staged->path() : std::filesystem::path();
  auto skipped = [&](const char* name, const std::string& why) { record({name, false, 0, -1, "", why}); };

  // Load (or make) the objects that break and place them: the object, then any further ones (a world).
  if (!progress("load", 0)) return cancelled;
  auto t = Clock::now();
  const bool world = isWorld(s);
  struct Breaking {   // an object that breaks, placed
    std::string path; // its JSON path
    std::filesystem::path name;
    PlacedShape placed;
    double shell = 0;
    mesh::Vec3 velocity = mesh::Vec3::Zero(), angular_velocity = mesh::Vec3::Zero();
  };
  std::vector<Breaking> objects;
  MeshCache meshes_read;
  {
    auto first = loadShape(s, file + ": ", s.drop_height, s.ground ? s.ground->height : 0.0, &meshes_read);
    if (!first) return first.status();
    objects.push_back({s.object_path, s.mesh.empty() ? std::filesystem::path(s.primitive) : s.mesh,
                       std::move(first).value(), s.shell, s.velocity, s.angular_velocity});
  }
  for (const SceneBreakable& b : s.breakables) {
    auto made = loadShape(b, {}, {}, 0, &meshes_read);
    if (!made) return Status(made.status().code(), file + ": " + b.json_path + ": " + made.status().message());
    objects.push_back({b.json_path, b.mesh.empty() ? std::filesystem::path(b.primitive) : b.mesh,
                       std::move(made).value(), b.shell, b.velocity, b.angular_velocity});
  }
  {
    std::string note;
    for (std::size_t i = 0; i < objects.size(); ++i) {
      const Breaking& o = objects[i];
      const bool primitive = i == 0 ? s.mesh.empty() : s.breakables[i - 1].mesh.empty();
      note += (i ? "; " : "") + (world && objects.size() > 1 ? o.path + ": " : std::string()) +
              std::to_string(o.placed.mesh.triangleCount()) + " triangles" +
              (primitive ? " (" + o.name.string() + ")" : " from " + o.name.string());
      for (const std::string& n : o.placed.notes) note += "; " + n;
      for (const std::string& w : o.placed.warnings) out.warnings.push_back(w);
    }
    record({"load", true, since(t), -1, "", note});
  }
  if (!progress("load", 1)) return cancelled;

  for (const Breaking& o : objects) {
    // Sizes the grids and solvers are made for: from 0.1 mm to 10 km.
    const mesh::Aabb object_box = mesh::vertexBounds(o.placed.mesh);
    const double extent = object_box.extent().maxCoeff();
    if (!(extent >= kMinSize && extent <= kMaxSize)) {
      char text[160];
      std::snprintf(text, sizeof text, ": its largest extent, %.3g m, is outside 0.1 mm to 10 km", extent);
      return Status(ErrorCode::InvalidArgument, file + ": " + o.path + text);
    }
    // Each object must start on or above the ground.
    if (s.ground) {
      const double low = object_box.min.z();
      if (low < s.ground->height - 1e-6 * object_box.diagonal())
        return Status(ErrorCode::InvalidArgument,
                      file + ": /ground/height: " + (objects.size() > 1 ? o.path : std::string("the object")) +
                          " starts below the ground (its lowest point is " + std::to_string(s.ground->height - low) +
                          " m under it)");
    }
  }
  // No object starts inside another (touching is resting on it): each one's box centre and up to 64
  // of its vertices, by the other's winding number (1 inside; 0.5 on its surface).
  for (std::size_t i = 0; i < objects.size(); ++i)
    for (std::size_t j = 0; j < objects.size(); ++j) {
      if (i == j || boxGap(objects[i].placed.mesh, objects[j].placed.mesh) > 0) continue;
      if (probedInside(objects[i].placed.mesh, objects[j].placed.mesh, kInsideWinding))
        return Status(ErrorCode::InvalidArgument, file + ": " + objects[j].path + ": starts inside " + objects[i].path);
    }
  // Impactors must start clear of every object (each tested on its own, in parallel: every test scans
  // the object's triangles; the first one inside, in order, is named).
  auto thrown = [&](std::size_t k) { return thrownImpactor(s, k); };
  for (const Breaking& o : objects) {
    std::vector<char> inside(s.impactors.size(), 0);
    const mesh::SphereImpactTarget target(o.placed.mesh);
    tbb::parallel_for(std::size_t(0), s.impactors.size(), [&](std::size_t k) {
      if (thrown(k)) return; // a mesh: firstContact refuses one that touches the object
      const sim::EventImpactor& b = s.impactors[k];
      const mesh::Vec3 dir = b.velocity.norm() > 0 ? mesh::Vec3(b.velocity) : mesh::Vec3::UnitX();
      auto hit = target.predict(b.position, b.radius, dir);
      inside[k] = hit && hit->overlapping;
    });
    for (std::size_t k = 0; k < s.impactors.size(); ++k)
      if (inside[k])
        return Status(ErrorCode::InvalidArgument, file + ": /impactors/" + std::to_string(k) + ": inside or touching " +
                                                      (objects.size() > 1 ? o.path : std::string("the object")) +
                                                      " at time 0");
  }

  // The static objects, placed; the object must not start inside one (touching it at rest, it stands
  // on it: firstContact).
  t = Clock::now();
  std::vector<mesh::TriangleMesh> statics;
  for (const SceneStatic& st : s.statics) {
    std::vector<std::string> static_notes;
    auto made = loadStatic(st, static_notes);
    if (!made) return Status(made.status().code(), file + ": " + st.json_path + ": " + made.status().message());
    for (std::string& n : static_notes) out.warnings.push_back(file + ": " + st.json_path + ": " + n);
    statics.push_back(std::move(made).value());
  }
  if (!s.statics.empty()) {
    std::string note = std::to_string(statics.size()) + " static objects:";
    for (std::size_t k = 0; k < statics.size(); ++k) {
      const mesh::Aabb b = mesh::vertexBounds(statics[k]);
      char text[200];
      std::snprintf(text, sizeof text, " %s%s (%zu triangles, %.3g x %.3g x %.3g m)", k ? "; " : "",
                    s.statics[k].mesh.empty() ? s.statics[k].primitive.c_str() : s.statics[k].mesh.string().c_str(),
                    statics[k].triangleCount(), b.extent().x(), b.extent().y(), b.extent().z());
      note += text;
    }
    record({"statics", true, since(t), -1, "", note});
  }

  // The first contact decides the seeding.
  t = Clock::now();
  sim::EventOptions eo;
  eo.material = s.material;
  eo.gravity = s.gravity;
  eo.velocity = s.velocity;
  eo.ground = s.ground;
  eo.impactors = s.impactors;
  // Thrown meshes and primitives, placed as a static object is (their box's centre at `position`).
  std::vector<mesh::TriangleMesh> thrown_meshes(s.impactors.size());
  for (std::size_t k = 0; k < s.impactors.size(); ++k) {
    if (!thrown(k)) continue;
    std::vector<std::string> shape_notes;
    auto made = loadStatic(s.impactor_shapes[k], shape_notes);
    if (!made)
      return Status(made.status().code(), file + ": /impactors/" + std::to_string(k) + ": " + made.status().message());
    for (std::string& nt : shape_notes) out.warnings.push_back(file + ": /impactors/" + std::to_string(k) + ": " + nt);
    thrown_meshes[k] = std::move(made).value();
    // One that starts wholly inside the object touches none of its surface: its box's centre and
    // corners (up to 64 of its vertices) are tested by the object's winding number.
    for (const Breaking& o : objects)
      if (probedInside(o.placed.mesh, thrown_meshes[k], 0.5))
        return Status(ErrorCode::InvalidArgument,
                      file + ": /impactors/" + std::to_string(k) + ": inside or touching the object at time 0");
    eo.impactors[k].mesh = &thrown_meshes[k];
    eo.impactors[k].position = mesh::vertexBounds(thrown_meshes[k]).center();
  }
  for (std::size_t k = 0; k < statics.size(); ++k)
    eo.colliders.push_back({&statics[k], s.statics[k].friction, s.statics[k].restitution});
  eo.mode = s.mode;
  eo.seed = s.seed;
  eo.duration = s.duration;
  eo.frame_rate = s.frame_rate;
  eo.pd = s.pd;
  eo.refracture_speed = s.refracture_speed;
  eo.strike_speed = s.strike_speed;
  // Each object's own first contact with the ground, the static objects and the impactors (in a
  // world, as if the other objects were not there: it only places the seeds).
  std::vector<sim::FirstContact> contacts;
  {
    std::string note;
    for (const Breaking& o : objects) {
      sim::EventOptions alone = eo;
      alone.velocity = o.velocity;
      auto contact = sim::firstContact(o.placed.mesh, alone);
      if (!contact) {
        std::string message = contact.status().message();
        // A collider's refusal names it by its place in the scene.
        for (std::size_t k = 0; k < statics.size(); ++k) {
          const std::string name = "static collider " + std::to_string(k);
          if (const auto at = message.find(name); at != std::string::npos)
            message.replace(at, name.size(), "the static object " + s.statics[k].json_path);
        }
        return Status(contact.status().code(), file + ": " + (objects.size() > 1 ? o.path + ": " : "") + message);
      }
      std::string what = contact->collider >= 0
                             ? "the static object " + s.statics[std::size_t(contact->collider)].json_path
                         : contact->impactor < 0 ? std::string("the ground")
                                                 : "impactor " + std::to_string(contact->impactor);
      if (!note.empty()) note += "; ";
      if (objects.size() > 1) note += o.path + ": ";
      note += contact->time < 0
                  ? "nothing is hit: uniform seeds"
                  : what + " at " + std::to_string(contact->time) + " s, " + std::to_string(contact->speed) + " m/s";
      if (contact->resting_on >= 0)
        note += "; the object stands on the static object " + s.statics[std::size_t(contact->resting_on)].json_path;
      contacts.push_back(*contact);
    }
    if (world)
      note += s.motion && s.pd ? " (a world of bodies: each object is cut where it is first struck, its seeds "
                                 "placed around the strike; these contacts, each as if the object were alone, only "
                                 "check the start)"
                               : " (a world of bodies: the seeds are placed by each object's own first contact, as if "
                                 "alone)";
    record({"impact", true, since(t), 0, "exact (closed form and swept sphere)", note});
  }

  // Pre-fracture, each object on its own: repair, level set, seeds, Voronoi, clipping, validation. In
  // a world that moves and breaks, each closed object is cut lazily, where it is first struck (its
  // whole mesh until then, and for good where nothing strikes it); the others now, seeded by their own
  // first contact as if alone. The fragments of all follow each other, object by object
  // (sim::EventOptions::bodies), and their attributes are one table.
  const bool lazy = world && s.motion && s.pd;
  struct Parts {
    std::unique_ptr<ShatterJobResult> cut;        // its fragments, once cut
    std::optional<volume::ShatterFragment> whole; // its whole mesh, while it is not
  };
  std::vector<Parts> parts(objects.size());
  // Cuts object i around `point` (on it at time 0) at `speed`; `when` names a lazy cut's strike.
  auto cutObject = [&](std::size_t i, std::optional<mesh::Vec3> point, double speed,
                       const std::string& when) -> Status {
    const Breaking& o = objects[i];
    ShatterRequest rq;
    rq.mesh = o.name;
    rq.object = o.placed.mesh;
    rq.attributes = o.placed.attributes;
    rq.pieces = s.pieces;
    rq.seed = s.seed + i; // each object its own draw
    rq.sigma_relative = s.sigma_relative;
    rq.uniform = s.uniform;
    rq.max_pieces = s.max_pieces;
    rq.material_values = s.material;
    rq.shell = o.shell;
    if (point) {
      rq.impact_point = *point;
      rq.impact_speed = speed;
    }
    rq.progress = ro.progress; // "level set" and "shatter"
    auto shattered = runShatter(rq);
    if (!shattered)
      return objects.size() > 1 ? Status(shattered.status().code(), o.path + ": " + shattered.status().message())
                                : shattered.status();
    if (shattered->shatter.fragments.empty())
      return Status(ErrorCode::Degenerate, file + ": " + o.path + ": the object gave no fragment");
    for (const std::string& w : shattered->warnings) out.warnings.push_back(w);
    for (StageRecord st : shattered->stages)
      if (st.name != "write") {
        if (objects.size() > 1 || !when.empty()) st.name += " (" + o.path + when + ")";
        record(st);
      }
    parts[i].cut = std::make_unique<ShatterJobResult>(std::move(shattered).value());
    return Status::ok();
  };
  auto eventFragment = [](const volume::ShatterFragment& f) -> sim::EventFragment {
    return {&f.fragment.mesh, f.volume, f.mass.mass, f.mass.centroid, f.mass.inertia};
  };
  std::vector<sim::EventFragment> frags;
  std::size_t whole_count = 0;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    sim::EventBody body;
    body.velocity = objects[i].velocity;
    body.angular_velocity = objects[i].angular_velocity;
    if (lazy) {
      // Whole while it is not struck: its mesh, welded, when that bounds a solid.
      auto welded = mesh::repair(objects[i].placed.mesh);
      if (welded && mesh::edgeTopology(welded->mesh).closed) {
        auto mp = mesh::massProperties(welded->mesh, s.material.density);
        if (mp && mp->volume > 0) {
          volume::ShatterFragment w;
          w.fragment.mesh = std::move(welded->mesh);
          w.fragment.cap.assign(w.fragment.mesh.triangleCount(), 0);
          w.fragment.uv.assign(w.fragment.mesh.triangleCount(), std::array<float, 6>{});
          w.mass = mp.value();
          w.volume = w.level_set_volume = mp->volume;
          w.closed = true;
          parts[i].whole = std::move(w);
          body.whole = true;
          body.members.push_back(std::uint32_t(frags.size()));
          frags.push_back(eventFragment(*parts[i].whole));
          ++whole_count;
          eo.bodies.push_back(std::move(body));
          continue;
        }
      }
      out.warnings.push_back(
          file + ": " + objects[i].path +
          ": not a closed solid as it is: cut now, at its own first contact, not where it is struck");
    }
    std::optional<mesh::Vec3> at;
    if (contacts[i].time >= 0) at = contacts[i].point_on_object;
    if (Status st = cutObject(i, at, contacts[i].speed, ""); !st) return st;
    for (const volume::ShatterFragment& f : parts[i].cut->shatter.fragments) {
      body.members.push_back(std::uint32_t(frags.size()));
      frags.push_back(eventFragment(f));
    }
    eo.bodies.push_back(std::move(body));
  }
  if (!world) eo.bodies.clear(); // one object: its flight in closed form
  if (lazy && whole_count > 0) {
    eo.cut = [&](std::size_t body, const mesh::Vec3& point, const mesh::Vec3&,
                 double speed) -> Result<std::vector<sim::EventFragment>> {
      char when[64];
      std::snprintf(when, sizeof when, ", struck at %.3g m/s", speed);
      if (Status st = cutObject(body, point, speed, when); !st) return st;
      std::vector<sim::EventFragment> cut;
      for (const volume::ShatterFragment& f : parts[body].cut->shatter.fragments) cut.push_back(eventFragment(f));
      return cut;
    };
  }
  // The fragments as one shatter result, body by body: each body's cut, or its whole mesh where it was
  // never cut. Their source ids follow their object's faces into the one table, their cells the others'.
  volume::ShatterResult sr;
  mesh::TriangleMesh fractured; // the repaired objects, one mesh
  std::shared_ptr<const volume::LevelSet> solid;
  auto attributes = objects.front().placed.attributes;
  std::vector<std::size_t> fragment_object; // per fragment of `sr`: its object
  auto assemble = [&]() {
    fragment_object.clear();
    if (objects.size() == 1 && parts[0].cut) {
      sr = std::move(parts[0].cut->shatter);
      fractured = std::move(parts[0].cut->object);
      solid = parts[0].cut->solid;
      fragment_object.assign(sr.fragments.size(), 0);
      return;
    }
    sr = volume::ShatterResult();
    fractured = mesh::TriangleMesh();
    const bool any_attributes =
        std::any_of(objects.begin(), objects.end(), [](const Breaking& o) { return o.placed.attributes->any(); });
    attributes = std::make_shared<mesh::SurfaceAttributes>();
    for (std::size_t i = 0; i < objects.size(); ++i) {
      const Breaking& o = objects[i];
      const std::size_t faces =
          any_attributes ? mesh::appendAttributes(*attributes, *o.placed.attributes, o.placed.mesh) : 0;
      const auto cells = std::uint32_t(sr.cell_seeds.size());
      std::vector<volume::ShatterFragment> taken;
      if (parts[i].cut) {
        taken = std::move(parts[i].cut->shatter.fragments);
        sr.cell_seeds.insert(sr.cell_seeds.end(), parts[i].cut->shatter.cell_seeds.begin(),
                             parts[i].cut->shatter.cell_seeds.end());
        addReport(sr.report, parts[i].cut->shatter.report);
        appendMesh(fractured, parts[i].cut->object);
      } else {
        taken = {*parts[i].whole};
        sr.cell_seeds.push_back(parts[i].whole->mass.centroid);
        appendMesh(fractured, parts[i].whole->fragment.mesh);
      }
      for (volume::ShatterFragment& f : taken) {
        for (std::uint32_t& id : f.fragment.mesh.source)
          if (id < mesh::kUnknownSource) id += std::uint32_t(faces);
        f.cell += cells;
        sr.fragments.push_back(std::move(f));
        fragment_object.push_back(i);
      }
    }
  };
  if (!lazy || whole_count == 0) { // (the event then takes the fragments from the one result)
    assemble();
    for (std::size_t f = 0; f < frags.size(); ++f) frags[f] = eventFragment(sr.fragments[f]);
  }
  std::size_t n = frags.size();
  if (const std::string why = rigidBudget(s, n); !why.empty())
    return Status(ErrorCode::InvalidArgument, file + ": /seeding: the shatter made " + std::to_string(n) +
                                                  " fragments; " + why + " (or set /seeding/max)");

  // Network and simulation, when motion is wanted.
  if (s.motion) {
    t = Clock::now();
    if (s.pd && s.mode == sim::PdMode::Volumetric) {
      double volume = 0;
      for (const auto& f : sr.fragments) volume += f.volume;
      const double h = s.spacing > 0 ? s.spacing : spacingFor(volume, s.points);
      mesh::Aabb box;
      for (const mesh::Vec3& v : fractured.vertices) box.extend(v);
      if (Status budget = pointBudget(latticeBound(box.extent(), h)); !budget)
        return Status(ErrorCode::InvalidArgument, file + ": /pd/spacing: " + budget.message());
      if (latticeBound(box.extent(), h) > 20 * kMaxPoints)
        return Status(ErrorCode::InvalidArgument, file + ": /pd/spacing: too fine for the object's size");
      // A point belongs to its Voronoi cell's fragment. Where the cell's piece fell apart into several
      // solids, each its own fragment, it belongs to the one whose surface winds around it most: w is
      // 1 inside exactly one of them, and near a surface, where the level set and the exact fragments
      // differ by up to a voxel, the largest w is the nearest solid. (Giving all of a split cell's
      // points to one of its solids left the other with one point of its whole mass at its centroid:
      // the volumetric bunny's stable step fell 20-fold.)
      std::vector<std::vector<std::uint32_t>> fragments_of_cell(sr.cell_seeds.size());
      for (std::size_t f = 0; f < n; ++f) fragments_of_cell[sr.fragments[f].cell].push_back(std::uint32_t(f));
      const NearestSeed nearest(sr.cell_seeds);
      const volume::LevelSet& level_set = *solid;
      auto owner = [&](const mesh::Vec3& p) {
        const std::vector<std::uint32_t>& of = fragments_of_cell[nearest(p)];
        if (of.size() == 1) return of.front();
        std::uint32_t best = of.front();
        double most = -HUGE_VAL;
        for (std::uint32_t f : of)
          if (const double w = mesh::windingNumber(sr.fragments[f].fragment.mesh, p); w > most) most = w, best = f;
        return best;
      };
      auto pts = sim::latticeWhere(
          box, h, [&](const mesh::Vec3& p) { return level_set.inside(p) && !fragments_of_cell[nearest(p)].empty(); },
          owner);
      if (!pts) return named(pts.status());
      eo.points = std::move(pts).value();
      record({"network", true, since(t), -1, "",
              std::to_string(eo.points.size()) + " lattice points at h = " + std::to_string(h) +
                  " m inside the level set, owned by their Voronoi cell's fragment (by the winding number where the "
                  "cell split into solids); bonds "
                  "are made at contact"});
    } else if (s.pd) {
      record({"network", true, since(t), -1, "",
              std::to_string(n) + " points, one per fragment at its centroid; bonds are made at contact"});
    } else {
      skipped("network", "pd mode none: the object stays whole");
    }
    mesh::TriangleMesh whole_world; // the objects as they start (a world's bodies)
    if (lazy && whole_count > 0)
      for (const sim::EventFragment& f : frags) appendMesh(whole_world, *f.mesh);
    auto ev = sim::simulateEvent(frags, lazy && whole_count > 0 ? whole_world : fractured, eo, ro.progress);
    if (!ev) return named(ev.status());
    if (lazy && whole_count > 0) {
      assemble();
      n = sr.fragments.size();
      if (ev->final_pose.size() != n)
        return Status(ErrorCode::Degenerate, file + ": internal: fragments lost in the event");
    }
    for (const sim::PhaseRecord& ph : ev->phases)
      record({ph.name, ph.ran, ph.seconds, ph.error, ph.error_kind, ph.summary});
    for (const std::string& nt : ev->notes) out.warnings.push_back(file + ": " + nt);
    out.event = std::move(ev).value();
  } else {
    skipped("network", "no motion asked for (shatter only)");
    for (const char* ph : {"flight", "peridynamics", "rigid"}) skipped(ph, "no motion asked for (shatter only)");
  }

  // Per-fragment results.
  const double ground_h = s.ground ? s.ground->height : 0.0;
  const std::vector<std::size_t>& object_of = fragment_object;
  for (std::size_t f = 0; f < n; ++f) {
    SceneFragment sf;
    sf.id = f;
    sf.object = object_of[f];
    sf.volume = sr.fragments[f].volume;
    sf.mass = sr.fragments[f].mass.mass;
    const mesh::Vec3 c = sr.fragments[f].mass.centroid;
    sim::Pose pose{c, Eigen::Quaterniond::Identity()};
    if (out.event) {
      pose = out.event->final_pose[f];
      sf.piece = out.event->piece[f];
      sf.final_speed = out.event->final_velocity[f].norm();
    } else {
      sf.piece = std::uint32_t(f);
    }
    sf.final_position = pose.position;
    sf.final_rotation = pose.rotation;
    double low = HUGE_VAL;
    for (const mesh::Vec3& v : sr.fragments[f].fragment.mesh.vertices)
      low = std::min(low, (pose.rotation * (v - c) + pose.position).z());
    sf.lowest_point = low - ground_h;
    out.fragments.push_back(sf);
  }

  // Frames (rendered into memory; written with the other files at the end).
  std::vector<std::pair<std::size_t, std::vector<std::uint8_t>>> pngs;
  if (s.frames && out.event) {
    t = Clock::now();
    if (!progress("render", 0)) return cancelled;
    RenderOptions opt;
    opt.width = s.frame_width;
    opt.height = std::max(9, s.frame_width * 9 / 16);
    opt.supersample = s.supersample;
    opt.shadows = s.shadows;
    opt.normal_map = s.normal_map;
    opt.up = mesh::Vec3::UnitZ();
    if (s.ground)
      opt.ground_level = s.ground->height;
    else
      opt.ground = false;
    // A given camera stays where it is; the default one follows the event (followingCameras), from
    // 3.2 object sizes away at the nearest.
    mesh::Aabb box;
    for (const mesh::Vec3& v : fractured.vertices) box.extend(v);
    std::vector<double> reach(n, 0.0);
    std::vector<std::uint8_t> framed(n, 0);
    double total_mass = 0;
    std::size_t largest = 0;
    for (std::size_t f = 0; f < n; ++f) {
      for (const mesh::Vec3& v : sr.fragments[f].fragment.mesh.vertices)
        reach[f] = std::max(reach[f], (v - sr.fragments[f].mass.centroid).norm());
      total_mass += sr.fragments[f].mass.mass;
      if (sr.fragments[f].mass.mass > sr.fragments[largest].mass.mass) largest = f;
    }
    for (std::size_t f = 0; f < n; ++f)
      framed[f] = f == largest || sr.fragments[f].mass.mass >= kCameraPieceShare * total_mass;
    if (s.camera) {
      opt.camera = Camera{s.camera->eye, s.camera->target, s.camera->fov_degrees};
      out.cameras.assign(out.event->frames.size(), *opt.camera);
    } else {
      out.cameras = followingCameras(*out.event, reach, framed, Camera{}.fov_degrees, double(opt.width) / opt.height,
                                     3.2 * box.diagonal());
      opt.camera = out.cameras.front();
    }
    opt.cap_colour = s.interior_colour;
    opt.cap_texture = s.interior_texture;
    auto renderer = Renderer::create(opt);
    if (!renderer) return named(renderer.status());
    // The asset's look at every fragment corner, at rest; each frame turns its normals with the pose.
    const std::vector<mesh::CornerAttributes> corners = sampleAttributes(sr, *attributes);
    if (!corners.empty() || !s.interior_texture.empty())
      for (const std::string& w : renderer->setMaterials(attributes->materials))
        out.warnings.push_back(file + ": " + w);
    std::vector<mesh::TriangleMesh> moved(n);
    const mesh::TriangleMesh ball = mesh::makeIcosphere(1.0, 3);
    std::vector<mesh::TriangleMesh> balls(s.impactors.size(), ball);
    const auto& frames = out.event->frames;
    for (std::size_t k = 0; k < frames.size(); k += std::size_t(s.frame_every)) {
      std::vector<RenderItem> items;
      for (std::size_t f = 0; f < n; ++f) {
        const auto& src = sr.fragments[f];
        posed(src, frames[k][f], moved[f]);
        RenderItem item{&moved[f], src.fragment.cap, src.fragment.uv, mesh::Vec3::Zero()};
        if (f < corners.size()) {
          item.attributes = &corners[f];
          item.attributes_turn = frames[k][f].rotation.normalized().toRotationMatrix();
        }
        items.push_back(item);
      }
      for (std::size_t q = 0; q < statics.size(); ++q)
        items.push_back({&statics[q], {}, {}, mesh::Vec3::Zero(), s.statics[q].colour});
      for (std::size_t b = 0; b < balls.size() && b < out.event->impactor_paths[k].size(); ++b) {
        const mesh::Vec3& at = out.event->impactor_paths[k][b];
        if (eo.impactors[b].mesh) { // a thrown mesh, turned about its point and moved with it
          const Eigen::Quaterniond turn = b < out.event->impactor_turns[k].size() ? out.event->impactor_turns[k][b]
                                                                                  : Eigen::Quaterniond::Identity();
          balls[b] = *eo.impactors[b].mesh;
          for (mesh::Vec3& v : balls[b].vertices) v = turn * (v - eo.impactors[b].position) + at;
        } else {
          balls[b] = ball;
          for (mesh::Vec3& v : balls[b].vertices) v = v * s.impactors[b].radius + at;
        }
        items.push_back({&balls[b], {}, {}, mesh::Vec3::Zero(), {0.55f, 0.18f, 0.12f}});
      }
      renderer->setCamera(out.cameras[k]);
      auto img = renderer->frame(items);
      if (!img) return named(img.status());
      pngs.emplace_back(k, encodePng(*img));
      if (!progress("render", double(k + 1) / double(frames.size()))) return cancelled;
    }
    record({"render", true, since(t), -1, "",
            std::to_string(pngs.size()) + " frames of " + std::to_string(opt.width) + "x" + std::to_string(opt.height) +
                " through OSMesa"});
  } else {
    skipped("render", s.frames ? "no motion" : "no frames asked for: no GL context opened");
  }

  // Export: fragments at their final poses, the animated glTF, the frames. Atomic files.
  if (!progress("export", 0)) return cancelled;
  t = Clock::now();
  std::size_t written = 0;
  if (!ro.out_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) return Status(ErrorCode::IoError, ro.out_dir.string() + ": cannot create the folder: " + ec.message());
    if (s.fragment_format) {
      const std::filesystem::path dir = out_dir / "fragments";
      std::filesystem::create_directories(dir, ec);
      if (ec) return Status(ErrorCode::IoError, dir.string() + ": cannot create the folder: " + ec.message());
      // At their final poses, in the scene's world (metres; OBJ y up by its convention), with the
      // asset's look.
      std::vector<sim::Pose> poses(n);
      for (std::size_t f = 0; f < n; ++f) poses[f] = {out.fragments[f].final_position, out.fragments[f].final_rotation};
      detail::FragmentFileOptions fo;
      fo.format = *s.fragment_format;
      fo.frame = mesh::conventionalFrame(fo.format);
      fo.poses = poses;
      fo.interior_colour = s.interior_colour;
      fo.interior_texture = s.interior_texture;
      auto files = detail::writeFragmentFiles(sr, sampleAttributes(sr, *attributes), *attributes, fo, dir,
                                              s.mesh.empty() ? std::string("the scene's object") : s.mesh.string());
      if (!files) return files.status();
      for (std::string& w : files->warnings) out.warnings.push_back(std::move(w));
      for (auto* list : {&files->files, &files->extra})
        for (std::filesystem::path& p : *list) {
          out.files.push_back(std::move(p));
          ++written;
        }
    }
    if (s.gltf && out.event) {
      const auto path = out_dir / "event.glb";
      GltfOptions go;
      go.frame_rate = s.frame_rate;
      go.materials = attributes->materials;
      go.warnings = &out.warnings;
      go.cap_colour = s.interior_colour;
      go.cap_texture = s.interior_texture;
      const std::vector<mesh::CornerAttributes> corners = sampleAttributes(sr, *attributes);
      std::vector<GltfFragment> parts = gltfFragments(sr, corners);
      if (statics.empty()) {
        if (auto st = writeGlb(parts, out.event->frames, path, go); !st) return st;
      } else {
        // The static objects after the fragments, each a node that stays where it is.
        std::vector<std::vector<RigidPose>> frames = out.event->frames;
        for (std::size_t q = 0; q < statics.size(); ++q) {
          const mesh::TriangleMesh& m = statics[q];
          const mesh::Vec3 c = mesh::vertexBounds(m).center();
          parts.push_back({&m, {}, {}, c, nullptr, s.statics[q].colour});
          for (std::vector<RigidPose>& f : frames) f.push_back({c, Eigen::Quaterniond::Identity()});
        }
        if (auto st = writeGlb(parts, frames, path, go); !st) return st;
      }
      out.files.push_back(path);
      ++written;
    }
    if (!pngs.empty()) {
      const std::filesystem::path dir = out_dir / "frames";
      std::filesystem::create_directories(dir, ec);
      if (ec) return Status(ErrorCode::IoError, dir.string() + ": cannot create the folder: " + ec.message());
      for (const auto& frame : pngs) {
        const auto& bytes = frame.second; // a plain reference: Clang 14 cannot capture a structured binding
        char name[64];
        std::snprintf(name, sizeof name, "frame_%05zu.png", frame.first);
        auto write = [&bytes](std::ostream& os) {
          return bool(os.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size())));
        };
        if (auto st = mesh::writeFileAtomically(dir / name, write); !st) return st;
        out.files.push_back(dir / name);
        ++written;
      }
    }
    if (s.mp4 && !pngs.empty()) {
      // The library runs no programs: the caller's encoder (the cleave command's calls ffmpeg) makes
      // the video, into a temporary name that is renamed here.
      if (!ro.encode_video) {
        out.warnings.push_back("no video encoder was given (SceneRunOptions::encode_video): no event.mp4");
      } else {
        const std::filesystem::path part = out_dir / "event.part.mp4", mp4 = out_dir / "event.mp4";
        const Status encoded = ro.encode_video(out_dir / "frames", s.frame_rate / s.frame_every, part);
        if (!encoded) {
          std::filesystem::remove(part, ec);
          if (encoded.code() == ErrorCode::NotFound) { // the encoder's program is not installed
            out.warnings.push_back(encoded.message() + ": no event.mp4");
          } else {
            return Status(ErrorCode::IoError, mp4.string() + ": " + encoded.message());
          }
        } else {
          if (!std::filesystem::is_regular_file(part, ec))
            return Status(ErrorCode::IoError, mp4.string() + ": the video encoder wrote no file");
          std::filesystem::rename(part, mp4, ec);
          if (ec) return Status(ErrorCode::IoError, mp4.string() + ": " + ec.message());
          out.files.push_back(mp4);
          ++written;
        }
      }
    }
    if (s.obj_sequence && out.event) {
      const std::filesystem::path dir = out_dir / "sequence";
      std::filesystem::create_directories(dir, ec);
      if (ec) return Status(ErrorCode::IoError, dir.string() + ": cannot create the folder: " + ec.message());
      const auto& frames = out.event->frames;
      const Eigen::Matrix3d to_obj = mesh::conventionalFrame(mesh::MeshFormat::Obj).toWorld().transpose();
      for (std::size_t k = 0; k < frames.size(); k += std::size_t(s.frame_every)) {
        char name[64];
        std::snprintf(name, sizeof name, "frame_%05zu.obj", k);
        mesh::TriangleMesh m;
        auto write = [&](std::ostream& os) {
          char line[160];
          std::size_t base = 1;
          os << "# cleave: frame " << k << " at " << double(k) / s.frame_rate << " s, " << n << " fragments\n";
          for (std::size_t f = 0; f < n; ++f) {
            posed(sr.fragments[f], frames[k][f], m);
            std::snprintf(line, sizeof line, "o fragment_%04zu\n", f);
            os << line;
            for (const mesh::Vec3& w : m.vertices) {
              const mesh::Vec3 v = to_obj * w; // OBJ's y up (mesh::conventionalFrame), exact
              std::snprintf(line, sizeof line, "v %.17g %.17g %.17g\n", v.x(), v.y(), v.z());
              os << line;
            }
            for (const auto& tri : m.triangles) {
              std::snprintf(line, sizeof line, "f %zu %zu %zu\n", base + tri[0], base + tri[1], base + tri[2]);
              os << line;
            }
            base += m.vertices.size();
          }
          return bool(os);
        };
        if (auto st = mesh::writeFileAtomically(dir / name, write); !st) return st;
        out.files.push_back(dir / name);
        ++written;
      }
    }
  }
  record({"export", !ro.out_dir.empty(), since(t), -1, "",
          ro.out_dir.empty() ? "no output folder" : std::to_string(written) + " files in " + ro.out_dir.string()});

  // Report.
  double sim_seconds = 0, all_but_output = 0;
  for (const StageRecord& st : out.stages) {
    if (st.name == "flight" || st.name.rfind("peridynamics", 0) == 0 || st.name.rfind("rigid", 0) == 0)
      sim_seconds += st.seconds;
    if (st.name != "render" && st.name != "export") all_but_output += st.seconds;
  }
  const double frame_count = out.event ? double(out.event->frames.size()) : 1.0;
  out.seconds_per_frame = sim_seconds / frame_count;
  out.total_seconds = since(t_all);
  json stages = json::array();
  for (const StageRecord& st : out.stages)
    stages.push_back({{"name", st.name},
                      {"ran", st.ran},
                      {"seconds", st.seconds},
                      {"error", st.error >= 0 ? json(st.error) : json(nullptr)},
                      {"error_kind", st.error_kind},
                      {"note", st.summary}});
  stages.push_back({{"name", "report"},
                    {"ran", true},
                    {"seconds", 0.0},
                    {"error", nullptr},
                    {"error_kind", ""},
                    {"note", ro.out_dir.empty() ? "in memory" : "report.json"}});
  json fragments = json::array();
  for (const SceneFragment& f : out.fragments) {
    const Eigen::Quaterniond& q = f.final_rotation;
    fragments.push_back({{"id", f.id},
                         {"object", f.object == 0 ? s.object_path : s.breakables[f.object - 1].json_path},
                         {"piece", f.piece},
                         {"volume", f.volume},
                         {"mass", f.mass},
                         {"final_position", vec(f.final_position)},
                         {"final_rotation", {q.w(), q.x(), q.y(), q.z()}},
                         {"final_speed", f.final_speed},
                         {"lowest_point", f.lowest_point}});
  }
  json report = {{"scene", file},
                 {"description", s.description},
                 {"material", s.material.name},
                 {"fragment_count", n},
                 {"pieces", out.event ? out.event->clusters : n},
                 {"stages", stages},
                 {"fragments", fragments},
                 {"seconds_per_frame", out.seconds_per_frame},
                 {"seconds_per_frame_all_stages", all_but_output / frame_count},
                 {"frames", out.event ? out.event->frames.size() : 0},
                 {"total_seconds", out.total_seconds},
                 {"warnings", out.warnings}};
  if (out.event) {
    const sim::EventResult& e = *out.event;
    json sw = json::array();
    for (const sim::PhaseSwitch& x : e.switches)
      sw.push_back({{"name", x.name},
                    {"time", x.time},
                    {"momentum_before", vec(x.momentum_before)},
                    {"momentum_after", vec(x.momentum_after)},
                    {"energy_before", x.energy_before},
                    {"energy_after", x.energy_after},
                    {"vibration", x.vibration},
                    {"stored", x.stored},
                    {"rotation_dropped", x.rotation_dropped},
                    {"momentum_error", number(x.momentum_error)},
                    {"energy_error", number(x.energy_error)}});
    report["event"] = {{"contact_time", e.contact_time},
                       {"contact_point", vec(e.contact_point)},
                       {"contact_speed", e.contact_speed},
                       {"points", e.points},
                       {"bonds", e.bonds},
                       {"broken_bonds", e.broken_bonds},
                       {"refractures", e.refractures},
                       {"pd_time_step", e.pd_time_step},
                       {"wave_crossing", e.wave_crossing},
                       {"pd_energy_error", e.pd_energy_error},
                       {"pd_energy",
                        {{"kinetic", e.pd_energy.kinetic},
                         {"elastic", e.pd_energy.elastic},
                         {"contact", e.pd_energy.contact},
                         {"ground", e.pd_energy.ground},
                         {"impactor", e.pd_energy.impactor},
                         {"cracks", e.pd_energy.released},
                         {"losses", e.pd_energy.damped},
                         {"external_work", e.pd_energy.external_work}}},
                       {"ground_lift", e.ground_lift},
                       {"fastest_speed", e.fastest_speed},
                       {"separation", e.separation},
                       {"overlap_left", e.overlap_left},
                       {"switches", sw},
                       {"at_rest", e.at_rest},
                       {"rest_time", e.rest_time}};
  }
  out.report_json = report.dump(2);
  out.shatter = sr;
  if (!ro.out_dir.empty()) {
    const auto path = out_dir / "report.json";
    auto write = [&out](std::ostream& os) { return bool(os << out.report_json << "\n"); };
    if (auto st = mesh::writeFileAtomically(path, write); !st) return st;
    out.files.push_back(path);
    if (auto st = staged->commit(out.files); !st) return st;
    for (auto& f : out.files) f = staged->finalPath(f);
  }
  return out;
}

} // namespace

Result<SceneResult> runScene(const Scene& scene, const SceneRunOptions& options) {
  if (options.threads < 0) return {ErrorCode::InvalidArgument, "a negative thread count"};
  if (options.threads == 0) return runSceneHere(scene, options);
  tbb::task_arena arena(options.threads);
  return arena.execute([&] { return runSceneHere(scene, options); });
}

} // namespace cleave

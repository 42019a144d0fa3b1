#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/scene.hpp>

#include "scene_common.hpp"
#include "scene_run.hpp"
#include "staged_folder.hpp"

#include <nlohmann/json.hpp>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

namespace cleave {

namespace {

using nlohmann::json;
using namespace scene_detail;

// Budgets a scene must stay within, checked before anything runs.
constexpr double kMaxFrames = 1e5;     // output frames (duration × frame rate)
constexpr double kMaxRigidSteps = 2e6; // rigid steps at 240 Hz (about 2.3 hours of scene)
// Bodies (pieces and impactors) times rigid steps at 240 Hz, as the seeds asked for bound them. On 2
// cores the bunny's rigid phase over 3 s took 1.1 s for 500 seeds and 6.2 s for 2,000 (2.2 million),
// a rain of 800 balls 8.9 s (0.6 million): this bounds it at about a minute. 5,000 seeds over 5.5 s
// ask for 6.6 million.
constexpr double kMaxRigidBodySteps = 4e6;
constexpr double kMaxPieces = 1e5;
constexpr double kMaxSpeed = 1e5;    // m/s
constexpr double kMaxSpin = 1e5;     // rad/s
constexpr double kMaxGravity = 1e4;  // m/s²
constexpr double kMaxDistance = 1e6; // m

} // namespace

namespace scene_run {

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

// Whether impactor k is a thrown mesh or primitive (Scene::impactor_shapes), not a ball.
bool thrownImpactor(const Scene& s, std::size_t k) {
  return k < s.impactor_shapes.size() && !(s.impactor_shapes[k].mesh.empty() && s.impactor_shapes[k].primitive.empty());
}

// Whether the scene is a world of bodies (sim::EventOptions::bodies): further objects that break, or
// an object that spins from the start (the flight in closed form does not turn).
bool isWorld(const Scene& s) { return !s.breakables.empty() || s.angular_velocity.squaredNorm() > 0; }

} // namespace scene_run

namespace {

using scene_run::isWorld;
using scene_run::kMaxPoints;
using scene_run::rigidBudget;
using scene_run::thrownImpactor;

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
  if (jo.contains("node")) {
    if (out.mesh.empty()) return r.fail(op + "/node", "needs a mesh file");
    const json& jn = jo["node"];
    if (jn.is_string())
      out.node = jn.get<std::string>();
    else
      out.node_index = int(r.whole(jo, op, "node", 0, 1e6, {}, "must be a node's name or its index from 0"));
    if (out.node.empty() && out.node_index < 0) r.fail(op + "/node", "must be a node's name or its index from 0");
    out.in_place = !jo.contains("position");
  }
}

// The names of a model's mesh nodes, in order (mesh::MeshPart::node), for listing in messages; at most
// `most`, then "...".
std::string nodeList(const std::vector<mesh::MeshPart>& parts, std::size_t most = 12) {
  std::string out;
  std::size_t count = 0;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    if (k > 0 && parts[k].node_index == parts[k - 1].node_index) continue;
    if (count++ < most) out += (out.empty() ? "" : ", ") + parts[k].node;
  }
  if (count > most) out += ", ...";
  return std::to_string(count) + ": " + out;
}

// An entry at `op` that picks a node of its file (SceneShape::node): the node must be there. (A
// model's entries are made from its nodes, so they are.)
void checkNode(Reader& r, const SceneShape& shape, const std::string& op) {
  if (r.failed() || (shape.node.empty() && shape.node_index < 0) || shape.mesh.empty() || op.rfind("/model/", 0) == 0)
    return;
  mesh::LoadOptions lo;
  lo.attributes = false;
  auto loaded = mesh::loadMesh(shape.mesh.string(), lo);
  if (!loaded) return r.fail(op + "/mesh", loaded.status().message());
  for (const mesh::MeshPart& part : loaded->report.parts)
    if (shape.node_index >= 0 ? part.node_index == std::uint32_t(shape.node_index) : part.node == shape.node) return;
  r.fail(op + "/node",
         "names no mesh node of " + shape.mesh.string() + " (its " + nodeList(loaded->report.parts) + ")");
}

// The keys of every object entry, static or not: what it is (parseShape) and where it goes.
const std::set<std::string> kShapeKeys = {"mesh",  "primitive", "dimensions", "radius", "height", "size",
                                          "scale", "rotation",  "position",   "up",     "node"};
std::set<std::string> shapeKeysAnd(std::initializer_list<std::string> more) {
  std::set<std::string> keys = kShapeKeys;
  keys.insert(more.begin(), more.end());
  return keys;
}

// A "seeding" object at `path`, each key it leaves out `fallback`'s.
SceneSeeding parseSeeding(Reader& r, const json& js, const std::string& path, const SceneSeeding& fallback) {
  SceneSeeding out = fallback;
  r.allow(js, path, {"count", "seed", "sigma", "uniform", "max"});
  if (js.contains("count"))
    out.pieces = std::size_t(r.whole(js, path, "count", 1, kMaxPieces, {}, "must be a whole number from 1 to 100000"));
  out.seed =
      std::uint64_t(r.whole(js, path, "seed", 0, 9.007e15, double(fallback.seed), "must be a whole number >= 0"));
  out.sigma_relative = r.positive(js, path, "sigma", fallback.sigma_relative);
  out.uniform = r.flag(js, path, "uniform", fallback.uniform);
  out.max_pieces = std::size_t(
      r.whole(js, path, "max", 1, kMaxPieces, double(fallback.max_pieces), "must be a whole number from 1 to 100000"));
  return out;
}

// A "material" object at `path`: a preset (glass without one) with any of its values overridden. An
// object's (`base` set: the scene's) starts from the scene's where it names no preset, and keeps the
// scene's horizon factor, spread and alpha, which one peridynamic phase holds for every body.
sim::Material parseMaterial(Reader& r, const json& jm, const std::string& path, const sim::Material* base) {
  if (base)
    for (const char* phase_wide : {"horizon_factor", "spread", "alpha"})
      if (jm.is_object() && jm.contains(phase_wide))
        r.fail(path + "/" + phase_wide, "is the scene's (one peridynamic phase holds it for every object): give it "
                                        "at /material");
  r.allow(jm, path,
          {"preset", "density", "bulk_modulus", "fracture_energy", "horizon_factor", "spread", "alpha", "friction"});
  if (r.failed()) return {};
  sim::Material out;
  if (base && !jm.contains("preset")) {
    out = *base;
  } else {
    auto m = sim::materialPreset(r.text(jm, path, "preset", {}, std::string("glass")));
    if (r.failed()) return {};
    if (!m) r.fail(path + "/preset", m.status().message()); // the name as given, escaped to one line
    if (r.failed()) return {};
    out = m.value();
    if (base) {
      out.horizon_factor = base->horizon_factor;
      out.stretch_spread = base->stretch_spread;
      out.compression_alpha = base->compression_alpha;
    }
  }
  out.density = r.positive(jm, path, "density", out.density);
  out.bulk_modulus = r.positive(jm, path, "bulk_modulus", out.bulk_modulus);
  out.fracture_energy = r.positive(jm, path, "fracture_energy", out.fracture_energy);
  out.horizon_factor = r.positive(jm, path, "horizon_factor", out.horizon_factor);
  out.stretch_spread = r.number(jm, path, "spread", out.stretch_spread);
  out.compression_alpha = r.number(jm, path, "alpha", out.compression_alpha);
  out.fragment_friction = r.number(jm, path, "friction", out.fragment_friction);
  // (An object's material with values of its own is named by its path too: "glass (/objects/2/material)".)
  bool own_values = false;
  for (const auto& kv : jm.items()) own_values = own_values || kv.key() != "preset";
  if (base && own_values) out.name += " (" + path + ")";
  return out;
}

// An object's "pd" at `path`: only its strike and refracture speeds are its own.
void parseObjectPd(Reader& r, const json& jp, const std::string& path, std::optional<double>& strike,
                   std::optional<double>& refracture) {
  for (const char* phase_wide : {"mode", "spacing", "points"})
    if (jp.is_object() && jp.contains(phase_wide)) r.fail(path + "/" + phase_wide, "is the scene's: give it at /pd");
  r.allow(jp, path, {"strike_speed", "refracture_speed"});
  if (r.failed()) return;
  if (jp.contains("strike_speed")) strike = r.number(jp, path, "strike_speed");
  if (jp.contains("refracture_speed")) refracture = r.number(jp, path, "refracture_speed");
}

// An entry of `objects`, or of the model's nodes: its JSON object and its path.
struct Entry {
  json value;
  std::string path;
};

// /model: a glTF, Collada, FBX or OBJ file whose every mesh node becomes an entry (before those of
// /objects), with the model's placement keys, then /model/default's keys, then those the file gives
// the node (its extras' cleave_KEY), then its own from /model/nodes/NAME. Its path is
// /model/nodes/NAME (NAME the node's, or #K for the K-th mesh node where its name is empty or
// shared). A node given "skip": true is left out.
std::vector<Entry> modelEntries(Reader& r, const json& j, const std::filesystem::path& name) {
  const json& jm = j["model"];
  r.allow(jm, "/model", {"file", "size", "scale", "rotation", "position", "up", "default", "nodes"});
  const std::string spec = r.text(jm, "/model", "file", {});
  if (j.contains("drop_height"))
    r.fail("/drop_height", "not with /model: its nodes stand where the file puts them (move them with "
                           "/model/position)");
  if (r.failed()) return {};
  auto where = meshPath(spec, name);
  if (!where) {
    r.fail("/model/file", where.status().message());
    return {};
  }
  mesh::LoadOptions lo;
  lo.attributes = false;
  auto loaded = mesh::loadMesh(where->string(), lo);
  if (!loaded) {
    r.fail("/model/file", loaded.status().message());
    return {};
  }
  struct Node {
    std::string name;
    std::uint32_t index = 0;
    json extras = json::object(); // its cleave_ keys from the file, without the prefix
  };
  std::vector<Node> nodes;
  std::map<std::string, int> named;
  for (const mesh::MeshPart& p : loaded->report.parts) {
    if (!nodes.empty() && nodes.back().index == p.node_index) continue;
    nodes.push_back({p.node, p.node_index});
    ++named[p.node];
    // glTF extras (Blender's custom properties) named cleave_KEY give the node's KEY; a flag written
    // as 0 or 1 (Blender writes a boolean property so) is one.
    const json extras = json::parse(p.node_extras.empty() ? std::string("{}") : p.node_extras, nullptr, false);
    if (!extras.is_object()) continue;
    for (const auto& [key, value] : extras.items()) {
      if (key.rfind("cleave_", 0) != 0 || key.size() == 7) continue;
      const std::string k = key.substr(7);
      const bool flag = (k == "static" || k == "skip") && value.is_number_integer() &&
                        (value.get<long long>() == 0 || value.get<long long>() == 1);
      nodes.back().extras[k] = flag ? json(value.get<long long>() == 1) : value;
    }
  }
  auto unique = [&](const Node& nd) { return !nd.name.empty() && named[nd.name] == 1; };
  const json given = jm.contains("nodes") ? jm["nodes"] : json::object();
  const json fallback = jm.contains("default") ? jm["default"] : json::object();
  if (!given.is_object()) r.fail("/model/nodes", "must be an object of node names");
  if (!fallback.is_object()) r.fail("/model/default", "must be an object");
  if (r.failed()) return {};
  std::string listed;
  for (std::size_t k = 0; k < nodes.size() && k < 12; ++k)
    listed += (k ? ", " : "") + (unique(nodes[k]) ? nodes[k].name : "#" + std::to_string(k));
  if (nodes.size() > 12) listed += ", ...";
  for (const auto& [key, value] : given.items()) {
    const bool by_index = key.size() > 1 && key[0] == '#' &&
                          key.find_first_not_of("0123456789", 1) == std::string::npos &&
                          std::stoul(key.substr(1, 7)) < nodes.size();
    const bool by_name = named.count(key) && named[key] == 1 && !key.empty();
    if (!by_index && !by_name)
      r.fail("/model/nodes/" + key, "names no mesh node of " + where->string() + " (its " +
                                        std::to_string(nodes.size()) + ": " + listed + ")");
    else if (!value.is_object())
      r.fail("/model/nodes/" + key, "must be an object");
  }
  std::vector<Entry> out;
  for (std::size_t k = 0; k < nodes.size() && !r.failed(); ++k) {
    const std::string key = unique(nodes[k]) ? nodes[k].name : "#" + std::to_string(k);
    Entry e{fallback, "/model/nodes/" + key};
    e.value.merge_patch(nodes[k].extras); // the file's, then the scene's
    if (given.contains(key)) e.value.merge_patch(given[key]);
    for (const char* placement : {"mesh", "primitive", "node", "size", "scale", "rotation", "position", "up"})
      if (e.value.contains(placement))
        r.fail(e.path + "/" + placement, "is the model's: give it in /model (every node is placed with the file)");
    if (r.flag(e.value, e.path, "skip", false)) continue;
    e.value.erase("skip");
    e.value["mesh"] = spec;
    if (unique(nodes[k]))
      e.value["node"] = nodes[k].name;
    else
      e.value["node"] = k;
    for (const char* placement : {"size", "scale", "rotation", "position", "up"})
      if (jm.contains(placement)) e.value[placement] = jm[placement];
    out.push_back(std::move(e));
  }
  if (!r.failed() && out.empty()) r.fail("/model/nodes", "every node is skipped: there is no object");
  return out;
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
          {"description", "object", "objects", "model", "material", "ground", "impactors", "drop_height", "velocity",
           "gravity", "seeding", "pd", "duration", "frame_rate", "outputs"});
  if (r.failed()) return bad();
  Scene s;
  s.file = name;
  if (j.contains("description")) {
    if (!j["description"].is_string())
      r.fail("/description", "must be a string");
    else
      s.description = j["description"].get<std::string>();
  }
  // Objects: `object`, or the first entry of the model's nodes and `objects` that is not static; the
  // further ones that are not static break too (a world), the rest are static.
  if (!j.contains("object") && !j.contains("objects") && !j.contains("model")) r.fail("/object", "missing");
  if (j.contains("object") && j.contains("model"))
    r.fail("/model", "given with /object: give the model's nodes "
                     "or one object");
  if (r.failed()) return bad();
  std::vector<Entry> entries;
  if (j.contains("model")) entries = modelEntries(r, j, name);
  if (r.failed()) return bad();
  if (j.contains("objects")) {
    const json& jl = j["objects"];
    if (!jl.is_array()) r.fail("/objects", "must be a list");
    for (std::size_t k = 0; !r.failed() && k < jl.size(); ++k)
      entries.push_back({jl[k], "/objects/" + std::to_string(k)});
  }
  const json* breakable = nullptr;
  std::string op = "/object"; // where the object was given
  if (j.contains("object")) breakable = &j["object"];
  for (const Entry& e : entries) {
    if (r.failed()) break;
    const std::string& p = e.path;
    const json& je = e.value;
    if (!je.is_object()) {
      r.fail(p, "must be an object");
      break;
    }
    if (!r.flag(je, p, "static", false)) {
      if (!breakable) {
        breakable = &je;
        op = p;
        continue;
      }
      // A further object that breaks: the scene is a world of bodies.
      SceneBreakable b;
      b.json_path = p;
      r.allow(je, p, shapeKeysAnd({"static", "shell", "velocity", "angular_velocity", "seeding", "material", "pd"}));
      if (r.failed()) break;
      parseShape(r, je, p, name, b);
      checkNode(r, b, p);
      if (je.contains("shell")) b.shell = r.positive(je, p, "shell");
      b.velocity = r.vec(je, p, "velocity", mesh::Vec3::Zero());
      b.angular_velocity = r.vec(je, p, "angular_velocity", mesh::Vec3::Zero());
      s.breakables.push_back(std::move(b));
      continue;
    }
    SceneStatic st;
    st.json_path = p;
    r.allow(je, p, shapeKeysAnd({"static", "friction", "restitution", "color"}));
    if (r.failed()) break;
    parseShape(r, je, p, name, st);
    checkNode(r, st, p);
    st.friction = r.number(je, p, "friction", st.friction);
    st.restitution = r.number(je, p, "restitution", st.restitution);
    if (je.contains("color")) {
      const mesh::Vec3 c = r.vec(je, p, "color", mesh::Vec3::Zero());
      st.colour = {float(c.x()), float(c.y()), float(c.z())};
    }
    s.statics.push_back(std::move(st));
  }
  if (!r.failed() && !breakable)
    r.fail(j.contains("model") ? "/model/nodes" : "/objects", "every entry is static: there is no object to break");
  if (r.failed()) return bad();
  s.object_path = op;
  const json& jo = *breakable;
  r.allow(jo, op,
          shapeKeysAnd({"shell", "interior_color", "interior_texture", "velocity", "angular_velocity", "seeding",
                        "material", "pd", op == "/object" ? "" : "static"}));
  if (r.failed()) return bad();
  parseShape(r, jo, op, name, s);
  checkNode(r, s, op);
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

  // Material: the scene's, a preset with any of its values overridden; then each object's own.
  s.material = parseMaterial(r, j.contains("material") ? j["material"] : json::object(), "/material", nullptr);
  if (r.failed()) return bad();
  if (jo.contains("material")) s.object_material = parseMaterial(r, jo["material"], op + "/material", &s.material);
  if (jo.contains("pd")) parseObjectPd(r, jo["pd"], op + "/pd", s.object_strike_speed, s.object_refracture_speed);
  for (SceneBreakable& b : s.breakables)
    for (const Entry& e : entries)
      if (e.path == b.json_path) {
        if (e.value.contains("material"))
          b.material = parseMaterial(r, e.value["material"], b.json_path + "/material", &s.material);
        if (e.value.contains("pd"))
          parseObjectPd(r, e.value["pd"], b.json_path + "/pd", b.strike_speed, b.refracture_speed);
      }
  if (r.failed()) return bad();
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

  // Seeding (the scene's, then each object's own over it) and PD.
  {
    const SceneSeeding given =
        parseSeeding(r, j.contains("seeding") ? j["seeding"] : json::object(), "/seeding", SceneSeeding());
    s.pieces = given.pieces, s.seed = given.seed, s.sigma_relative = given.sigma_relative, s.uniform = given.uniform,
    s.max_pieces = given.max_pieces;
    if (jo.contains("seeding")) s.object_seeding = parseSeeding(r, jo["seeding"], op + "/seeding", given);
    for (SceneBreakable& b : s.breakables)
      for (const Entry& e : entries)
        if (e.path == b.json_path && e.value.contains("seeding"))
          b.seeding = parseSeeding(r, e.value["seeding"], b.json_path + "/seeding", given);
  }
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
  if ((!s.node.empty() || s.node_index >= 0) && s.mesh.empty()) r.fail(op + "/node", "needs a mesh file");
  if (!finite(s.rotation_degrees)) r.fail(op + "/rotation", "must be finite");
  if (!finite(s.position))
    r.fail(op + "/position", "must be finite");
  else if (s.position.norm() > kMaxDistance)
    r.fail(op + "/position", "farther than 1000 km");
}

} // namespace

SceneSeeding Scene::seedingOf(std::size_t k) const {
  const std::optional<SceneSeeding>& own = k == 0                   ? object_seeding
                                           : k <= breakables.size() ? breakables[k - 1].seeding
                                                                    : std::nullopt;
  if (own) return *own;
  return {pieces, seed + k, sigma_relative, uniform, max_pieces};
}

const std::optional<sim::Material>& Scene::ownMaterial(std::size_t k) const {
  static const std::optional<sim::Material> none;
  return k == 0 ? object_material : k <= breakables.size() ? breakables[k - 1].material : none;
}

const sim::Material& Scene::materialOf(std::size_t k) const {
  const std::optional<sim::Material>& own = ownMaterial(k);
  return own ? *own : material;
}

double Scene::strikeSpeedOf(std::size_t k) const {
  const std::optional<double>& own = k == 0                   ? object_strike_speed
                                     : k <= breakables.size() ? breakables[k - 1].strike_speed
                                                              : std::nullopt;
  return own.value_or(strike_speed);
}

double Scene::refractureSpeedOf(std::size_t k) const {
  const std::optional<double>& own = k == 0                   ? object_refracture_speed
                                     : k <= breakables.size() ? breakables[k - 1].refracture_speed
                                                              : std::nullopt;
  return own.value_or(refracture_speed);
}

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
    if (s.in_place)
      r.fail("/drop_height", "not with a node that stands where its file puts it: give " + s.object_path +
                                 " a position, or move it in the file");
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
  }
  within("/gravity", s.gravity, kMaxGravity, "stronger than 10,000 m/s^2");
  // Seeding and PD.
  if (!(double(s.pieces) <= kMaxPieces)) r.fail("/seeding/count", "must be a whole number from 1 to 100000");
  if (!(s.max_pieces >= 1 && double(s.max_pieces) <= kMaxPieces))
    r.fail("/seeding/max", "must be a whole number from 1 to 100000");
  if (!positive(s.sigma_relative)) r.fail("/seeding/sigma", "must be positive");
  for (std::size_t k = 0; k < 1 + s.breakables.size(); ++k) {
    const std::optional<SceneSeeding>& own = k == 0 ? s.object_seeding : s.breakables[k - 1].seeding;
    if (!own) continue;
    const std::string op = (k == 0 ? s.object_path : s.breakables[k - 1].json_path) + "/seeding";
    if (!(double(own->pieces) <= kMaxPieces)) r.fail(op + "/count", "must be a whole number from 1 to 100000");
    if (!(own->max_pieces >= 1 && double(own->max_pieces) <= kMaxPieces))
      r.fail(op + "/max", "must be a whole number from 1 to 100000");
    if (!positive(own->sigma_relative)) r.fail(op + "/sigma", "must be positive");
  }
  if (!(s.spacing == 0 || positive(s.spacing))) r.fail("/pd/spacing", "must be positive");
  if (!(s.refracture_speed >= 0 && s.refracture_speed <= kMaxSpeed))
    r.fail("/pd/refracture_speed", "must be zero or more");
  if (s.refracture_speed > 0 && s.mode == sim::PdMode::Volumetric)
    r.fail("/pd/refracture_speed", "needs one point per fragment (mode fragment)");
  // Each object's own material and speeds; the materials of a world's objects within the range one
  // peridynamic phase steps together.
  std::size_t stiffest = 0, softest = 0;
  for (std::size_t k = 0; k < 1 + s.breakables.size(); ++k) {
    const std::string at = k == 0 ? s.object_path : s.breakables[k - 1].json_path;
    if (const std::optional<sim::Material>& own = s.ownMaterial(k)) {
      if (auto v = sim::validate(*own); !v) r.fail(at + "/material", v.message());
      if (own->horizon_factor != s.material.horizon_factor || own->stretch_spread != s.material.stretch_spread ||
          own->compression_alpha != s.material.compression_alpha)
        r.fail(at + "/material", "its horizon factor, spread and alpha must be the scene's /material's");
    }
    // (Only its own speeds: those it takes from /pd are checked there, by that path.)
    const std::optional<double>& strike = k == 0 ? s.object_strike_speed : s.breakables[k - 1].strike_speed;
    const std::optional<double>& again = k == 0 ? s.object_refracture_speed : s.breakables[k - 1].refracture_speed;
    if (strike && !(positive(*strike) && *strike <= kMaxSpeed))
      r.fail(at + "/pd/strike_speed", "must be positive (m/s)");
    if (again && !(*again >= 0 && *again <= kMaxSpeed)) r.fail(at + "/pd/refracture_speed", "must be zero or more");
    if (again && *again > 0 && s.mode == sim::PdMode::Volumetric)
      r.fail(at + "/pd/refracture_speed", "needs one point per fragment (mode fragment)");
    if (s.materialOf(k).bulk_modulus > s.materialOf(stiffest).bulk_modulus) stiffest = k;
    if (s.materialOf(k).bulk_modulus < s.materialOf(softest).bulk_modulus) softest = k;
  }
  if (!r.failed() && s.pd &&
      s.materialOf(softest).bulk_modulus * sim::kWorldStiffnessRange < s.materialOf(stiffest).bulk_modulus) {
    auto at = [&](std::size_t k) { return k == 0 ? s.object_path : s.breakables[k - 1].json_path; };
    r.fail(at(softest) + "/material",
           "its bulk modulus is more than " + std::to_string(int(sim::kWorldStiffnessRange)) + " times below " +
               at(stiffest) + "'s: one peridynamic phase steps every object at the stiffest's step");
  }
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
  std::size_t asked = 0;
  for (std::size_t k = 0; k < 1 + s.breakables.size(); ++k) asked += s.seedingOf(k).pieces;
  if (const std::string why = rigidBudget(s, asked); !why.empty())
    r.fail(asked > 0 ? "/seeding/count" : "/impactors", why);
  if (r.failed()) return {ErrorCode::InvalidArgument, r.error()};
  return Status::ok();
}

std::string modelSceneJson(const std::filesystem::path& model, double ground_height) {
  const json scene = {
      {"description", "The model " + model.filename().string() +
                          ": every mesh node an object where the file puts it, breaking as glass (a node whose "
                          "glTF extras say cleave_static is a static object)"},
      {"model", {{"file", std::filesystem::absolute(model).lexically_normal().string()}}},
      {"material", {{"preset", "glass"}}},
      {"ground", {{"height", ground_height}, {"friction", 0.6}, {"restitution", 0.15}}},
      {"seeding", {{"count", 20}, {"seed", 1}}},
      {"pd", {{"mode", "fragment"}}},
      {"duration", 3},
      {"frame_rate", 60},
      {"outputs", {{"fragments", "obj"}, {"gltf", true}, {"frames", false}}}};
  return scene.dump(2);
}

Result<Scene> loadScene(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  for (char& c : extension) c = char(std::tolower(static_cast<unsigned char>(c)));
  if (extension == ".glb" || extension == ".gltf" || extension == ".dae" || extension == ".fbx" ||
      extension == ".obj") {
    // The ground under its lowest point, in metres (where the file says its unit).
    mesh::LoadOptions lo;
    lo.attributes = false;
    auto loaded = mesh::loadMesh(path.string(), lo);
    if (!loaded) return loaded.status();
    const double unit = loaded->report.frame.metres_per_unit > 0 ? loaded->report.frame.metres_per_unit : 1.0;
    return parseScene(modelSceneJson(path, unit * mesh::vertexBounds(loaded->mesh).min.z()), path);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return {ErrorCode::NotFound, path.string() + ": cannot open the scene"};
  std::stringstream text;
  text << in.rdbuf();
  return parseScene(text.str(), path);
}

namespace {

// place, check, shatter, simulate, render, export, report: each stage in scene_run.cpp (the first
// four) or scene_output.cpp (the pictures and files).
Result<SceneResult> runSceneHere(const Scene& s, const SceneRunOptions& ro) {
  // A scene made in code is held to what a scene file is.
  if (Status valid = validate(s); !valid) return valid;
  scene_run::SceneRun run(s, ro);
  // The output folder, refused or locked before any work; written under a hidden sibling and swapped
  // into place once report.json is written.
  if (!ro.out_dir.empty()) {
    auto begun = detail::StagedFolder::begin(ro.out_dir, "run " + run.file);
    if (!begun) return begun.status();
    run.staged.emplace(std::move(begun).value());
    run.out_dir = run.staged->path();
  }
  for (Status (*stage)(scene_run::SceneRun&) :
       {scene_run::placeObjects, scene_run::checkStart, scene_run::shatterObjects, scene_run::simulate,
        scene_run::renderFrames, scene_run::exportFiles, scene_run::writeReport})
    if (Status st = stage(run); !st) return st;
  run.out.shatter = std::move(run.sr);
  return std::move(run.out);
}

} // namespace

Result<SceneResult> runScene(const Scene& scene, const SceneRunOptions& options) {
  if (options.threads < 0) return {ErrorCode::InvalidArgument, "a negative thread count"};
  if (options.threads == 0) return runSceneHere(scene, options);
  tbb::task_arena arena(options.threads);
  return arena.execute([&] { return runSceneHere(scene, options); });
}

} // namespace cleave

#include "scene_run.hpp"

#include "scene_common.hpp"

#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/sim/bonds.hpp>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace cleave::scene_run {

using namespace scene_detail;

namespace {

// Sizes the grids and solvers are made for, m: an object's largest extent.
constexpr double kMinSize = 1e-4, kMaxSize = 1e4;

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
  if (s.in_place) { // the file's own coordinates: no move of the box's centre
    const mesh::Vec3 shift = done->transform.translation();
    for (mesh::Vec3& v : done->mesh.vertices) v -= shift;
    done->transform.translation().setZero();
  }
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

// The triangles of `whole` that shape `st`'s node holds (its parts), with only the vertices they use;
// their source ids stay the file's. NotFound when no part is that node's.
Result<mesh::TriangleMesh> nodeOf(const mesh::TriangleMesh& whole, const std::vector<mesh::MeshPart>& parts,
                                  const SceneShape& st) {
  mesh::TriangleMesh out;
  std::vector<std::uint32_t> index(whole.vertices.size(), UINT32_MAX);
  for (const mesh::MeshPart& p : parts) {
    if (st.node_index >= 0 ? p.node_index != std::uint32_t(st.node_index) : p.node != st.node) continue;
    for (std::size_t k = p.first_triangle;
         k < std::size_t(p.first_triangle) + p.triangle_count && k < whole.triangles.size(); ++k) {
      mesh::Triangle tri = whole.triangles[k];
      for (std::uint32_t& v : tri) {
        if (index[v] == UINT32_MAX) {
          index[v] = std::uint32_t(out.vertices.size());
          out.vertices.push_back(whole.vertices[v]);
        }
        v = index[v];
      }
      out.triangles.push_back(tri);
      if (k < whole.source.size()) out.source.push_back(whole.source[k]);
    }
  }
  if (out.triangles.empty())
    return Status(ErrorCode::NotFound, st.node_index >= 0 ? "no mesh node #" + std::to_string(st.node_index)
                                                          : "no mesh node named '" + st.node + "'");
  return out;
}

// A placement's failure is prefixed with `placing` ("FILE: " for the object; the reader's own
// failures name the mesh file).
// `cache` (optional) keeps every file read, so that a scene of many copies of one model (a shelf of
// glasses) reads it once; the reader's notes are told the first time only.
Result<PlacedShape> loadShape(const SceneShape& st, const std::string& placing = {},
                              std::optional<double> drop_height = {}, double ground_height = 0,
                              MeshCache* cache = nullptr) {
  PlacedShape out;
  mesh::TriangleMesh raw;
  std::vector<mesh::MeshPart> parts;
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
    parts = std::move(loaded->report.parts);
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
  if (!st.node.empty() || st.node_index >= 0) {
    auto picked = nodeOf(out.mesh, parts, st);
    if (!picked) return Status(picked.status().code(), st.mesh.string() + ": " + picked.status().message());
    out.mesh = std::move(picked).value();
    out.notes.push_back("node " + (st.node.empty() ? "#" + std::to_string(st.node_index) : st.node) + " of the file");
  }
  return out;
}

// A static object loaded (or made) and placed in the scene, in metres; `notes` gets what loading found.
// A static object loaded (or made) and placed in the scene, in metres; `notes` gets what loading found.
Result<mesh::TriangleMesh> loadStatic(const SceneStatic& st, std::vector<std::string>& notes) {
  auto made = loadShape(st);
  if (!made) return made.status();
  for (std::string& n : made->warnings) notes.push_back(std::move(n));
  return std::move(made->mesh);
}

// The lattice spacing that gives about `target` points in a solid of volume V.
double spacingFor(double volume, std::size_t target) { return std::cbrt(volume / double(target)); }

} // namespace

SceneRun::SceneRun(const Scene& scene, const SceneRunOptions& options)
    : s(scene), ro(options), file(scene.file.empty() ? std::string("scene") : scene.file.string()) {}

Status placeObjects(SceneRun& run) {
  const Scene& s = run.s;
  if (!run.progress("load", 0)) return run.cancelled();
  auto t = Clock::now();
  run.world = isWorld(s);
  {
    auto first = loadShape(s, run.file + ": ", s.drop_height, s.ground ? s.ground->height : 0.0, &run.meshes_read);
    if (!first) return first.status();
    run.objects.push_back({s.object_path, s.mesh.empty() ? std::filesystem::path(s.primitive) : s.mesh, s.mesh.empty(),
                           std::move(first).value(), s.shell, s.velocity, s.angular_velocity});
  }
  for (const SceneBreakable& b : s.breakables) {
    auto made = loadShape(b, {}, {}, 0, &run.meshes_read);
    if (!made) return run.refused(made.status().code(), b.json_path, made.status().message());
    run.objects.push_back({b.json_path, b.mesh.empty() ? std::filesystem::path(b.primitive) : b.mesh, b.mesh.empty(),
                           std::move(made).value(), b.shell, b.velocity, b.angular_velocity});
  }
  std::string note;
  for (std::size_t i = 0; i < run.objects.size(); ++i) {
    const Breaking& o = run.objects[i];
    note += (i ? "; " : "") + (run.objects.size() > 1 ? o.path + ": " : std::string()) +
            std::to_string(o.placed.mesh.triangleCount()) + " triangles" +
            (o.primitive ? " (" + o.name.string() + ")" : " from " + o.name.string());
    for (const std::string& n : o.placed.notes) note += "; " + n;
    for (const std::string& w : o.placed.warnings) run.out.warnings.push_back(w);
  }
  run.record({"load", true, since(t), -1, "", note});
  if (!run.progress("load", 1)) return run.cancelled();

  // The static objects.
  t = Clock::now();
  for (const SceneStatic& st : s.statics) {
    std::vector<std::string> static_notes;
    auto made = loadStatic(st, static_notes);
    if (!made) return run.refused(made.status().code(), st.json_path, made.status().message());
    for (std::string& n : static_notes) run.out.warnings.push_back(run.file + ": " + st.json_path + ": " + n);
    run.statics.push_back(std::move(made).value());
  }
  if (!s.statics.empty()) {
    std::string what = std::to_string(run.statics.size()) + " static objects:";
    for (std::size_t k = 0; k < run.statics.size(); ++k) {
      const mesh::Aabb b = mesh::vertexBounds(run.statics[k]);
      char text[200];
      const SceneStatic& st = s.statics[k];
      std::snprintf(text, sizeof text, " (%zu triangles, %.3g x %.3g x %.3g m)", run.statics[k].triangleCount(),
                    b.extent().x(), b.extent().y(), b.extent().z());
      what += (k ? "; " : " ") + (st.mesh.empty() ? st.primitive : st.mesh.filename().string()) +
              (st.node.empty() ? std::string() : "#" + st.node) + text;
    }
    run.record({"statics", true, since(t), -1, "", what});
  }

  // Thrown meshes and primitives, placed as a static object is (their box's centre at `position`).
  run.thrown_meshes.resize(s.impactors.size());
  for (std::size_t k = 0; k < s.impactors.size(); ++k) {
    if (!thrownImpactor(s, k)) continue;
    const std::string path = "/impactors/" + std::to_string(k);
    std::vector<std::string> shape_notes;
    auto made = loadStatic(s.impactor_shapes[k], shape_notes);
    if (!made) return run.refused(made.status().code(), path, made.status().message());
    for (std::string& nt : shape_notes) run.out.warnings.push_back(run.file + ": " + path + ": " + nt);
    run.thrown_meshes[k] = std::move(made).value();
  }
  return Status::ok();
}

Status checkStart(SceneRun& run) {
  const Scene& s = run.s;
  const std::vector<Breaking>& objects = run.objects;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    // Sizes the grids and solvers are made for: from 0.1 mm to 10 km.
    const mesh::Aabb object_box = mesh::vertexBounds(objects[i].placed.mesh);
    const double extent = object_box.extent().maxCoeff();
    if (!(extent >= kMinSize && extent <= kMaxSize)) {
      char text[160];
      std::snprintf(text, sizeof text, "its largest extent, %.3g m, is outside 0.1 mm to 10 km", extent);
      return run.refused(ErrorCode::InvalidArgument, objects[i].path, text);
    }
    // Each object must start on or above the ground.
    if (s.ground) {
      const double low = object_box.min.z();
      if (low < s.ground->height - 1e-6 * object_box.diagonal())
        return run.refused(ErrorCode::InvalidArgument, "/ground/height",
                           run.objectName(i) + " starts below the ground (its lowest point is " +
                               std::to_string(s.ground->height - low) + " m under it)");
    }
  }
  // No object starts inside another (touching is resting on it): each one's box centre and up to 64
  // of its vertices, by the other's winding number (1 inside; 0.5 on its surface).
  for (std::size_t i = 0; i < objects.size(); ++i)
    for (std::size_t j = 0; j < objects.size(); ++j) {
      if (i == j || boxGap(objects[i].placed.mesh, objects[j].placed.mesh) > 0) continue;
      if (probedInside(objects[i].placed.mesh, objects[j].placed.mesh, kInsideWinding))
        return run.refused(ErrorCode::InvalidArgument, objects[j].path, "starts inside " + objects[i].path);
    }
  // Impactors must start clear of every object. A ball is swept against it (each on its own, in
  // parallel: every test scans the object's triangles; the first one inside, in order, is named); a
  // thrown mesh that starts wholly inside touches none of its surface, so its box's centre and up to 64
  // of its vertices are tested by the object's winding number (firstContact refuses one that touches).
  for (std::size_t i = 0; i < objects.size(); ++i) {
    std::vector<char> inside(s.impactors.size(), 0);
    const mesh::SphereImpactTarget target(objects[i].placed.mesh);
    tbb::parallel_for(std::size_t(0), s.impactors.size(), [&](std::size_t k) {
      if (thrownImpactor(s, k)) {
        inside[k] = probedInside(objects[i].placed.mesh, run.thrown_meshes[k], 0.5);
        return;
      }
      const sim::EventImpactor& b = s.impactors[k];
      const mesh::Vec3 dir = b.velocity.norm() > 0 ? mesh::Vec3(b.velocity) : mesh::Vec3::UnitX();
      auto hit = target.predict(b.position, b.radius, dir);
      inside[k] = hit && hit->overlapping;
    });
    for (std::size_t k = 0; k < s.impactors.size(); ++k)
      if (inside[k])
        return run.refused(ErrorCode::InvalidArgument, "/impactors/" + std::to_string(k),
                           "inside or touching " + run.objectName(i) + " at time 0");
  }
  return Status::ok();
}

namespace {

// The event's options from the scene: its bodies are added by the shatter.
sim::EventOptions eventOptions(SceneRun& run) {
  const Scene& s = run.s;
  sim::EventOptions eo;
  // (A world's bodies each take their own where they have one: sim::EventBody::material.)
  eo.material = run.world ? s.material : s.materialOf(0);
  eo.gravity = s.gravity;
  eo.velocity = s.velocity;
  eo.ground = s.ground;
  eo.impactors = s.impactors;
  for (std::size_t k = 0; k < s.impactors.size(); ++k)
    if (thrownImpactor(s, k)) {
      eo.impactors[k].mesh = &run.thrown_meshes[k];
      eo.impactors[k].position = mesh::vertexBounds(run.thrown_meshes[k]).center();
    }
  for (std::size_t k = 0; k < run.statics.size(); ++k)
    eo.colliders.push_back({&run.statics[k], s.statics[k].friction, s.statics[k].restitution});
  eo.mode = s.mode;
  eo.seed = s.seed;
  eo.duration = s.duration;
  eo.frame_rate = s.frame_rate;
  eo.pd = s.pd;
  eo.refracture_speed = run.world ? s.refracture_speed : s.refractureSpeedOf(0);
  eo.strike_speed = s.strike_speed;
  return eo;
}

// Each object's own first contact with the ground, the static objects and the impactors (in a world,
// as if the other objects were not there: it only places the seeds), into run.contacts ("impact").
Status firstContacts(SceneRun& run) {
  const Scene& s = run.s;
  const auto t = Clock::now();
  std::string note;
  for (std::size_t i = 0; i < run.objects.size(); ++i) {
    const Breaking& o = run.objects[i];
    sim::EventOptions alone = run.eo;
    alone.velocity = o.velocity;
    auto contact = sim::firstContact(o.placed.mesh, alone);
    const std::string who = run.objects.size() > 1 ? o.path + ": " : "";
    if (!contact) {
      std::string message = contact.status().message();
      // A collider's refusal names it by its place in the scene.
      for (std::size_t k = 0; k < run.statics.size(); ++k) {
        const std::string name = "static collider " + std::to_string(k);
        if (const auto at = message.find(name); at != std::string::npos)
          message.replace(at, name.size(), "the static object " + s.statics[k].json_path);
      }
      return Status(contact.status().code(), run.file + ": " + who + message);
    }
    const std::string what = contact->collider >= 0
                                 ? "the static object " + s.statics[std::size_t(contact->collider)].json_path
                             : contact->impactor < 0 ? std::string("the ground")
                                                     : "impactor " + std::to_string(contact->impactor);
    note += (note.empty() ? "" : "; ") + who;
    note += contact->time < 0
                ? "nothing is hit: uniform seeds"
                : what + " at " + std::to_string(contact->time) + " s, " + std::to_string(contact->speed) + " m/s";
    if (contact->resting_on >= 0)
      note += "; the object stands on the static object " + s.statics[std::size_t(contact->resting_on)].json_path;
    run.contacts.push_back(*contact);
  }
  if (run.world)
    note += run.lazy ? " (a world of bodies: each object is cut where it is first struck, its seeds placed around "
                       "the strike; these contacts, each as if the object were alone, only check the start)"
                     : " (a world of bodies: the seeds are placed by each object's own first contact, as if alone)";
  run.record({"impact", true, since(t), 0, "exact (closed form and swept sphere)", note});
  return Status::ok();
}

sim::EventFragment eventFragment(const volume::ShatterFragment& f) {
  return {&f.fragment.mesh, f.volume, f.mass.mass, f.mass.centroid, f.mass.inertia};
}

// Object i whole, as one fragment: its mesh welded, when that bounds a solid.
std::optional<volume::ShatterFragment> wholeFragment(const SceneRun& run, std::size_t i) {
  auto welded = mesh::repair(run.objects[i].placed.mesh);
  if (!welded || !mesh::edgeTopology(welded->mesh).closed) return std::nullopt;
  auto mp = mesh::massProperties(welded->mesh, run.s.materialOf(i).density);
  if (!mp || !(mp->volume > 0)) return std::nullopt;
  volume::ShatterFragment w;
  w.fragment.mesh = std::move(welded->mesh);
  w.fragment.cap.assign(w.fragment.mesh.triangleCount(), 0);
  w.fragment.uv.assign(w.fragment.mesh.triangleCount(), std::array<float, 6>{});
  w.mass = mp.value();
  w.volume = w.level_set_volume = mp->volume;
  w.closed = true;
  return w;
}

} // namespace

Status SceneRun::cutObject(std::size_t i, std::optional<mesh::Vec3> point, double speed, const std::string& when) {
  const Breaking& o = objects[i];
  ShatterRequest rq;
  rq.mesh = o.name;
  rq.object = o.placed.mesh;
  rq.attributes = o.placed.attributes;
  const SceneSeeding seeding = s.seedingOf(i); // each object its own draw
  rq.pieces = seeding.pieces;
  rq.seed = seeding.seed;
  rq.sigma_relative = seeding.sigma_relative;
  rq.uniform = seeding.uniform;
  rq.max_pieces = seeding.max_pieces;
  rq.material_values = s.materialOf(i);
  rq.shell = o.shell;
  if (point) {
    rq.impact_point = *point;
    rq.impact_speed = speed;
  }
  rq.progress = ro.progress; // "level set" and "shatter"
  auto shattered = runShatter(rq);
  if (!shattered)
    return objects.size() > 1 ? refused(shattered.status().code(), o.path, shattered.status().message())
                              : shattered.status();
  if (shattered->shatter.fragments.empty())
    return refused(ErrorCode::Degenerate, o.path, "the object gave no fragment");
  for (const std::string& w : shattered->warnings) out.warnings.push_back(w);
  for (StageRecord st : shattered->stages)
    if (st.name != "write") {
      if (objects.size() > 1 || !when.empty()) st.name += " (" + o.path + when + ")";
      record(st);
    }
  parts[i].cut = std::make_unique<ShatterJobResult>(std::move(shattered).value());
  return Status::ok();
}

void SceneRun::assemble() {
  fragment_object.clear();
  source_offset.clear();
  if (objects.size() == 1 && parts[0].cut) {
    source_offset = {0};
    sr = std::move(parts[0].cut->shatter);
    fractured = std::move(parts[0].cut->object);
    solid = parts[0].cut->solid;
    attributes = objects[0].placed.attributes;
    fragment_object.assign(sr.fragments.size(), 0);
    return;
  }
  // Body by body: each body's cut, or its whole mesh where it was never cut. Their source ids follow
  // their object's faces into the one table, their cells the others'.
  sr = volume::ShatterResult();
  fractured = mesh::TriangleMesh();
  const bool any_attributes =
      std::any_of(objects.begin(), objects.end(), [](const Breaking& o) { return o.placed.attributes->any(); });
  attributes = std::make_shared<mesh::SurfaceAttributes>();
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const Breaking& o = objects[i];
    const std::size_t faces =
        any_attributes ? mesh::appendAttributes(*attributes, *o.placed.attributes, o.placed.mesh) : 0;
    source_offset.push_back(faces);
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
}

Status shatterObjects(SceneRun& run) {
  const Scene& s = run.s;
  run.eo = eventOptions(run);
  // In a world that moves and breaks, each closed object is cut lazily, where it is first struck (its
  // whole mesh until then, and for good where nothing strikes it); the others now, seeded by their own
  // first contact as if alone. The fragments of all follow each other, object by object
  // (sim::EventOptions::bodies), and their attributes are one table.
  run.lazy = run.world && s.motion && s.pd;
  if (Status st = firstContacts(run); !st) return st;
  run.parts.resize(run.objects.size());
  for (std::size_t i = 0; i < run.objects.size(); ++i) {
    sim::EventBody body;
    body.velocity = run.objects[i].velocity;
    body.angular_velocity = run.objects[i].angular_velocity;
    body.name = run.objects[i].path;
    body.material = s.ownMaterial(i);
    body.strike_speed = s.strikeSpeedOf(i);
    body.refracture_speed = s.refractureSpeedOf(i);
    if (run.lazy) {
      if (auto whole = wholeFragment(run, i)) {
        run.parts[i].whole = std::move(whole);
        body.whole = true;
        body.members.push_back(std::uint32_t(run.frags.size()));
        run.frags.push_back(eventFragment(*run.parts[i].whole));
        ++run.whole_count;
        run.eo.bodies.push_back(std::move(body));
        continue;
      }
      run.out.warnings.push_back(run.file + ": " + run.objects[i].path +
                                 ": not a closed solid as it is: cut now, at its own first contact, not where it "
                                 "is struck");
    }
    std::optional<mesh::Vec3> at;
    if (run.contacts[i].time >= 0) at = run.contacts[i].point_on_object;
    if (Status st = run.cutObject(i, at, run.contacts[i].speed, ""); !st) return st;
    for (const volume::ShatterFragment& f : run.parts[i].cut->shatter.fragments) {
      body.members.push_back(std::uint32_t(run.frags.size()));
      run.frags.push_back(eventFragment(f));
    }
    run.eo.bodies.push_back(std::move(body));
  }
  if (!run.world) run.eo.bodies.clear(); // one object: its flight in closed form
  if (run.lazy && run.whole_count > 0) {
    run.eo.cut = [&run](std::size_t body, const mesh::Vec3& point, const mesh::Vec3&,
                        double speed) -> Result<std::vector<sim::EventFragment>> {
      char when[64];
      std::snprintf(when, sizeof when, ", struck at %.3g m/s", speed);
      if (Status st = run.cutObject(body, point, speed, when); !st) return st;
      std::vector<sim::EventFragment> cut;
      for (const volume::ShatterFragment& f : run.parts[body].cut->shatter.fragments) cut.push_back(eventFragment(f));
      return cut;
    };
  } else { // every object is cut: the event takes its fragments from the one result
    run.assemble();
    for (std::size_t f = 0; f < run.frags.size(); ++f) run.frags[f] = eventFragment(run.sr.fragments[f]);
  }
  const std::size_t n = run.frags.size();
  if (const std::string why = rigidBudget(s, n); !why.empty())
    return run.refused(ErrorCode::InvalidArgument, "/seeding",
                       "the shatter made " + std::to_string(n) + " fragments; " + why + " (or set /seeding/max)");
  return Status::ok();
}

namespace {

// The volumetric mode's lattice points inside the level set, each owned by its Voronoi cell's
// fragment, into run.eo.points ("network", timed from `t`).
Status volumetricPoints(SceneRun& run, Clock::time_point t) {
  const Scene& s = run.s;
  const volume::ShatterResult& sr = run.sr;
  const std::size_t n = sr.fragments.size();
  double volume = 0;
  for (const auto& f : sr.fragments) volume += f.volume;
  const double h = s.spacing > 0 ? s.spacing : spacingFor(volume, s.points);
  mesh::Aabb box;
  for (const mesh::Vec3& v : run.fractured.vertices) box.extend(v);
  if (Status budget = pointBudget(latticeBound(box.extent(), h)); !budget)
    return run.refused(ErrorCode::InvalidArgument, "/pd/spacing", budget.message());
  if (latticeBound(box.extent(), h) > 20 * kMaxPoints)
    return run.refused(ErrorCode::InvalidArgument, "/pd/spacing", "too fine for the object's size");
  // A point belongs to its Voronoi cell's fragment. Where the cell's piece fell apart into several
  // solids, each its own fragment, it belongs to the one whose surface winds around it most: w is 1
  // inside exactly one of them, and near a surface, where the level set and the exact fragments differ
  // by up to a voxel, the largest w is the nearest solid. (Giving all of a split cell's points to one
  // of its solids left the other with one point of its whole mass at its centroid: the volumetric
  // bunny's stable step fell 20-fold.)
  std::vector<std::vector<std::uint32_t>> fragments_of_cell(sr.cell_seeds.size());
  for (std::size_t f = 0; f < n; ++f) fragments_of_cell[sr.fragments[f].cell].push_back(std::uint32_t(f));
  const NearestSeed nearest(sr.cell_seeds);
  const volume::LevelSet& level_set = *run.solid;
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
  if (!pts) return run.named(pts.status());
  run.eo.points = std::move(pts).value();
  run.record({"network", true, since(t), -1, "",
              std::to_string(run.eo.points.size()) + " lattice points at h = " + std::to_string(h) +
                  " m inside the level set, owned by their Voronoi cell's fragment (by the winding number where the "
                  "cell split into solids); bonds are made at contact"});
  return Status::ok();
}

// Each fragment's final pose, speed, piece and lowest point, into run.out.fragments.
void fragmentResults(SceneRun& run) {
  const double ground_h = run.s.ground ? run.s.ground->height : 0.0;
  const volume::ShatterResult& sr = run.sr;
  const std::optional<sim::EventResult>& ev = run.out.event;
  for (std::size_t f = 0; f < sr.fragments.size(); ++f) {
    SceneFragment sf;
    sf.id = f;
    sf.object = run.fragment_object[f];
    sf.volume = sr.fragments[f].volume;
    sf.mass = sr.fragments[f].mass.mass;
    const mesh::Vec3 c = sr.fragments[f].mass.centroid;
    sim::Pose pose{c, Eigen::Quaterniond::Identity()};
    if (ev) {
      pose = ev->final_pose[f];
      sf.piece = ev->piece[f];
      sf.final_speed = ev->final_velocity[f].norm();
    } else {
      sf.piece = std::uint32_t(f);
    }
    sf.final_position = pose.position;
    sf.final_rotation = pose.rotation;
    double low = HUGE_VAL;
    for (const mesh::Vec3& v : sr.fragments[f].fragment.mesh.vertices)
      low = std::min(low, (pose.rotation * (v - c) + pose.position).z());
    sf.lowest_point = low - ground_h;
    run.out.fragments.push_back(sf);
  }
}

} // namespace

Status simulate(SceneRun& run) {
  const Scene& s = run.s;
  if (!s.motion) {
    run.skipped("network", "no motion asked for (shatter only)");
    for (const char* ph : {"flight", "peridynamics", "rigid"}) run.skipped(ph, "no motion asked for (shatter only)");
    fragmentResults(run);
    return Status::ok();
  }
  const auto t = Clock::now();
  if (s.pd && s.mode == sim::PdMode::Volumetric) {
    if (Status st = volumetricPoints(run, t); !st) return st;
  } else if (s.pd) {
    run.record(
        {"network", true, since(t), -1, "",
         std::to_string(run.frags.size()) + " points, one per fragment at its centroid; bonds are made at contact"});
  } else {
    run.skipped("network", "pd mode none: the object stays whole");
  }
  const bool late_cuts = run.lazy && run.whole_count > 0;
  mesh::TriangleMesh whole_world; // the objects as they start (a world's bodies)
  if (late_cuts)
    for (const sim::EventFragment& f : run.frags) appendMesh(whole_world, *f.mesh);
  auto ev = sim::simulateEvent(run.frags, late_cuts ? whole_world : run.fractured, run.eo, run.ro.progress);
  if (!ev) return run.named(ev.status());
  if (late_cuts) {
    run.assemble();
    if (ev->final_pose.size() != run.sr.fragments.size())
      return Status(ErrorCode::Degenerate, run.file + ": internal: fragments lost in the event");
  }
  for (const sim::PhaseRecord& ph : ev->phases)
    run.record({ph.name, ph.ran, ph.seconds, ph.error, ph.error_kind, ph.summary});
  for (const std::string& nt : ev->notes) run.out.warnings.push_back(run.file + ": " + nt);
  run.out.event = std::move(ev).value();
  fragmentResults(run);
  return Status::ok();
}

} // namespace cleave::scene_run

/// @file scene_run.hpp
/// @brief Internal to src/lib: runScene's stages and the state they hand each other. runScene reads
///        as place, check, shatter, simulate, render, export, report (scene.cpp); the first four are
///        in scene_run.cpp, the last three, which make pictures and write files, in scene_output.cpp.
///        Every stage returns a one-line failure that names the scene file, and appends its StageRecord
///        to SceneRun::out.stages.
#pragma once

#include "staged_folder.hpp"

#include <cleave/mesh/files.hpp>
#include <cleave/scene.hpp>
#include <cleave/shatter_job.hpp>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace cleave::scene_run {

using Clock = std::chrono::steady_clock;
/// Seconds since `t`.
inline double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// Volumetric PD points a scene may ask for (`pd.points`).
constexpr double kMaxPoints = 5e6;

/// Empty when the scene's `pieces` and impactors, stepped as rigid bodies for its duration, fit the
/// rigid phase's budget; otherwise why not, in words (scene.cpp; validate and the shatter use it).
std::string rigidBudget(const Scene& s, std::size_t pieces);
/// Whether impactor k is a thrown mesh or primitive (Scene::impactor_shapes), not a ball.
bool thrownImpactor(const Scene& s, std::size_t k);
/// Whether the scene is a world of bodies (sim::EventOptions::bodies): further objects that break, or
/// an object that spins from the start (the flight in closed form does not turn).
bool isWorld(const Scene& s);

/// A shape loaded (or made) and placed in the scene, in metres, with its surface attributes placed
/// the same way (empty for a primitive).
struct PlacedShape {
  mesh::TriangleMesh mesh;
  std::shared_ptr<mesh::SurfaceAttributes> attributes = std::make_shared<mesh::SurfaceAttributes>();
  std::vector<std::string> notes;    ///< what loading and placing chose (the file's axes, its unit)
  std::vector<std::string> warnings; ///< what the reader found, each naming the file
};

/// Every mesh file read by a run, so that a scene of many copies of one model reads it once.
using MeshCache = std::map<std::filesystem::path, mesh::LoadedMesh>;

/// An object that breaks, placed: the scene's object, then each SceneBreakable.
struct Breaking {
  std::string path;           ///< its JSON path, for messages
  std::filesystem::path name; ///< its mesh file, or its primitive's name
  bool primitive = false;
  PlacedShape placed;
  double shell = 0;
  mesh::Vec3 velocity = mesh::Vec3::Zero(), angular_velocity = mesh::Vec3::Zero();
};

/// An object's fragments: its cut, once cut; its whole mesh, while it is not (lazy cutting).
struct Parts {
  std::unique_ptr<ShatterJobResult> cut;
  std::optional<volume::ShatterFragment> whole;
};

/// What the stages hand each other, in the order they fill it. Not copyable: the event's cutter
/// (EventOptions::cut) points back at it.
struct SceneRun {
  SceneRun(const Scene& scene, const SceneRunOptions& options);
  SceneRun(const SceneRun&) = delete;
  SceneRun& operator=(const SceneRun&) = delete;

  const Scene& s;
  const SceneRunOptions& ro;
  std::string file; ///< the scene file's name, or "scene"
  SceneResult out;
  Clock::time_point started = Clock::now();
  std::optional<detail::StagedFolder> staged; ///< the output folder, written under a hidden sibling
  std::filesystem::path out_dir;              ///< where files go until staged commits; empty: none

  // place
  bool world = false; ///< a world of bodies (isWorld)
  std::vector<Breaking> objects;
  MeshCache meshes_read;
  std::vector<mesh::TriangleMesh> statics;       ///< per Scene::statics, placed
  std::vector<mesh::TriangleMesh> thrown_meshes; ///< per impactor: its mesh when thrown, else empty
  // shatter
  sim::EventOptions eo;
  std::vector<sim::FirstContact> contacts; ///< per object, as if it were alone
  bool lazy = false;                       ///< objects cut where they are first struck
  std::vector<Parts> parts;                ///< per object
  std::vector<sim::EventFragment> frags;   ///< the event's fragments, body by body
  std::size_t whole_count = 0;             ///< objects left whole for a lazy cut
  // simulate (and, without lazy cutting, shatter): the fragments as one result, body by body
  volume::ShatterResult sr;
  mesh::TriangleMesh fractured; ///< the repaired objects as one mesh
  std::shared_ptr<const volume::LevelSet> solid;
  std::shared_ptr<mesh::SurfaceAttributes> attributes; ///< indexed by the fragments' source ids
  std::vector<std::size_t> fragment_object;            ///< per fragment of `sr`: its object
  std::vector<std::size_t> source_offset;              ///< per object: what its source ids moved by into `attributes`
  // render
  std::vector<std::pair<std::size_t, std::vector<std::uint8_t>>> pngs; ///< frame index, PNG bytes
  /// The asset's look at every fragment corner (sampleAttributes of `sr`), made once for the frames,
  /// event.glb and the fragment files (scene_output.cpp's cornersOf).
  std::optional<std::vector<mesh::CornerAttributes>> corners;

  void record(StageRecord st) { out.stages.push_back(std::move(st)); }
  void skipped(const char* name, const std::string& why) { record({name, false, 0, -1, "", why}); }
  /// `st` with the scene file's name in front.
  Status named(const Status& st) const { return Status(st.code(), file + ": " + st.message()); }
  /// A failure at JSON path `path` of the scene file.
  Status refused(ErrorCode code, const std::string& path, const std::string& what) const {
    return Status(code, file + ": " + path + ": " + what);
  }
  bool progress(std::string_view stage, double f) const { return reportProgress(ro.progress, stage, f); }
  Status cancelled() const { return Status(ErrorCode::Cancelled, file + ": cancelled"); }
  /// The name of object i in messages: its JSON path in a world, "the object" alone.
  std::string objectName(std::size_t i) const {
    return objects.size() > 1 ? objects[i].path : std::string("the object");
  }
  /// Cuts object i around `point` (on it at time 0; none: uniform seeds) at `speed` into parts[i];
  /// `when` names a lazy cut's strike in the stage names.
  Status cutObject(std::size_t i, std::optional<mesh::Vec3> point, double speed, const std::string& when);
  /// sr, fractured, solid, attributes and fragment_object from `parts`, object by object.
  void assemble();
};

/// Loads (or makes) and places every object, static object and thrown mesh ("load", "statics").
Status placeObjects(SceneRun& run);
/// Refuses a start that cannot be simulated: a size out of range, an object below the ground or inside
/// another, an impactor inside or touching an object.
Status checkStart(SceneRun& run);
/// The event's options, each object's first contact ("impact") and the pre-fracture: each object cut
/// now, or left whole to be cut where it is first struck.
Status shatterObjects(SceneRun& run);
/// The network ("network") and the event (its phases' records), then the per-fragment results.
Status simulate(SceneRun& run);
/// The frames, rendered into memory ("render").
Status renderFrames(SceneRun& run);
/// The fragment files, event.glb, the frames, event.mp4 and the OBJ sequence ("export").
Status exportFiles(SceneRun& run);
/// report.json, in memory and in the output folder, which it then commits.
Status writeReport(SceneRun& run);

} // namespace cleave::scene_run

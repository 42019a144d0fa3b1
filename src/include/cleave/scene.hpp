/// @file scene.hpp
/// @brief The fracture event as one call: a scene (JSON) in, a result and its files out.
///
/// The world is z-up, in metres, seconds and kilograms. A scene names the object (a mesh file or a
/// primitive), where it is and how it moves, its material, the ground and impactors, the seeding, the
/// PD resolution, the duration and frame rate, and the outputs. `cleave run SCENE` runs it; the keys
/// are listed in README.md ("Scenes"). Only the stages the outputs need run: without motion no bond
/// network is built, without frames no GL context is opened, without a ground nothing touches one.
///
/// The same stages are callable one by one for users who want their own loop: mesh::place
/// (mesh/primitives.hpp), Shatterer (shatterer.hpp), sim::toEventFragments and sim::simulateEvent
/// (sim/event.hpp), Renderer (render.hpp), writeGlb (gltf.hpp); src/examples/ shows them.
#pragma once

#include <cleave/inspect.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/render.hpp>
#include <cleave/sim/event.hpp>
#include <cleave/volume/shatter.hpp>

#include <array>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace cleave {

/// What an object of a scene is and where it goes: a mesh file or a primitive, scaled, turned and
/// placed (the object, a static object, a further object that breaks and a thrown mesh share these
/// keys).
struct SceneShape {
  std::filesystem::path mesh;                    ///< empty with a primitive
  std::string primitive;                         ///< "box", "sphere", "cylinder" (empty with a mesh)
  mesh::Vec3 box_size = mesh::Vec3::Constant(1); ///< m, box
  double radius = 0.5, height = 1;               ///< m, sphere and cylinder (axis z)
  double size = 0;                               ///< m: scale the mesh so its largest extent is this (0: `scale`)
  double scale = 1;                              ///< mesh units to metres
  /// The mesh file's up axis ("+x", "-x", "+y", "-y", "+z", "-z"), overriding what its format says
  /// (mesh::FileFrame: glTF and Collada are y up, FBX names its own, others are taken as z up);
  /// empty: the file's own. Turned to the world's +z before `rotation_degrees`.
  std::string up;
  mesh::Vec3 rotation_degrees = mesh::Vec3::Zero(); ///< about x, then y, then z
  mesh::Vec3 position = mesh::Vec3::Zero();         ///< m, the bounding box's centre
  /// One scene node of the mesh file (a glTF, Collada, FBX or OBJ node: mesh::MeshPart::node), by its
  /// name, or by `node_index` (its place among the file's nodes that hold meshes, from 0) where that is
  /// >= 0; both empty: the whole file. The placement above then applies to the whole file, so that the
  /// nodes of one file given with the same keys keep their places relative to each other.
  std::string node;
  int node_index = -1;
  /// Keep the file's own coordinates (in metres, turned up, scaled and rotated about the file's
  /// origin) instead of moving the bounding box's centre to `position`: a node given without a
  /// position stands where its file puts it.
  bool in_place = false;
};

/// A static object: a collider that never moves or breaks (a table, a shelf, stairs, a floor made of a
/// mesh). It is placed the way the object is (the same keys, in `objects` with "static": true) and is
/// met by the flight, the PD phase and the rigid phase (sim::EventCollider). Any soup will do.
struct SceneStatic : SceneShape {
  double friction = 0.5, restitution = 0.2;
  std::array<float, 3> colour = {0.62f, 0.50f, 0.38f}; ///< linear RGB in the frames (a light wood)
  std::string json_path;                               ///< where it was given ("/objects/1"), for messages
};

/// How an object is seeded: its cells (0: from the impact speed, by Grady's law), their draw and its
/// spread around the impact point (sigma, relative to the object's size), uniform seeds instead, and
/// the most cells Grady's law may ask for. The scene's `seeding`, or an object entry's own.
struct SceneSeeding {
  std::size_t pieces = 0;
  std::uint64_t seed = 1;
  double sigma_relative = 0.25;
  bool uniform = false;
  std::size_t max_pieces = 10000;
};

/// A further object that breaks (the second and later entries of `objects` without "static"): placed
/// as the object is, cut with the scene's seeding into `seeding.count` pieces of its own (or as its
/// own first contact says), of the scene's material, and moving from time 0 with its own velocity
/// and spin. With one, the scene is a world of bodies (sim::EventOptions::bodies).
struct SceneBreakable : SceneShape {
  double shell = 0;                                 ///< m, as Scene::shell
  mesh::Vec3 velocity = mesh::Vec3::Zero();         ///< m/s at time 0, of its centre of mass
  mesh::Vec3 angular_velocity = mesh::Vec3::Zero(); ///< rad/s at time 0, world axes
  std::string json_path;                            ///< where it was given ("/objects/2"), for messages
  /// Its own "seeding" (each key it leaves out is the scene's); empty: the scene's, with the seed
  /// plus its place among the objects that break.
  std::optional<SceneSeeding> seeding;
  /// Its own "material" (the scene's, with its keys over it, or its "preset"'s; the horizon factor,
  /// spread and alpha are the scene's): its fragments' density, Grady's count and its bonds in the PD
  /// phase (sim::EventBody::material). Empty: the scene's.
  std::optional<sim::Material> material;
  /// Its own "pd": the speeds of a strike that cuts it while whole and of one that sends a piece of it
  /// back to peridynamics (m/s; empty: the scene's /pd/strike_speed and /pd/refracture_speed).
  std::optional<double> strike_speed, refracture_speed;
};

struct Scene : SceneShape {
  std::filesystem::path file; ///< where it was read from (names it in messages)
  std::string description;
  std::string object_path = "/object"; ///< where the object was given ("/objects/0" from a list), for messages
  // The object: its shape (SceneShape), and
  double shell = 0; ///< m, > 0: open parts become shells this thick, once placed
  /// The fracture surface's colour (linear RGB in [0, 1]) and texture (an image file, mapped by the caps'
  /// planar UVs, which run on across neighbouring pieces), in the frames and the exported files.
  std::array<float, 3> interior_colour = {0.92f, 0.91f, 0.87f};
  std::filesystem::path interior_texture;
  std::optional<double> drop_height;                ///< m: the lowest point this far above the ground
  mesh::Vec3 velocity = mesh::Vec3::Zero();         ///< m/s at time 0
  mesh::Vec3 angular_velocity = mesh::Vec3::Zero(); ///< rad/s at time 0 (non-zero: the scene is a world)
  /// The further objects that break, after the object (which is the first); non-empty: a world of
  /// bodies, each flying whole as a rigid body until something strikes it (sim::EventOptions::bodies).
  std::vector<SceneBreakable> breakables;
  sim::Material material;
  std::optional<sim::EventGround> ground;
  std::vector<sim::EventImpactor> impactors;
  std::vector<SceneStatic> statics; ///< the static objects of `objects`
  /// Per impactor: what it is when it is a thrown mesh or primitive rather than a ball (its `mesh` or
  /// `primitive` and placement, as a static object's; `position` is its box's centre, the point its
  /// path follows); empty mesh and primitive: a ball. Empty, or shorter than `impactors`: balls.
  std::vector<SceneStatic> impactor_shapes;
  mesh::Vec3 gravity = mesh::Vec3(0, 0, -9.81);
  // Seeding.
  std::size_t pieces = 0; ///< 0: from the impact speed (Grady's law)
  std::uint64_t seed = 1;
  double sigma_relative = 0.25;
  bool uniform = false;
  std::size_t max_pieces = 10000;
  /// The object's own "seeding" where its entry of `objects` gives one (as SceneBreakable::seeding).
  std::optional<SceneSeeding> object_seeding;
  /// The seeding of object `k` (0 the object, k the k-th of `breakables`; k < 1 + breakables.size()):
  /// its own, or the scene's with the seed plus k, so that copies of one model are cut differently.
  SceneSeeding seedingOf(std::size_t k) const;
  /// The object's own "material" and "pd" speeds where its entry of `objects` gives them (as
  /// SceneBreakable's).
  std::optional<sim::Material> object_material;
  std::optional<double> object_strike_speed, object_refracture_speed;
  /// The material of object `k` (numbered as for seedingOf): its own, or the scene's.
  const sim::Material& materialOf(std::size_t k) const;
  /// Object `k`'s own material, strike speed and refracture speed (empty where it takes the scene's).
  const std::optional<sim::Material>& ownMaterial(std::size_t k) const;
  double strikeSpeedOf(std::size_t k) const;     ///< m/s
  double refractureSpeedOf(std::size_t k) const; ///< m/s
  // PD resolution.
  sim::PdMode mode = sim::PdMode::PerFragment;
  bool pd = true;              ///< false: the object stays whole (rigid only)
  double spacing = 0;          ///< m, volumetric mode (0: from `points`)
  std::size_t points = 20000;  ///< volumetric mode without a spacing: about this many points
  double refracture_speed = 0; ///< m/s, sim::EventOptions::refracture_speed (0: a piece stays whole once rigid)
  double strike_speed = 1.0;   ///< m/s, sim::EventOptions::strike_speed (a world: what breaks a whole body)
  // Time.
  double duration = 3, frame_rate = 60;
  // Outputs.
  bool motion = true;                                                      ///< simulate at all (false: shatter only)
  std::optional<mesh::MeshFormat> fragment_format = mesh::MeshFormat::Obj; ///< empty: no fragment files
  bool gltf = true;                                                        ///< DIR/event.glb, animated
  bool frames = false;                                                     ///< DIR/frames/frame_NNNN.png
  int frame_width = 640;                                                   ///< pixels (height 9/16 of it)
  int frame_every = 1;                                                     ///< render every n-th frame
  /// The frames' camera (m, world coordinates; field of view in degrees). Empty: one camera on the
  /// first contact, five object sizes away, looking slightly down.
  struct View {
    mesh::Vec3 eye = mesh::Vec3::Zero(), target = mesh::Vec3::Zero();
    double fov_degrees = 35;
  };
  std::optional<View> camera;
  /// DIR/sequence/frame_NNNNN.obj at every `frame_every`-th frame: every fragment at its pose that
  /// frame, one `o fragment_FFFF` object each (for tools that read mesh sequences).
  bool obj_sequence = false;
  /// DIR/event.mp4 from the frames (the frame rate over frame_every), made by
  /// SceneRunOptions::encode_video (the cleave command's encodes H.264 with ffmpeg when it is
  /// installed); without an encoder, a warning and no MP4. Needs `frames`.
  bool mp4 = false;
  bool shadows = true;    ///< the frames' shadows from the key light (RenderOptions::shadows)
  bool normal_map = true; ///< fracture faces bump-mapped (false: flat, the paper's Fig. 7/8 comparison)
  int supersample = 1;    ///< anti-aliasing: n × n samples per pixel (1 to 4)
};

/// Reads and checks a scene. The object is `object`, or the first entry of `model`'s nodes and the list
/// `objects` without "static": true (`model` names a glTF, Collada, FBX or OBJ file whose every mesh
/// node is such an entry, placed where the file puts it: see README "Scenes from a model file"); every
/// further such entry is another object that breaks (SceneBreakable: the scene
/// is then a world of bodies), and every entry with "static": true a static object (SceneStatic: the
/// object's placement keys plus "friction", "restitution" and "color"). Every problem is one line
/// "FILE: /json/path: problem" with InvalidArgument (unknown keys, wrong types, out-of-range values, a
/// mesh file that does not exist, an impactor inside the object's bounds, a duration over the step
/// budget); NotFound or ParseError for a file that cannot be read or is not JSON.
///
/// A model file (.glb, .gltf, .dae, .fbx or .obj) is a scene of its own: modelSceneJson's, every mesh
/// node an object where the file puts it, on a ground under its lowest point; its reader's failure
/// otherwise.
Result<Scene> loadScene(const std::filesystem::path& path);
/// The scene a model file makes by itself: `/model` the file (every mesh node an object where the
/// file puts it; a node whose glTF extras hold cleave_static: true or 1 is a static object, and any
/// other cleave_KEY extra is its KEY), glass, a ground at `ground_height` (m; loadScene puts it under
/// the model's lowest point), 20 fragments per object that breaks, 3 s at 60 frames per second,
/// fragment files and event.glb.
std::string modelSceneJson(const std::filesystem::path& model, double ground_height = 0);
/// The same from text; `name` stands for the file in messages and anchors relative mesh paths.
Result<Scene> parseScene(const std::string& text, const std::filesystem::path& name);

/// Checks every value of a scene against the ranges and budgets a scene file is held to (the parser
/// calls it last, runScene first), so that a scene made in code fails the same way. A default Scene
/// with a mesh or a primitive passes.
/// @return InvalidArgument with one line "FILE: /json/path: problem" (FILE is "scene" when
///         Scene::file is empty) for the first value out of range; ok otherwise.
Status validate(const Scene& scene);

/// The built-in default scene (`cleave demo`): CGAL's bunny, 30 cm tall, glass, dropped from 10 m
/// onto the ground, all outputs on.
std::string defaultSceneJson();

struct SceneFragment {
  std::size_t id = 0;
  std::uint32_t piece = 0; ///< the cluster it ended in (the smallest fragment id of it)
  std::size_t object = 0;  ///< the object it was cut from: 0 the object, k the k-th of Scene::breakables
  double volume = 0;       ///< m³
  double mass = 0;         ///< kg
  mesh::Vec3 final_position = mesh::Vec3::Zero();                     ///< centroid, m
  Eigen::Quaterniond final_rotation = Eigen::Quaterniond::Identity(); ///< since time 0
  double final_speed = 0;                                             ///< m/s
  double lowest_point = 0; ///< m, its lowest vertex above the ground plane (above z = 0 without one)
};

struct SceneResult {
  std::vector<StageRecord> stages; ///< every stage, ran or skipped
  volume::ShatterResult shatter;   ///< the fragments' meshes at time 0 (fragment f's final mesh: its
                                   ///< vertices v at final_rotation · (v − centroid) + final_position)
  std::vector<SceneFragment> fragments;
  std::optional<sim::EventResult> event; ///< when motion was simulated
  /// With frames: the camera of every event frame (the given one, or the default that follows the
  /// event and keeps in view every piece that holds at least 2% of the mass).
  std::vector<Camera> cameras;
  double seconds_per_frame = 0; ///< wall seconds of the simulation stages per output frame
  double total_seconds = 0;
  std::vector<std::filesystem::path> files; ///< everything written, report last
  std::vector<std::string> warnings;
  std::string report_json;
};

/// Makes a video of a scene's frames: `frames` is the folder of frame_NNNNN.png (in order),
/// `frames_per_second` their rate, and `video` the file to write. Returns NotFound when its program is
/// not installed (the scene then warns and goes on), any other failure with a one-line reason (the
/// run fails). The library itself starts no process; the cleave command's encoder runs ffmpeg.
using VideoEncoder = std::function<Status(const std::filesystem::path& frames, double frames_per_second,
                                          const std::filesystem::path& video)>;

struct SceneRunOptions {
  std::filesystem::path out_dir; ///< empty: write nothing
  /// For Scene::mp4; empty: no video, with a warning.
  VideoEncoder encode_video;
  /// Stages "load", "level set", "shatter", "flight", "peridynamics", "rigid", "render" and "export",
  /// each from 0 to 1 as it runs. Returning false stops the run with ErrorCode::Cancelled; the output
  /// folder is then left as it was.
  Progress progress;
  /// Worker threads for the whole run; 0: those of the calling context (all cores by default). The
  /// results do not depend on it.
  int threads = 0;
};

/// Runs the scene. Files are written atomically, and only after every computing stage succeeded.
/// Fails with the scene's refusals (validate), each stage's own, InvalidArgument for a negative
/// thread count, and Cancelled when the progress callback says stop.
Result<SceneResult> runScene(const Scene& scene, const SceneRunOptions& options = {});

} // namespace cleave

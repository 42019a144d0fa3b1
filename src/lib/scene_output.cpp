#include "fragment_files.hpp"
#include "scene_run.hpp"

#include <cleave/gltf.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/render.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace cleave::scene_run {

namespace {

using nlohmann::json;
json vec(const mesh::Vec3& v) { return {v.x(), v.y(), v.z()}; }
json number(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

// The colour balls and thrown meshes are drawn in (linear RGB): a dark red.
constexpr std::array<float, 3> kImpactorColour = {0.55f, 0.18f, 0.12f};

// `out` becomes fragment f's mesh at `pose`: its centroid at pose.position, turned by pose.rotation
// since time 0.
void posed(const volume::ShatterFragment& f, const sim::Pose& pose, mesh::TriangleMesh& out) {
  out = f.fragment.mesh;
  for (mesh::Vec3& v : out.vertices) v = pose.rotation * (v - f.mass.centroid) + pose.position;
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

// The default camera of every frame (followingCameras), from 3.2 object sizes away at the nearest,
// framing every piece that holds kCameraPieceShare of the mass.
std::vector<Camera> defaultCameras(const SceneRun& run, double aspect) {
  const volume::ShatterResult& sr = run.sr;
  const std::size_t n = sr.fragments.size();
  mesh::Aabb box;
  for (const mesh::Vec3& v : run.fractured.vertices) box.extend(v);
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
  return followingCameras(*run.out.event, reach, framed, Camera{}.fov_degrees, aspect, 3.2 * box.diagonal());
}

// The asset's look at every fragment corner, sampled the first time it is asked for.
const std::vector<mesh::CornerAttributes>& cornersOf(SceneRun& run) {
  if (!run.corners) run.corners = sampleAttributes(run.sr, *run.attributes);
  return *run.corners;
}

// An object cut where it was first struck, after time 0: until then the frames and event.glb show its
// whole mesh (its fragments, which move as it did, would show their seams on an unbroken glass).
struct LateCut {
  std::size_t object = 0;
  volume::ShatterResult whole;                 // its whole mesh as one fragment, source ids into run.attributes
  std::vector<mesh::CornerAttributes> corners; // the asset's look on it
  std::size_t first = 0;                       // its first fragment in run.sr
  double time = 0;                             // s, of the cut
};

std::vector<LateCut> lateCuts(const SceneRun& run) {
  std::vector<LateCut> out;
  if (!run.out.event) return out;
  const std::vector<double>& cut_time = run.out.event->body_cut_time;
  for (std::size_t i = 0; i < cut_time.size() && i < run.objects.size(); ++i) {
    const auto at = std::find(run.fragment_object.begin(), run.fragment_object.end(), i);
    if (!(cut_time[i] > 0) || !run.parts[i].whole || at == run.fragment_object.end()) continue;
    LateCut lc;
    lc.object = i;
    lc.time = cut_time[i];
    lc.first = std::size_t(at - run.fragment_object.begin());
    volume::ShatterFragment w = *run.parts[i].whole;
    if (i < run.source_offset.size())
      for (std::uint32_t& id : w.fragment.mesh.source)
        if (id < mesh::kUnknownSource) id += std::uint32_t(run.source_offset[i]);
    lc.whole.fragments.push_back(std::move(w));
    lc.corners = sampleAttributes(lc.whole, *run.attributes);
    out.push_back(std::move(lc));
  }
  return out;
}

// The whole mesh's pose when its first fragment's is `p`: until the cut they move as one.
sim::Pose wholePose(const SceneRun& run, const LateCut& lc, const sim::Pose& p) {
  const mesh::Vec3 c_f = run.sr.fragments[lc.first].mass.centroid, c_w = lc.whole.fragments[0].mass.centroid;
  return {p.rotation * (c_w - c_f) + p.position, p.rotation};
}

} // namespace

Status renderFrames(SceneRun& run) {
  const Scene& s = run.s;
  SceneResult& out = run.out;
  if (!s.frames || !out.event) {
    run.skipped("render", s.frames ? "no motion" : "no frames asked for: no GL context opened");
    return Status::ok();
  }
  const auto t = Clock::now();
  if (!run.progress("render", 0)) return run.cancelled();
  const volume::ShatterResult& sr = run.sr;
  const std::size_t n = sr.fragments.size();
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
  if (s.camera) { // a given camera stays where it is
    opt.camera = Camera{s.camera->eye, s.camera->target, s.camera->fov_degrees};
    out.cameras.assign(out.event->frames.size(), *opt.camera);
  } else { // the default one follows the event, from 3.2 object sizes away at the nearest
    out.cameras = defaultCameras(run, double(opt.width) / opt.height);
    opt.camera = out.cameras.front();
  }
  opt.cap_colour = s.interior_colour;
  opt.cap_texture = s.interior_texture;
  auto renderer = Renderer::create(opt);
  if (!renderer) return run.named(renderer.status());
  // The asset's look at every fragment corner, at rest; each frame turns its normals with the pose.
  const std::vector<mesh::CornerAttributes>& corners = cornersOf(run);
  if (!corners.empty() || !s.interior_texture.empty())
    for (const std::string& w : renderer->setMaterials(run.attributes->materials))
      out.warnings.push_back(run.file + ": " + w);
  std::vector<mesh::TriangleMesh> moved(n);
  const std::vector<LateCut> late = lateCuts(run);
  std::vector<int> late_of(run.objects.size(), -1); // per object: its LateCut, or -1
  for (std::size_t c = 0; c < late.size(); ++c) late_of[late[c].object] = int(c);
  std::vector<mesh::TriangleMesh> wholes(late.size());
  const mesh::TriangleMesh ball = mesh::makeIcosphere(1.0, 3);
  std::vector<mesh::TriangleMesh> balls(s.impactors.size(), ball);
  const sim::EventOptions& eo = run.eo;
  const auto& frames = out.event->frames;
  for (std::size_t k = 0; k < frames.size(); k += std::size_t(s.frame_every)) {
    std::vector<RenderItem> items;
    const double time = double(k) / s.frame_rate;
    for (std::size_t c = 0; c < late.size(); ++c) {
      if (time >= late[c].time) continue; // not cut yet: whole
      const volume::ShatterFragment& w = late[c].whole.fragments[0];
      const sim::Pose pose = wholePose(run, late[c], frames[k][late[c].first]);
      posed(w, pose, wholes[c]);
      RenderItem item{&wholes[c], w.fragment.cap, w.fragment.uv, mesh::Vec3::Zero()};
      if (!late[c].corners.empty()) {
        item.attributes = &late[c].corners[0];
        item.attributes_turn = pose.rotation.normalized().toRotationMatrix();
      }
      items.push_back(item);
    }
    for (std::size_t f = 0; f < n; ++f) {
      const int c = f < run.fragment_object.size() ? late_of[run.fragment_object[f]] : -1;
      if (c >= 0 && time < late[std::size_t(c)].time) continue; // its whole mesh stands for it
      const auto& src = sr.fragments[f];
      posed(src, frames[k][f], moved[f]);
      RenderItem item{&moved[f], src.fragment.cap, src.fragment.uv, mesh::Vec3::Zero()};
      if (f < corners.size()) {
        item.attributes = &corners[f];
        item.attributes_turn = frames[k][f].rotation.normalized().toRotationMatrix();
      }
      items.push_back(item);
    }
    for (std::size_t q = 0; q < run.statics.size(); ++q)
      items.push_back({&run.statics[q], {}, {}, mesh::Vec3::Zero(), s.statics[q].colour});
    for (std::size_t b = 0; b < balls.size() && b < out.event->impactor_paths[k].size(); ++b) {
      const mesh::Vec3& at = out.event->impactor_paths[k][b];
      if (eo.impactors[b].mesh) { // a thrown mesh, turned about its point and moved with it
        const Eigen::Quaterniond turn =
            b < out.event->impactor_turns[k].size() ? out.event->impactor_turns[k][b] : Eigen::Quaterniond::Identity();
        balls[b] = *eo.impactors[b].mesh;
        for (mesh::Vec3& v : balls[b].vertices) v = turn * (v - eo.impactors[b].position) + at;
      } else {
        balls[b] = ball;
        for (mesh::Vec3& v : balls[b].vertices) v = v * s.impactors[b].radius + at;
      }
      items.push_back({&balls[b], {}, {}, mesh::Vec3::Zero(), kImpactorColour});
    }
    renderer->setCamera(out.cameras[k]);
    auto img = renderer->frame(items);
    if (!img) return run.named(img.status());
    run.pngs.emplace_back(k, encodePng(*img));
    if (!run.progress("render", double(k + 1) / double(frames.size()))) return run.cancelled();
  }
  run.record({"render", true, since(t), -1, "",
              std::to_string(run.pngs.size()) + " frames of " + std::to_string(opt.width) + "x" +
                  std::to_string(opt.height) + " through OSMesa"});
  return Status::ok();
}

namespace {

Status makeFolder(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status(ErrorCode::IoError, dir.string() + ": cannot create the folder: " + ec.message());
  return Status::ok();
}

// The fragments at their final poses, in the scene's world (metres; OBJ y up by its convention), with
// the asset's look, under DIR/fragments.
Status writeFragments(SceneRun& run) {
  const std::filesystem::path dir = run.out_dir / "fragments";
  if (Status st = makeFolder(dir); !st) return st;
  const std::size_t n = run.sr.fragments.size();
  std::vector<sim::Pose> poses(n);
  for (std::size_t f = 0; f < n; ++f)
    poses[f] = {run.out.fragments[f].final_position, run.out.fragments[f].final_rotation};
  detail::FragmentFileOptions fo;
  fo.format = *run.s.fragment_format;
  fo.frame = mesh::conventionalFrame(fo.format);
  fo.poses = poses;
  fo.interior_colour = run.s.interior_colour;
  fo.interior_texture = run.s.interior_texture;
  auto files = detail::writeFragmentFiles(run.sr, cornersOf(run), *run.attributes, fo, dir,
                                          run.s.mesh.empty() ? std::string("the scene's object") : run.s.mesh.string());
  if (!files) return files.status();
  for (std::string& w : files->warnings) run.out.warnings.push_back(std::move(w));
  for (auto* list : {&files->files, &files->extra})
    for (std::filesystem::path& p : *list) run.out.files.push_back(std::move(p));
  return Status::ok();
}

// Impactor b's mesh where it starts, in the world (a ball: an icosphere of its radius about its centre;
// a thrown mesh: as placed), and the point its path follows (the pose's centroid).
std::pair<mesh::TriangleMesh, mesh::Vec3> impactorAtStart(const SceneRun& run, std::size_t b) {
  const sim::EventImpactor& im = run.eo.impactors[b];
  if (im.mesh) return {*im.mesh, im.position};
  mesh::TriangleMesh ball = mesh::makeIcosphere(1.0, 3);
  for (mesh::Vec3& v : ball.vertices) v = v * run.s.impactors[b].radius + im.position;
  return {std::move(ball), im.position};
}

// DIR/event.glb: the fragments animated, then the static objects, each a node that stays where it is,
// then the impactors, each a node that follows its path and turn ("impactor K").
Status writeEventGlb(SceneRun& run) {
  const Scene& s = run.s;
  const auto path = run.out_dir / "event.glb";
  GltfOptions go;
  go.frame_rate = s.frame_rate;
  go.materials = run.attributes->materials;
  go.warnings = &run.out.warnings;
  go.cap_colour = s.interior_colour;
  go.cap_texture = s.interior_texture;
  const std::vector<mesh::CornerAttributes>& corners = cornersOf(run);
  std::vector<GltfFragment> parts = gltfFragments(run.sr, corners);
  std::vector<std::vector<RigidPose>> frames = run.out.event->frames;
  for (std::size_t q = 0; q < run.statics.size(); ++q) {
    const mesh::TriangleMesh& m = run.statics[q];
    const mesh::Vec3 c = mesh::vertexBounds(m).center();
    const SceneStatic& st = s.statics[q];
    parts.push_back({&m, {}, {}, c, nullptr, st.colour, "static " + (st.node.empty() ? st.json_path : st.node)});
    for (std::vector<RigidPose>& f : frames) f.push_back({c, Eigen::Quaterniond::Identity()});
  }
  // An object cut late: its fragments from the cut, its whole mesh until then.
  const std::vector<LateCut> late = lateCuts(run);
  for (const LateCut& lc : late) {
    for (std::size_t f = 0; f < run.sr.fragments.size(); ++f)
      if (run.fragment_object[f] == lc.object) parts[f].shown_from = lc.time;
    GltfFragment whole{&lc.whole.fragments[0].fragment.mesh, lc.whole.fragments[0].fragment.cap,
                       lc.whole.fragments[0].fragment.uv, lc.whole.fragments[0].mass.centroid,
                       lc.corners.empty() ? nullptr : &lc.corners[0]};
    whole.name = run.objects[lc.object].path + " whole";
    whole.shown_until = lc.time;
    parts.push_back(whole);
    for (std::size_t k = 0; k < frames.size(); ++k)
      frames[k].push_back(wholePose(run, lc, run.out.event->frames[k][lc.first]));
  }
  const sim::EventResult& ev = *run.out.event;
  std::vector<mesh::TriangleMesh> impactors(run.eo.impactors.size());
  for (std::size_t b = 0; b < impactors.size(); ++b) {
    mesh::Vec3 at;
    std::tie(impactors[b], at) = impactorAtStart(run, b);
    parts.push_back({&impactors[b], {}, {}, at, nullptr, kImpactorColour, "impactor " + std::to_string(b)});
    RigidPose pose{at, Eigen::Quaterniond::Identity()};
    for (std::size_t k = 0; k < frames.size(); ++k) { // (a frame without it keeps its pose before)
      if (k < ev.impactor_paths.size() && b < ev.impactor_paths[k].size()) pose.position = ev.impactor_paths[k][b];
      if (k < ev.impactor_turns.size() && b < ev.impactor_turns[k].size()) pose.rotation = ev.impactor_turns[k][b];
      frames[k].push_back(pose);
    }
  }
  if (auto st = writeGlb(parts, frames, path, go); !st) return st;
  run.out.files.push_back(path);
  return Status::ok();
}

// DIR/frames/frame_NNNNN.png.
Status writeFrames(SceneRun& run) {
  const std::filesystem::path dir = run.out_dir / "frames";
  if (Status st = makeFolder(dir); !st) return st;
  for (const auto& frame : run.pngs) {
    const auto& bytes = frame.second; // a plain reference: Clang 14 cannot capture a structured binding
    char name[64];
    std::snprintf(name, sizeof name, "frame_%05zu.png", frame.first);
    auto write = [&bytes](std::ostream& os) {
      return bool(os.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size())));
    };
    if (auto st = mesh::writeFileAtomically(dir / name, write); !st) return st;
    run.out.files.push_back(dir / name);
  }
  return Status::ok();
}

// DIR/event.mp4 from the frames. The library runs no programs: the caller's encoder (the cleave
// command's calls ffmpeg) makes the video, into a temporary name that is renamed here.
Status encodeVideo(SceneRun& run) {
  if (!run.ro.encode_video) {
    run.out.warnings.push_back("no video encoder was given (SceneRunOptions::encode_video): no event.mp4");
    return Status::ok();
  }
  const std::filesystem::path part = run.out_dir / "event.part.mp4", mp4 = run.out_dir / "event.mp4";
  const Status encoded = run.ro.encode_video(run.out_dir / "frames", run.s.frame_rate / run.s.frame_every, part);
  std::error_code ec;
  if (!encoded) {
    std::filesystem::remove(part, ec);
    if (encoded.code() != ErrorCode::NotFound)
      return Status(ErrorCode::IoError, mp4.string() + ": " + encoded.message());
    run.out.warnings.push_back(encoded.message() + ": no event.mp4"); // the encoder's program is not installed
    return Status::ok();
  }
  if (!std::filesystem::is_regular_file(part, ec))
    return Status(ErrorCode::IoError, mp4.string() + ": the video encoder wrote no file");
  std::filesystem::rename(part, mp4, ec);
  if (ec) return Status(ErrorCode::IoError, mp4.string() + ": " + ec.message());
  run.out.files.push_back(mp4);
  return Status::ok();
}

// DIR/sequence/frame_NNNNN.obj: every fragment at its pose in every frame_every-th frame.
Status writeObjSequence(SceneRun& run) {
  const std::filesystem::path dir = run.out_dir / "sequence";
  if (Status st = makeFolder(dir); !st) return st;
  const auto& frames = run.out.event->frames;
  const std::size_t n = run.sr.fragments.size();
  const Eigen::Matrix3d to_obj = mesh::conventionalFrame(mesh::MeshFormat::Obj).toWorld().transpose();
  for (std::size_t k = 0; k < frames.size(); k += std::size_t(run.s.frame_every)) {
    char name[64];
    std::snprintf(name, sizeof name, "frame_%05zu.obj", k);
    mesh::TriangleMesh m;
    auto write = [&](std::ostream& os) {
      char line[160];
      std::size_t base = 1;
      os << "# cleave: frame " << k << " at " << double(k) / run.s.frame_rate << " s, " << n << " fragments\n";
      for (std::size_t f = 0; f < n; ++f) {
        posed(run.sr.fragments[f], frames[k][f], m);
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
    run.out.files.push_back(dir / name);
  }
  return Status::ok();
}

} // namespace

Status exportFiles(SceneRun& run) {
  const Scene& s = run.s;
  if (!run.progress("export", 0)) return run.cancelled();
  const auto t = Clock::now();
  if (run.ro.out_dir.empty()) {
    run.record({"export", false, since(t), -1, "", "no output folder"});
    return Status::ok();
  }
  std::error_code ec;
  std::filesystem::create_directories(run.out_dir, ec);
  if (ec) return Status(ErrorCode::IoError, run.ro.out_dir.string() + ": cannot create the folder: " + ec.message());
  const std::size_t before = run.out.files.size();
  if (s.fragment_format)
    if (Status st = writeFragments(run); !st) return st;
  if (s.gltf && run.out.event)
    if (Status st = writeEventGlb(run); !st) return st;
  if (!run.pngs.empty())
    if (Status st = writeFrames(run); !st) return st;
  if (s.mp4 && !run.pngs.empty())
    if (Status st = encodeVideo(run); !st) return st;
  if (s.obj_sequence && run.out.event)
    if (Status st = writeObjSequence(run); !st) return st;
  run.record({"export", true, since(t), -1, "",
              std::to_string(run.out.files.size() - before) + " files in " + run.ro.out_dir.string()});
  return Status::ok();
}

namespace {

json stagesJson(const SceneRun& run) {
  json stages = json::array();
  for (const StageRecord& st : run.out.stages)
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
                    {"note", run.ro.out_dir.empty() ? "in memory" : "report.json"}});
  return stages;
}

json fragmentsJson(const SceneRun& run) {
  json fragments = json::array();
  for (const SceneFragment& f : run.out.fragments) {
    const Eigen::Quaterniond& q = f.final_rotation;
    fragments.push_back({{"id", f.id},
                         {"object", f.object == 0 ? run.s.object_path : run.s.breakables[f.object - 1].json_path},
                         {"material", run.s.materialOf(f.object).name},
                         {"piece", f.piece},
                         {"volume", f.volume},
                         {"mass", f.mass},
                         {"final_position", vec(f.final_position)},
                         {"final_rotation", {q.w(), q.x(), q.y(), q.z()}},
                         {"final_speed", f.final_speed},
                         {"lowest_point", f.lowest_point}});
  }
  return fragments;
}

json eventJson(const sim::EventResult& e) {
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
  return {{"contact_time", e.contact_time},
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

} // namespace

Status writeReport(SceneRun& run) {
  SceneResult& out = run.out;
  double sim_seconds = 0, all_but_output = 0;
  for (const StageRecord& st : out.stages) {
    if (st.name == "flight" || st.name.rfind("peridynamics", 0) == 0 || st.name.rfind("rigid", 0) == 0)
      sim_seconds += st.seconds;
    if (st.name != "render" && st.name != "export") all_but_output += st.seconds;
  }
  const double frame_count = out.event ? double(out.event->frames.size()) : 1.0;
  const std::size_t n = run.sr.fragments.size();
  out.seconds_per_frame = sim_seconds / frame_count;
  out.total_seconds = since(run.started);
  json report = {{"scene", run.file},
                 {"description", run.s.description},
                 {"material", run.world ? run.s.material.name : run.s.materialOf(0).name},
                 {"fragment_count", n},
                 {"pieces", out.event ? out.event->clusters : n},
                 {"stages", stagesJson(run)},
                 {"fragments", fragmentsJson(run)},
                 {"seconds_per_frame", out.seconds_per_frame},
                 {"seconds_per_frame_all_stages", all_but_output / frame_count},
                 {"frames", out.event ? out.event->frames.size() : 0},
                 {"total_seconds", out.total_seconds},
                 {"warnings", out.warnings}};
  if (out.event) report["event"] = eventJson(*out.event);
  out.report_json = report.dump(2);
  if (run.ro.out_dir.empty()) return Status::ok();
  const auto path = run.out_dir / "report.json";
  auto write = [&out](std::ostream& os) { return bool(os << out.report_json << "\n"); };
  if (auto st = mesh::writeFileAtomically(path, write); !st) return st;
  out.files.push_back(path);
  if (auto st = run.staged->commit(out.files); !st) return st;
  for (auto& f : out.files) f = run.staged->finalPath(f);
  return Status::ok();
}

} // namespace cleave::scene_run

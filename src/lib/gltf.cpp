#include <cleave/gltf.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/render.hpp>

#include "shading.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace cleave {

namespace {

using nlohmann::json;

// The binary chunk and the JSON arrays that describe it.
class GlbBuilder {
public:
  // A float accessor of `components` per element over `values` (count = size / components).
  int floats(const std::vector<float>& values, int components, const char* type, bool min_max, int target = 0) {
    const int view = bytes(values.data(), values.size() * sizeof(float), target);
    json a = {{"bufferView", view},
              {"componentType", 5126},
              {"count", values.size() / std::size_t(components)},
              {"type", type}};
    if (min_max) {
      std::vector<float> lo(components, std::numeric_limits<float>::max()), hi(components, -lo[0]);
      for (std::size_t i = 0; i < values.size(); ++i) {
        lo[i % components] = std::min(lo[i % components], values[i]);
        hi[i % components] = std::max(hi[i % components], values[i]);
      }
      a["min"] = lo, a["max"] = hi;
    }
    accessors.push_back(a);
    return int(accessors.size()) - 1;
  }
  int bytes(const void* data, std::size_t size, int target = 0) {
    while (bin.size() % 4) bin.push_back(0);
    json v = {{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", size}};
    if (target) v["target"] = target;
    bin.insert(bin.end(), static_cast<const std::uint8_t*>(data), static_cast<const std::uint8_t*>(data) + size);
    views.push_back(v);
    return int(views.size()) - 1;
  }
  std::vector<std::uint8_t> bin;
  json views = json::array(), accessors = json::array();
};

bool finitePose(const RigidPose& p) { return p.position.allFinite() && p.rotation.coeffs().allFinite(); }

} // namespace

std::vector<GltfFragment> gltfFragments(const volume::ShatterResult& result) {
  std::vector<GltfFragment> out;
  for (const auto& f : result.fragments)
    out.push_back({&f.fragment.mesh, f.fragment.cap, f.fragment.uv, f.mass.centroid});
  return out;
}

Status writeGlb(std::span<const GltfFragment> fragments, std::span<const std::vector<RigidPose>> frames,
                const std::filesystem::path& path, const GltfOptions& o) {
  const std::string file = path.string();
  if (fragments.empty()) return {ErrorCode::InvalidArgument, file + ": no fragments to write"};
  if (!(o.frame_rate > 0) || !std::isfinite(o.frame_rate) || o.normal_map_size < 16 || o.normal_map_size > 2048)
    return {ErrorCode::InvalidArgument, file + ": frame rate must be positive and the map 16 to 2048 pixels"};
  for (std::size_t f = 0; f < fragments.size(); ++f)
    if (!fragments[f].mesh || fragments[f].mesh->triangles.empty() || !fragments[f].centroid.allFinite())
      return {ErrorCode::InvalidArgument, file + ": fragment " + std::to_string(f) + " has no triangles"};
  for (std::size_t k = 0; k < frames.size(); ++k) {
    if (frames[k].size() != fragments.size())
      return {ErrorCode::InvalidArgument, file + ": frame " + std::to_string(k) + " has " +
                                              std::to_string(frames[k].size()) + " poses for " +
                                              std::to_string(fragments.size()) + " fragments"};
    for (const RigidPose& p : frames[k])
      if (!finitePose(p)) return {ErrorCode::NonFiniteInput, file + ": frame " + std::to_string(k) + " is not finite"};
  }

  // Everything is given in cleave's world, z up; glTF is y up by specification, so every position,
  // direction and rotation is turned by G: a rotation q becomes G q G⁻¹, the quaternion whose axis is
  // turned by G.
  const Eigen::Matrix3d to_gltf = mesh::worldToGltf();
  const Eigen::Quaterniond g(to_gltf);
  auto turned = [&](const Eigen::Quaterniond& q) { return g * q.normalized() * g.conjugate(); };
  GlbBuilder b;
  json meshes = json::array(), nodes = json::array(), scene_nodes = json::array();
  for (std::size_t f = 0; f < fragments.size(); ++f) {
    const GltfFragment& fr = fragments[f];
    const mesh::TriangleMesh& m = *fr.mesh;
    const std::vector<mesh::Vec3> normals = detail::cornerNormals(m, fr.cap, o.crease_degrees);
    std::vector<float> pos[2], nrm[2], uv, tan;
    for (std::size_t t = 0; t < m.triangles.size(); ++t) {
      if (!(normals[3 * t].norm() > 0)) continue;
      const int part = t < fr.cap.size() && fr.cap[t] ? 1 : 0;
      const bool mapped = part == 1 && t < fr.uv.size();
      mesh::Vec3 tangent = mesh::Vec3::UnitX();
      float handedness = 1;
      if (part == 1) {
        const std::array<float, 6> corners = mapped ? fr.uv[t] : std::array<float, 6>{};
        tangent = detail::uvTangent(m, t, corners);
        // The bitangent glTF implies, cross(N, T) · w, must point along increasing v.
        const auto& tri = m.triangles[t];
        const mesh::Vec3 e1 = m.vertices[tri[1]] - m.vertices[tri[0]], e2 = m.vertices[tri[2]] - m.vertices[tri[0]];
        const double du1 = corners[2] - corners[0], du2 = corners[4] - corners[0];
        const mesh::Vec3 along_v = e2 * du1 - e1 * du2;
        if (normals[3 * t].cross(tangent).dot(along_v) < 0) handedness = -1;
      }
      for (int c = 0; c < 3; ++c) {
        const mesh::Vec3 p = to_gltf * (m.vertices[m.triangles[t][c]] - fr.centroid), n = to_gltf * normals[3 * t + c];
        for (int k = 0; k < 3; ++k) pos[part].push_back(float(p[k])), nrm[part].push_back(float(n[k]));
        if (part == 1) {
          uv.push_back(mapped ? fr.uv[t][2 * c] : 0.0f);
          uv.push_back(mapped ? fr.uv[t][2 * c + 1] : 0.0f);
          const mesh::Vec3 tg = to_gltf * tangent;
          for (int k = 0; k < 3; ++k) tan.push_back(float(tg[k]));
          tan.push_back(handedness);
        }
      }
    }
    json primitives = json::array();
    for (int part = 0; part < 2; ++part) {
      if (pos[part].empty()) continue;
      json attributes = {{"POSITION", b.floats(pos[part], 3, "VEC3", true, 34962)},
                         {"NORMAL", b.floats(nrm[part], 3, "VEC3", false, 34962)}};
      if (part == 1) {
        attributes["TEXCOORD_0"] = b.floats(uv, 2, "VEC2", false, 34962);
        attributes["TANGENT"] = b.floats(tan, 4, "VEC4", false, 34962);
      }
      primitives.push_back({{"attributes", attributes}, {"material", part}, {"mode", 4}});
    }
    meshes.push_back({{"name", "fragment " + std::to_string(f)}, {"primitives", primitives}});
    const RigidPose start = frames.empty() ? RigidPose{fr.centroid, Eigen::Quaterniond::Identity()} : frames[0][f];
    const Eigen::Quaterniond q = turned(start.rotation);
    const mesh::Vec3 at = to_gltf * start.position;
    nodes.push_back({{"name", "fragment " + std::to_string(f)},
                     {"mesh", f},
                     {"translation", {at.x(), at.y(), at.z()}},
                     {"rotation", {q.x(), q.y(), q.z(), q.w()}}});
    scene_nodes.push_back(f);
  }

  json out = {{"asset", {{"version", "2.0"}, {"generator", "cleave"}}},
              {"scene", 0},
              {"scenes", {{{"nodes", scene_nodes}}}},
              {"nodes", nodes},
              {"meshes", meshes}};
  json fracture = {{"name", "fracture surface"},
                   {"pbrMetallicRoughness",
                    {{"baseColorFactor", {o.cap_colour[0], o.cap_colour[1], o.cap_colour[2], 1.0}},
                     {"metallicFactor", 0.0},
                     {"roughnessFactor", 0.85}}}};
  if (o.normal_map) {
    const std::vector<std::uint8_t> png = encodePng(noiseNormalMap(o.normal_map_size));
    if (png.empty()) return {ErrorCode::IoError, file + ": the normal map did not encode"};
    const int view = b.bytes(png.data(), png.size());
    out["images"] = {{{"bufferView", view}, {"mimeType", "image/png"}}};
    out["samplers"] = {{{"magFilter", 9729}, {"minFilter", 9987}, {"wrapS", 10497}, {"wrapT", 10497}}};
    out["textures"] = {{{"sampler", 0}, {"source", 0}}};
    fracture["normalTexture"] = {{"index", 0}};
  }
  out["materials"] = {{{"name", "outer surface"},
                       {"pbrMetallicRoughness",
                        {{"baseColorFactor", {o.outer_colour[0], o.outer_colour[1], o.outer_colour[2], 1.0}},
                         {"metallicFactor", 0.0},
                         {"roughnessFactor", 0.25}}}},
                      fracture};
  if (frames.size() > 1) {
    std::vector<float> times(frames.size());
    for (std::size_t k = 0; k < frames.size(); ++k) times[k] = float(double(k) / o.frame_rate);
    const int input = b.floats(times, 1, "SCALAR", true);
    json samplers = json::array(), channels = json::array();
    for (std::size_t f = 0; f < fragments.size(); ++f) {
      std::vector<float> t, r;
      Eigen::Quaterniond previous = Eigen::Quaterniond::Identity();
      for (std::size_t k = 0; k < frames.size(); ++k) {
        const RigidPose& p = frames[k][f];
        const mesh::Vec3 at = to_gltf * p.position;
        for (int c = 0; c < 3; ++c) t.push_back(float(at[c]));
        Eigen::Quaterniond q = turned(p.rotation);
        if (k > 0 && q.dot(previous) < 0) q.coeffs() = -q.coeffs(); // the short way between keys
        previous = q;
        r.push_back(float(q.x())), r.push_back(float(q.y())), r.push_back(float(q.z())), r.push_back(float(q.w()));
      }
      samplers.push_back({{"input", input}, {"output", b.floats(t, 3, "VEC3", false)}, {"interpolation", "LINEAR"}});
      channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", f}, {"path", "translation"}}}});
      samplers.push_back({{"input", input}, {"output", b.floats(r, 4, "VEC4", false)}, {"interpolation", "LINEAR"}});
      channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", f}, {"path", "rotation"}}}});
    }
    out["animations"] = {{{"name", "fracture"}, {"samplers", samplers}, {"channels", channels}}};
  }
  while (b.bin.size() % 4) b.bin.push_back(0);
  out["buffers"] = {{{"byteLength", b.bin.size()}}};
  out["bufferViews"] = b.views;
  out["accessors"] = b.accessors;
  const std::string_view bin(reinterpret_cast<const char*>(b.bin.data()), b.bin.size());
  return mesh::writeFileAtomically(path,
                                   [&](std::ostream& os) { return mesh::writeGlbContainer(os, out.dump(), bin); });
}

} // namespace cleave

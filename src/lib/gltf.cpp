#include <cleave/mesh/detail/internal.hpp>
#include <cleave/gltf.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/render.hpp>

#include "shading.hpp"
#include "textures.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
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

std::vector<GltfFragment> gltfFragments(const volume::ShatterResult& result,
                                        std::span<const mesh::CornerAttributes> attributes) {
  std::vector<GltfFragment> out;
  for (std::size_t i = 0; i < result.fragments.size(); ++i) {
    const auto& f = result.fragments[i];
    out.push_back({&f.fragment.mesh, f.fragment.cap, f.fragment.uv, f.mass.centroid,
                   i < attributes.size() ? &attributes[i] : nullptr});
  }
  return out;
}

std::vector<mesh::CornerAttributes> sampleAttributes(const volume::ShatterResult& result,
                                                     const mesh::SurfaceAttributes& table) {
  std::vector<mesh::CornerAttributes> out;
  if (!table.any() || table.faceCount() == 0) return out;
  mesh::AttributeSampler sampler(table);
  for (const auto& f : result.fragments) out.push_back(sampler.sample(f.fragment.mesh, f.fragment.cap));
  return out;
}

Status writeGlb(std::span<const GltfFragment> fragments, std::span<const std::vector<RigidPose>> frames,
                const std::filesystem::path& path, const GltfOptions& o) {
  const std::string file = path.string();
  if (fragments.empty()) return {ErrorCode::InvalidArgument, file + ": no fragments to write"};
  if (!(o.frame_rate > 0) || !std::isfinite(o.frame_rate) || o.normal_map_size < 16 || o.normal_map_size > 2048)
    return {ErrorCode::InvalidArgument, file + ": frame rate must be positive and the map 16 to 2048 pixels"};
  for (std::size_t f = 0; f < fragments.size(); ++f) {
    const GltfFragment& fr = fragments[f];
    if (!fr.mesh || fr.mesh->triangles.empty() || !fr.centroid.allFinite())
      return {ErrorCode::InvalidArgument, file + ": fragment " + std::to_string(f) + " has no triangles"};
    if (const mesh::CornerAttributes* a = fr.attributes) {
      const std::size_t n = fr.mesh->triangleCount();
      bool ok = a->material.size() == n && a->normal.size() == n && (a->colour.empty() || a->colour.size() == n) &&
                (a->tangent.empty() || a->tangent.size() == n);
      for (const auto& set : a->uv) ok = ok && set.size() == n;
      for (std::uint32_t m : a->material)
        ok = ok && (m == mesh::CornerAttributes::kCapMaterial || m == mesh::SurfaceAttributes::kNoMaterial ||
                    m < o.materials.size());
      if (!ok)
        return {ErrorCode::InvalidArgument,
                file + ": fragment " + std::to_string(f) + "'s attributes do not match its mesh or the materials"};
    }
  }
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
  // Materials in the file: the asset's that some triangle uses, the default outer surface where a
  // triangle has none, the fracture surface. Keys: the asset's index, kNoMaterial, kCapMaterial.
  constexpr std::uint32_t kNo = mesh::SurfaceAttributes::kNoMaterial, kCap = mesh::CornerAttributes::kCapMaterial;
  // A fragment's own colour (GltfFragment::colour) is a material of its own: key kColour + f.
  constexpr std::uint32_t kColour = 0xf0000000u;
  if (fragments.size() >= kCap - kColour)
    return {ErrorCode::InvalidArgument, file + ": too many fragments for one file"};
  auto outerKey = [&](std::size_t f) { return fragments[f].colour ? kColour + std::uint32_t(f) : kNo; };
  std::vector<std::uint32_t> used = {kCap}; // the fracture material is always there
  for (std::size_t f = 0; f < fragments.size(); ++f) {
    const GltfFragment& fr = fragments[f];
    for (std::size_t t = 0; t < fr.mesh->triangleCount(); ++t) {
      const bool cap = t < fr.cap.size() && fr.cap[t];
      used.push_back(cap ? kCap : fr.attributes ? fr.attributes->material[t] : outerKey(f));
    }
  }
  // The asset's in their order, then the outer default, then the fracture surface last.
  auto rank = [&](std::uint32_t key) { return key == kNo ? kCap : key == kCap ? kNo : key; };
  auto byRank = [&](std::uint32_t x, std::uint32_t y) { return rank(x) < rank(y); };
  std::sort(used.begin(), used.end(), byRank);
  used.erase(std::unique(used.begin(), used.end()), used.end());
  auto materialIndex = [&](std::uint32_t key) {
    return int(std::lower_bound(used.begin(), used.end(), key, byRank) - used.begin());
  };
  std::size_t uv_sets = 0;
  for (const GltfFragment& fr : fragments)
    if (fr.attributes) uv_sets = std::max(uv_sets, fr.attributes->uv.size());

  json meshes = json::array(), nodes = json::array(), scene_nodes = json::array();
  for (std::size_t f = 0; f < fragments.size(); ++f) {
    const GltfFragment& fr = fragments[f];
    const mesh::TriangleMesh& m = *fr.mesh;
    const mesh::CornerAttributes* attr = fr.attributes;
    const std::vector<mesh::Vec3> normals = detail::cornerNormals(m, fr.cap, o.crease_degrees);
    // One primitive per material, triangles in their order.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> order; // (key, triangle)
    for (std::uint32_t t = 0; t < m.triangleCount(); ++t) {
      if (!(normals[3 * t].norm() > 0)) continue;
      const bool cap = t < fr.cap.size() && fr.cap[t];
      order.push_back({cap ? kCap : attr ? attr->material[t] : outerKey(f), t});
    }
    std::stable_sort(order.begin(), order.end(),
                     [&](const auto& x, const auto& y) { return byRank(x.first, y.first); });
    json primitives = json::array();
    for (std::size_t i = 0; i < order.size();) {
      const std::uint32_t key = order[i].first;
      std::size_t j = i;
      while (j < order.size() && order[j].first == key) ++j;
      const bool cap_part = key == kCap;
      std::vector<float> pos, nrm, tan, colour;
      std::vector<std::vector<float>> uv(cap_part ? 1 : (attr ? attr->uv.size() : 0));
      bool tangents = cap_part || (attr && !attr->tangent.empty());
      for (std::size_t k = i; k < j; ++k) {
        const std::uint32_t t = order[k].second;
        const auto& tri = m.triangles[t];
        mesh::Vec3 tangent = mesh::Vec3::UnitX();
        float handedness = 1;
        const bool mapped = cap_part && t < fr.uv.size();
        if (cap_part) {
          const std::array<float, 6> corners = mapped ? fr.uv[t] : std::array<float, 6>{};
          tangent = detail::uvTangent(m, t, corners);
          // The bitangent glTF implies, cross(N, T) · w, must point along increasing v.
          const mesh::Vec3 e1 = m.vertices[tri[1]] - m.vertices[tri[0]], e2 = m.vertices[tri[2]] - m.vertices[tri[0]];
          const double du1 = corners[2] - corners[0], du2 = corners[4] - corners[0];
          const mesh::Vec3 along_v = e2 * du1 - e1 * du2;
          if (normals[3 * t].cross(tangent).dot(along_v) < 0) handedness = -1;
        }
        for (int c = 0; c < 3; ++c) {
          const mesh::Vec3 p = to_gltf * (m.vertices[tri[c]] - fr.centroid);
          mesh::Vec3 n = normals[3 * t + c];
          if (!cap_part && attr) {
            const float* given = &attr->normal[t][3 * c];
            if (given[0] != 0 || given[1] != 0 || given[2] != 0) n = mesh::Vec3(given[0], given[1], given[2]);
          }
          n = to_gltf * n;
          for (int k2 = 0; k2 < 3; ++k2) pos.push_back(float(p[k2])), nrm.push_back(float(n[k2]));
          if (cap_part) {
            uv[0].push_back(mapped ? fr.uv[t][2 * c] : 0.0f);
            uv[0].push_back(mapped ? fr.uv[t][2 * c + 1] : 0.0f);
            const mesh::Vec3 tg = to_gltf * tangent;
            for (int k2 = 0; k2 < 3; ++k2) tan.push_back(float(tg[k2]));
            tan.push_back(handedness);
            continue;
          }
          // glTF's UV origin is the image's top left, assimp's (OpenGL's) its bottom left.
          for (std::size_t s2 = 0; s2 < uv.size(); ++s2) {
            uv[s2].push_back(attr->uv[s2][t][2 * c]);
            uv[s2].push_back(1.0f - attr->uv[s2][t][2 * c + 1]);
          }
          if (attr && !attr->colour.empty())
            for (int k2 = 0; k2 < 4; ++k2) colour.push_back(attr->colour[t][4 * c + k2]);
          if (tangents) {
            const float* tg = &attr->tangent[t][4 * c];
            if (tg[3] == 0) {
              tangents = false;
            } else {
              const mesh::Vec3 d = to_gltf * mesh::Vec3(tg[0], tg[1], tg[2]);
              for (int k2 = 0; k2 < 3; ++k2) tan.push_back(float(d[k2]));
              tan.push_back(tg[3]);
            }
          }
        }
      }
      json attributes = {{"POSITION", b.floats(pos, 3, "VEC3", true, 34962)},
                         {"NORMAL", b.floats(nrm, 3, "VEC3", false, 34962)}};
      for (std::size_t s2 = 0; s2 < uv.size(); ++s2)
        attributes["TEXCOORD_" + std::to_string(s2)] = b.floats(uv[s2], 2, "VEC2", false, 34962);
      if (!colour.empty()) attributes["COLOR_0"] = b.floats(colour, 4, "VEC4", false, 34962);
      if (tangents && tan.size() == pos.size() / 3 * 4) attributes["TANGENT"] = b.floats(tan, 4, "VEC4", false, 34962);
      primitives.push_back({{"attributes", attributes}, {"material", materialIndex(key)}, {"mode", 4}});
      i = j;
    }
    const std::string name = fr.name.empty() ? "fragment " + std::to_string(f) : fr.name;
    meshes.push_back({{"name", name}, {"primitives", primitives}});
    const RigidPose start = frames.empty() ? RigidPose{fr.centroid, Eigen::Quaterniond::Identity()} : frames[0][f];
    const Eigen::Quaterniond q = turned(start.rotation);
    const mesh::Vec3 at = to_gltf * start.position;
    nodes.push_back({{"name", name},
                     {"mesh", f},
                     {"translation", {at.x(), at.y(), at.z()}},
                     {"rotation", {q.x(), q.y(), q.z(), q.w()}}});
    if (!(0 >= fr.shown_from && 0 < fr.shown_until)) nodes.back()["scale"] = {0.0, 0.0, 0.0}; // not seen at first
    scene_nodes.push_back(f);
  }

  json out = {{"asset", {{"version", "2.0"}, {"generator", "cleave"}}},
              {"scene", 0},
              {"scenes", {{{"nodes", scene_nodes}}}},
              {"nodes", nodes},
              {"meshes", meshes}};
  json images = json::array(), textures = json::array(), materials = json::array();
  std::vector<std::pair<std::string, int>> texture_of; // (file or "embedded N/slot", texture index)
  auto textureIndex = [&](const mesh::TextureRef& ref, const std::string& key) -> int {
    for (const auto& [k, i] : texture_of)
      if (k == key) return i;
    auto encoded = detail::encodeTexture(ref);
    int index = -1;
    if (encoded) {
      const int view = b.bytes(encoded->bytes.data(), encoded->bytes.size());
      images.push_back({{"bufferView", view}, {"mimeType", encoded->mime}});
      textures.push_back({{"sampler", 0}, {"source", images.size() - 1}});
      index = int(textures.size()) - 1;
    } else if (o.warnings) {
      o.warnings->push_back(encoded.status().message() + "; its material keeps its colour");
    }
    texture_of.push_back({key, index});
    return index;
  };
  for (std::uint32_t key : used) {
    if (key == kCap) {
      json fracture = {{"name", "fracture surface"},
                       {"pbrMetallicRoughness",
                        {{"baseColorFactor", {o.cap_colour[0], o.cap_colour[1], o.cap_colour[2], 1.0}},
                         {"metallicFactor", 0.0},
                         {"roughnessFactor", 0.85}}}};
      if (o.normal_map) {
        const std::vector<std::uint8_t> png = encodePng(noiseNormalMap(o.normal_map_size));
        if (png.empty()) return {ErrorCode::IoError, file + ": the normal map did not encode"};
        const int view = b.bytes(png.data(), png.size());
        images.push_back({{"bufferView", view}, {"mimeType", "image/png"}});
        textures.push_back({{"sampler", 0}, {"source", images.size() - 1}});
        fracture["normalTexture"] = {{"index", textures.size() - 1}};
      }
      if (!o.cap_texture.empty()) {
        mesh::TextureRef ref;
        ref.file = o.cap_texture;
        if (const int index = textureIndex(ref, "interior " + o.cap_texture.string()); index >= 0)
          fracture["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", index}, {"texCoord", 0}};
      }
      materials.push_back(fracture);
    } else if (key >= kColour && key < kCap) {
      const std::array<float, 3>& c = *fragments[key - kColour].colour;
      materials.push_back(
          {{"name", "object " + std::to_string(key - kColour)},
           {"pbrMetallicRoughness",
            {{"baseColorFactor", {c[0], c[1], c[2], 1.0}}, {"metallicFactor", 0.0}, {"roughnessFactor", 0.6}}}});
    } else if (key == kNo) {
      materials.push_back({{"name", "outer surface"},
                           {"pbrMetallicRoughness",
                            {{"baseColorFactor", {o.outer_colour[0], o.outer_colour[1], o.outer_colour[2], 1.0}},
                             {"metallicFactor", 0.0},
                             {"roughnessFactor", 0.25}}}});
    } else {
      const mesh::SurfaceMaterial& sm = o.materials[key];
      json pbr = {{"baseColorFactor", {sm.base_colour[0], sm.base_colour[1], sm.base_colour[2], sm.base_colour[3]}},
                  {"metallicFactor", sm.metallic},
                  {"roughnessFactor", sm.roughness}};
      json mat = {{"name", sm.name.empty() ? "material " + std::to_string(key) : sm.name}};
      auto slot = [&](const mesh::TextureRef& ref, const char* which) -> json {
        if (ref.empty() || ref.uv_set >= uv_sets) return nullptr;
        const std::string k = ref.file.empty() ? "embedded " + std::to_string(key) + " " + which : ref.file;
        const int index = textureIndex(ref, k);
        if (index < 0) return nullptr;
        return {{"index", index}, {"texCoord", ref.uv_set}};
      };
      if (json t = slot(sm.base_colour_texture, "base"); !t.is_null()) pbr["baseColorTexture"] = t;
      if (json t = slot(sm.normal_texture, "normal"); !t.is_null()) mat["normalTexture"] = t;
      if (json t = slot(sm.emissive_texture, "emissive"); !t.is_null()) mat["emissiveTexture"] = t;
      if (json t = slot(sm.metallic_roughness_texture, "metallic-roughness"); !t.is_null())
        pbr["metallicRoughnessTexture"] = t;
      if (json t = slot(sm.occlusion_texture, "occlusion"); !t.is_null()) mat["occlusionTexture"] = t;
      mat["pbrMetallicRoughness"] = pbr;
      if (sm.emissive[0] > 0 || sm.emissive[1] > 0 || sm.emissive[2] > 0 || mat.contains("emissiveTexture"))
        mat["emissiveFactor"] = {mat.contains("emissiveTexture") ? 1.0f : sm.emissive[0],
                                 mat.contains("emissiveTexture") ? 1.0f : sm.emissive[1],
                                 mat.contains("emissiveTexture") ? 1.0f : sm.emissive[2]};
      if (sm.base_colour[3] < 1) mat["alphaMode"] = "BLEND";
      if (sm.double_sided) mat["doubleSided"] = true;
      materials.push_back(mat);
    }
  }
  out["materials"] = materials;
  if (!images.empty()) {
    out["images"] = images;
    out["samplers"] = {{{"magFilter", 9729}, {"minFilter", 9987}, {"wrapS", 10497}, {"wrapT", 10497}}};
    out["textures"] = textures;
  }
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
      // A part seen for a while only: its scale steps between 0 and 1 where the window opens and shuts.
      const GltfFragment& fr = fragments[f];
      if (std::isfinite(fr.shown_from) || std::isfinite(fr.shown_until)) {
        // (Each key's value is decided in double precision, not from its time rounded to a float.)
        const float at_start = 0 >= fr.shown_from && 0 < fr.shown_until ? 1.0f : 0.0f;
        std::vector<float> when = {0.0f}, scale = {at_start, at_start, at_start};
        for (const auto& [edge, after] : {std::pair{fr.shown_from, 1.0f}, std::pair{fr.shown_until, 0.0f}})
          if (std::isfinite(edge) && edge > 0 && float(edge) > when.back()) {
            when.push_back(float(edge));
            scale.insert(scale.end(), {after, after, after});
          }
        samplers.push_back({{"input", b.floats(when, 1, "SCALAR", true)},
                            {"output", b.floats(scale, 3, "VEC3", false)},
                            {"interpolation", "STEP"}});
        channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", f}, {"path", "scale"}}}});
      }
    }
    out["animations"] = {{{"name", "fracture"}, {"samplers", samplers}, {"channels", channels}}};
  }
  while (b.bin.size() % 4) b.bin.push_back(0);
  out["buffers"] = {{{"byteLength", b.bin.size()}}};
  out["bufferViews"] = b.views;
  out["accessors"] = b.accessors;
  const std::string_view bin(reinterpret_cast<const char*>(b.bin.data()), b.bin.size());
  return mesh::writeFileAtomically(
      path, [&](std::ostream& os) { return mesh::detail::writeGlbContainer(os, out.dump(), bin); });
}

} // namespace cleave

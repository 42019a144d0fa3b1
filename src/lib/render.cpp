#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/render.hpp>

#include "shading.hpp"
#include "textures.hpp"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/osmesa.h>
#include <GL/gl.h>
#include <GL/glext.h>
#include <stb_image.h>
#include <stb_image_write.h>
#include <stb_perlin.h>

#include <Eigen/Geometry>
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <filesystem>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <dlfcn.h>
#include <functional>
#include <map>
#include <memory>
#include <string>

namespace cleave {

namespace {

// OSMesa is opened on the first Renderer::create, not linked: its llvmpipe pulls in libLLVM, whose
// relocation cost every cleave run about 0.15 s before main, rendering or not. The names below are
// function pointers in this namespace; unqualified calls in cleave resolve to them, not to the
// prototypes gl.h declares at global scope (which nothing here takes the address of, so nothing links).
// clang-format off
#define CLEAVE_GL_FUNCTIONS(X) \
  X(glActiveTexture) \
  X(glAttachShader) \
  X(glBindBuffer) \
  X(glBindFramebuffer) \
  X(glBindTexture) \
  X(glBindVertexArray) \
  X(glBufferData) \
  X(glBufferSubData) \
  X(glCheckFramebufferStatus) \
  X(glClear) \
  X(glClearColor) \
  X(glCompileShader) \
  X(glCreateProgram) \
  X(glCreateShader) \
  X(glDeleteBuffers) \
  X(glDeleteFramebuffers) \
  X(glDeleteProgram) \
  X(glDeleteShader) \
  X(glDeleteTextures) \
  X(glDeleteVertexArrays) \
  X(glDrawArrays) \
  X(glDrawBuffer) \
  X(glEnable) \
  X(glEnableVertexAttribArray) \
  X(glFinish) \
  X(glFramebufferTexture2D) \
  X(glGenBuffers) \
  X(glGenFramebuffers) \
  X(glGenTextures) \
  X(glGenVertexArrays) \
  X(glGenerateMipmap) \
  X(glGetError) \
  X(glGetProgramiv) \
  X(glGetShaderInfoLog) \
  X(glGetShaderiv) \
  X(glGetUniformLocation) \
  X(glLinkProgram) \
  X(glPixelStorei) \
  X(glReadBuffer) \
  X(glShaderSource) \
  X(glTexImage2D) \
  X(glTexImage3D) \
  X(glTexSubImage3D) \
  X(glTexParameteri) \
  X(glUniform1f) \
  X(glUniform1i) \
  X(glUniform3f) \
  X(glUniformMatrix4fv) \
  X(glUseProgram) \
  X(glVertexAttribPointer) \
  X(glViewport)
// clang-format on
#define CLEAVE_OSMESA_FUNCTIONS(X) X(OSMesaCreateContextAttribs) X(OSMesaMakeCurrent) X(OSMesaDestroyContext)
#define CLEAVE_DECLARE_POINTER(name) decltype(&::name) name = nullptr;
CLEAVE_GL_FUNCTIONS(CLEAVE_DECLARE_POINTER)
CLEAVE_OSMESA_FUNCTIONS(CLEAVE_DECLARE_POINTER)
#undef CLEAVE_DECLARE_POINTER

// Opens libOSMesa and fills the pointers above, once per process (thread-safe). Fails, with the
// loader's message, where the library or one of its entry points is missing; the pointers are then
// left null and nothing calls them.
Status loadOsmesa() {
  static const Status loaded = []() -> Status {
    void* lib = nullptr;
    std::string why;
    for (const char* name : {CLEAVE_OSMESA_LIBRARY, "libOSMesa.so.8", "libOSMesa.so"}) {
      if ((lib = dlopen(name, RTLD_NOW | RTLD_LOCAL))) break;
      if (const char* e = dlerror(); e && why.empty()) why = e;
    }
    if (!lib) return {ErrorCode::IoError, "OSMesa: cannot load the library: " + why};
    using GetProc = void* (*)(const char*);
    auto get_proc = reinterpret_cast<GetProc>(dlsym(lib, "OSMesaGetProcAddress"));
    std::string missing;
    auto find = [&](const char* name) -> void* {
      void* f = dlsym(lib, name);
      if (!f && get_proc) f = get_proc(name);
      if (!f) missing += std::string(missing.empty() ? "" : ", ") + name;
      return f;
    };
#define CLEAVE_LOAD_POINTER(name) name = reinterpret_cast<decltype(name)>(find(#name));
    CLEAVE_OSMESA_FUNCTIONS(CLEAVE_LOAD_POINTER)
    CLEAVE_GL_FUNCTIONS(CLEAVE_LOAD_POINTER)
#undef CLEAVE_LOAD_POINTER
    if (!missing.empty()) {
#define CLEAVE_CLEAR_POINTER(name) name = nullptr;
      CLEAVE_OSMESA_FUNCTIONS(CLEAVE_CLEAR_POINTER)
      CLEAVE_GL_FUNCTIONS(CLEAVE_CLEAR_POINTER)
#undef CLEAVE_CLEAR_POINTER
      return {ErrorCode::IoError, "OSMesa: the library lacks " + missing};
    }
    return {};
  }();
  return loaded;
}

using Vec3f = Eigen::Vector3f;
using Mat4f = Eigen::Matrix4f;
// The asset's textures are drawn from one array of this many layers at most, each resampled to
// kAlbedoSide texels square (mipmapped): 64 MiB of texels at most.
constexpr std::size_t kMaxAlbedoLayers = 64;
constexpr int kAlbedoSide = 512;
constexpr double kPi = 3.14159265358979323846;

// One vertex as the shaders take it: position, normal, tangent, uv, cap flag, colour, and the layer
// of its base-colour texture (-1: none) (16 floats).
struct Vertex {
  float p[3], n[3], t[3], uv[2], cap, c[3], layer;
};

// The asset's materials as the renderer draws them: a base colour and a texture layer each.
struct DrawnMaterial {
  std::array<float, 3> colour = {1, 1, 1};
  float layer = -1;
  std::uint32_t uv_set = 0;
};

const char* kVertexShader = R"(#version 330 core
layout(location = 0) in vec3 p;
layout(location = 1) in vec3 n;
layout(location = 2) in vec3 t;
layout(location = 3) in vec2 uv;
layout(location = 4) in float cap;
layout(location = 5) in vec3 colour;
layout(location = 6) in float layer;
uniform mat4 view_projection;
uniform mat4 light_projection;
out vec3 world; out vec4 light_space; out vec3 normal; out vec3 tangent; out vec2 tex; out float is_cap; out vec3 base;
out float albedo_layer;
void main() {
  world = p; normal = n; tangent = t; tex = uv; is_cap = cap; base = colour; albedo_layer = layer;
  light_space = light_projection * vec4(p, 1.0);
  gl_Position = view_projection * vec4(p, 1.0);
}
)";

// Blinn-Phong under a key light and a sky/ground hemisphere; caps perturbed by the normal map; the
// ground gets a soft checker so that scale and contact read; gamma 2.2 on the way out.
const char* kFragmentShader = R"(#version 330 core
in vec3 world; in vec4 light_space; in vec3 normal; in vec3 tangent; in vec2 tex; in float is_cap; in vec3 base;
in float albedo_layer;
uniform sampler2DArray albedo_maps; // the asset's base-colour textures, sRGB, one layer each
uniform float cap_layer;            // the fracture faces' texture layer, -1: none
uniform vec3 eye; uniform vec3 light; uniform vec3 up; uniform sampler2D normal_map; uniform int use_map;
uniform float checker;
uniform sampler2D shadow_map; uniform int use_shadows; uniform float shadow_bias;
// The share of the key light that reaches this point: 3 x 3 depth-map taps (percentage closer).
float lightReaching(vec3 N, vec3 L) {
  if (use_shadows == 0) return 1.0;
  vec3 q = light_space.xyz / light_space.w * 0.5 + 0.5;
  if (q.x <= 0.0 || q.x >= 1.0 || q.y <= 0.0 || q.y >= 1.0 || q.z >= 1.0) return 1.0;
  float bias = shadow_bias * (1.0 + 2.0 * (1.0 - max(dot(N, L), 0.0)));
  vec2 texel = 1.0 / vec2(textureSize(shadow_map, 0));
  float lit = 0.0;
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      lit += q.z - bias <= texture(shadow_map, q.xy + vec2(dx, dy) * texel).r ? 1.0 : 0.0;
  return lit / 9.0;
}
out vec4 colour;
void main() {
  vec3 N = normalize(normal);
  vec3 V = normalize(eye - world);
  if (dot(N, V) < 0.0) N = -N;
  vec3 albedo = base;
  if (is_cap < 0.5 && albedo_layer > -0.5) albedo *= pow(texture(albedo_maps, vec3(tex, albedo_layer)).rgb, vec3(2.2));
  if (is_cap > 0.5 && is_cap < 1.5 && cap_layer > -0.5) albedo *= pow(texture(albedo_maps, vec3(tex, cap_layer)).rgb, vec3(2.2));
  float shininess = 60.0, spec_strength = 0.35;
  if (is_cap > 1.5) { // the ground
    vec2 q = floor(world.xy * checker) + floor(world.yz * checker) + floor(world.zx * checker);
    albedo *= 0.92 + 0.08 * mod(q.x + q.y, 2.0);
    spec_strength = 0.05;
  } else if (is_cap > 0.5) {
    if (use_map == 1) {
      vec3 T = normalize(tangent - N * dot(N, tangent));
      vec3 B = cross(N, T);
      vec3 m = texture(normal_map, tex).xyz * 2.0 - 1.0;
      N = normalize(T * m.x + B * m.y + N * m.z);
    }
    shininess = 12.0; spec_strength = 0.15;
  }
  vec3 L = normalize(light);
  float reach = lightReaching(normalize(normal), L);
  float diffuse = max(dot(N, L), 0.0) * reach;
  float hemi = 0.5 + 0.5 * dot(N, normalize(up));
  float spec = pow(max(dot(N, normalize(L + V)), 0.0), shininess) * spec_strength * reach;
  vec3 lit = albedo * (0.22 + 0.18 * hemi + 0.75 * diffuse) + vec3(spec);
  colour = vec4(pow(clamp(lit, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
)";

// The item's triangles as vertices: smooth outer normals (the asset's own where it gives them), flat
// cap normals with their UV tangents; outer triangles with the asset's attributes take their
// material's colour, times the vertex colour, and its texture at their UVs.
void appendItem(const RenderItem& item, const RenderOptions& o, const std::array<float, 3>& cap_colour,
                const std::vector<DrawnMaterial>& materials, std::vector<Vertex>& out) {
  const mesh::TriangleMesh& m = *item.mesh;
  const mesh::CornerAttributes* a = item.attributes;
  if (a && a->material.size() != m.triangleCount()) a = nullptr; // not this mesh's
  const std::vector<mesh::Vec3> normals = detail::cornerNormals(m, item.cap, o.crease_degrees);
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    if (!(normals[3 * t].norm() > 0)) continue; // degenerate: nothing to see
    const bool cap = t < item.cap.size() && item.cap[t];
    const bool mapped = cap && t < item.uv.size();
    const mesh::Vec3 tangent = mapped ? detail::uvTangent(m, t, item.uv[t]) : mesh::Vec3::UnitX();
    const DrawnMaterial* dm = nullptr;
    if (!cap && a && a->material[t] < materials.size()) dm = &materials[a->material[t]];
    for (int c = 0; c < 3; ++c) {
      Vertex v{};
      const mesh::Vec3 p = m.vertices[m.triangles[t][c]] + item.offset;
      mesh::Vec3 n = normals[3 * t + c];
      if (!cap && a) {
        const float* g = &a->normal[t][3 * c];
        if (g[0] != 0 || g[1] != 0 || g[2] != 0) n = item.attributes_turn * mesh::Vec3(g[0], g[1], g[2]);
      }
      for (int k = 0; k < 3; ++k) v.p[k] = float(p[k]), v.n[k] = float(n[k]), v.t[k] = float(tangent[k]);
      if (mapped) v.uv[0] = item.uv[t][2 * c], v.uv[1] = item.uv[t][2 * c + 1];
      v.cap = cap ? 1.0f : 0.0f;
      v.layer = -1;
      const auto& col = cap ? cap_colour : dm ? dm->colour : item.colour;
      for (int k = 0; k < 3; ++k) v.c[k] = col[k];
      if (dm && !a->colour.empty())
        for (int k = 0; k < 3; ++k) v.c[k] *= a->colour[t][4 * c + k];
      if (dm && dm->layer >= 0 && dm->uv_set < a->uv.size()) {
        // Texture rows are uploaded top first, so the image's top is t = 0; the asset's v runs up.
        v.uv[0] = a->uv[dm->uv_set][t][2 * c], v.uv[1] = 1.0f - a->uv[dm->uv_set][t][2 * c + 1];
        v.layer = dm->layer;
      }
      out.push_back(v);
    }
  }
}

Mat4f lookAt(const Vec3f& eye, const Vec3f& target, const Vec3f& up) {
  const Vec3f f = (target - eye).normalized(), s = f.cross(up).normalized(), u = s.cross(f);
  Mat4f m = Mat4f::Identity();
  m.block<1, 3>(0, 0) = s.transpose();
  m.block<1, 3>(1, 0) = u.transpose();
  m.block<1, 3>(2, 0) = -f.transpose();
  m(0, 3) = -s.dot(eye), m(1, 3) = -u.dot(eye), m(2, 3) = f.dot(eye);
  return m;
}

// A box [-half, half]² × [near, far] in front of the eye onto the clip cube.
Mat4f orthographic(double half, double near, double far) {
  Mat4f m = Mat4f::Identity();
  m(0, 0) = m(1, 1) = float(1 / half);
  m(2, 2) = float(-2 / (far - near)), m(2, 3) = float(-(far + near) / (far - near));
  return m;
}

// The depth pass: positions only, from the light.
const char* kDepthVertexShader = R"(#version 330 core
layout(location = 0) in vec3 p;
uniform mat4 light_projection;
void main() { gl_Position = light_projection * vec4(p, 1.0); }
)";
const char* kDepthFragmentShader = R"(#version 330 core
void main() {}
)";
// The shadow map's side: the larger side of the render, from 512 to 2048 texels.
int shadowMapSize(int W, int H) { return std::clamp(std::max(W, H), 512, 2048); }

Mat4f perspective(double fov_degrees, double aspect, double near, double far) {
  const double f = 1.0 / std::tan(0.5 * fov_degrees * kPi / 180.0);
  Mat4f m = Mat4f::Zero();
  m(0, 0) = float(f / aspect), m(1, 1) = float(f);
  m(2, 2) = float((far + near) / (near - far)), m(2, 3) = float(2 * far * near / (near - far));
  m(3, 2) = -1;
  return m;
}

GLuint compile(GLenum kind, const char* source, std::string& log) {
  const GLuint s = glCreateShader(kind);
  glShaderSource(s, 1, &source, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char text[1024] = {};
    glGetShaderInfoLog(s, sizeof text - 1, nullptr, text);
    log = text;
  }
  return s;
}

// The normal map from the disk cache, made and cached when missing or unreadable.
Image cachedNormalMap(const RenderOptions& o) {
  constexpr int kSize = 512;
  std::error_code ec;
  const std::filesystem::path dir =
      o.cache_dir.empty() ? std::filesystem::temp_directory_path(ec) / "cleave-cache" : o.cache_dir;
  const std::filesystem::path file = dir / ("fracture-normal-map-" + std::to_string(kSize) + "-v1.png");
  if (auto cached = readPng(file); cached && cached->width == kSize && cached->height == kSize) return *cached;
  Image map = noiseNormalMap(kSize);
  (void)writePng(map, file); // a cache: failing to keep it only costs time next run
  return map;
}

} // namespace

Image noiseNormalMap(int size, double strength, std::uint32_t seed) {
  // fBm of tileable Perlin noise: octave k repeats every 2^(k+2) cells across the map.
  std::vector<double> height(std::size_t(size) * size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double sum = 0, amp = 1;
      for (int k = 0; k < 6; ++k) {
        const int wrap = 4 << k;
        const float u = float(x) / float(size) * float(wrap), v = float(y) / float(size) * float(wrap);
        sum += amp * stb_perlin_noise3_seed(u, v, 0.5f * float(k), wrap, wrap, 0, int(seed));
        amp *= 0.5;
      }
      height[std::size_t(y) * size + x] = sum;
    }
  Image img;
  img.width = img.height = size;
  img.rgb.resize(std::size_t(size) * size * 3);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      auto h = [&](int i, int j) { return height[std::size_t((j + size) % size) * size + (i + size) % size]; };
      const double dx = (h(x + 1, y) - h(x - 1, y)) * 0.5 * strength * size / 64.0;
      const double dy = (h(x, y + 1) - h(x, y - 1)) * 0.5 * strength * size / 64.0;
      const mesh::Vec3 n = mesh::Vec3(-dx, -dy, 1).normalized();
      for (int k = 0; k < 3; ++k)
        img.rgb[(std::size_t(y) * size + x) * 3 + k] = std::uint8_t(std::lround((n[k] * 0.5 + 0.5) * 255.0));
    }
  return img;
}

std::vector<RenderItem> fragmentItems(const volume::ShatterResult& result, double explode,
                                      std::span<const mesh::CornerAttributes> attributes) {
  double volume = 0;
  mesh::Vec3 centre = mesh::Vec3::Zero();
  for (const auto& f : result.fragments) volume += f.volume, centre += f.volume * f.mass.centroid;
  if (volume > 0) centre /= volume;
  std::vector<RenderItem> items;
  for (const auto& f : result.fragments) {
    RenderItem item;
    item.mesh = &f.fragment.mesh;
    item.cap = f.fragment.cap;
    item.uv = f.fragment.uv;
    item.offset = explode * (f.mass.centroid - centre);
    if (items.size() < attributes.size()) item.attributes = &attributes[items.size()];
    items.push_back(item);
  }
  return items;
}

Result<Image> renderFragments(const volume::ShatterResult& result, double explode, const RenderOptions& options,
                              const mesh::SurfaceAttributes* attributes, std::vector<std::string>* warnings) {
  if (!std::isfinite(explode) || explode < 0) return {ErrorCode::InvalidArgument, "explode must be >= 0"};
  auto r = Renderer::create(options);
  if (!r) return r.status();
  std::vector<mesh::CornerAttributes> corners;
  const bool asset = attributes && attributes->any();
  if (asset || !options.cap_texture.empty()) {
    std::vector<std::string> w = r->setMaterials(asset ? std::span<const mesh::SurfaceMaterial>(attributes->materials)
                                                       : std::span<const mesh::SurfaceMaterial>());
    if (warnings) warnings->insert(warnings->end(), w.begin(), w.end());
  }
  if (asset) {
    mesh::AttributeSampler sampler(*attributes);
    for (const auto& f : result.fragments) corners.push_back(sampler.sample(f.fragment.mesh, f.fragment.cap));
  }
  return r->frame(fragmentItems(result, explode, corners));
}

Result<Image> renderFile(const std::filesystem::path& path, double explode, const RenderOptions& options) {
  if (!std::isfinite(explode) || explode < 0) return {ErrorCode::InvalidArgument, "explode must be >= 0"};
  // The loader reads the file first in its forked, time-limited child (assimp crashes or hangs on
  // some malformed files); only a file it read is parsed again here, for its nodes and materials.
  auto checked = mesh::loadMesh(path);
  if (!checked) return checked.status();
  // The file's up axis, as the loader read it (a .glb is y up): the picture is drawn in cleave's z up.
  const Eigen::Matrix3d to_world = checked->report.frame.toWorld();
  Assimp::Importer importer;
  const aiScene* scene = importer.ReadFile(path.string(), aiProcess_Triangulate);
  if (!scene || !scene->mRootNode)
    return {ErrorCode::ParseError, path.string() + ": " + std::string(importer.GetErrorString())};
  // One part per node that holds meshes, in the node's world transform.
  struct Part {
    mesh::TriangleMesh mesh;
    std::vector<std::uint8_t> cap;
    std::vector<std::array<float, 6>> uv;
  };
  std::vector<Part> parts;
  std::function<void(const aiNode*, const aiMatrix4x4&)> walk = [&](const aiNode* node, const aiMatrix4x4& parent) {
    const aiMatrix4x4 world = parent * node->mTransformation;
    if (node->mNumMeshes > 0) {
      Part part;
      std::map<std::array<float, 3>, std::uint32_t> welded;
      for (unsigned k = 0; k < node->mNumMeshes; ++k) {
        const aiMesh* m = scene->mMeshes[node->mMeshes[k]];
        const aiMaterial* mat = scene->mMaterials[m->mMaterialIndex];
        const bool cap = std::string(mat->GetName().C_Str()) == "fracture surface";
        // glTF stores corners unshared; equal positions are welded again so that outer normals smooth.
        std::vector<std::uint32_t> index(m->mNumVertices);
        for (unsigned v = 0; v < m->mNumVertices; ++v) {
          const aiVector3D p = world * m->mVertices[v];
          const auto [it, fresh] = welded.try_emplace({p.x, p.y, p.z}, std::uint32_t(part.mesh.vertices.size()));
          if (fresh) part.mesh.vertices.push_back(to_world * mesh::Vec3(p.x, p.y, p.z));
          index[v] = it->second;
        }
        for (unsigned f = 0; f < m->mNumFaces; ++f) {
          const aiFace& face = m->mFaces[f];
          if (face.mNumIndices != 3) continue;
          part.mesh.triangles.push_back({index[face.mIndices[0]], index[face.mIndices[1]], index[face.mIndices[2]]});
          part.mesh.source.push_back(cap ? mesh::Fragment::kCapSource : f);
          part.cap.push_back(cap ? 1 : 0);
          std::array<float, 6> uv{};
          if (cap && m->HasTextureCoords(0))
            for (int c = 0; c < 3; ++c) {
              const aiVector3D t = m->mTextureCoords[0][face.mIndices[c]];
              uv[2 * c] = t.x, uv[2 * c + 1] = t.y;
            }
          part.uv.push_back(uv);
        }
      }
      if (!part.mesh.triangles.empty()) parts.push_back(std::move(part));
    }
    for (unsigned c = 0; c < node->mNumChildren; ++c) walk(node->mChildren[c], world);
  };
  walk(scene->mRootNode, aiMatrix4x4());
  if (parts.empty()) return {ErrorCode::EmptyMesh, path.string() + ": no triangles to render"};
  std::vector<mesh::Vec3> centres;
  mesh::Vec3 all = mesh::Vec3::Zero();
  std::size_t count = 0;
  for (const Part& p : parts) {
    mesh::Vec3 c = mesh::Vec3::Zero();
    for (const mesh::Vec3& v : p.mesh.vertices) c += v;
    all += c, count += p.mesh.vertices.size();
    centres.push_back(c / double(p.mesh.vertices.size()));
  }
  all /= double(count);
  std::vector<RenderItem> items;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    RenderItem item;
    item.mesh = &parts[k].mesh, item.cap = parts[k].cap, item.uv = parts[k].uv;
    item.offset = explode * (centres[k] - all);
    items.push_back(item);
  }
  auto img = render(items, options);
  if (!img) return {img.status().code(), path.string() + ": " + img.status().message()};
  return img;
}

std::vector<std::uint8_t> encodePng(const Image& image) {
  std::vector<std::uint8_t> png;
  if (image.width <= 0 || image.height <= 0 || image.rgb.size() != std::size_t(image.width) * image.height * 3)
    return png;
  const auto sink = [](void* context, void* data, int size) {
    auto* out = static_cast<std::vector<std::uint8_t>*>(context);
    out->insert(out->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + size);
  };
  if (!stbi_write_png_to_func(sink, &png, image.width, image.height, 3, image.rgb.data(), image.width * 3)) png.clear();
  return png;
}

Status writePng(const Image& image, const std::filesystem::path& path) {
  const std::vector<std::uint8_t> png = encodePng(image);
  if (png.empty()) return {ErrorCode::InvalidArgument, path.string() + ": image has no pixels"};
  return mesh::writeFileAtomically(path, [&](std::ostream& os) {
    os.write(reinterpret_cast<const char*>(png.data()), std::streamsize(png.size()));
    return bool(os);
  });
}

Result<Image> readPng(const std::filesystem::path& path) {
  int w = 0, h = 0, channels = 0;
  unsigned char* data = stbi_load(path.string().c_str(), &w, &h, &channels, 3);
  if (!data) return {ErrorCode::ParseError, path.string() + ": not a readable image"};
  Image img;
  img.width = w, img.height = h;
  img.rgb.assign(data, data + std::size_t(w) * h * 3);
  stbi_image_free(data);
  return img;
}

// The GL state kept between frames: context, colour/depth buffer, program, normal-map texture.
struct Renderer::Impl {
  RenderOptions o;
  OSMesaContext ctx = nullptr;
  std::vector<std::uint8_t> buffer;
  GLuint program = 0, vs = 0, fs = 0, vao = 0, vbo = 0, tex = 0;
  GLuint depth_program = 0, depth_vs = 0, depth_fs = 0, shadow_fbo = 0, shadow_tex = 0; // shadows only
  GLuint albedo = 0; // the asset's base-colour textures as one array, a layer each (1 × 1 white until set)
  std::vector<DrawnMaterial> materials;
  float cap_layer = -1; // the fracture faces' texture in `albedo`
  int W = 0, H = 0;
  // Kept between frames: the vertex list (no allocation once it has grown) and the GL buffer's size
  // (re-specified only when a frame needs more, otherwise overwritten in place).
  std::vector<Vertex> vertices;
  std::size_t vbo_bytes = 0;
  ~Impl() {
    if (!ctx) return;
    if (OSMesaMakeCurrent(ctx, buffer.data(), GL_UNSIGNED_BYTE, W, H)) {
      glDeleteTextures(1, &tex);
      glDeleteTextures(1, &albedo);
      if (shadow_fbo) glDeleteFramebuffers(1, &shadow_fbo);
      if (shadow_tex) glDeleteTextures(1, &shadow_tex);
      if (depth_program) glDeleteProgram(depth_program);
      if (depth_vs) glDeleteShader(depth_vs);
      if (depth_fs) glDeleteShader(depth_fs);
      glDeleteBuffers(1, &vbo);
      glDeleteVertexArrays(1, &vao);
      glDeleteProgram(program);
      glDeleteShader(vs);
      glDeleteShader(fs);
    }
    OSMesaDestroyContext(ctx);
  }
};

Renderer::Renderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;
Renderer::~Renderer() = default;

Result<Renderer> Renderer::create(const RenderOptions& o) {
  if (o.width < 1 || o.height < 1 || o.width > 8192 || o.height > 8192 || o.supersample < 1 || o.supersample > 4)
    return {ErrorCode::InvalidArgument, "image size must be 1 to 8192 and supersampling 1 to 4"};
  if (!o.up.allFinite() || !(o.up.norm() > 0)) return {ErrorCode::InvalidArgument, "the up direction is zero"};
  if (auto st = loadOsmesa(); !st) return st;
  auto r = std::make_unique<Impl>();
  r->o = o;
  r->W = o.width * o.supersample, r->H = o.height * o.supersample;
  const int attribs[] = {OSMESA_FORMAT,
                         OSMESA_RGBA,
                         OSMESA_DEPTH_BITS,
                         24,
                         OSMESA_PROFILE,
                         OSMESA_CORE_PROFILE,
                         OSMESA_CONTEXT_MAJOR_VERSION,
                         3,
                         OSMESA_CONTEXT_MINOR_VERSION,
                         3,
                         0};
  r->ctx = OSMesaCreateContextAttribs(attribs, nullptr);
  if (!r->ctx) return {ErrorCode::IoError, "OSMesa: no GL 3.3 core context"};
  r->buffer.resize(std::size_t(r->W) * r->H * 4);
  if (!OSMesaMakeCurrent(r->ctx, r->buffer.data(), GL_UNSIGNED_BYTE, r->W, r->H))
    return {ErrorCode::IoError,
            "OSMesa: cannot bind a " + std::to_string(r->W) + "x" + std::to_string(r->H) + " buffer"};
  // Compiles and links a vertex and fragment shader pair into `program`.
  auto build = [](const char* vertex, const char* fragment, GLuint& vs, GLuint& fs, GLuint& program,
                  const char* what) -> Status {
    std::string log;
    vs = compile(GL_VERTEX_SHADER, vertex, log);
    fs = compile(GL_FRAGMENT_SHADER, fragment, log);
    if (!log.empty())
      return {ErrorCode::IoError, std::string("OSMesa: ") + what + ": " + log.substr(0, log.find('\n'))};
    program = glCreateProgram();
    glAttachShader(program, vs);
    glAttachShader(program, fs);
    glLinkProgram(program);
    GLint linked = 0;
    glGetProgramiv(program, GL_LINK_STATUS, &linked);
    if (!linked) return {ErrorCode::IoError, std::string("OSMesa: the ") + what + " does not link"};
    return {};
  };
  if (auto st = build(kVertexShader, kFragmentShader, r->vs, r->fs, r->program, "shader"); !st) return st;
  glGenVertexArrays(1, &r->vao);
  glBindVertexArray(r->vao);
  glGenBuffers(1, &r->vbo);
  glBindBuffer(GL_ARRAY_BUFFER, r->vbo);
  const std::size_t offsets[] = {offsetof(Vertex, p),    offsetof(Vertex, n),   offsetof(Vertex, t),
                                 offsetof(Vertex, uv),   offsetof(Vertex, cap), offsetof(Vertex, c),
                                 offsetof(Vertex, layer)};
  const int sizes[] = {3, 3, 3, 2, 1, 3, 1};
  for (GLuint a = 0; a < 7; ++a) {
    glEnableVertexAttribArray(a);
    glVertexAttribPointer(a, sizes[a], GL_FLOAT, GL_FALSE, sizeof(Vertex), reinterpret_cast<const void*>(offsets[a]));
  }
  const Image map = cachedNormalMap(o);
  glGenTextures(1, &r->tex);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, r->tex);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, map.width, map.height, 0, GL_RGB, GL_UNSIGNED_BYTE, map.rgb.data());
  glGenerateMipmap(GL_TEXTURE_2D);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  // Until setMaterials: a one-texel white array, so that the sampler is always complete.
  glGenTextures(1, &r->albedo);
  glActiveTexture(GL_TEXTURE2);
  glBindTexture(GL_TEXTURE_2D_ARRAY, r->albedo);
  const std::uint8_t white[4] = {255, 255, 255, 255};
  glTexImage3D(GL_TEXTURE_2D_ARRAY, 0, GL_RGBA8, 1, 1, 1, 0, GL_RGBA, GL_UNSIGNED_BYTE, white);
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glActiveTexture(GL_TEXTURE0);
  if (o.shadows) {
    if (auto st =
            build(kDepthVertexShader, kDepthFragmentShader, r->depth_vs, r->depth_fs, r->depth_program, "depth shader");
        !st)
      return st;
    glGenTextures(1, &r->shadow_tex);
    glActiveTexture(GL_TEXTURE1);
    glBindTexture(GL_TEXTURE_2D, r->shadow_tex);
    const int side = shadowMapSize(r->W, r->H);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT24, side, side, 0, GL_DEPTH_COMPONENT, GL_FLOAT, nullptr);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glGenFramebuffers(1, &r->shadow_fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, r->shadow_fbo);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, r->shadow_tex, 0);
    glDrawBuffer(GL_NONE);
    glReadBuffer(GL_NONE);
    const bool complete = glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glActiveTexture(GL_TEXTURE0);
    if (!complete) return {ErrorCode::IoError, "OSMesa: the shadow map's framebuffer is incomplete"};
  }
  if (glGetError() != GL_NO_ERROR) return {ErrorCode::IoError, "OSMesa: GL reported an error while setting up"};
  return Renderer(std::move(r));
}

void Renderer::setCamera(const Camera& camera) { impl_->o.camera = camera; }

std::vector<std::string> Renderer::setMaterials(std::span<const mesh::SurfaceMaterial> materials) {
  Impl& r = *impl_;
  std::vector<std::string> warnings;
  r.materials.assign(materials.size(), DrawnMaterial{});
  std::vector<std::vector<std::uint8_t>> layers;
  std::vector<std::pair<std::string, int>> layer_of; // (texture's file or "embedded N", layer)
  for (std::size_t i = 0; i < materials.size(); ++i) {
    const mesh::SurfaceMaterial& sm = materials[i];
    DrawnMaterial& dm = r.materials[i];
    for (int k = 0; k < 3; ++k) dm.colour[k] = sm.base_colour[k];
    dm.uv_set = sm.base_colour_texture.uv_set;
    const mesh::TextureRef& ref = sm.base_colour_texture;
    if (ref.empty()) continue;
    const std::string key = ref.file.empty() ? "embedded " + std::to_string(i) : ref.file;
    auto known = std::find_if(layer_of.begin(), layer_of.end(), [&](const auto& e) { return e.first == key; });
    if (known != layer_of.end()) {
      dm.layer = float(known->second);
      continue;
    }
    int layer = -1;
    if (layers.size() >= kMaxAlbedoLayers) {
      warnings.push_back(key + ": over " + std::to_string(kMaxAlbedoLayers) + " textures; drawn in its colour");
    } else if (auto image = detail::decodeTexture(ref); !image) {
      warnings.push_back(image.status().message() + "; drawn in its colour");
    } else {
      layers.push_back(detail::resampleSquare(*image, kAlbedoSide));
      layer = int(layers.size()) - 1;
    }
    layer_of.push_back({key, layer});
    dm.layer = float(layer);
  }
  r.cap_layer = -1;
  if (!r.o.cap_texture.empty()) {
    mesh::TextureRef ref;
    ref.file = r.o.cap_texture;
    if (auto image = detail::decodeTexture(ref); !image) {
      warnings.push_back(image.status().message() + "; the fracture faces keep their colour");
    } else if (layers.size() < kMaxAlbedoLayers) {
      layers.push_back(detail::resampleSquare(*image, kAlbedoSide));
      r.cap_layer = float(layers.size() - 1);
    }
  }
  if (!OSMesaMakeCurrent(r.ctx, r.buffer.data(), GL_UNSIGNED_BYTE, r.W, r.H)) {
    warnings.push_back("OSMesa: cannot make the context current; textures not drawn");
    for (DrawnMaterial& dm : r.materials) dm.layer = -1;
    return warnings;
  }
  glActiveTexture(GL_TEXTURE2);
  glBindTexture(GL_TEXTURE_2D_ARRAY, r.albedo);
  if (!layers.empty()) {
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage3D(GL_TEXTURE_2D_ARRAY, 0, GL_RGBA8, kAlbedoSide, kAlbedoSide, GLsizei(layers.size()), 0, GL_RGBA,
                 GL_UNSIGNED_BYTE, nullptr);
    for (std::size_t l = 0; l < layers.size(); ++l)
      glTexSubImage3D(GL_TEXTURE_2D_ARRAY, 0, 0, 0, GLint(l), kAlbedoSide, kAlbedoSide, 1, GL_RGBA, GL_UNSIGNED_BYTE,
                      layers[l].data());
    glGenerateMipmap(GL_TEXTURE_2D_ARRAY);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_T, GL_REPEAT);
  }
  glActiveTexture(GL_TEXTURE0);
  if (glGetError() != GL_NO_ERROR) {
    warnings.push_back("OSMesa: the textures did not upload; drawn in their colours");
    for (DrawnMaterial& dm : r.materials) dm.layer = -1;
    r.cap_layer = -1;
  }
  return warnings;
}

Result<Image> Renderer::frame(std::span<const RenderItem> items) {
  Impl& r = *impl_;
  const RenderOptions& o = r.o;
  std::vector<Vertex>& vertices = r.vertices;
  vertices.clear();
  for (const RenderItem& item : items)
    if (item.mesh) appendItem(item, o, o.cap_colour, r.materials, vertices);
  if (vertices.empty()) return {ErrorCode::InvalidArgument, "nothing to render: no triangles"};
  // Frame: the bounding sphere of everything drawn.
  mesh::Aabb box;
  for (const Vertex& v : vertices) box.extend(mesh::Vec3(v.p[0], v.p[1], v.p[2]));
  const mesh::Vec3 centre = 0.5 * (box.min + box.max);
  const double radius = std::max(0.5 * box.extent().norm(), 1e-9);
  const mesh::Vec3 up = o.up.normalized();
  Camera cam;
  if (o.camera) {
    cam = *o.camera;
  } else {
    // 35° azimuth, 25° elevation, far enough that the sphere fits the narrower field of view.
    const mesh::Vec3 side = up.unitOrthogonal(), other = up.cross(side);
    const double az = 35 * kPi / 180, el = 25 * kPi / 180;
    const mesh::Vec3 dir = std::cos(el) * (std::cos(az) * side + std::sin(az) * other) + std::sin(el) * up;
    const double aspect = double(o.width) / o.height;
    const double half = 0.5 * cam.fov_degrees * kPi / 180;
    const double narrow = aspect >= 1 ? half : std::atan(std::tan(half) * aspect);
    cam.eye = centre + dir * (1.02 * radius / std::sin(narrow));
    cam.target = centre;
  }
  const std::size_t item_vertices = vertices.size(); // the shadow casters (not the ground)
  // The ground: a square of 30 radii under the lowest point, drawn as flag 2.
  if (o.ground) {
    double lowest = HUGE_VAL;
    for (const Vertex& v : vertices) lowest = std::min(lowest, mesh::Vec3(v.p[0], v.p[1], v.p[2]).dot(up));
    if (o.ground_level) lowest = *o.ground_level;
    const mesh::Vec3 a = up.unitOrthogonal() * 15 * radius, b = up.cross(up.unitOrthogonal()) * 15 * radius;
    const mesh::Vec3 base = centre + (lowest - centre.dot(up)) * up;
    const mesh::Vec3 corner[4] = {base - a - b, base + a - b, base + a + b, base - a + b};
    for (int k : {0, 1, 2, 0, 2, 3}) {
      Vertex v{};
      for (int d = 0; d < 3; ++d) v.p[d] = float(corner[k][d]), v.n[d] = float(up[d]);
      v.cap = 2;
      v.layer = -1;
      v.c[0] = 0.55f, v.c[1] = 0.56f, v.c[2] = 0.58f;
      vertices.push_back(v);
    }
  }
  if (!OSMesaMakeCurrent(r.ctx, r.buffer.data(), GL_UNSIGNED_BYTE, r.W, r.H))
    return {ErrorCode::IoError, "OSMesa: cannot make the context current"};
  glUseProgram(r.program);
  glBindVertexArray(r.vao);
  glBindBuffer(GL_ARRAY_BUFFER, r.vbo);
  const std::size_t bytes = vertices.size() * sizeof(Vertex);
  if (bytes > r.vbo_bytes) {
    r.vbo_bytes = bytes + bytes / 4;
    glBufferData(GL_ARRAY_BUFFER, GLsizeiptr(r.vbo_bytes), nullptr, GL_DYNAMIC_DRAW);
  }
  glBufferSubData(GL_ARRAY_BUFFER, 0, GLsizeiptr(bytes), vertices.data());
  glActiveTexture(GL_TEXTURE2);
  glBindTexture(GL_TEXTURE_2D_ARRAY, r.albedo);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, r.tex);

  const Vec3f eye = cam.eye.cast<float>(), target = cam.target.cast<float>();
  Vec3f view_up = up.cast<float>();
  if (std::abs((target - eye).normalized().dot(view_up)) > 0.999f) view_up = up.unitOrthogonal().cast<float>();
  const double distance = (cam.eye - cam.target).norm();
  // Near at a fiftieth of the distance (the ground reaches to 15 radii): depth keeps 24 bits' worth.
  const Mat4f vp = perspective(cam.fov_degrees, double(r.W) / r.H, 0.02 * distance, distance + 40 * radius) *
                   lookAt(eye, target, view_up);
  const GLuint program = r.program;
  const mesh::Vec3 light = (0.6 * up + 0.5 * up.unitOrthogonal() + 0.35 * up.cross(up.unitOrthogonal())).normalized();
  // The light's view: an orthographic box around the items' bounding sphere, looking along −light.
  const Vec3f light_up = (std::abs(light.dot(up)) > 0.999 ? up.unitOrthogonal() : up).cast<float>();
  const Mat4f light_vp = orthographic(radius, 0.0, 4 * radius) *
                         lookAt((centre + 2 * radius * light).cast<float>(), centre.cast<float>(), light_up);
  const int shadow_side = shadowMapSize(r.W, r.H);
  if (o.shadows) {
    glBindFramebuffer(GL_FRAMEBUFFER, r.shadow_fbo);
    glViewport(0, 0, shadow_side, shadow_side);
    glEnable(GL_DEPTH_TEST);
    glClear(GL_DEPTH_BUFFER_BIT);
    glUseProgram(r.depth_program);
    glUniformMatrix4fv(glGetUniformLocation(r.depth_program, "light_projection"), 1, GL_FALSE, light_vp.data());
    glDrawArrays(GL_TRIANGLES, 0, GLsizei(item_vertices));
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glUseProgram(program);
    glActiveTexture(GL_TEXTURE1);
    glBindTexture(GL_TEXTURE_2D, r.shadow_tex);
    glActiveTexture(GL_TEXTURE0);
  }
  glUniformMatrix4fv(glGetUniformLocation(program, "view_projection"), 1, GL_FALSE, vp.data());
  glUniformMatrix4fv(glGetUniformLocation(program, "light_projection"), 1, GL_FALSE, light_vp.data());
  glUniform1i(glGetUniformLocation(program, "shadow_map"), 1);
  glUniform1i(glGetUniformLocation(program, "use_shadows"), o.shadows ? 1 : 0);
  // 1.5 texels (2 r / side each) over the box's depth range of 4 r: 0.75 / side in depth units, against acne.
  glUniform1f(glGetUniformLocation(program, "shadow_bias"), float(0.75 / shadow_side));
  glUniform3f(glGetUniformLocation(program, "eye"), eye.x(), eye.y(), eye.z());
  glUniform3f(glGetUniformLocation(program, "light"), float(light.x()), float(light.y()), float(light.z()));
  glUniform3f(glGetUniformLocation(program, "up"), float(up.x()), float(up.y()), float(up.z()));
  glUniform1i(glGetUniformLocation(program, "normal_map"), 0);
  glUniform1i(glGetUniformLocation(program, "albedo_maps"), 2);
  glUniform1f(glGetUniformLocation(program, "cap_layer"), r.cap_layer);
  glUniform1i(glGetUniformLocation(program, "use_map"), o.normal_map ? 1 : 0);
  glUniform1f(glGetUniformLocation(program, "checker"), float(2.0 / radius));
  glViewport(0, 0, r.W, r.H);
  glEnable(GL_DEPTH_TEST);
  glClearColor(0.86f, 0.89f, 0.93f, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glDrawArrays(GL_TRIANGLES, 0, GLsizei(vertices.size()));
  glFinish();
  if (glGetError() != GL_NO_ERROR) return {ErrorCode::IoError, "OSMesa: GL reported an error while drawing"};

  // Box-filter the supersamples; OSMesa's rows run bottom to top.
  Image img;
  img.width = o.width, img.height = o.height;
  img.rgb.resize(std::size_t(o.width) * o.height * 3);
  const int s = o.supersample, W = r.W, H = r.H;
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x)
      for (int k = 0; k < 3; ++k) {
        int sum = 0;
        for (int dy = 0; dy < s; ++dy)
          for (int dx = 0; dx < s; ++dx)
            sum += r.buffer[(std::size_t(H - 1 - (y * s + dy)) * W + (x * s + dx)) * 4 + k];
        img.rgb[(std::size_t(y) * o.width + x) * 3 + k] = std::uint8_t((sum + s * s / 2) / (s * s));
      }
  return img;
}

Result<Image> render(std::span<const RenderItem> items, const RenderOptions& o) {
  auto r = Renderer::create(o);
  if (!r) return r.status();
  return r->frame(items);
}

} // namespace cleave

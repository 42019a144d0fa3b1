/// @file render.hpp
/// @brief Offscreen rendering through OSMesa (no display): shaded fragments on a ground plane, the
///        fracture faces bump-mapped with a normal map made from Perlin noise, written as PNG.
///
/// Units: whatever the meshes use (metres in scenes); angles in degrees. The outer surface takes
/// smooth normals across edges flatter than the crease angle and its material colour; cap (fracture)
/// triangles take their plane's normal perturbed by the normal map, sampled with their planar UVs in
/// a tangent frame from those UVs.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/volume/shatter.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace cleave {

/// One mesh to draw: triangles, which are caps (1) and their UVs (as mesh::Fragment holds them), an
/// offset applied to every vertex, and the outer surface's colour (linear RGB, 0..1).
struct RenderItem {
  const mesh::TriangleMesh* mesh = nullptr;
  std::span<const std::uint8_t> cap;        ///< empty: no caps
  std::span<const std::array<float, 6>> uv; ///< per triangle, with cap
  mesh::Vec3 offset = mesh::Vec3::Zero();
  std::array<float, 3> colour = {0.46f, 0.62f, 0.70f}; ///< a glazed celadon
  /// The asset's attributes at this mesh's corners (mesh::AttributeSampler::sample): outer triangles
  /// then take their material's colour and texture (Renderer::setMaterials) and the asset's normals.
  const mesh::CornerAttributes* attributes = nullptr;
  /// The rotation the mesh has been turned by since its attributes were sampled (their normals follow).
  mesh::Mat3 attributes_turn = mesh::Mat3::Identity();
};

struct Camera {
  mesh::Vec3 eye = mesh::Vec3::Zero(), target = mesh::Vec3::Zero();
  double fov_degrees = 35;
};

struct RenderOptions {
  int width = 1280, height = 720;      ///< pixels (1 to 8192)
  int supersample = 2;                 ///< anti-aliasing: render n×n samples per pixel (1 to 4)
  bool normal_map = true;              ///< false: caps are flat (the paper's Fig. 7/8 comparison)
  mesh::Vec3 up = mesh::Vec3::UnitZ(); ///< the scene's up (the ground lies below everything along it)
  bool ground = true;
  std::optional<double> ground_level; ///< the ground's height along `up`; empty: under the lowest point
  std::optional<Camera> camera;       ///< empty: framed on the items' bounding sphere
  double crease_degrees = 40;         ///< outer-surface normals are smoothed across flatter edges
  /// Shadows of the items from the key light: a depth map over the items' bounding sphere, as many
  /// texels square as the render's larger side (512 to 2048), sampled with 3 × 3 percentage-closer
  /// filtering. They fall on the ground and on other items. Off by default.
  bool shadows = false;
  std::array<float, 3> cap_colour = {0.92f, 0.91f, 0.87f}; ///< the unglazed body inside
  /// An image for the fracture faces' colour, mapped by their planar UVs (empty: cap_colour alone).
  std::filesystem::path cap_texture;
  std::filesystem::path cache_dir; ///< where the normal map is kept (empty: the system temp folder)
};

/// An 8-bit RGB image, rows top to bottom.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
};

/// An offscreen GL context kept between frames (OSMesa), with its shaders and normal map: the
/// per-frame cost is the upload, the draw and the read-back. Not thread-safe: one thread at a time.
class Renderer {
public:
  /// InvalidArgument for bad sizes or up; IoError when no OSMesa GL 3.3 core context can be made.
  static Result<Renderer> create(const RenderOptions& options = {});
  /// One frame of the items (InvalidArgument when they hold no triangle).
  Result<Image> frame(std::span<const RenderItem> items);
  /// The camera of the frames that follow (a camera that moves with the event); RenderOptions::camera
  /// until it is called.
  void setCamera(const Camera& camera);
  /// The asset's materials that items' attributes index: base colours, and base-colour textures
  /// decoded, resampled to 512 × 512 and kept in one texture array (64 at most). Returns a line per
  /// texture that could not be read or kept; those materials are drawn in their colour.
  std::vector<std::string> setMaterials(std::span<const mesh::SurfaceMaterial> materials);
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;
  ~Renderer();

private:
  struct Impl;
  explicit Renderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Renders the items once (Renderer::create, then frame). Fails with InvalidArgument for bad sizes or no triangles, and
/// with IoError when no OSMesa GL 3.3 core context can be made (the message says which step failed).
Result<Image> render(std::span<const RenderItem> items, const RenderOptions& options = {});

/// A shatter result's fragments as items, each moved away from the object's (volume-weighted) centroid
/// by `explode` times its own centroid's offset. The items point into `result`, which must outlive them.
/// With `attributes` (one per fragment), each item points at its own.
std::vector<RenderItem> fragmentItems(const volume::ShatterResult& result, double explode = 0,
                                      std::span<const mesh::CornerAttributes> attributes = {});

/// A shatter result's fragments, each moved away from the object's centroid by `explode` times its
/// own centroid's offset (0: the object as it was; 0.3 opens the cracks so the fracture faces show).
/// With `attributes` (the input's, as the shatter job keeps them) the outer surface wears the asset's
/// materials and textures; textures that could not be drawn are named in `warnings`.
Result<Image> renderFragments(const volume::ShatterResult& result, double explode, const RenderOptions& options = {},
                              const mesh::SurfaceAttributes* attributes = nullptr,
                              std::vector<std::string>* warnings = nullptr);

/// Writes a PNG atomically (a temporary file, then rename). IoError names the path.
Status writePng(const Image& image, const std::filesystem::path& path);

/// Renders a .glb written by writeGlb (or any glTF/asset assimp reads) again: each node's meshes at
/// their transforms (at rest, the first frame), primitives whose material is named "fracture surface"
/// drawn as caps with their TEXCOORD_0, each node moved out by `explode` times its offset from the
/// mean of all vertices (a file holds no volumes to weight by).
/// Fails with the reader's message, naming the file.
Result<Image> renderFile(const std::filesystem::path& path, double explode, const RenderOptions& options = {});

/// The PNG file's bytes (for embedding); empty when the image has no pixels.
std::vector<std::uint8_t> encodePng(const Image& image);

/// Reads a PNG back (for tests and the normal-map cache). IoError or ParseError name the path.
Result<Image> readPng(const std::filesystem::path& path);

/// The tangent-space normal map of a tileable Perlin height field (fBm, 6 octaves), size × size,
/// normal components mapped from [-1, 1] to [0, 255] (paper III.D). `strength` scales the slopes.
Image noiseNormalMap(int size, double strength = 2.5, std::uint32_t seed = 7);

} // namespace cleave

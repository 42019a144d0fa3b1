/// @file gltf.hpp
/// @brief Fragments as one glTF 2.0 binary (.glb): a node per fragment, its mesh once (outer surface
///        and fracture faces as two primitives with their own materials, the fracture normal map as
///        an embedded texture), and optionally translation and rotation keyframes per frame.
///
/// Units: metres, seconds. Each fragment's mesh is stored relative to its centroid, so a node's
/// translation is where its centroid is and its rotation turns the fragment about it. Everything is
/// given in cleave's z-up world and written y up, as glTF's specification says (mesh::worldToGltf):
/// Blender and every glTF viewer show the world's +z as up.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>
#include <cleave/sim/rigid.hpp>
#include <cleave/volume/shatter.hpp>

#include <Eigen/Geometry>

#include <array>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace cleave {

/// One fragment: its triangles (in the object's frame), which are caps and their UVs (as
/// mesh::Fragment holds them), its centroid (the origin of its node), and optionally the asset's
/// attributes at its corners (mesh::AttributeSampler::sample of this mesh): then its outer triangles
/// keep the asset's materials, UV sets, normals, colours and tangents.
struct GltfFragment {
  const mesh::TriangleMesh* mesh = nullptr;
  std::span<const std::uint8_t> cap;
  std::span<const std::array<float, 6>> uv;
  mesh::Vec3 centroid = mesh::Vec3::Zero();
  const mesh::CornerAttributes* attributes = nullptr;
  /// Linear RGB in [0, 1] for its triangles that have no material of the asset's (a scene's static
  /// objects); empty: GltfOptions::outer_colour.
  std::optional<std::array<float, 3>> colour;
  /// Its node's and mesh's name; empty: "fragment F", its index.
  std::string name;
  /// Seen only from `shown_from` until `shown_until` (s, animation time; a step in its node's scale,
  /// 0 outside): an object's whole mesh until it is cut, its fragments from then. Always by default.
  double shown_from = -HUGE_VAL, shown_until = HUGE_VAL;
};

/// A shatter result's fragments as glTF fragments (pointing into `result`, which must outlive them).
/// With `attributes` (one per fragment, as sampleAttributes gives them), each points at its own.
std::vector<GltfFragment> gltfFragments(const volume::ShatterResult& result,
                                        std::span<const mesh::CornerAttributes> attributes = {});

/// The asset's attributes at the corners of every fragment of `result`, in fragment order; empty when
/// the table carries nothing (an OFF file, a primitive).
std::vector<mesh::CornerAttributes> sampleAttributes(const volume::ShatterResult& result,
                                                     const mesh::SurfaceAttributes& table);

/// Where a fragment is at one frame: its centroid's position (m) and its rotation since the start.
using RigidPose = sim::Pose;

struct GltfOptions {
  double frame_rate = 60; ///< frames per second of the keyframes
  std::array<float, 3> outer_colour = {0.46f, 0.62f, 0.70f};
  std::array<float, 3> cap_colour = {0.92f, 0.91f, 0.87f};
  /// An image file for the fracture surface's base colour, mapped by the caps' UVs (empty: none).
  std::filesystem::path cap_texture;
  bool normal_map = true;     ///< embed the fracture normal map and use it
  int normal_map_size = 256;  ///< pixels per side (16 to 2048)
  double crease_degrees = 40; ///< outer normals are smoothed across flatter edges (where the asset gives none)
  /// The asset's materials (mesh::SurfaceAttributes::materials), which fragments' attributes index.
  /// Those used are written after glTF's conventions, their textures embedded as PNG or JPEG;
  /// triangles without one take `outer_colour`.
  std::span<const mesh::SurfaceMaterial> materials;
  /// Textures that could not be embedded are named here (the material keeps its colour), when given.
  std::vector<std::string>* warnings = nullptr;
};

/// Writes the fragments atomically. `frames[k][f]` is fragment f's pose at time k / frame_rate; with no
/// frames the file holds the fragments at rest and no animation. Each frame must list every fragment.
/// @return InvalidArgument for a missing mesh, a frame of the wrong size, non-finite poses or a bad
///         option; IoError naming the path when the write fails.
Status writeGlb(std::span<const GltfFragment> fragments, std::span<const std::vector<RigidPose>> frames,
                const std::filesystem::path& path, const GltfOptions& options = {});

} // namespace cleave

/// @file attributes.hpp
/// @brief What an asset's surface carries besides its positions (UV sets, normals, colours, tangents,
///        the material of each face, and the materials with their textures), kept per input face and
///        carried to any later surface through `TriangleMesh::source`.
///
/// The stages between load and output keep positions and source ids only. Attributes are looked up at
/// the end: a triangle that came from input face s (whole, cut by the clip, turned by the solid stage,
/// thickened by the shell) takes, at each corner, the attributes of face s interpolated barycentrically
/// at the corner's closest point on that face. A triangle with no input face of its own (a level-set
/// re-extraction, a hole fill) takes those of the closest point of the whole input surface. So UVs run
/// on exactly where the clip cut a textured face, and hard edges and split normals stay split.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace cleave::mesh {

/// A texture a material uses: a file (its path resolved against the model's folder) or bytes the model
/// file embeds (the image as stored: PNG, JPEG, ..., named by `hint`).
struct TextureRef {
  std::string file;                ///< the file's path; empty for an embedded texture
  std::vector<std::uint8_t> bytes; ///< an embedded texture's compressed image
  std::string hint;                ///< an embedded texture's format as assimp names it ("png", "jpg")
  std::uint32_t uv_set = 0;        ///< the UV set it is mapped by
  bool empty() const { return file.empty() && bytes.empty(); }
};

/// A material of the asset in glTF's metallic-roughness terms. Phong materials (OBJ's MTL, Collada)
/// are mapped: diffuse → base colour, dissolve → alpha, shininess Ns → roughness √(2 / (Ns + 2)).
struct SurfaceMaterial {
  std::string name;
  std::array<float, 4> base_colour = {0.8f, 0.8f, 0.8f, 1.0f}; ///< linear RGB in [0, 1] and alpha
  float metallic = 0;                                          ///< [0, 1]
  float roughness = 0.5f;                                      ///< [0, 1]
  std::array<float, 3> emissive = {0, 0, 0};                   ///< linear RGB in [0, 1]
  bool double_sided = false;
  TextureRef base_colour_texture, normal_texture, emissive_texture;
  /// glTF's own maps, read from glTF files only: roughness in G and metallic in B of one image, and
  /// ambient occlusion in R (assimp gives them as its UNKNOWN and LIGHTMAP textures).
  TextureRef metallic_roughness_texture, occlusion_texture;

  /// Every texture slot, in the order above.
  std::array<TextureRef*, 5> textures() {
    return {&base_colour_texture, &normal_texture, &emissive_texture, &metallic_roughness_texture, &occlusion_texture};
  }
  std::array<const TextureRef*, 5> textures() const {
    return {&base_colour_texture, &normal_texture, &emissive_texture, &metallic_roughness_texture, &occlusion_texture};
  }
};

/// Attributes of the input's faces, indexed by the source ids the loader gave (`TriangleMesh::source`;
/// for assimp, the triangle's index after triangulation, lines and points counted). Each face is a
/// triangle: its corners' positions (in the same frame as the mesh: `transform` follows any placement),
/// and per corner its UVs, normal, colour and tangent.
///
/// Invariants (`valid()`): every per-face array is either empty (the input has no such attribute) or
/// holds one entry per face; every material index is < materials.size() or kNoMaterial. A zero normal or
/// tangent means the input gave none for that corner.
struct SurfaceAttributes {
  static constexpr std::uint32_t kNoMaterial = 0xffffffffu;
  std::vector<std::array<Vec3, 3>> corners;          ///< positions of each face's corners
  std::vector<std::vector<std::array<float, 6>>> uv; ///< uv[set][face]: (u, v) of its 3 corners
  std::vector<std::array<float, 9>> normal;          ///< per face: 3 corner normals (unit or zero)
  std::vector<std::array<float, 12>> colour;         ///< per face: 3 corner RGBA colours in [0, 1]
  std::vector<std::array<float, 12>> tangent;        ///< per face: 3 corner (xyz unit, w = ±1) or zero
  std::vector<std::uint32_t> material;               ///< per face: index into materials
  std::vector<SurfaceMaterial> materials;

  std::size_t faceCount() const { return corners.size(); }
  /// True when the input carries anything beyond positions (UVs, normals, colours or materials).
  bool any() const { return !uv.empty() || !normal.empty() || !colour.empty() || !materials.empty(); }
  bool valid() const;
  /// Moves the faces with the mesh: positions by `a`, normals by its inverse transpose and tangents by
  /// its linear part, both renormalised. Precondition: `a` is invertible.
  void transform(const Eigen::Affine3d& a);
};

/// "image/png" or "image/jpeg" for bytes that start as those formats do (the two glTF embeds), else null.
const char* imageMime(std::span<const std::uint8_t> bytes);

/// Appends `from`'s faces and materials to `into` (one table for several objects): its faces become
/// faces into.faceCount() onwards (a surface that used source id s of `from` now uses s plus that
/// count) and its materials are renumbered after into's. What one table carries and the other does
/// not is filled in: UV sets and normals and tangents with zeros (none), colours with opaque white,
/// materials with kNoMaterial. A `from` without faces (a primitive, a file without attributes) gets
/// one face per source id of `surface`, its triangle's corners, with nothing but positions.
/// @return the offset its source ids moved by (into.faceCount() before the call).
/// Precondition: both tables valid(); `surface` is the mesh `from` belongs to.
std::size_t appendAttributes(SurfaceAttributes& into, const SurfaceAttributes& from, const TriangleMesh& surface);

/// What the table carries in words: "1 UV set, normals, 2 materials (1 textured)", or "positions only".
std::string describe(const SurfaceAttributes& attributes);

/// The attributes of every corner of a surface, as `AttributeSampler::sample` found them.
struct CornerAttributes {
  static constexpr std::uint32_t kCapMaterial = 0xfffffffeu; ///< a fracture face
  std::vector<std::uint32_t> material;                       ///< per triangle: asset material, kCap or kNo
  std::vector<std::vector<std::array<float, 6>>> uv;         ///< uv[set][triangle], 0 on caps
  std::vector<std::array<float, 9>> normal;                  ///< per triangle: corner normals, zero: none
  std::vector<std::array<float, 12>> colour;                 ///< per triangle: corner RGBA (empty: none)
  std::vector<std::array<float, 12>> tangent;                ///< per triangle: corner tangents, zero: none
  std::size_t from_own_face = 0;                             ///< outer triangles interpolated in their own source face
  std::size_t from_nearest_face = 0; ///< outer triangles with no source face, given the nearest face's
  /// Corners of outer triangles farther than RelativeTolerance::kWeld of the table's box from their own
  /// face (moved across a crease by the sliver passes), given the face they lie on instead.
  std::size_t from_face_beside = 0;
  double max_distance_to_face = 0; ///< length units: the farthest a corner lay from the face it used
};

/// Samples a SurfaceAttributes table at the corners of later surfaces. Builds a search tree over the
/// input faces the first time a triangle without a source face needs the nearest one, and searches it
/// once per vertex, in parallel (TBB; the same answers whatever the thread count). Not thread-safe:
/// one thread at a time per sampler. The table must outlive the sampler.
class AttributeSampler {
public:
  explicit AttributeSampler(const SurfaceAttributes& table);
  AttributeSampler(AttributeSampler&&) noexcept;
  ~AttributeSampler();

  /// The attributes at every corner of `m` (in the table's frame). Triangles with `cap[t] != 0` or
  /// source Fragment::kCapSource are fracture faces (kCapMaterial, zero UVs and normals). Every other
  /// triangle interpolates in its source face when the table has it, else in the nearest face of the
  /// table; a corner farther than RelativeTolerance::kWeld (of the table's box) from its own face takes
  /// the face of the table it lies on. With an empty table everything is kNoMaterial with no UVs.
  /// Normals are flipped to the triangle's side where the solid stage turned a face. Never fails;
  /// never produces a NaN.
  CornerAttributes sample(const TriangleMesh& m, std::span<const std::uint8_t> cap);

  const SurfaceAttributes& table() const { return table_; }

private:
  const SurfaceAttributes& table_;
  struct Tree;
  std::unique_ptr<Tree> tree_;
  double off_face_ = -1; ///< length units; set on first use
};

/// Barycentric coordinates (summing to 1, each in [0, 1]) of the point of triangle (a, b, c) closest to
/// p. For a degenerate triangle the closest point of its longest edge (or its first corner).
Eigen::Vector3d closestBarycentric(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c);

} // namespace cleave::mesh

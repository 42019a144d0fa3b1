/// @file files.hpp
/// @brief How cleave writes files: atomically (a temporary name, then a rename), removed when a signal
///        ends the process; and a fragment's files with the asset's look (OBJ with its MTL and
///        textures, PLY with colours).
///
/// Kept apart from io.hpp so that io.hpp (and cleave/cleave.hpp) need no <filesystem>.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <iosfwd>
#include <span>
#include <string>
#include <vector>

namespace cleave::mesh {

/// A material's textures as files beside the fragment files, by name ("" where it has none).
struct TextureFiles {
  std::string base_colour, normal, emissive;
};

/// How a fragment looks, for the writers that carry more than positions: the asset's attributes at its
/// corners (AttributeSampler::sample), the materials they index, and its caps with their UVs.
struct FragmentLook {
  const CornerAttributes* corners = nullptr; ///< null: the outer surface takes `outer_colour`
  std::span<const SurfaceMaterial> materials;
  /// Per material: the file names (beside the fragment files) of its textures; exportTextures gives them.
  std::span<const TextureFiles> texture_files;
  std::span<const std::uint8_t> cap;            ///< per triangle: 1 on a fracture face
  std::span<const std::array<float, 6>> cap_uv; ///< per triangle: the caps' planar UVs
  std::array<float, 3> cap_colour = {0.92f, 0.91f, 0.87f};
  std::array<float, 3> outer_colour = {0.46f, 0.62f, 0.70f};
  std::string cap_texture_file; ///< the fracture surface's texture, a file name beside the fragment files
};

/// Writes a fragment like saveMesh(mesh, path, format, frame), with its look where the format has room:
/// OBJ gets per-corner UVs (the asset's first set; the caps' own) and normals (the asset's, else the
/// face's), a `usemtl` per material and an MTL file of the same stem beside it (the asset's materials
/// with their base colours, alpha, roughness as Ns, emission, and their textures: `map_Kd`, the normal
/// map as `map_Bump` (which Blender reads as one) and `norm` (assimp's name), `map_Ke`; plus
/// "fracture_surface" and, where needed, "outer_surface"); PLY gets per-vertex RGBA colours (the
/// material's base colour times the vertex colour; the cap colour on caps), a vertex split where its
/// corners differ; STL and glTF are written as saveMesh writes them. Every file is written atomically.
/// Failures as saveMesh; InvalidArgument when the look does not match the mesh.
Status saveFragment(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format,
                    const FileFrame& frame, const FragmentLook& look);

struct ExportedTextures {
  std::vector<TextureFiles> files;            ///< per material
  std::vector<std::filesystem::path> written; ///< every file written, once
};

/// Copies the materials' textures (base colour, normal map, emission) into `folder` once each
/// (embedded PNG or JPEG images written as files) and gives, per material, their names there (""
/// where it has none, where the file is missing, or where an embedded image is neither PNG nor JPEG).
/// Two different textures of one name are told apart by a prefix.
/// Failures: IoError naming the texture or the folder.
Result<ExportedTextures> exportTextures(std::span<const SurfaceMaterial> materials,
                                        const std::filesystem::path& folder);

/// Registers a temporary file or folder of this process to be removed when the process is ended by
/// SIGINT, SIGTERM or SIGHUP; the signal is then raised again with its default action (exit status
/// 128 + signal). The handlers are installed on the first call, only for signals whose action is still
/// the default. Returns a slot for keepOnSignal, or -1 when all 64 slots are taken (then nothing is
/// registered). Thread-safe.
int removeOnSignal(const std::filesystem::path& path);

/// Installs removeOnSignal's handlers now (for SIGINT, SIGTERM and SIGHUP whose action is still the
/// default), so that a signal at any point, with or without output registered, ends the process the
/// same way: one line on standard error naming the signal, the registered paths removed, and the
/// signal raised again (exit status 128 + signal). The CLI calls it first thing. Thread-safe.
void stopCleanlyOnSignals();

/// Forgets a registration (the path was renamed into place or removed). -1 is ignored.
void keepOnSignal(int slot);

/// Write a file atomically: `write` fills a stream opened on a temporary file next to `path`; when it
/// returns true and the stream is good, the temporary file is renamed to `path` (keeping the mode of
/// a regular file it replaces), else it is removed; a signal that ends the process meanwhile removes
/// it too (removeOnSignal). Creates missing parent folders. Used for every file cleave writes.
/// A symbolic link is followed (through chains) and what it names is replaced. A character device
/// (/dev/null, /dev/full) or a FIFO is not replaced but written into, whole, after `write` has
/// finished; a FIFO that nothing reads is refused rather than waited on. Anything else that is not a
/// regular file (a folder, a socket, a block device) is refused. Failures: IoError naming `path`.
Status writeFileAtomically(const std::filesystem::path& path, const std::function<bool(std::ostream&)>& write);

} // namespace cleave::mesh

/// @file io.hpp
/// @brief Reading meshes of any format assimp knows (plus cleave's own OFF reader), writing OBJ, PLY,
///        STL and binary glTF, always atomically.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <Eigen/Core>

#include <filesystem>
#include <functional>
#include <iosfwd>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace cleave::mesh {

/// A named part of the loaded scene (one assimp mesh instance, or the whole OFF file).
struct MeshPart {
  std::string name;
  std::uint32_t first_triangle = 0; ///< index into TriangleMesh::triangles right after loading
  std::uint32_t triangle_count = 0;
};

/// A file's own axes against cleave's world, which is z up: which of the file's axes points up, where
/// that came from, and the rotation the loader applied to every vertex. Units are kept as read
/// (assimp already scales Collada by its `<unit>`).
struct FileFrame {
  char up_axis = 'z';       ///< 'x', 'y' or 'z': the file's up axis
  bool up_negative = false; ///< the file's up points along minus that axis
  /// Why: "gltf" (y up by specification), "collada" (assimp turns every Collada file y up), "fbx"
  /// (its UpAxis and UpAxisSign), "obj convention" (OBJ says nothing, but the tools that write it,
  /// Blender and Sweet Home 3D among them, write y up, and Blender reads it so), "given" (the caller
  /// named it: reorient), or "none" (the format says nothing: taken as z up, as it is).
  std::string from = "none";
  /// Metres per unit of the file's coordinates where the file says (glTF: 1 by specification; Collada:
  /// 1, assimp scales it by its `<unit>`; FBX: UnitScaleFactor / 100, its unit being centimetres), else 0.
  /// The loader keeps the file's units; scenes, which are in metres, scale by it.
  double metres_per_unit = 0;
  /// The rotation taken file → world (upToWorld of the two fields above).
  Eigen::Matrix3d toWorld() const;
  /// "+y", "-z", ...
  std::string upName() const;
};

/// The rotation that turns a frame whose up is `axis` (x, y or z; minus it when `negative`) into one
/// whose up is +z: a quarter turn about x for y up, about y for x up, a half turn for -z, identity for
/// +z. Any other axis gives the identity.
Eigen::Matrix3d upToWorld(char axis, bool negative);

/// cleave's world (z up) to glTF's y up: (x, y, z) → (x, z, −y), the inverse of upToWorld('y', false).
Eigen::Matrix3d worldToGltf();

/// What the reader found and did. Nothing is changed silently: every dropped or merged item is counted.
struct LoadReport {
  std::string reader;                        ///< "cleave-off" or "assimp"
  std::string format;                        ///< file extension or assimp's format id
  std::size_t faces_read = 0;                ///< faces in the file (polygons count once)
  std::size_t polygons_triangulated = 0;     ///< faces with more than three corners, split into triangles
  std::size_t non_surface_faces_skipped = 0; ///< points and lines, which carry no surface
  std::size_t exact_duplicates_merged = 0;   ///< vertices at bit-identical positions, merged into one
  std::vector<MeshPart> parts;
  FileFrame frame;                ///< the file's up axis, applied: the mesh is in cleave's z-up world
  std::vector<std::string> notes; ///< anything else worth telling the user
};

struct LoadOptions {
  /// Merge vertices with bit-identical coordinates. Most formats split a vertex wherever its normal or
  /// UV changes, and cleave keeps positions only, so without this a closed OBJ would look open.
  /// It never moves a vertex.
  bool merge_exact_duplicates = true;
  /// Refuse files with more triangles than this (guards against hostile headers).
  std::size_t max_triangles = std::size_t(1) << 28;
  /// Run assimp in a forked child process, so that a reader that crashes or loops forever on a hostile
  /// file (assimp 5.2 has both) becomes an error instead of taking the caller down. Costs a fork per
  /// load (a few milliseconds). Turn it off where forking is not allowed.
  bool isolate_reader = true;
  /// With isolate_reader: give up on a reader that has not finished after this long (seconds). The
  /// largest real assets cleave meets (assimp's 2CylinderEngine, 121k triangles; sweethome3d's largest
  /// furniture) read in about a second; assimp's Collada reader spins for minutes on a face index
  /// mutated to 2^31 - 1. A sanitizer build (CLEAVE_SANITIZE) allows ten times as long.
  double reader_timeout_seconds = 30;
  /// Keep the faces' UVs, normals, colours, tangents and materials (`LoadedMesh::attributes`). Off,
  /// only positions are read (what the geometry stages need).
  bool attributes = true;
  /// The file's up axis when the caller knows better than the file or its format's convention: "+x",
  /// "-x", "+y", "-y", "+z" or "-z" (report.frame.from is then "given"). Empty: the file's own.
  std::string up;
};

struct LoadedMesh {
  TriangleMesh mesh;
  LoadReport report;
  /// Per source face: UVs, normals, colours, tangents, material; and the materials. Empty for OFF
  /// files and with LoadOptions::attributes off. In the same z-up frame as `mesh`.
  SurfaceAttributes attributes;
};

/// Load a triangle mesh from `path`: every mesh of every scene node, with node transforms applied,
/// then turned from the file's up axis to cleave's z up (`report.frame`): glTF and Collada files are
/// y up, an FBX file says its own, OBJ files are y up by convention, other formats are taken as z up.
///
/// `.off` files are read by cleave's own OFF reader (OFF, COFF, NOFF, CNOFF, STOFF, 4OFF headers,
/// counts on the header line, comments, colours, polygons); everything else goes through assimp.
/// Source ids: for OFF, the polygon's index in the file; for assimp, the triangle's index after
/// assimp's triangulation, counted over the scene's meshes in node order.
///
/// @return the mesh, or an error (NotFound, UnsupportedFormat, ParseError, EmptyMesh,
///         NonFiniteInput; InvalidArgument for a LoadOptions::up that names no axis) whose message
///         starts with the path. NotFound also for a folder, a device,
///         a FIFO or a socket, refused before they are opened.
Result<LoadedMesh> loadMesh(const std::filesystem::path& path, const LoadOptions& options = {});

/// Parse OFF text from a stream. `name` is used in error messages. Exposed for tests and pipes.
Result<LoadedMesh> readOff(std::istream& in, const std::string& name, const LoadOptions& options = {});

enum class MeshFormat { Obj, Ply, Stl, Glb };

/// The format an extension names (.obj .ply .stl .glb, case-insensitive), or an UnsupportedFormat error.
Result<MeshFormat> formatFromExtension(const std::filesystem::path& path);

/// The extension a format's files get, with its dot: ".obj", ".ply", ".stl" or ".glb".
const char* extensionOf(MeshFormat format);

/// The frame a format's files have when nothing else is known: y up for OBJ (by convention) and glTF
/// (by specification, in metres); z up, as it is, for PLY and STL.
FileFrame conventionalFrame(MeshFormat format);

/// A caller's up axis for a file ("+x", "-x", "+y", "-y", "+z" or "-z"), as a frame with `from` =
/// "given". @return InvalidArgument, naming the text, for anything else.
Result<FileFrame> parseUp(const std::string& up);

/// Take `loaded` as if its file's up axis were `frame`'s: undo the loader's turn (report.frame) and
/// turn from `frame` instead, the mesh and its attributes alike; report.frame becomes `frame` (keeping
/// the file's metres_per_unit where `frame` has none). Exact: the turns are quarter turns.
void reorient(LoadedMesh& loaded, const FileFrame& frame);

/// Write `mesh` to `path` in `format`. Coordinates are written at full double precision for OBJ and
/// PLY; STL and glTF store 32-bit floats by specification. Each format gets its conventionalFrame:
/// OBJ and glTF are turned from cleave's z up to y up (worldToGltf), PLY and STL get the coordinates
/// as they are; so loadMesh reads back what was written. The file is written to a temporary name in
/// the same folder and renamed, so a failure never leaves a half-written file at `path`.
/// @return IoError on failure (the message names the path), EmptyMesh for a mesh with no triangles.
Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format);

/// As above with the format taken from the extension.
Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path);

/// Write `mesh`, given in cleave's z-up world, in the frame of the file it was read from: OBJ, PLY
/// and STL turned back by `frame` (the inverse of FileFrame::toWorld), so that the result sits where
/// the input sat in the user's tool; glTF y up as above, whatever the input. Failures as saveMesh.
Status saveMesh(const TriangleMesh& mesh, const std::filesystem::path& path, MeshFormat format, const FileFrame& frame);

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

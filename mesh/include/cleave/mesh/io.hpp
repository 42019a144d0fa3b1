/// @file io.hpp
/// @brief Reading meshes of any format assimp knows (plus cleave's own OFF reader), writing OBJ, PLY,
///        STL and binary glTF, always atomically.
///
/// Paths are UTF-8 strings; a std::filesystem::path converts to one implicitly, so this header (and
/// cleave/cleave.hpp) needs no <filesystem>. Fragment files with their look, textures and the atomic
/// writer itself are in cleave/mesh/files.hpp.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <Eigen/Core>

#include <iosfwd>
#include <string>
#include <vector>

namespace cleave::mesh {

/// A named part of the loaded scene (one assimp mesh instance, or the whole OFF file).
struct MeshPart {
  std::string name;                 ///< the mesh's name, or its node's where the mesh has none
  std::uint32_t first_triangle = 0; ///< index into TriangleMesh::triangles right after loading
  std::uint32_t triangle_count = 0;
  /// The scene node that places it (assimp's): its name (empty where it has none) and its place in
  /// the depth-first order of the nodes that hold meshes, so that two nodes of one name differ. A node
  /// with several meshes (a glTF mesh of several primitives) gives several parts of one node.
  std::string node;
  std::uint32_t node_index = 0;
  /// The node's metadata as a JSON object's text (glTF's `extras`, FBX's user properties, as assimp
  /// reads them; "{}" or empty when it has none). Not parsed here: the scene reader takes its keys.
  std::string node_extras;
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
  /// Run assimp in a process of its own, the helper program `cleave-reader` (installed in
  /// libexec/cleave/ beside the library's lib/, or named by $CLEAVE_READER), so that a reader that
  /// crashes or loops forever on a hostile file (assimp 5.2 has both) becomes an error instead of taking
  /// the caller down. The helper is spawned, not forked, so this is safe from any thread of a threaded
  /// program. Costs a process start per load (a few milliseconds). Without the helper, the file is read
  /// in the caller's process and `LoadReport::notes` says so. Turn it off where starting a process is
  /// not allowed.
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
  // Defined in the library, so that an application that only passes a LoadedMesh along does not
  // compile the destructors of its dozen vectors and strings (bench/consumer_compile.sh).
  LoadedMesh();
  ~LoadedMesh();
  LoadedMesh(const LoadedMesh&);
  LoadedMesh(LoadedMesh&&) noexcept;
  LoadedMesh& operator=(const LoadedMesh&);
  LoadedMesh& operator=(LoadedMesh&&) noexcept;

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
Result<LoadedMesh> loadMesh(const std::string& path, const LoadOptions& options = {});

/// Parse OFF text from a stream. `name` is used in error messages. Exposed for tests and pipes.
Result<LoadedMesh> readOff(std::istream& in, const std::string& name, const LoadOptions& options = {});

enum class MeshFormat { Obj, Ply, Stl, Glb };

/// The format an extension names (.obj .ply .stl .glb, case-insensitive), or an UnsupportedFormat error.
Result<MeshFormat> formatFromExtension(const std::string& path);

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
Status saveMesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format);

/// As above with the format taken from the extension.
Status saveMesh(const TriangleMesh& mesh, const std::string& path);

/// Write `mesh`, given in cleave's z-up world, in the frame of the file it was read from: OBJ, PLY
/// and STL turned back by `frame` (the inverse of FileFrame::toWorld), so that the result sits where
/// the input sat in the user's tool; glTF y up as above, whatever the input. Failures as saveMesh.
Status saveMesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format, const FileFrame& frame);

} // namespace cleave::mesh

// Where the corpora that scenes name ("cgal:NAME", "assimp:PATH") are found, resolved at run time so that
// an installed or moved copy of cleave carries no path of the tree it was built in. Internal to
// cleave::cleave.
#pragma once

#include <cleave/mesh/result.hpp>

#include <filesystem>
#include <string>

namespace cleave::detail {

/// CGAL's mesh corpus ships inside a tarball of Debian's libcgal-demo; this is where the package puts it.
inline constexpr const char* kCgalTarball = "/usr/share/doc/libcgal-dev/data.tar.gz";
/// The folder of the meshes inside that tarball.
inline constexpr const char* kCgalTarballMeshes = "data/meshes/";
/// assimp's test models (Debian's assimp-testmodels), plain files.
inline constexpr const char* kAssimpModels = "/usr/share/assimp/models";

/// The file of CGAL's corpus called `name` (such as "bunny00.off"):
/// - in $CLEAVE_CGAL_MESHES when that is set (a folder holding the corpus' meshes; no fallback then);
/// - else in cleave's cache folder ($XDG_CACHE_HOME/cleave/cgal-meshes, else ~/.cache/cleave/...,
///   else the temporary folder), where it is extracted from the tarball ($CLEAVE_CGAL_TARBALL, else
///   kCgalTarball) on first use. The extraction writes a temporary file and renames it, so runs at
///   the same time are safe.
/// Fails with InvalidArgument for a name that is empty or holds a folder part, NotFound naming the
/// tarball and the package when the corpus is not installed or lacks the name, IoError when the cache
/// cannot be written.
Result<std::filesystem::path> cgalMesh(const std::string& name);

/// The folder holding all of CGAL's corpus, extracted into the cache when needed (the report's sweeps
/// walk it). Failures as for cgalMesh.
Result<std::filesystem::path> cgalCorpus();

/// Debian's sweethome3d-furniture: zip archives (.sh3f) of OBJ+MTL models with their textures.
inline constexpr const char* kSweetHome3dFurniture = "/usr/share/sweethome3d/furniture";
/// The model `member` (a path inside the archive, such as "katorlegaz/cafe-table/cafe-table.obj") of
/// the archive `archive` (such as "KatorLegaz.sh3f") in $CLEAVE_SWEETHOME3D_FURNITURE, else
/// kSweetHome3dFurniture: the member's whole folder (its MTL and textures) is extracted on first use
/// into cleave's cache folder (sweethome3d/ARCHIVE/...), each file through a temporary name and a
/// rename. Fails with InvalidArgument for a name that climbs out of its folder ("..") or is not
/// ARCHIVE/MEMBER, NotFound naming the archive and the package when it is missing or lacks the
/// member, ParseError for a damaged archive (a bad record, a CRC that does not match, an entry
/// compressed other than stored or deflated), IoError when the cache cannot be written.
Result<std::filesystem::path> sweetHome3dModel(const std::string& archive_and_member);
/// Extracts the files under `member_folder` (ending in '/') of a zip archive into `destination`
/// (keeping their paths below it), checking each one's CRC-32. Returns how many were written.
/// Failures as for sweetHome3dModel.
Result<std::size_t> extractFromZip(const std::filesystem::path& zip, const std::string& member_folder,
                                   const std::filesystem::path& destination);
/// assimp's test models: $CLEAVE_ASSIMP_MODELS when set, else kAssimpModels.
std::filesystem::path assimpModels();

/// Extracts the regular files under `member_folder` (a tarball path ending in '/') of a gzip-compressed
/// tar file into `destination`, each through a temporary name and a rename; `only` (when not empty)
/// limits it to that one file name. Returns how many files were written. Fails with NotFound when the
/// tarball cannot be opened, ParseError naming the tarball for a damaged header or a truncated member,
/// NotFound when `only` is not in it, IoError when a file cannot be written.
Result<std::size_t> extractFromTarball(const std::filesystem::path& tarball, const std::string& member_folder,
                                       const std::filesystem::path& destination, const std::string& only);

} // namespace cleave::detail

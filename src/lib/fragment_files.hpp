// One file per fragment, with the asset's look: the shatter command's `--out` and a scene's
// `outputs.fragments` both write through here. Internal to cleave::cleave.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/sim/rigid.hpp>
#include <cleave/volume/shatter.hpp>

#include <array>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace cleave::detail {

struct FragmentFileOptions {
  mesh::MeshFormat format = mesh::MeshFormat::Obj;
  /// The files' frame: OBJ, PLY and STL are turned from cleave's z-up world into it (the input's own
  /// for the shatter command; mesh::conventionalFrame for a scene's world). glTF is always y up.
  mesh::FileFrame frame;
  /// Empty: each fragment where it was cut. Else one pose per fragment: the fragment moved from its
  /// centroid to the pose, its normals and tangents turned with it (a scene's final poses).
  std::span<const sim::Pose> poses;
  std::array<float, 3> interior_colour = {0.92f, 0.91f, 0.87f}; ///< linear RGB of the fracture surface
  std::filesystem::path interior_texture;                       ///< empty: none
};

struct WrittenFragmentFiles {
  std::vector<std::filesystem::path> files; ///< fragment_NNNN.EXT, one per fragment, in fragment order
  std::vector<std::filesystem::path> extra; ///< the MTL files and textures beside them
  std::string note;                         ///< what the look carried, for the stage's note
  std::vector<std::string> warnings;        ///< textures that could not be carried
};

/// Writes `result`'s fragments into `folder` (which must exist) as fragment_0000.EXT ...: with
/// `corners` (sampleAttributes, one per fragment, or empty for none) the outer surface keeps the
/// asset's materials, UVs, normals and colours (mesh::saveFragment; writeGlb for .glb), and the
/// textures `attributes.materials` name are copied beside OBJ files once. Files are written in
/// parallel, each atomically; the first failure in fragment order is returned, whatever the thread
/// count. `input` names the asset in warnings. Failures: IoError naming the file; InvalidArgument
/// when `poses` or `corners` does not have one entry per fragment.
Result<WrittenFragmentFiles> writeFragmentFiles(const volume::ShatterResult& result,
                                                std::span<const mesh::CornerAttributes> corners,
                                                const mesh::SurfaceAttributes& attributes,
                                                const FragmentFileOptions& options, const std::filesystem::path& folder,
                                                const std::string& input);

} // namespace cleave::detail

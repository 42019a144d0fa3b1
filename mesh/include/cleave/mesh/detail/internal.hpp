/// @file internal.hpp
/// @brief Pieces of cleave::mesh that the other modules build on but that are not part of the library's
///        interface: the weld map, the boundary chain, the glb container. Not installed; no public
///        header includes it.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <cstdint>
#include <iosfwd>
#include <string>
#include <string_view>
#include <vector>

namespace cleave::mesh::detail {

/// One edge of the surface's boundary chain: an undirected edge whose directed uses do not cancel
/// (a hole's rim, a fin, an orientation seam), given in the direction of its surplus uses.
struct ChainEdge {
  std::uint32_t from = 0, to = 0;
  std::uint32_t surplus = 0; ///< uses from→to minus uses to→from (> 0)
};
/// The boundary chain, sorted by (min, max) vertex index. Away from it the winding number is constant
/// off the surface; closing it (mesh::fillHoles) closes the surface. Empty for a closed, oriented mesh.
std::vector<ChainEdge> boundaryChain(const TriangleMesh& mesh);

/// For each vertex, the index of the earliest vertex within `weld` of it along a greedy scan in index
/// order (itself when none). The map the weld in repair uses.
std::vector<std::uint32_t> weldMap(const std::vector<Vec3>& vertices, double weld);

/// The glTF 2.0 binary container: the 12-byte header, the JSON chunk (padded with spaces) and the
/// BIN chunk (padded with zeros), lengths as the spec wants them. False when the stream fails.
bool writeGlbContainer(std::ostream& out, std::string json, std::string_view bin);

/// The main function of `cleave-reader`, the helper program that runs assimp for loadMesh when
/// LoadOptions::isolate_reader is on: argv is a protocol word, the caller's pid, the file and the
/// reader's options, as the loader passes them. Writes the serialized result to standard output.
/// @return the exit status: 0 when a result was written (an error is a result too); 2 for arguments
///         that are not the loader's; 3 when the caller is gone; 4 when the pipe failed.
int readerHelperMain(int argc, char** argv);

} // namespace cleave::mesh::detail

/// @file inspect.hpp
/// @brief Pipeline stage 1 as a single call: load a mesh, diagnose it, optionally repair it and compute
///        its mass properties, timing every step. Used by `cleave info` and `cleave demo`.
#pragma once

#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/stage.hpp>

#include <optional>
#include <string>
#include <vector>

namespace cleave {

struct InspectOptions {
  bool repair = false;
  bool self_intersections = true;
  /// Mass properties are computed when the (repaired) mesh is closed, for this density (kg/m³).
  double density = 1000.0;
  mesh::RepairOptions repair_options;
};

struct Inspection {
  std::string path;
  mesh::LoadReport load;
  mesh::SurfaceAttributes attributes;            ///< UVs, normals, colours, materials as loaded
  mesh::MeshDiagnostics diagnostics;             ///< of the mesh as loaded
  std::optional<mesh::RepairReport> repair;      ///< when repair was asked for
  std::optional<mesh::MeshDiagnostics> repaired; ///< of the repaired mesh
  std::optional<mesh::MassProperties> mass;      ///< when the final mesh is closed
  std::string mass_skipped_reason;               ///< why `mass` is empty
  mesh::TriangleMesh mesh;                       ///< repaired when repair ran, else as loaded
  std::vector<StageRecord> stages;
};

/// Run load → diagnose → [repair → diagnose] → mass properties on the file at `path`.
/// @return the inspection, or the loader's error (one line naming the file).
Result<Inspection> inspectMesh(const std::string& path, const InspectOptions& options = {});

/// The inspection as JSON (keys documented in docs/ARCHITECTURE.md; the top level has at least
/// vertices, triangles, components, boundary_edges, nonmanifold_edges, closed, self_intersecting, volume).
std::string inspectionJson(const Inspection& inspection, int indent = 2);

/// The inspection as text for a terminal.
std::string inspectionText(const Inspection& inspection);

} // namespace cleave

/// @file shatter_job.hpp
/// @brief The whole shatter command as a library call: load, repair, level set, impact, seeds,
///        Voronoi, clipping, validation, mass properties, fragment files and the JSON report.
#pragma once

#include <cleave/inspect.hpp>
#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/solid.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/volume/shatter.hpp>

#include <array>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

namespace cleave {

struct ShatterRequest {
  std::filesystem::path mesh; ///< input mesh file (with `object`: only its name, for messages)
  /// The input file's up axis, "+x" ... "-z", where its format says nothing or says wrong (OBJ is
  /// taken as y up by convention, PLY, STL and OFF as z up); empty: the file's own. Fragment files
  /// are written back into this frame.
  std::string file_up;
  std::optional<mesh::TriangleMesh> object; ///< a mesh already in memory (placed, in m): no load stage
  /// With `object`: its surface attributes, placed the same way (else the fragments carry none).
  std::shared_ptr<const mesh::SurfaceAttributes> attributes;
  std::size_t pieces = 0;                 ///< explicit seed count; 0: from the impact speed (Grady), else 100
  std::optional<mesh::Vec3> impact_point; ///< given impact point (with impact_speed)
  double impact_speed = 0;                ///< m/s, with impact_point
  struct Impactor {
    mesh::Vec3 center = mesh::Vec3::Zero();
    double radius = 0;
    mesh::Vec3 velocity = mesh::Vec3::Zero();
  };
  std::optional<Impactor> impactor;  ///< a sphere whose first contact gives the point and speed
  std::optional<double> drop_height; ///< m above the ground; the lowest point along −up hits first
  mesh::Vec3 up = mesh::Vec3::UnitZ();
  std::string material = "glass";
  std::optional<sim::Material> material_values; ///< overrides the preset `material` when given
  std::uint64_t seed = 1;
  double sigma_relative = 0.25; ///< seed spread around the impact point / the object's diagonal
  bool uniform = false;         ///< uniform seeds even when an impact point is known
  int resolution = 0;           ///< level-set voxels along the diagonal; 0: 128 closed (256 when the
                                ///< volume at 128 is 0.5% off the divergence volume), 256 open
  double voxel_size = 0;        ///< overrides resolution when > 0
  /// > 0: every open part (a sheet, a single-sided wall) becomes a shell this thick (mesh units,
  /// metres in a scene; mesh::shellOpenParts) before the solid is found; closed parts stay as they are.
  double shell = 0;
  std::size_t max_pieces = 10000;
  bool repair = true;
  /// Linear RGB in [0, 1] of the fracture surface's material in the fragment files.
  std::array<float, 3> interior_colour = {0.92f, 0.91f, 0.87f};
  /// An image file for the fracture surface, mapped by the caps' UVs (empty: none); copied beside OBJ
  /// fragment files, embedded in .glb ones.
  std::filesystem::path interior_texture;
  std::filesystem::path out_dir; ///< empty: write no fragment files
  mesh::MeshFormat format = mesh::MeshFormat::Obj;
  /// As ShatterSettings::threads and ShatterSettings::progress ("level set", "shatter"); a cancel
  /// returns ErrorCode::Cancelled with no file written.
  int threads = 0;
  Progress progress;
};

struct ShatterJobResult {
  volume::ShatterResult shatter;
  std::vector<std::filesystem::path> files; ///< one per fragment, in fragment order
  std::string report_json;                  ///< the report (see README: `cleave shatter`)
  std::vector<std::string> warnings;        ///< reader notes and anything the run chose for the user
  std::vector<StageRecord> stages;          ///< load, repair, levelset, seeds, voronoi, bsp, clip, validate, write
  mesh::TriangleMesh object;                ///< the repaired object that was fractured
  /// The input file's up axis (identity for an object given in memory). The object and the fragments
  /// are in cleave's z-up world; fragment files in OBJ, PLY or STL are turned back into this frame.
  mesh::FileFrame frame;
  /// The input's surface attributes (UVs, normals, colours, materials) in the world frame of `object`,
  /// indexed by its source ids: the loaded file's, or the request's. Never null; empty for OFF files.
  std::shared_ptr<const mesh::SurfaceAttributes> attributes;
  /// Its level set (inside tests for sampling), in the frame it was computed in: `object` moved by
  /// −shift.
  std::shared_ptr<const volume::LevelSet> solid;
  /// Zero, or the exact move of an object far from the origin against its size (a 2-unit cube at
  /// 1e8): everything was computed at object − shift, and the fragments, the object and the report
  /// were moved back.
  mesh::Vec3 shift = mesh::Vec3::Zero();
  std::size_t pieces = 0; ///< seeds asked for (given, or from the impact speed)
  /// The solid stage: whether the surface was resolved (anything but a closed surface free of
  /// self-intersections), and what mesh::solidSurface found.
  bool solid_resolved = false;
  mesh::SolidReport solid_report;
};

/// Runs the request. Failures name the input file and the problem in one line; files are written
/// atomically, and nothing is written when the run fails before the write stage.
Result<ShatterJobResult> runShatter(const ShatterRequest& request);

} // namespace cleave

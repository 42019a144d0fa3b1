/// @file shatterer.hpp
/// @brief The shatter stage as an object: a mesh is prepared once (repair, a shell for open parts,
///        the solid behind a soup, the level set, the clipping BSP) and fractured as often as asked,
///        with new seeds each time.
///
/// What `cleave shatter` and a scene do between loading a mesh and writing its fragments is this
/// object: runShatter (shatter_job.hpp) is a Shatterer plus the load, the impact and the files. A
/// library user who builds a Shatterer gets the same policy as the CLI: holes filled and soups
/// resolved into their solid, the level-set resolution chosen (and raised for thin or coarse parts),
/// fragments held to the object's volume. Lengths are in the mesh's units; masses use the material's
/// density per unit³ (kg/m³ when the mesh is in metres).
#pragma once

#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/progress.hpp>
#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>
#include <cleave/sim/fragmentation.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/stage.hpp>
#include <cleave/volume/shatter.hpp>

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace cleave {

/// How a Shatterer prepares its mesh.
struct ShatterSettings {
  std::string name = "object"; ///< what messages call the mesh (a file name)
  bool repair = true;          ///< weld, drop degenerate and duplicate triangles, orient (mesh::repair)
  /// > 0: every open part (a sheet, a single-sided wall) becomes a shell this thick (mesh units;
  /// mesh::shellOpenParts) before the solid is found; closed parts stay as they are. 0: none.
  double shell = 0;
  /// Level-set voxels along the bounding-box diagonal; 0: 128 for a surface that bounds its solid
  /// (256 where the volume at 128 is 0.5% off the divergence volume, and finer for parts too thin to
  /// be seen), 256 for a soup that defines its own solid.
  int resolution = 0;
  double voxel_size = 0;  ///< mesh units; overrides `resolution` when > 0
  sim::Material material; ///< its density gives the fragments' masses (glass by default)
  /// Worker threads for this object's work (creation and every shatter); 0: those of the calling
  /// context (all cores by default). The results do not depend on it.
  int threads = 0;
  /// Stages "level set" (in create(), once per grid it builds) and "shatter" (in every shatter call).
  /// Returning false stops the call with ErrorCode::Cancelled.
  Progress progress;
};

/// How many seeds, and where.
struct SeedSettings {
  /// Seeds to draw. 0: from the impact's normal speed by Grady's law (sim::fragmentCount) when there
  /// is an impact, else 100.
  std::size_t count = 0;
  std::size_t max_count = 10000; ///< `count`, given or from the law, is clamped to this
  std::uint64_t seed = 1;        ///< the random stream (the same seed gives the same seeds everywhere)
  double sigma_relative = 0.25;  ///< normal spread around the impact point / the object's diagonal
  bool uniform = false;          ///< uniform in the object even when there is an impact
};

/// What drawing the seeds found.
struct SeedDraw {
  std::vector<mesh::Vec3> seeds; ///< inside the solid, mesh units
  std::size_t asked = 0;         ///< the count asked for, after the law and the clamp
  bool clamped = false;          ///< the count was over SeedSettings::max_count
  bool from_law = false;         ///< `asked` came from Grady's law (then `law` holds its numbers)
  sim::FragmentEstimate law;
  volume::SeedReport report; ///< draws and rejections; `exhausted` when fewer seeds than asked landed
  bool normal = false;       ///< drawn normal around the impact point (else uniform)
};

class Shatterer {
public:
  /// Prepares `object` (any triangle soup: overlapping, open or single-sided parts; vertices finite;
  /// without source ids, each triangle is taken as its own input face).
  /// Far from the origin against its size (a 2-unit cube at 1e8), it is computed moved there exactly
  /// and every result is moved back.
  /// @return the mesh's problem, in one line starting with `settings.name`: EmptyMesh, Degenerate for
  ///         a surface with no interior (open sheets without a shell) or one thinner than the finest
  ///         grid it is given, InvalidArgument for a material that fails sim::validate, the level
  ///         set's own refusals (a grid over its memory budget).
  static Result<Shatterer> create(mesh::TriangleMesh object, const ShatterSettings& settings = {});

  Shatterer(Shatterer&&) noexcept;
  Shatterer& operator=(Shatterer&&) noexcept;
  ~Shatterer();

  /// Fragments at the given seeds (mesh units, any number ≥ 1, inside the object or not: a cell
  /// without material gives no fragment). Each fragment is closed, validated against the level set
  /// and carries its mass properties; they hold the object's volume (exact() says to what).
  /// @return InvalidArgument for no seed or a non-finite one; Degenerate, naming the counts, when the
  ///         fragments hold the object's volume no better than 5% (seeds all fallen together).
  Result<volume::ShatterResult> shatter(std::span<const mesh::Vec3> seeds) const;

  /// Fragments from seeds drawn normal around `impact.point` (uniform with `seeds.uniform`), as many
  /// as `seeds.count`, or as Grady's law gives for `impact.normal_speed` (m/s) when it is 0.
  /// @return as above, or Degenerate when no seed lands inside the solid.
  Result<volume::ShatterResult> shatter(const mesh::Impact& impact, const SeedSettings& seeds = {}) const;

  /// Fragments from seeds drawn uniformly inside the object (`seeds.count`, 100 when 0).
  Result<volume::ShatterResult> shatter(const SeedSettings& seeds) const;

  /// The seeds the two calls above use, with what drawing them found. `impact` may be null.
  Result<SeedDraw> drawSeeds(const mesh::Impact* impact, const SeedSettings& seeds) const;

  /// The prepared object (repaired and shelled), where it was given.
  const mesh::TriangleMesh& object() const;
  /// What is clipped: the surface of the object's solid (resolved from a soup, holes closed), in the
  /// computing frame (the object moved by −shift()).
  const mesh::TriangleMesh& surface() const;
  /// The solid's level set, in the computing frame.
  const volume::LevelSet& levelSet() const;
  /// Zero, or the exact move of a far object to the origin that everything is computed at.
  mesh::Vec3 shift() const;
  /// True when the surface bounds the solid exactly (closed, no hole fill, no soup-defined solid):
  /// the fragments then hold its divergence volume to 1e-9; otherwise the level set's to 1%.
  bool exact() const;
  /// The volume the fragments are held to, mesh units³: the divergence volume when exact(), else the
  /// level set's.
  double volume() const;
  /// The preparation's stages as they ran: repair, solid, levelset (seconds, error, one line each),
  /// and the k-d BSP's build in seconds.
  const std::vector<StageRecord>& stages() const;
  double bspSeconds() const;
  /// What the preparation chose for the user (the move to the origin), one line each, named.
  const std::vector<std::string>& warnings() const;
  const ShatterSettings& settings() const;

  struct Impl; ///< private to the library (src/lib/shatterer_impl.hpp)
  const Impl& impl() const { return *impl_; }

private:
  explicit Shatterer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

} // namespace cleave

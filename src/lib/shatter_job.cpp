#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/tolerances.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/mesh/solid.hpp>
#include <cleave/gltf.hpp>
#include <cleave/shatter_job.hpp>
#include <cleave/sim/fragmentation.hpp>

#include "fragment_files.hpp"
#include "staged_folder.hpp"

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>

namespace cleave {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// A closed surface's level set whose volume is off its divergence volume by more than this (relative)
// is built once more at twice the resolution: at 128 voxels per diagonal, thin parts (a plane's
// wings) gain a voxel's width of volume, and the validation would then measure fragments against a
// reference that is itself wrong.
constexpr double kLevelSetRebuildError = 5e-3;

// The solid stage's check: this many points of the box (a fixed stream). The resolved solid stands
// where its volume agrees with the soup's, the points in one solid only netted against those in the
// other only, to kSolidCheckSlack + kSolidCheckFraction of the points inside the soup's solid, and
// where the points on other sides in all are at most kSolidCheckSlack + kSolidCheckShapeFraction of
// them. Near the rim of an open part the w = 1/2 surface curves away from the fans that close it:
// a lantern's shade, open at both ends, puts 2.5% of its inside points on other sides for a net 0.5%.
constexpr std::size_t kSolidCheckSamples = 4096;
constexpr std::uint64_t kSolidCheckSeed = 0x5eed;
constexpr double kSolidCheckSlack = 3;
constexpr double kSolidCheckFraction = 0.01;
constexpr double kSolidCheckShapeFraction = 0.05;

// With --shell, the level set's voxel is at most the shell's thickness over kShellVoxels, up to
// kMaxShellResolution voxels along the diagonal.
constexpr double kShellVoxels = 4;
constexpr int kMaxShellResolution = 1024;

// A solid the level set sees no inside of at the default resolution is built again at twice it, up to
// this many voxels per diagonal: the resolution a soup that defines its own solid gets anyway. Finer
// grids let thinner solids through whose check (kSolidCheckSamples over the whole box) is too coarse
// to trust: CGAL's negative.off came out at 91 against a winding-number volume of 256 +- 9 at 512.
constexpr int kMaxThinResolution = 256;

// The solid surface's slivers (cuts of the arrangement that pass a rounding error from a corner) go
// by flips and collapses that each move the solid by at most this fraction of its volume: far below
// the check's resolution (1/4096 of the box) and any volume tolerance a fragment is held to, and
// enough for a needle whose short edge is a degenerate height (1e-6 of the diagonal) to collapse
// where the surface bends. At 1e-10 a furniture dog-house kept 9 slivers whose dropping opened slits.
constexpr double kSolidSliverVolumeFraction = 1e-6;

// A shatter whose fragments hold a volume further than this (relative) from the object's is refused:
// far beyond any error of a clip (1e-9) or of re-extraction (each fragment to 1e-3 of its cell's
// level-set volume), it means cells were lost.
constexpr double kMaxVolumeSumError = 0.05;
// Where the resolved surface failed its check and the soup's level set defines the solid, the exact
// fragments together may be this far (relative to the whole) from their cells' level-set volume before
// the cells adding most to it are re-extracted: half the 1% bar on the volume sum, the other
// half left to the level set. Where the check passed, the resolved solid is the better measure (the
// level set rounds thin panels), and no such limit applies.
constexpr double kMaxExactDrift = 0.005;

// The most crossings per triangle of the resolved surface that the fans closing its holes may make
// before the second pass over the filled surface is skipped (the soup then defines the solid).
constexpr double kMaxFillCrossingsPerTriangle = 4;
// The most self-intersecting pairs per triangle of the soup itself before its exact arrangement is
// skipped (the soup then defines the solid, and its fan-filled copy is clipped). The arrangement's
// exact constructions (GMP rationals) cost more the more cuts each triangle takes: the furniture
// corpus's densest, a bonsai at 7.9 pairs per triangle, resolves in 25 s; a mutated duck at 15.5
// (4,212 triangles) had not in 120 s.
constexpr double kMaxPairsPerTriangle = 10;

nlohmann::json vec(const mesh::Vec3& v) { return {v.x(), v.y(), v.z()}; }

// A JSON number, or null when the value is not finite (JSON has no NaN).
nlohmann::json number(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

// The level set's build, as the report gives it: what it cost and what it evaluated.
nlohmann::json levelSetJson(const volume::LevelSetReport& r) {
  return {{"voxel_size", r.voxel_size},
          {"active_voxels", r.active_voxels},
          {"band_voxels_signed", r.band_voxels_signed},
          {"tiles_signed", r.tiles_signed},
          {"refined_evaluations", r.refined_evaluations},
          {"boundary_edges", r.boundary_edges},
          {"boundary_leaves", r.boundary_leaves},
          {"voxels_carried", r.voxels_carried},
          {"seconds_band", r.seconds_band},
          {"seconds_winding_tree", r.seconds_winding_tree},
          {"seconds_sign", r.seconds_sign}};
}

// x with three significant digits, for messages.
std::string threeDigits(double x) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", x);
  return text;
}

// An object whose box lies this many diagonals or more from the origin (along some axis) is computed
// moved to it: at 5e7 diagonals (a 2-unit cube at 1e8) the Voronoi cells' volumes came out 5e5 off.
constexpr double kFarFromOriginDiagonals = 1e4;

// The exact move that brings a far box to the origin: per axis, the bound nearer the origin where the
// other is within twice it (then x − bound is exact for every x between them, by Sterbenz's lemma),
// else 0. Zero unless the box is kFarFromOriginDiagonals away.
mesh::Vec3 exactShiftToOrigin(const mesh::Aabb& box) {
  mesh::Vec3 shift = mesh::Vec3::Zero();
  if (box.empty()) return shift;
  for (int a = 0; a < 3; ++a) {
    if (box.min[a] > 0 && box.max[a] <= 2 * box.min[a]) shift[a] = box.min[a];
    if (box.max[a] < 0 && box.min[a] >= 2 * box.max[a]) shift[a] = box.max[a];
  }
  if (!(shift.cwiseAbs().maxCoeff() >= kFarFromOriginDiagonals * box.diagonal())) return mesh::Vec3::Zero();
  return shift;
}

} // namespace

Result<ShatterJobResult> runShatter(const ShatterRequest& rq) {
  const std::string file = rq.mesh.string();
  auto failed = [&](const Status& s) { return Status(s.code(), file + ": " + s.message()); };
  ShatterJobResult out;
  nlohmann::json stages = nlohmann::json::array();
  auto stage = [&](const char* name, double seconds, nlohmann::json error, const std::string& note,
                   const char* error_kind = "") {
    stages.push_back({{"name", name}, {"seconds", seconds}, {"error", error}, {"note", note}});
    out.stages.push_back({name, true, seconds, error.is_number() ? error.get<double>() : -1.0, error_kind, note});
  };
  const auto t_all = Clock::now();
  // The output folder, refused or locked before any work: the files go into a hidden sibling that is
  // swapped into place once all of them are written (a failed run leaves the folder as it was).
  std::optional<detail::StagedFolder> staged;
  if (!rq.out_dir.empty()) {
    auto begun = detail::StagedFolder::begin(rq.out_dir, "shatter " + file);
    if (!begun) return begun.status();
    staged.emplace(std::move(begun).value());
  }

  auto t = Clock::now();
  mesh::TriangleMesh object;
  if (rq.object) {
    object = *rq.object;
    out.attributes = rq.attributes ? rq.attributes : std::make_shared<const mesh::SurfaceAttributes>();
  } else {
    mesh::LoadOptions load_options;
    load_options.up = rq.file_up;
    auto loaded = mesh::loadMesh(rq.mesh, load_options);
    if (!loaded) return loaded.status(); // the loader's message names the file
    for (const std::string& n : loaded->report.notes) out.warnings.push_back(file + ": " + n);
    object = std::move(loaded->mesh);
    out.frame = loaded->report.frame;
    out.attributes = std::make_shared<const mesh::SurfaceAttributes>(std::move(loaded->attributes));
    stage("load", since(t), nullptr,
          std::to_string(object.triangleCount()) + " triangles; up axis " + out.frame.upName() + " (" + out.frame.from +
              ")" + (out.frame.toWorld().isIdentity() ? "" : ", turned to cleave's +z") + "; " +
              mesh::describe(*out.attributes));
  }

  // An object far from the origin against its size (a 2-unit cube at 1e8) is computed moved to it: the
  // Voronoi cells, the clip and the mass properties all work in coordinates about the origin. The move
  // is exact (each axis shifts by a bound within a factor two of every coordinate on it: Sterbenz), and
  // the fragments, their centroids, the impact and the object are moved back before anything is
  // written or reported.
  const mesh::Vec3 shift = exactShiftToOrigin(mesh::referencedBounds(object));
  if (!shift.isZero()) {
    for (mesh::Vec3& v : object.vertices) v -= shift;
    out.warnings.push_back(file + ": the object lies " + threeDigits(shift.norm()) +
                           " from the origin, far against its size; computed moved there (exactly) and moved back");
  }
  out.shift = shift;

  t = Clock::now();
  std::string repair_note = "not requested";
  if (rq.repair) {
    auto repaired = mesh::repair(object);
    if (!repaired) return failed(repaired.status());
    const auto& r = repaired->report;
    repair_note = std::to_string(r.vertices_welded) + " vertices welded, " + std::to_string(r.triangles_flipped) +
                  " triangles flipped";
    object = std::move(repaired->mesh);
  }
  if (rq.shell > 0) {
    mesh::ShellReport shell;
    auto shelled = mesh::shellOpenParts(object, rq.shell, &shell);
    if (!shelled) return failed(shelled.status());
    object = std::move(shelled).value();
    repair_note += "; " + std::to_string(shell.open_parts) + " of " + std::to_string(shell.parts) +
                   " parts open, given a shell " + std::to_string(rq.shell) + " thick";
  }
  // After repair (welded, oriented) the directed-edge test is the whole question: closed, consistently
  // oriented, no edge used twice the same way.
  const bool input_closed = mesh::edgeTopology(object).closed;
  stage("repair", since(t), nullptr, repair_note + (input_closed ? "; closed" : "; open or non-manifold"));

  // The solid is where the winding number of the surface exceeds 1/2 (MISSION.md). A closed surface
  // free of self-intersections bounds it already; any other soup (overlapping, open, single-sided
  // parts) is resolved exactly into the surface of that solid, made of pieces of its triangles, and
  // the holes left where the w = 1/2 surface leaves an open part are closed by fans. That surface is
  // what the level set is built from and what is clipped.
  t = Clock::now();
  // A soup's coordinates that differ by rounding alone (single precision) are made equal first, so
  // that faces meant to be coplanar are coplanar and the arrangement merges them instead of cutting
  // slivers between them. An open input is a soup whatever its pairs; a closed one is only where it
  // intersects itself, so its pairs are found first, and found again only if the snap moved it.
  mesh::AxisSnapReport snap;
  auto snapSoup = [&] {
    mesh::TriangleMesh snapped = mesh::snapAxisCoordinates(
        object, mesh::RelativeTolerance::kAxisSnap * mesh::referencedBounds(object).diagonal(), &snap);
    if (snap.coordinates_moved) object = std::move(snapped);
    return snap.coordinates_moved > 0;
  };
  if (!input_closed) snapSoup();
  auto pairs = mesh::selfIntersections(object, 0.0);
  if (input_closed && !pairs.empty() && snapSoup()) pairs = mesh::selfIntersections(object, 0.0);
  const std::string snap_note = snap.coordinates_moved
                                    ? std::to_string(snap.coordinates_moved) + " coordinates within " +
                                          threeDigits(mesh::RelativeTolerance::kAxisSnap) +
                                          " of the diagonal along an axis made equal (" +
                                          std::to_string(snap.vertices_merged) + " vertices merged, " +
                                          std::to_string(snap.triangles_dropped) + " triangles collapsed); "
                                    : std::string();
  // Where the solid stage's time goes, by step (seconds).
  nlohmann::json solid_seconds = {{"pairs", since(t)}};
  auto lap = [&solid_seconds, last = Clock::now()](const char* step) mutable {
    solid_seconds[step] = since(last);
    last = Clock::now();
  };
  mesh::SolidReport sol;
  mesh::HoleFillReport fill;
  std::optional<mesh::TriangleMesh> resolved;
  std::string solid_note;
  bool open_as_is = false;
  // Fans across the holes that cross the surface more than kMaxFillCrossingsPerTriangle times per
  // triangle: their resolution would cost more than the rest of the job (a table-tennis table's net:
  // 78,510 crossings, 46 s), and the fans guess the w = 1/2 surface badly anyway.
  bool fans_tangled = false;
  const bool soup_tangled = double(pairs.size()) > kMaxPairsPerTriangle * double(object.triangleCount());
  if (input_closed && pairs.empty()) {
    solid_note = "closed, no self-intersections: the surface bounds its solid as it is";
  } else if (soup_tangled) {
    sol.intersecting_pairs = pairs.size();
    solid_note = std::to_string(pairs.size()) + " intersecting pairs, more than " + threeDigits(kMaxPairsPerTriangle) +
                 " per triangle: no exact arrangement; the soup defines the solid, its holes closed by fans for "
                 "clipping";
  } else {
    const volume::WindingNumber winding(object);
    auto s = mesh::solidSurface(
        object, [&winding](const mesh::Vec3& p) { return winding(p); }, &sol, &pairs);
    if (!s) return failed(s.status());
    lap("resolve");
    solid_seconds["resolve_steps"] = {
        {"split", sol.seconds_split}, {"group", sol.seconds_group}, {"label", sol.seconds_label}};
    if (pairs.empty() && sol.inside == 0 && sol.outside == 0 && sol.flipped == 0) {
      // An open surface free of intersections whose every triangle bounds the solid (a mesh with
      // holes): nothing to resolve. The surface defines its solid itself, and its holes are closed by
      // fans for clipping.
      open_as_is = true;
      resolved = mesh::fillHoles(object, &fill);
      solid_note = "open, no self-intersections, every triangle on the solid's surface: the surface defines "
                   "its solid; " +
                   std::to_string(fill.holes) + " holes closed with " + std::to_string(fill.triangles_added) +
                   " triangles for clipping";
    } else if (s->triangles.empty())
      return Status(ErrorCode::Degenerate,
                    file + ": no interior: no part of the surface bounds a solid" +
                        (rq.shell > 0 ? std::string()
                                      : " (open sheets or single-sided parts; --shell T, or a scene's object.shell, "
                                        "gives them a thickness T)"));
    else
      resolved = std::move(s).value();
    if (!open_as_is && !sol.closed) {
      // The fans across the holes may cross the surface or each other: the filled surface is closed
      // in the edge sense (its winding number is an integer), so its own solid resolves that exactly.
      const mesh::TriangleMesh filled = mesh::fillHoles(*resolved, &fill);
      const auto fill_crossings = mesh::selfIntersections(filled, 0.0);
      fans_tangled = double(fill_crossings.size()) > kMaxFillCrossingsPerTriangle * double(resolved->triangleCount());
      mesh::SolidReport again;
      Result<mesh::TriangleMesh> s2 = mesh::TriangleMesh{};
      if (!fans_tangled) {
        const volume::WindingNumber filled_winding(filled);
        s2 = mesh::solidSurface(
            filled, [&filled_winding](const mesh::Vec3& p) { return filled_winding(p); }, &again, &fill_crossings);
      }
      if (!s2) return failed(s2.status());
      if (fans_tangled) sol.fill_pairs = fill_crossings.size();
      if (!s2->triangles.empty()) {
        resolved = std::move(s2).value();
        sol.closed = again.closed;
        sol.boundary_edges = again.boundary_edges;
        sol.nonmanifold_edges = again.nonmanifold_edges;
        sol.fill_pairs = again.intersecting_pairs;
      }
      lap("fill_and_resolve_again");
    }
    if (!open_as_is)
      solid_note =
          std::to_string(sol.intersecting_pairs) + " intersecting pairs, " + std::to_string(sol.triangles_split) +
          " triangles split into " + std::to_string(sol.pieces) + " pieces (" + std::to_string(sol.coincident_pieces) +
          " coincident merged, " + std::to_string(sol.rounded_away) + " lost in rounding); kept " +
          std::to_string(sol.kept) + ", turned " + std::to_string(sol.flipped) + ", dropped " +
          std::to_string(sol.inside) + " inside and " + std::to_string(sol.outside) + " outside; " +
          (fill.holes == 0 ? std::string("closed")
                           : std::to_string(fill.holes) + " holes closed with " + std::to_string(fill.triangles_added) +
                                 " triangles, " + std::to_string(sol.fill_pairs) +
                                 (fans_tangled ? " crossings" : " crossings resolved")) +
          (sol.nonmanifold_edges ? ", " + std::to_string(sol.nonmanifold_edges) + " non-manifold edges" : "");
  }
  // The check of the solid stage: the resolved surface's solid against the soup's own, both winding
  // numbers at the same points of the box. Where their volumes or shapes disagree beyond the bounds
  // above (an open sheet whose w = 1/2 surface bulges far beyond its rim, where the fans are a poor
  // guess), the soup itself defines the solid, as the level set; the resolved surface is still what is
  // clipped, each fragment checked against that level set.
  bool soup_defines = open_as_is;
  // The soup defines the solid because the resolved surface failed the check below.
  bool check_failed = false;
  // Slits that dropping the arrangement's slivers left open: the surface then no longer bounds a
  // volume exactly (the level set stays sound: near open edges its gradient bound stops carrying
  // signs, and the voxels there are evaluated).
  bool slits_open = false;
  nlohmann::json sliver_json = nullptr;
  nlohmann::json solid_check = nullptr;
  // Too tangled to resolve (the soup, or the fans across its holes): the soup defines the solid, and
  // its fan-filled copy is what is clipped.
  if (soup_tangled || fans_tangled) {
    soup_defines = true;
    resolved = mesh::fillHoles(object, &fill);
  }
  if (fans_tangled)
    solid_note += "; the fans cross the surface more than " + threeDigits(kMaxFillCrossingsPerTriangle) +
                  " times per triangle: the soup defines the solid, its holes closed by fans for clipping";
  if (resolved && !soup_defines) {
    const volume::WindingNumber of_soup(object), of_solid(*resolved);
    const mesh::Aabb box = mesh::referencedBounds(object);
    std::mt19937_64 rng(kSolidCheckSeed);
    std::vector<mesh::Vec3> points(kSolidCheckSamples);
    for (mesh::Vec3& p : points) {
      mesh::Vec3 u;
      for (int k = 0; k < 3; ++k) u[k] = double(rng() >> 11) * 0x1.0p-53;
      p = box.min + u.cwiseProduct(box.extent());
    }
    std::vector<double> w0(points.size()), w1(points.size());
    of_soup.evaluate(points, w0);
    of_solid.evaluate(points, w1);
    std::size_t inside = 0, soup_only = 0, solid_only = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      inside += w0[i] > 0.5;
      soup_only += w0[i] > 0.5 && !(w1[i] > 0.5);
      solid_only += !(w0[i] > 0.5) && w1[i] > 0.5;
    }
    const std::size_t disagree = soup_only + solid_only;
    const double net = std::abs(double(solid_only) - double(soup_only));
    soup_defines = net > kSolidCheckSlack + kSolidCheckFraction * double(inside) ||
                   double(disagree) > kSolidCheckSlack + kSolidCheckShapeFraction * double(inside);
    solid_check = {{"samples", points.size()}, {"inside", inside},         {"disagree", disagree},
                   {"soup_only", soup_only},   {"solid_only", solid_only}, {"soup_defines_solid", soup_defines}};
    solid_note += "; check: " + std::to_string(disagree) + " of " + std::to_string(points.size()) +
                  " points on other sides (" + std::to_string(soup_only) + " in the soup's solid only, " +
                  std::to_string(solid_only) + " in the resolved one only; " + std::to_string(inside) + " inside)";
    if (soup_defines) {
      // The soup's level set is then the solid, but the resolved surface is still what is clipped:
      // closed, its fragments are exact wherever the two solids agree within validation's tolerance,
      // and re-extracted from the soup's level set where they do not (the fan-filled soup itself,
      // clipped, was open in nearly every cell).
      check_failed = true;
      solid_note += ": the soup defines the solid (its level set), the resolved surface is clipped and each "
                    "fragment checked against it";
    }
    lap("check");
  }
  if (resolved && (!soup_defines || check_failed)) {
    // The arrangement's slivers (cuts that pass a rounding error from a corner) out before clipping.
    // First the fragments' own pass, which keeps the surface a closed 2-manifold: caps flipped and
    // needles collapsed, each change moving the solid by at most kSolidSliverVolumeFraction of it.
    mesh::SliverReport slivers;
    {
      mesh::Fragment whole;
      whole.mesh = std::move(*resolved);
      // Where the solid touches itself along an edge or at a corner, its fans get vertices of their
      // own first: such vertices would otherwise be locked, and the slivers beside them left for the
      // pass below, which may open slits there.
      const std::size_t unzipped = mesh::unzipPinches(whole.mesh);
      if (unzipped) solid_note += "; " + std::to_string(unzipped) + " vertices of pinched edges and corners unzipped";
      whole.cap.assign(whole.mesh.triangleCount(), 0);
      whole.uv.assign(whole.mesh.triangleCount(), {});
      const mesh::Tolerances st = mesh::Tolerances::forBounds(mesh::referencedBounds(whole.mesh));
      const double before = mesh::signedVolume(whole.mesh);
      slivers = mesh::removeSlivers(whole, st.degenerate_height,
                                    std::max(st.zero_volume, kSolidSliverVolumeFraction * std::abs(before)));
      resolved = std::move(whole.mesh);
      if (slivers.found) {
        const double moved = mesh::signedVolume(*resolved) - before;
        solid_note += "; " + std::to_string(slivers.found) + " slivers: " + std::to_string(slivers.flipped) +
                      " flipped, " + std::to_string(slivers.collapsed) + " collapsed (volume moved by " +
                      threeDigits(before != 0 ? moved / std::abs(before) : 0.0) + " of it), " +
                      std::to_string(slivers.left) + " left";
        sliver_json = {{"found", slivers.found},
                       {"flipped", slivers.flipped},
                       {"collapsed", slivers.collapsed},
                       {"left", slivers.left},
                       {"volume_moved", number(moved)}};
      }
    }
    // Then, for what that left (needles whose collapse would pinch the surface, or a surface that is
    // not closed), repair's degenerate-triangle pass, which splits the neighbour across a needle;
    // no weld (the arrangement is welded at the clip's tolerance already), no reorienting.
    mesh::RepairOptions ro;
    ro.weld = false;
    ro.orient = false;
    // Where a sliver's neighbours are slivers too (two needles along one edge), the pass leaves the
    // slit open, and the cells it touches are re-extracted; keeping the slivers instead left
    // degenerate triangles in exact fragments (furniture's dog-house), and no fragment may keep one.
    if (slivers.found == 0 || slivers.left > 0) {
      auto cleaned = mesh::repair(*resolved, ro);
      if (cleaned && !cleaned->mesh.triangles.empty() && cleaned->report.degenerate_triangles_dropped) {
        const std::size_t chain_before = mesh::boundaryChain(*resolved).size();
        const std::size_t chain_after = mesh::boundaryChain(cleaned->mesh).size();
        solid_note += "; " + std::to_string(cleaned->report.degenerate_triangles_dropped) + " more dropped";
        if (sliver_json.is_object()) sliver_json["dropped"] = cleaned->report.degenerate_triangles_dropped;
        if (chain_after > chain_before) {
          solid_note += " (" + std::to_string(chain_after - chain_before) + " edges left open where they were)";
          slits_open = true;
        }
        resolved = std::move(cleaned->mesh);
      }
    }
    lap("slivers");
  }
  const mesh::TriangleMesh& surface = resolved ? *resolved : object;
  // What the level set is built from: the solid's surface, or the soup where that failed its check.
  const mesh::TriangleMesh& definition = soup_defines ? object : surface;
  // Exact: the solid's surface is closed without any fill, so its divergence volume is the solid's.
  const bool closed =
      resolved ? !soup_defines && sol.closed && sol.nonmanifold_edges == 0 && fill.holes == 0 && !slits_open : true;
  const double divergence = mesh::signedVolume(surface);
  const double t_solid = since(t);
  stage("solid", t_solid, nullptr, snap_note + solid_note);
  out.solid_report = sol;
  out.solid_resolved = resolved.has_value();

  auto material = rq.material_values ? Result<sim::Material>(*rq.material_values) : sim::materialPreset(rq.material);
  if (!material) return material.status();

  t = Clock::now();
  volume::LevelSetOptions lso;
  // The resolved surface (closed), or a closed input free of self-intersections, bounds its own solid.
  const bool bounds_solid = !soup_defines && (!resolved || sol.boundary_edges == 0);
  // Validation only needs a coarse grid on a surface that bounds its solid (the clip then succeeds
  // and the grid only checks it); a soup that defines its solid leans on re-extraction more.
  lso.resolution = rq.resolution > 0 ? rq.resolution : (bounds_solid ? 128 : 256);
  // A shell must be a few voxels thick for the level set to see its inside (seeds, validation).
  if (rq.shell > 0 && rq.resolution <= 0)
    lso.resolution = std::max(
        lso.resolution,
        int(std::min<double>(kMaxShellResolution,
                             std::ceil(kShellVoxels * mesh::referencedBounds(surface).diagonal() / rq.shell))));
  lso.voxel_size = rq.voxel_size;
  auto solid = volume::LevelSet::fromMesh(definition, lso);
  // A surface that encloses a volume the grid does not see inside is thinner than two voxels (a
  // cabinet of thin panels at 128): finer grids, up to kMaxThinResolution, before giving up.
  std::string refined_for_thin;
  while (!solid && solid.status().code() == ErrorCode::Degenerate && divergence > 0 && rq.resolution <= 0 &&
         !(rq.voxel_size > 0) && lso.resolution * 2 <= kMaxThinResolution) {
    lso.resolution *= 2;
    solid = volume::LevelSet::fromMesh(definition, lso);
    refined_for_thin = "; no voxel inside at " + std::to_string(lso.resolution / 2) +
                       " voxels per diagonal, built at " + std::to_string(lso.resolution);
  }
  if (!solid && solid.status().code() == ErrorCode::Degenerate) {
    // A surface that encloses a volume the grid cannot see is thinner than a voxel: a finer grid sees
    // it. One that encloses none is a sheet: a shell gives it a thickness.
    const double voxel =
        rq.voxel_size > 0 ? rq.voxel_size : mesh::referencedBounds(definition).diagonal() / lso.resolution;
    if (divergence > 0)
      return Status(ErrorCode::Degenerate, file + ": " + solid.status().message() + " (its solid, " +
                                               threeDigits(divergence) + " cubic units, is thinner than the voxel " +
                                               threeDigits(voxel) + "; a finer --resolution N sees it)");
    if (!(rq.shell > 0))
      return Status(
          ErrorCode::Degenerate,
          file + ": " + solid.status().message() +
              " (--shell T, or a scene's object.shell, gives open sheets and single-sided parts a thickness T)");
  }
  if (!solid) return failed(solid.status());
  auto against = [&](double v) { return closed && divergence > 0 ? std::abs(v - divergence) / divergence : NAN; };
  // The grid against the surface it was built from, where that surface bounds its solid (with the
  // fans of a fill too): a grid too coarse for the thin parts is built again finer.
  auto againstSurface = [&](double v) {
    return bounds_solid && !slits_open && divergence > 0 ? std::abs(v - divergence) / divergence : NAN;
  };
  std::string rebuilt;
  if (const double first = againstSurface(solid->volume());
      first > kLevelSetRebuildError && rq.resolution <= 0 && !(rq.voxel_size > 0)) {
    lso.resolution *= 2;
    auto finer = volume::LevelSet::fromMesh(definition, lso);
    if (!finer) return failed(finer.status());
    char text[160];
    std::snprintf(text, sizeof text, "; built again at %d voxels per diagonal (volume %.3g%% off at %d)",
                  lso.resolution, 100 * first, lso.resolution / 2);
    rebuilt = text;
    solid = std::move(finer);
  }
  const double ls_volume = solid->volume();
  const double ls_error = against(ls_volume);
  const double t_levelset = since(t);
  stage("levelset", t_levelset, number(ls_error),
        "voxel " + std::to_string(solid->voxelSize()) + ", " + std::to_string(solid->activeVoxelCount()) +
            " active voxels" + refined_for_thin + rebuilt,
        "level-set volume against the mesh's divergence volume");

  // Impact: given, from an impactor's path, or from a drop.
  t = Clock::now();
  std::optional<mesh::Impact> impact;
  if (rq.impact_point) {
    mesh::Impact i;
    i.point = *rq.impact_point - shift;
    i.normal_speed = rq.impact_speed;
    impact = i;
  } else if (rq.impactor) {
    auto i = mesh::predictSphereImpact(object, rq.impactor->center - shift, rq.impactor->radius, rq.impactor->velocity);
    if (!i) return failed(i.status());
    if (i->overlapping) return Status(ErrorCode::InvalidArgument, file + ": the impactor already overlaps the object");
    impact = i.value();
  } else if (rq.drop_height) {
    auto i = mesh::predictDrop(object, rq.up, *rq.drop_height);
    if (!i) return failed(i.status());
    impact = i.value();
  }
  const mesh::Aabb bounds = mesh::referencedBounds(object);
  std::size_t pieces = rq.pieces;
  nlohmann::json count_law = nullptr;
  if (pieces == 0 && impact) {
    auto est = sim::fragmentCount(material.value(), impact->normal_speed, bounds.diagonal(),
                                  ls_volume > 0 ? ls_volume : divergence, rq.max_pieces);
    if (!est) return failed(est.status());
    pieces = est->count;
    count_law = {{"law", "Grady 1982: N = V / s^3, s = (sqrt(24) K_Ic / (rho c v/L))^(2/3)"},
                 {"strain_rate", est->strain_rate},
                 {"fragment_size", number(est->fragment_size)},
                 {"raw_count", est->raw_count}};
  }
  if (pieces == 0) pieces = 100;
  if (pieces > rq.max_pieces) {
    out.warnings.push_back(file + ": " + std::to_string(pieces) + " pieces asked for, clamped to " +
                           std::to_string(rq.max_pieces));
    pieces = rq.max_pieces;
  }
  volume::SeedOptions so;
  so.count = pieces;
  so.seed = rq.seed;
  so.sigma_relative = rq.sigma_relative;
  if (impact && !rq.uniform) {
    so.normal = true;
    so.center = impact->point;
  }
  volume::SeedReport seed_report;
  auto seeds = volume::scatterSeeds(solid.value(), bounds, so, &seed_report);
  if (!seeds) return failed(seeds.status());
  if (seed_report.exhausted)
    out.warnings.push_back(file + ": only " + std::to_string(seeds->size()) + " of " + std::to_string(pieces) +
                           " seeds landed inside the object");
  const double t_seeds = since(t);
  stage("seeds", t_seeds,
        seed_report.drawn ? nlohmann::json(double(seed_report.rejected) / double(seed_report.drawn)) : nullptr,
        std::to_string(seeds->size()) + " seeds, " + std::to_string(seed_report.rejected) + " draws rejected" +
            (so.normal ? " (normal around the impact point)" : " (uniform)"));

  volume::ShatterOptions sho;
  sho.exact_volume = closed;
  // A resolved surface that failed the check differs from the soup's solid somewhere: every fragment
  // of it is held as tightly as one that holds a fan across a hole.
  if (check_failed) {
    sho.validate_area_factor = sho.validate_fill_area_factor;
    sho.max_exact_drift = kMaxExactDrift;
    sho.cover = mesh::referencedBounds(object);
  }
  sho.density = material->density;
  auto shattered = volume::shatter(surface, solid.value(), seeds.value(), sho);
  if (!shattered) return failed(shattered.status());
  const volume::ShatterReport& sr = shattered->report;
  stage("voronoi", sr.seconds_voronoi, sr.voronoi_volume_error,
        std::to_string(sr.cells) + " cells, " + std::to_string(sr.duplicate_seeds) + " duplicate seeds");
  stage("bsp", sr.seconds_bsp, nullptr, "k-d BSP over " + std::to_string(surface.triangleCount()) + " triangles");
  const double sum_error = closed && divergence > 0
                               ? std::abs(sr.volume_sum - divergence) / divergence
                               : (ls_volume > 0 ? std::abs(sr.volume_sum - ls_volume) / ls_volume : NAN);
  stage("clip", sr.seconds_clip, number(sum_error),
        std::to_string(sr.clipped_triangles) + " triangles cut, " + std::to_string(sr.cap_triangles) +
            " cap triangles; error: volume sum against the " + (closed ? "divergence" : "level-set") + " volume",
        "fragment volume sum against the object's volume");
  stage("validate", sr.seconds_validate, sr.worst_relative_validation,
        std::to_string(sr.fallbacks) + " fragments re-extracted from the level set" +
            (sr.drift_extractions ? " (" + std::to_string(sr.drift_extractions) +
                                        " of them as the exact fragments together drifted from it)"
                                  : std::string()) +
            "; " + std::to_string(sr.cells_split) + " cells split into " + std::to_string(sr.split_solids) +
            " connected solids; worst |V - V_ls| / tolerance " + std::to_string(sr.worst_validation) + "; " +
            std::to_string(sr.slivers_found) + " sliver triangles, " + std::to_string(sr.slivers_left) +
            " left after " + std::to_string(sr.sliver_flips) + " flips and " + std::to_string(sr.sliver_collapses) +
            " collapses",
        "worst fragment's |V - V_levelset| / V_levelset");
  // Back where the object was.
  if (!shift.isZero()) {
    for (volume::ShatterFragment& f : shattered->fragments) {
      for (mesh::Vec3& v : f.fragment.mesh.vertices) v += shift;
      f.mass.centroid += shift;
    }
    if (impact) impact->point += shift;
  }
  // Nothing goes out that lost part of the object: seeds that all fell together (a spread of 1e-200),
  // cells lost or empty. The fragments must hold the object's volume to kMaxVolumeSumError.
  if (shattered->fragments.empty() || !(sum_error <= kMaxVolumeSumError))
    return Status(
        ErrorCode::Degenerate,
        file + ": the fragments hold " + threeDigits(sr.volume_sum) + " of the object's " +
            threeDigits(closed && divergence > 0 ? divergence : ls_volume) + " (" +
            std::to_string(shattered->fragments.size()) + " fragments from " + std::to_string(sr.cells) + " cells, " +
            std::to_string(sr.empty_cells) + " empty, " + std::to_string(sr.lost_cells) + " lost): nothing written" +
            (shattered->fragments.empty() || sr.empty_cells + sr.lost_cells > 0
                 ? "; spread the seeds wider (--sigma) or ask for fewer pieces"
                 : "; no cell was lost: the fragments fall short of the solid, a defect of cleave's to report"));

  // Files.
  t = Clock::now();
  nlohmann::json fragments = nlohmann::json::array();
  const std::filesystem::path out_dir = staged ? staged->path() : std::filesystem::path();
  const std::size_t count = shattered->fragments.size();
  std::vector<std::string> names(count);
  std::string look_note;
  if (!rq.out_dir.empty()) {
    // The asset's look at every corner (one sampler: its search tree is built once, when a
    // re-extracted fragment first needs it), and its textures copied beside the files once.
    const std::vector<mesh::CornerAttributes> corners = sampleAttributes(*shattered, *out.attributes);
    detail::FragmentFileOptions fo;
    fo.format = rq.format;
    fo.frame = out.frame; // in the input's own frame (a .glb y up, as glTF wants)
    fo.interior_colour = rq.interior_colour;
    fo.interior_texture = rq.interior_texture;
    auto files = detail::writeFragmentFiles(*shattered, corners, *out.attributes, fo, out_dir, file);
    if (!files) return files.status();
    look_note = files->note;
    for (std::string& w : files->warnings) out.warnings.push_back(std::move(w));
    for (std::size_t i = 0; i < count; ++i) names[i] = files->files[i].filename().string();
    std::vector<std::filesystem::path> written;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(out_dir, ec)) written.push_back(e.path());
    std::sort(written.begin(), written.end());
    if (auto st = staged->commit(written); !st) return st;
  }
  for (std::size_t i = 0; i < count; ++i) {
    const volume::ShatterFragment& f = shattered->fragments[i];
    std::string name;
    if (!rq.out_dir.empty()) {
      name = names[i];
      out.files.push_back(rq.out_dir / name);
    }
    std::size_t caps = 0;
    for (auto c : f.fragment.cap) caps += c;
    const auto& I = f.mass.inertia;
    fragments.push_back({{"id", i},
                         {"cell", f.cell},
                         {"file", name.empty() ? nlohmann::json(nullptr) : nlohmann::json(name)},
                         {"volume", f.volume},
                         {"level_set_volume", f.level_set_volume},
                         {"mass", f.mass.mass},
                         {"centroid", vec(f.mass.centroid)},
                         {"inertia", {vec(I.row(0)), vec(I.row(1)), vec(I.row(2))}},
                         {"triangles", f.fragment.mesh.triangleCount()},
                         {"cap_triangles", caps},
                         {"closed", f.closed},
                         {"method", f.method == volume::FragmentMethod::Bsp ? "clip" : "levelset"},
                         {"part", f.part},
                         {"parts", f.parts},
                         {"why", f.why},
                         {"grown", f.grown}});
  }
  const double t_write = since(t);
  stage("write", t_write, nullptr,
        rq.out_dir.empty() ? "no output folder" : std::to_string(out.files.size()) + " files" + look_note);

  nlohmann::json timings = {{"solid", t_solid},
                            {"levelset", t_levelset},
                            {"seeds", t_seeds},
                            {"voronoi", sr.seconds_voronoi},
                            {"bsp", sr.seconds_bsp},
                            {"clip", sr.seconds_clip},
                            {"validate", sr.seconds_validate},
                            {"write", t_write},
                            {"total", since(t_all)}};
  nlohmann::json report = {
      {"file", file},
      {"frame",
       {{"up", out.frame.upName()},
        {"from", out.frame.from},
        {"metres_per_unit",
         out.frame.metres_per_unit > 0 ? nlohmann::json(out.frame.metres_per_unit) : nlohmann::json(nullptr)}}},
      {"material", material->name},
      {"pieces_requested", pieces},
      {"count_law", count_law},
      {"impact", impact ? nlohmann::json{{"point", vec(impact->point)},
                                         {"normal", vec(impact->normal)},
                                         {"normal_speed", impact->normal_speed},
                                         {"time", impact->time}}
                        : nlohmann::json(nullptr)},
      {"seed", rq.seed},
      {"input_closed", input_closed},
      {"exact", closed},
      {"solid",
       {{"resolved", resolved.has_value()},
        {"intersecting_pairs", sol.intersecting_pairs},
        {"triangles_split", sol.triangles_split},
        {"pieces", sol.pieces},
        {"coincident_pieces", sol.coincident_pieces},
        {"kept", sol.kept},
        {"flipped", sol.flipped},
        {"dropped_inside", sol.inside},
        {"dropped_outside", sol.outside},
        {"rounded_away", sol.rounded_away},
        {"boundary_edges", sol.boundary_edges},
        {"nonmanifold_edges", sol.nonmanifold_edges},
        {"holes_filled", fill.holes},
        {"fill_intersecting_pairs", sol.fill_pairs},
        {"fill_area", fill.area_added},
        {"triangles", surface.triangleCount()},
        {"check", solid_check},
        {"slivers", sliver_json},
        {"seconds", solid_seconds}}},
      {"cells_split", sr.cells_split},
      {"split_solids", sr.split_solids},
      {"cells", sr.cells},
      {"cells_with_material", sr.cells_with_material},
      {"empty_cells", sr.empty_cells},
      {"lost_cells", sr.lost_cells},
      {"fallbacks", sr.fallbacks},
      {"drift_extractions", sr.drift_extractions},
      {"slivers",
       {{"found", sr.slivers_found},
        {"left", sr.slivers_left},
        {"flips", sr.sliver_flips},
        {"collapses", sr.sliver_collapses}}},
      {"fragments", fragments},
      {"volume_sum", sr.volume_sum},
      {"volume_reference",
       {{"level_set", ls_volume}, {"divergence", closed ? nlohmann::json(divergence) : nlohmann::json(nullptr)}}},
      {"volume_error",
       {{"against_divergence", closed && divergence > 0 ? nlohmann::json(sr.volume_sum / divergence - 1) : nullptr},
        {"against_level_set", ls_volume > 0 ? nlohmann::json(sr.volume_sum / ls_volume - 1) : nullptr}}},
      {"voxel_size", solid->voxelSize()},
      {"level_set", levelSetJson(solid->report())},
      {"timings", timings},
      {"stages", stages},
      {"warnings", out.warnings}};
  out.report_json = report.dump(2);
  out.shatter = std::move(shattered).value();
  if (!shift.isZero())
    for (mesh::Vec3& v : object.vertices) v += shift; // exact: each was moved by an exact difference
  out.object = std::move(object);
  out.solid = std::make_shared<const volume::LevelSet>(std::move(solid).value());
  out.pieces = pieces;
  return out;
}

} // namespace cleave

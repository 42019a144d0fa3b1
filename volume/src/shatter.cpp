#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/mesh/simplify.hpp>
#include <cleave/mesh/tolerances.hpp>
#include <cleave/mesh/solid.hpp>
#include <cleave/volume/shatter.hpp>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>

namespace cleave::volume {

namespace {

// Re-extraction's volume match: at most this many secant steps, stopping within this fraction of the
// level set's volume in the cell, and never moving the surface more than this many voxels.
constexpr int kMatchSteps = 6;
constexpr double kMatchTolerance = 1e-3;
constexpr double kMaxGrowVoxels = 1.0;
// A re-extracted surface's simplification (ShatterOptions::simplify_extracted): each collapse within
// this many voxels of the planes it absorbs, the volume moved by at most this fraction of the match.
constexpr double kSimplifyVoxels = 0.1;
constexpr double kSimplifyVolumeFraction = 0.1 * kMatchTolerance;
// Only surfaces of more triangles than this are simplified: below, writing them costs less than the
// collapses would (about 8 µs a triangle).
constexpr std::size_t kSimplifyAbove = 20000;
// Within such a surface, its solids of this many triangles or fewer stay as they are.
constexpr std::size_t kSimplifySolidsAbove = kSimplifyAbove / 4;
// Removing a fragment's sliver triangles may move its volume by at most this fraction of it (so a
// closed input's fragments still sum to its volume ten times closer than the 1e-9 asked of them).
// A re-extracted fragment is matched to its cell's level-set volume only to kMatchTolerance, and the
// fragments of a surface that is not closed to the level set's volume only: such a fragment may move
// by a thousandth of kMatchTolerance.
constexpr double kSliverVolumeFraction = 1e-10;
constexpr double kLooseSliverVolumeFraction = 1e-3 * kMatchTolerance;

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Shares of the shatter's progress: the Voronoi cells, the clip of every cell, its validation.
constexpr double kVoronoiShare = 0.05, kClipShare = 0.6, kValidateShare = 0.95;

// A double in [0, 1) from 53 bits of the stream: the same on every platform.
double unit(std::mt19937_64& rng) { return double(rng() >> 11) * 0x1.0p-53; }

// Standard normal by Box-Muller, from two uniforms (never log(0)).
double gaussian(std::mt19937_64& rng) {
  const double u1 = 1.0 - unit(rng), u2 = unit(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

// Tags a re-extracted fragment's triangles that lie on a cell face as fracture surface, with UVs.
mesh::Fragment tagExtracted(mesh::TriangleMesh m, const mesh::CellPolytope& cell, double voxel, double uv_scale) {
  mesh::Fragment f;
  f.cap.assign(m.triangleCount(), 0);
  f.uv.assign(m.triangleCount(), {});
  for (std::size_t t = 0; t < m.triangleCount(); ++t) {
    for (const mesh::CellFace& face : cell.faces) {
      const mesh::Plane& pl = cell.cell.planes[face.plane];
      bool on = true;
      for (std::uint32_t v : m.triangles[t]) on = on && std::abs(pl.signedDistance(m.vertices[v])) <= 0.5 * voxel;
      if (!on) continue;
      f.cap[t] = 1;
      m.source[t] = mesh::Fragment::kCapSource;
      const mesh::Vec3 u = pl.normal.unitOrthogonal(), w = pl.normal.cross(u);
      for (int c = 0; c < 3; ++c) {
        f.uv[t][2 * c] = float(m.vertices[m.triangles[t][c]].dot(u) / uv_scale);
        f.uv[t][2 * c + 1] = float(m.vertices[m.triangles[t][c]].dot(w) / uv_scale);
      }
      break;
    }
  }
  f.mesh = std::move(m);
  return f;
}

// A clipped piece closed in the edge sense whose non-manifold edges lie only where separate solids
// touch: split into its solids, each is a closed 2-manifold.
bool separatesIntoManifolds(const mesh::Fragment& f) {
  for (const mesh::Fragment& part : mesh::splitSolids(f))
    if (!mesh::edgeTopology(part.mesh).closed) return false;
  return true;
}

// A cell whose clip failed for some of its solids only (an open leaf among a plant's many, a sheet
// that stayed open beside closed parts) keeps the others exact and re-extracts each failing one from a
// level set of its own surface, on a grid of its own: at least kOwnResolution voxels along its
// diagonal and kOwnThinVoxels across its mean thickness 2V/A, no coarser than the object's grid, no
// finer than kMaxOwnResolution per diagonal, and about kMaxOwnVoxels active voxels at most. At most
// kMaxOwnGrids such solids per cell; beyond, the cell is re-extracted from the object's level set.
// Before any grid, a failing solid with open edges is closed by fans across them (mesh::fillHoles),
// and stays exact where that makes it a closed 2-manifold: the holes a clip leaves where two sheets of
// a resolved surface nearly meet are a few edges wide.
constexpr double kOwnResolution = 128;
constexpr double kMaxOwnResolution = 1024;
constexpr double kOwnThinVoxels = 2;
constexpr double kMaxOwnVoxels = 2e5;
constexpr std::size_t kMaxOwnGrids = 8;
// The estimated active voxels of a cell's own grids together (above) may not exceed this.
constexpr double kMaxCellOwnVoxels = 5e5;

// What one sliver pass found and did, added to a total.
void addSlivers(mesh::SliverReport& total, const mesh::SliverReport& s) {
  total.found += s.found;
  total.flipped += s.flipped;
  total.collapsed += s.collapsed;
  total.left += s.left;
}

// A grid of its own for one solid's surface (above), for an object grid of voxel h: its voxel and the
// active voxels it is estimated to hold, from its area A and mean thickness t as (A/2)/v² · (t/v + 2·band + 1).
struct GridPlan {
  double voxel = 0, voxels = 0;
};
GridPlan ownGridPlan(const mesh::TriangleMesh& m, double h, double half_width) {
  const double diag = mesh::referencedBounds(m).diagonal();
  const double area = mesh::surfaceArea(m);
  const double thickness = area > 0 ? 2 * std::abs(mesh::signedVolume(m)) / area : 0;
  double voxel = std::min(h, diag / kOwnResolution);
  if (thickness > 0) voxel = std::min(voxel, thickness / kOwnThinVoxels);
  voxel = std::max(voxel, diag / kMaxOwnResolution);
  auto estimate = [&](double v) { return 0.5 * area / (v * v) * (thickness / v + 2 * half_width + 1); };
  while (estimate(voxel) > kMaxOwnVoxels && voxel < h) voxel *= 1.1;
  if (!(voxel > 0) || !std::isfinite(voxel)) return {};
  return {voxel, estimate(voxel)};
}

} // namespace

Result<std::vector<mesh::Vec3>> scatterSeeds(const LevelSet& solid, const mesh::Aabb& box, const SeedOptions& o,
                                             SeedReport* report) {
  SeedReport r;
  std::vector<mesh::Vec3> out;
  for (const mesh::Vec3& p : o.given) {
    if (!p.allFinite()) return {ErrorCode::NonFiniteInput, "a given seed has a NaN or infinite coordinate"};
    out.push_back(p);
  }
  r.given = o.given.size();
  if (box.empty()) return {ErrorCode::InvalidArgument, "seeds in an empty box"};
  if (o.normal && !o.center.allFinite()) return {ErrorCode::NonFiniteInput, "the impact point is not finite"};
  std::mt19937_64 rng(o.seed);
  const mesh::Vec3 e = box.extent();
  const double sigma = o.sigma_relative * box.diagonal();
  const std::size_t budget = o.count * std::max<std::size_t>(1, o.attempts_per_seed);
  std::size_t found = 0;
  // Counts a drawn point and keeps it where it lies in the box and inside the solid.
  auto keep = [&](const mesh::Vec3& p) {
    ++r.drawn;
    if ((p.array() < box.min.array()).any() || (p.array() > box.max.array()).any() || !solid.inside(p)) {
      ++r.rejected;
      return false;
    }
    out.push_back(p);
    ++found;
    return true;
  };
  while (found < o.count && r.drawn < budget) {
    mesh::Vec3 p;
    if (o.normal) {
      const double x = gaussian(rng), y = gaussian(rng), z = gaussian(rng);
      p = o.center + sigma * mesh::Vec3(x, y, z);
    } else {
      const double x = unit(rng), y = unit(rng), z = unit(rng);
      p = box.min + mesh::Vec3(x * e.x(), y * e.y(), z * e.z());
    }
    keep(p);
  }
  // A solid that fills a tiny share of its box (a bush's leaves, a net) can exhaust the draws with
  // few or no seeds: the rest are drawn among the band's inside voxels instead, each jittered within
  // its voxel and kept where the level set says inside, from the same random stream.
  if (found < o.count) {
    const std::vector<mesh::Vec3> voxels = solid.insideVoxelCentres();
    const double h = solid.voxelSize();
    for (std::size_t tries = 0; found < o.count && !voxels.empty() && tries < budget; ++tries) {
      const mesh::Vec3& c = voxels[std::min(voxels.size() - 1, std::size_t(unit(rng) * double(voxels.size())))];
      const double x = unit(rng), y = unit(rng), z = unit(rng);
      if (keep(c + h * mesh::Vec3(x - 0.5, y - 0.5, z - 0.5))) ++r.from_voxels;
    }
  }
  r.exhausted = found < o.count;
  if (report) *report = r;
  if (out.empty())
    return {ErrorCode::Degenerate, "no seed landed inside the solid after " + std::to_string(r.drawn) + " draws"};
  return out;
}

Result<ShatterResult> shatter(const mesh::TriangleMesh& m, const LevelSet& solid, std::span<const mesh::Vec3> seeds,
                              const ShatterOptions& o) {
  if (o.threads < 0) return {ErrorCode::InvalidArgument, "shatter with a negative thread count"};
  if (o.threads > 0) { // the same shatter, in an arena of that many workers
    ShatterOptions here = o;
    here.threads = 0;
    tbb::task_arena arena(o.threads);
    return arena.execute([&] { return shatter(m, solid, seeds, here); });
  }
  if (m.triangles.empty()) return {ErrorCode::EmptyMesh, "shatter of a mesh without triangles"};
  if (seeds.empty()) return {ErrorCode::InvalidArgument, "shatter with no seeds"};
  if (o.bsp && &o.bsp->mesh() != &m) return {ErrorCode::InvalidArgument, "shatter with a BSP built on another mesh"};
  ShatterResult result;
  ShatterReport& rep = result.report;
  mesh::Aabb object = mesh::referencedBounds(m);
  if (!o.cover.empty()) {
    object.extend(o.cover.min);
    object.extend(o.cover.max);
  }
  const double diag = object.diagonal();
  mesh::Aabb box = object;
  box.min -= o.box_margin_relative * diag * mesh::Vec3::Ones();
  box.max += o.box_margin_relative * diag * mesh::Vec3::Ones();

  const Status cancelled{ErrorCode::Cancelled, "shatter cancelled"};
  if (!reportProgress(o.progress, "shatter", 0)) return cancelled;
  auto t = Clock::now();
  auto diagram = mesh::voronoiCells(seeds, box);
  if (!diagram) return diagram.status();
  rep.seconds_voronoi = since(t);
  rep.seeds = diagram->seeds.size();
  rep.duplicate_seeds = diagram->duplicate_seeds;
  rep.cells = diagram->cells.size();
  rep.voronoi_volume_error = diagram->volume_error;
  std::vector<mesh::Vec3> cell_seeds;
  for (const mesh::VoronoiCell& c : diagram->cells) cell_seeds.push_back(diagram->seeds[c.seed]);

  t = Clock::now();
  std::optional<mesh::TriangleBsp> own_bsp;
  if (!o.bsp) own_bsp.emplace(m);
  const mesh::TriangleBsp& bsp = o.bsp ? *o.bsp : *own_bsp;
  rep.seconds_bsp = o.bsp ? 0.0 : since(t);

  const mesh::WindingFunction inside = [&solid](const mesh::Vec3& p) { return solid.winding(p); };
  const mesh::ClipTolerances tol = mesh::ClipTolerances::forBounds(object);
  const double uv_scale = o.uv_scale_relative * diag;
  const std::size_t n = diagram->cells.size();
  std::vector<mesh::Fragment> clipped(n);
  std::vector<mesh::ClipReport> reports(n);
  t = Clock::now();
  ParallelProgress clipping(o.progress, "shatter", kVoronoiShare, kClipShare, n);
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    if (clipping.cancelled()) return;
    clipped[i] = mesh::clipToCell(bsp, diagram->cells[i].polytope, inside, tol, uv_scale, reports[i]);
    clipping.finish();
  });
  if (clipping.cancelled()) return cancelled;
  rep.seconds_clip = since(t);

  // Validation against the level set, and re-extraction where clipping failed.
  t = Clock::now();
  const double h = solid.voxelSize();
  // The validation tolerance of a fragment of surface area `area` (length³).
  auto holdsFill = [&](const mesh::Fragment& f) {
    return std::find(f.mesh.source.begin(), f.mesh.source.end(), mesh::kHoleFillSource) != f.mesh.source.end();
  };
  auto tolerance = [&](double area, bool fill) {
    return (fill ? o.validate_fill_area_factor : o.validate_area_factor) * h * area + h * h * h;
  };
  std::vector<std::vector<ShatterFragment>> slots(n);
  std::vector<char> lost(n, 0);
  std::vector<mesh::SliverReport> slivers(n);
  // Cells whose exact solids stay beside re-extracted ones.
  std::vector<char> mixed(n, 0);
  std::vector<std::size_t> filled(n, 0), own_grids(n, 0);
  // The fragment's solids, slivers out; what the sliver passes found and did is added to sr.
  auto partsOf = [&](const ShatterFragment& whole, mesh::SliverReport& sr,
                     std::vector<mesh::SliverReport>* per_part = nullptr) {
    // One solid per fragment: a cell that cut two separate bits of the object (both tips of an ear)
    // gives one fragment per bit, each with its own mass properties; a cavity stays with its solid,
    // and solids that touch along an edge come apart there.
    std::vector<mesh::Fragment> solids = mesh::splitSolids(whole.fragment);
    std::vector<ShatterFragment> parts;
    const bool exact = whole.method == FragmentMethod::Bsp && o.exact_volume;
    for (std::size_t k = 0; k < solids.size(); ++k) {
      ShatterFragment part;
      part.cell = whole.cell;
      part.method = whole.method;
      part.why = whole.why;
      part.grown = whole.grown;
      part.level_set_volume = whole.level_set_volume;
      part.mesher_triangles = k == 0 ? whole.mesher_triangles : 0;
      part.fragment = std::move(solids[k]);
      part.volume = solids.size() == 1 ? whole.volume : mesh::signedVolume(part.fragment.mesh);
      part.part = std::uint32_t(k);
      part.parts = std::uint32_t(solids.size());
      // Slivers out, on both paths: caps flipped and needles collapsed wherever that moves the volume
      // by no more than kSliverVolumeFraction of it (kLooseSliverVolumeFraction where it is held to
      // the level set only).
      const mesh::Tolerances ft = mesh::Tolerances::forBounds(mesh::referencedBounds(part.fragment.mesh));
      const double fraction = exact ? kSliverVolumeFraction : kLooseSliverVolumeFraction;
      const mesh::SliverReport sl = mesh::removeSlivers(part.fragment, ft.degenerate_height,
                                                        std::max(ft.zero_volume, fraction * std::abs(part.volume)));
      addSlivers(sr, sl);
      if (per_part) per_part->push_back(sl);
      if (sl.flipped || sl.collapsed) part.volume = mesh::signedVolume(part.fragment.mesh);
      const mesh::EdgeTopology topo = mesh::edgeTopology(part.fragment.mesh);
      part.closed = topo.closed;
      part.nonmanifold_edges = topo.nonmanifold_edges;
      auto mp = mesh::massProperties(part.fragment.mesh, o.density);
      if (mp) part.mass = mp.value();
      parts.push_back(std::move(part));
    }
    return parts;
  };
  // Cell i re-extracted from the level set into f (which holds its cell and reference volume), marked
  // with the reason; false when the level set holds nothing there.
  // From `grid` (the object's level set, or one solid's own), held to `reference` (its volume in the cell).
  auto extractFrom = [&](const LevelSet& grid, std::size_t i, const std::string& why, double reference,
                         ShatterFragment& f) {
    const mesh::CellPolytope& cell = diagram->cells[i].polytope;
    const double h = grid.voxelSize();
    auto extracted = grid.extract(cell.cell, cell.bounds);
    if (!extracted) return false;
    // The extracted surface loses volume where the solid is thinner than a few voxels (and gains it
    // in sharp hollows). Grow or shrink it, within kMaxGrowVoxels voxels, until it holds the level
    // set's own volume in the cell: secant steps on the offset, starting from volume error / area.
    double v = mesh::signedVolume(extracted.value()), grow = 0;
    const double area = mesh::surfaceArea(extracted.value());
    double prev_grow = 0, prev_v = v;
    for (int step = 0; step < kMatchSteps && std::abs(v - reference) > kMatchTolerance * reference && area > 0;
         ++step) {
      const double slope = grow == prev_grow ? area : (v - prev_v) / (grow - prev_grow);
      if (!(slope > 0)) break;
      const double next = std::clamp(grow + (reference - v) / slope, -kMaxGrowVoxels * h, kMaxGrowVoxels * h);
      if (next == grow) break;
      auto again = grid.extract(cell.cell, cell.bounds, 0.0, next);
      if (!again) break;
      const double v_next = mesh::signedVolume(again.value());
      // Keep the better surface; either way the two last offsets make the next secant (a step that
      // overshot, or met the mesher's noise, is followed by one between the two).
      if (std::abs(v_next - reference) < std::abs(v - reference)) {
        prev_grow = grow, prev_v = v;
        extracted = std::move(again);
        grow = next, v = v_next;
      } else {
        prev_grow = next, prev_v = v_next;
      }
    }
    f.mesher_triangles = extracted->triangleCount();
    if (o.simplify_extracted && f.mesher_triangles > kSimplifyAbove) {
      // Solid by solid, each a closed 2-manifold once split (the mesher's surface may pinch where
      // solids touch), joined again for the tags and the split that follow; a solid whose simplified
      // surface intersects itself tries once more at half the distance, else stays as it is.
      mesh::Fragment whole;
      whole.mesh = std::move(extracted).value();
      whole.cap.assign(whole.mesh.triangleCount(), 0);
      whole.uv.assign(whole.mesh.triangleCount(), {});
      mesh::TriangleMesh joined;
      joined.vertices.reserve(whole.mesh.vertexCount());
      for (mesh::Fragment& solid : mesh::splitSolids(whole)) {
        mesh::TriangleMesh surface = std::move(solid.mesh);
        const double bound = kSimplifyVolumeFraction * std::abs(mesh::signedVolume(surface));
        for (const double error : {kSimplifyVoxels * h, 0.5 * kSimplifyVoxels * h}) {
          if (surface.triangleCount() <= kSimplifySolidsAbove || !(bound > 0)) break;
          mesh::SimplifyReport simplified;
          auto fewer = mesh::simplifyClosed(surface, error, bound, &simplified);
          if (fewer && simplified.simplified) {
            surface = std::move(fewer).value();
            break;
          }
          if (!simplified.self_intersecting) break;
        }
        const auto base = std::uint32_t(joined.vertices.size());
        joined.vertices.insert(joined.vertices.end(), surface.vertices.begin(), surface.vertices.end());
        for (const mesh::Triangle& t : surface.triangles)
          joined.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
      }
      joined.source.assign(joined.triangles.size(), mesh::kUnknownSource);
      extracted = std::move(joined);
      v = mesh::signedVolume(extracted.value());
    }
    f.fragment = tagExtracted(std::move(extracted).value(), cell, h, uv_scale);
    f.grown = grow;
    f.method = FragmentMethod::LevelSet;
    f.why = why;
    f.volume = v; // the kept surface's (tagging moves nothing)
    return true;
  };
  auto extractCell = [&](std::size_t i, const std::string& why, ShatterFragment& f) {
    return extractFrom(solid, i, why, f.level_set_volume, f);
  };
  // Cell i's clip `clip` (its solids, with their sliver reports), some of which failed: the others
  // exact, each failing one closed by fans or else re-extracted from its own grid within the cell
  // (ownGridPlan), all of them together holding the cell's `reference` within `allowed`; nothing where
  // any step fails. The cheap steps and checks come first: the fans, then the estimate of the whole from
  // the failing solids' divergence volumes and the grids' voxel budget, then the grids.
  struct Mixed {
    std::vector<ShatterFragment> parts;
    std::size_t filled = 0, own_grids = 0;
  };
  auto passes = [&](const ShatterFragment& p, const mesh::SliverReport& s) {
    return p.closed && p.nonmanifold_edges == 0 && p.volume > 0 && std::isfinite(p.volume) &&
           (s.left == 0 || o.exact_volume);
  };
  auto mixCell = [&](std::size_t i, const std::string& why, double reference, double allowed,
                     std::vector<ShatterFragment>& clip, const std::vector<mesh::SliverReport>& clip_slivers,
                     mesh::SliverReport& sr) -> std::optional<Mixed> {
    const mesh::CellPolytope& cell = diagram->cells[i].polytope;
    if (clip_slivers.size() != clip.size()) return std::nullopt;
    std::vector<std::size_t> failing, passing;
    for (std::size_t k = 0; k < clip.size(); ++k) (passes(clip[k], clip_slivers[k]) ? passing : failing).push_back(k);
    if (passing.empty() || failing.size() > kMaxOwnGrids) return std::nullopt;
    Mixed m;
    mesh::SliverReport rep;
    double total = 0;
    for (std::size_t k : passing) {
      addSlivers(rep, clip_slivers[k]);
      total += clip[k].volume;
      m.parts.push_back(std::move(clip[k]));
    }
    // Fans across the open edges of each failing solid.
    std::vector<std::size_t> left;
    for (std::size_t k : failing) {
      const mesh::Fragment& c = clip[k].fragment;
      const std::size_t nt = c.mesh.triangleCount();
      mesh::TriangleMesh filled = mesh::fillHoles(c.mesh);
      bool closed = false;
      if (filled.triangleCount() > nt &&
          std::equal(c.mesh.triangles.begin(), c.mesh.triangles.end(), filled.triangles.begin())) {
        ShatterFragment w;
        w.cell = std::uint32_t(i);
        w.level_set_volume = reference;
        w.fragment.cap = c.cap;
        w.fragment.uv = c.uv;
        w.fragment.cap.resize(filled.triangleCount(), 0);
        w.fragment.uv.resize(filled.triangleCount(), {});
        w.fragment.mesh = std::move(filled);
        w.volume = mesh::signedVolume(w.fragment.mesh);
        mesh::SliverReport wr;
        std::vector<mesh::SliverReport> per;
        std::vector<ShatterFragment> q = partsOf(w, wr, &per);
        closed = !q.empty();
        for (std::size_t j = 0; j < q.size(); ++j) closed = closed && passes(q[j], per[j]);
        if (closed) {
          addSlivers(rep, wr);
          for (ShatterFragment& x : q) {
            total += x.volume;
            m.parts.push_back(std::move(x));
            ++m.filled;
          }
        }
      }
      if (!closed) left.push_back(k);
    }
    // What is left is re-extracted on grids of its own, where the whole would then plausibly hold the
    // cell's volume (the left solids' divergence volumes stand for theirs) and the grids are small.
    double estimate = total, voxels = 0;
    std::vector<GridPlan> plans;
    for (std::size_t k : left) {
      estimate += clip[k].volume;
      plans.push_back(ownGridPlan(clip[k].fragment.mesh, h, LevelSetOptions{}.half_width));
      voxels += plans.back().voxels;
      if (!(plans.back().voxel > 0)) return std::nullopt;
    }
    if (!(std::abs(estimate - reference) <= allowed) || voxels > kMaxCellOwnVoxels) return std::nullopt;
    for (std::size_t j = 0; j < left.size(); ++j) {
      LevelSetOptions lo;
      lo.voxel_size = plans[j].voxel;
      auto grid = LevelSet::fromMesh(clip[left[j]].fragment.mesh, lo);
      if (!grid) return std::nullopt;
      const double target = grid->volumeInside(cell.cell, cell.bounds);
      ShatterFragment g;
      g.cell = std::uint32_t(i);
      g.level_set_volume = reference;
      if (!(target > 0) || !extractFrom(grid.value(), i,
                                        why + "; this solid re-extracted on a grid of its own, voxel " +
                                            std::to_string(grid->voxelSize()),
                                        target, g))
        return std::nullopt;
      ++m.own_grids;
      for (ShatterFragment& q : partsOf(g, rep)) {
        total += q.volume;
        m.parts.push_back(std::move(q));
      }
    }
    if (!(std::abs(total - reference) <= allowed)) return std::nullopt;
    for (std::size_t k = 0; k < m.parts.size(); ++k) {
      m.parts[k].part = std::uint32_t(k);
      m.parts[k].parts = std::uint32_t(m.parts.size());
    }
    sr = rep;
    return m;
  };
  ParallelProgress validating(o.progress, "shatter", kClipShare, kValidateShare, n);
  struct Finished { // counts the cell however its body returns
    ParallelProgress& p;
    ~Finished() { p.finish(); }
  };
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    if (validating.cancelled()) return;
    const Finished finished{validating};
    const mesh::CellPolytope& cell = diagram->cells[i].polytope;
    if (cell.faces.empty()) return;
    const mesh::ClipReport& cr = reports[i];
    const double reference = solid.volumeInside(cell.cell, cell.bounds);
    ShatterFragment f;
    f.cell = std::uint32_t(i);
    f.level_set_volume = reference;
    std::string why;
    if (clipped[i].mesh.triangles.empty()) {
      // Nothing of the surface in the cell, and no cap: the level set decides whether that is right.
      if (reference <= h * h * h) return;
      why = "clipping found none of the surface, the level set holds " + std::to_string(reference);
    } else if (!cr.closed && !(cr.balanced && separatesIntoManifolds(clipped[i]))) {
      why = "not closed: " + std::to_string(cr.open_edges) + " open and " + std::to_string(cr.nonmanifold_edges) +
            " non-manifold edges";
    } else if (!(cr.volume > 0)) {
      why = "non-positive volume " + std::to_string(cr.volume);
    } else {
      const double err = std::abs(cr.volume - reference), allowed = tolerance(cr.area, holdsFill(clipped[i]));
      if (err > allowed)
        why = "volume " + std::to_string(cr.volume) + " differs from the level set's " + std::to_string(reference) +
              " by more than " + std::to_string(allowed);
    }
    // The clip's solids where some of them failed: those that passed may stay exact beside the
    // level set's surface for the rest (mixCell).
    std::vector<ShatterFragment> clip_parts;
    std::vector<mesh::SliverReport> clip_slivers;
    const bool clip_fill = holdsFill(clipped[i]);
    if (why.empty()) {
      f.fragment = std::move(clipped[i]);
      f.method = FragmentMethod::Bsp;
      f.closed = true;
      f.volume = cr.volume;
      mesh::SliverReport sr;
      std::vector<ShatterFragment> parts = partsOf(f, sr, &clip_slivers);
      if (sr.left == 0 || o.exact_volume) {
        slivers[i] = sr;
        slots[i] = std::move(parts);
        return;
      }
      // A sliver no allowed change removes is a degenerate triangle, which no fragment may keep; where
      // the fragment is held to the level set anyway (not exact_volume), re-extraction costs nothing the
      // user was promised. A fragment of a closed input keeps its exact volume instead.
      why = std::to_string(sr.left) + " sliver triangles left after the clip";
      clip_parts = std::move(parts);
      f = ShatterFragment{};
      f.cell = std::uint32_t(i);
      f.level_set_volume = reference;
    } else if (o.mix_exact_parts && !clipped[i].mesh.triangles.empty()) {
      ShatterFragment whole;
      whole.cell = std::uint32_t(i);
      whole.level_set_volume = reference;
      whole.fragment = std::move(clipped[i]);
      whole.volume = cr.volume;
      mesh::SliverReport sr;
      clip_parts = partsOf(whole, sr, &clip_slivers);
    }
    if (o.mix_exact_parts && !clip_parts.empty()) {
      if (auto m = mixCell(i, why, reference, tolerance(cr.area, clip_fill), clip_parts, clip_slivers, slivers[i])) {
        slots[i] = std::move(m->parts);
        // Mixed where some solid is re-extracted; where fans closed every failing one, the cell is exact.
        mixed[i] = m->own_grids > 0;
        filled[i] = m->filled;
        own_grids[i] = m->own_grids;
        return;
      }
    }
    if (!extractCell(i, why, f)) {
      lost[i] = 1;
      return;
    }
    slots[i] = partsOf(f, slivers[i]);
  });
  if (validating.cancelled()) return cancelled;
  // Each exact fragment of a surface held to the level set passed within its own tolerance, but a
  // surface off the level set's solid the same way in many cells (a resolved soup whose fans missed a
  // part) adds those errors up. The cells that add most are re-extracted, largest first, until the
  // exact fragments together hold their cells' level-set volume to max_exact_drift of the whole.
  if (o.max_exact_drift >= 0 && !o.exact_volume) {
    std::vector<double> excess(n, 0.0);
    double drift = 0, whole = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (slots[i].empty()) continue;
      whole += slots[i].front().level_set_volume;
      if (slots[i].front().method != FragmentMethod::Bsp) continue;
      for (const ShatterFragment& g : slots[i]) excess[i] += g.volume;
      excess[i] -= slots[i].front().level_set_volume;
      drift += excess[i];
    }
    std::vector<std::size_t> order;
    for (std::size_t i = 0; i < n; ++i)
      if (excess[i] * drift > 0) order.push_back(i);
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return std::abs(excess[a]) != std::abs(excess[b]) ? std::abs(excess[a]) > std::abs(excess[b]) : a < b;
    });
    const double total = drift;
    for (std::size_t i : order) {
      if (!(std::abs(drift) > o.max_exact_drift * whole)) break;
      ShatterFragment f;
      f.cell = std::uint32_t(i);
      f.level_set_volume = slots[i].front().level_set_volume;
      const std::string why = "the exact fragments together are " + std::to_string(total) +
                              " off their cells' level-set volume, this cell " + std::to_string(excess[i]);
      if (!extractCell(i, why, f)) continue; // nothing to extract: the exact fragment stays
      slivers[i] = {};
      slots[i] = partsOf(f, slivers[i]);
      mixed[i] = 0, filled[i] = 0, own_grids[i] = 0;
      drift -= excess[i];
      ++rep.drift_extractions;
    }
  }
  rep.seconds_validate = since(t);
  for (std::size_t i = 0; i < n; ++i) {
    rep.clipped_triangles += reports[i].clipped_triangles;
    rep.cap_triangles += reports[i].cap_triangles;
    if (lost[i]) ++rep.lost_cells;
    rep.slivers_found += slivers[i].found;
    rep.slivers_left += slivers[i].left;
    rep.sliver_flips += slivers[i].flipped;
    rep.sliver_collapses += slivers[i].collapsed;
    if (slots[i].empty()) {
      if (!lost[i]) ++rep.empty_cells;
      continue;
    }
    ++rep.cells_with_material;
    if (slots[i].size() > 1) {
      ++rep.cells_split;
      rep.split_solids += slots[i].size();
    }
    double cell_volume = 0;
    for (const ShatterFragment& f : slots[i]) cell_volume += f.volume;
    rep.volume_sum += cell_volume;
    ShatterFragment& f = slots[i].front();
    rep.mixed_filled += filled[i];
    rep.mixed_own_grids += own_grids[i];
    if (f.method == FragmentMethod::LevelSet || mixed[i]) {
      ++rep.fallbacks;
      if (mixed[i]) ++rep.mixed_cells;
    } else {
      bool fill = false;
      for (const ShatterFragment& g : slots[i]) fill = fill || holdsFill(g.fragment);
      rep.worst_validation =
          std::max(rep.worst_validation, std::abs(cell_volume - f.level_set_volume) / tolerance(reports[i].area, fill));
      if (f.level_set_volume > 0)
        rep.worst_relative_validation =
            std::max(rep.worst_relative_validation, std::abs(cell_volume - f.level_set_volume) / f.level_set_volume);
    }
    for (ShatterFragment& g : slots[i]) {
      if (g.method == FragmentMethod::LevelSet) {
        rep.mesher_triangles += g.mesher_triangles;
        rep.extracted_triangles += g.fragment.mesh.triangleCount();
      }
      result.fragments.push_back(std::move(g));
    }
  }
  rep.level_set_volume = solid.volume();
  result.cell_seeds = std::move(cell_seeds);
  if (!reportProgress(o.progress, "shatter", 1)) return cancelled;
  return result;
}

} // namespace cleave::volume

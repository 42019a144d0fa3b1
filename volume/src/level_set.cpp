#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/volume/level_set.hpp>

#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>
#include <numbers>
#include <optional>
#include <span>

namespace cleave::volume {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Shares of the level set's progress: the band and the winding tree, then the signing of the leaves.
constexpr double kBandShare = 0.2, kSignShare = 0.95;
Status cancelled() { return {ErrorCode::Cancelled, "level set cancelled"}; }

// A band voxel farther than this many voxel sizes from the surface has no surface between it and its
// face neighbours (their centres are one voxel away); 5% above 1 absorbs the float rounding of the
// distances the band holds (floats).
constexpr double kFarVoxelFactor = 1.05;

// Steps between voxel centres are searched for triangle crossings within this many voxels of the
// triangle's box and plane (index space: it only has to exceed the rounding of dividing by the voxel).
constexpr double kStepSlack = 1e-4;
// A triangle whose normal is this close to perpendicular to an axis (as a fraction of its length) is
// tested against every step of its box along that axis rather than the one its plane crosses.
constexpr double kAxisParallel = 1e-9;
// The error of a winding number evaluated at full accuracy (WindingNumberOptions::beta), as a sign
// carried from it counts it: 10× the worst measured on bunny00 (0.005). A coarse value's error is
// LevelSetOptions::sign_margin, which bounds it by contract.
constexpr double kFineWindingError = 0.05;

// The winding-number tree is built over pieces of the triangles no longer than this many voxels
// (WindingNumberOptions::max_edge): a voxel's evaluation near a long triangle then expands its far
// parts instead of summing, exactly, every long triangle whose node's sphere reaches the voxel.
constexpr double kWindingPieceVoxels = 4;

// Memory of the band build per band voxel, as measured on OpenVDB's (distance and closest-triangle
// grids, leaf slack: 43 bytes on bunny00 at 256 and 512 voxels per diagonal), rounded up. unsignedBand
// keeps no closest-triangle grid but 16 bytes per (leaf, triangle) pair: less at the fine resolutions
// where the budget matters; at coarse ones (bunny00 at 128: 2.4 MB) the pairs can outweigh the band.
constexpr double kBytesPerBandVoxel = 48;

// OpenVDB refuses a transform whose voxel volume is under 3e-15 (a voxel edge under 1.44e-5 units: a
// 2 mm object at 256 voxels in metres). A level set whose voxel is smaller than this is built on its
// mesh scaled by a power of two (exact), so that the grid's voxel is at least this.
constexpr double kMinGridVoxel = 1e-3;
// Voxel indices are 32-bit: a mesh farther than this many voxels from the origin is built moved to it.
constexpr double kFarFromOriginVoxels = double(1 << 28);
// volumeInside counts a run of a tile's voxels whole where both its ends lie inside the cell by a
// voxel and this fraction of one more: far above the rounding of a plane's distance in doubles
// (under 1e-6 of a voxel even 2^28 voxels from the origin), so every voxel between them lies inside
// by a voxel as the voxel-by-voxel walk computes it.
constexpr double kCellInteriorMargin = 1e-5;

openvdb::Coord leafOrigin(const openvdb::Coord& c) {
  constexpr int kMask = ~(int(openvdb::FloatTree::LeafNodeType::DIM) - 1);
  return openvdb::Coord(c.x() & kMask, c.y() & kMask, c.z() & kMask);
}

mesh::Vec3 toVec(const openvdb::Vec3d& v) { return {v.x(), v.y(), v.z()}; }

// Squared distance from p to the segment uv (length units squared; uv may be a point).
double squaredDistanceToSegment(const mesh::Vec3& p, const mesh::Vec3& u, const mesh::Vec3& v) {
  const mesh::Vec3 e = v - u;
  const double len2 = e.squaredNorm();
  const double s = len2 > 0 ? std::clamp((p - u).dot(e) / len2, 0.0, 1.0) : 0.0;
  return (p - u - s * e).squaredNorm();
}

// Off the surface the winding number's gradient depends on the boundary chain alone: the gradient of
// a surface's solid angle is the Biot–Savart field of a unit current along its boundary, so
//   |∇w(x)| <= (1/4π) Σ_e s_e ∫_e dl / |x − y|²
// over the chain's edges e (surplus s_e). For a segment of length L whose points all lie at least d
// from x, the integral is at most L/d², and at most π/d whatever L (the line through the segment,
// integrated from the foot of the perpendicular when it falls on the segment, from the nearer end
// when it does not). BoundaryGradient bounds |∇w| (per voxel: dimensionless) over small balls in a
// leaf, so that a value found at one voxel can be carried to its neighbours (with the exact jumps of
// the triangles crossed on the way) while the bound keeps it on the same side of 1/2.
class BoundaryGradient {
public:
  BoundaryGradient(const mesh::TriangleMesh& m, const std::vector<mesh::detail::ChainEdge>& chain,
                   const openvdb::math::Transform& xform) {
    segments_.reserve(chain.size());
    for (const auto& e : chain) {
      const mesh::Vec3 a = toVec(xform.worldToIndex(openvdb::Vec3d(m.vertices[e.from].data())));
      const mesh::Vec3 b = toVec(xform.worldToIndex(openvdb::Vec3d(m.vertices[e.to].data())));
      segments_.push_back({a, b, double(e.surplus), (b - a).norm()});
    }
    // Segments bucketed by the cell of their midpoint; each cell keeps the box of its segments.
    std::vector<std::pair<openvdb::Coord, std::uint32_t>> keyed;
    keyed.reserve(segments_.size());
    for (std::uint32_t i = 0; i < segments_.size(); ++i) {
      const mesh::Vec3 mid = 0.5 * (segments_[i].a + segments_[i].b) / double(kCell);
      keyed.emplace_back(openvdb::Coord::floor(openvdb::Vec3d(mid.x(), mid.y(), mid.z())), i);
    }
    std::sort(keyed.begin(), keyed.end(), [](const auto& x, const auto& y) {
      return x.first != y.first ? x.first < y.first : x.second < y.second;
    });
    for (std::size_t i = 0; i < keyed.size(); ++i) {
      const Segment& s = segments_[keyed[i].second];
      if (i == 0 || keyed[i].first != keyed[i - 1].first) {
        cells_.push_back({mesh::Vec3::Constant(std::numeric_limits<double>::max()),
                          mesh::Vec3::Constant(std::numeric_limits<double>::lowest()), mesh::Vec3::Zero(), 0, 0, i, i});
      }
      Cell& c = cells_.back();
      c.lo = c.lo.cwiseMin(s.a).cwiseMin(s.b);
      c.hi = c.hi.cwiseMax(s.a).cwiseMax(s.b);
      c.chord += s.surplus * (s.b - s.a);
      c.weighted_length += s.surplus * s.length;
      c.weight += s.surplus;
      c.end = i + 1;
    }
    order_.reserve(keyed.size());
    for (const auto& k : keyed) order_.push_back(k.second);
  }

  // The chain's part near the leaf at `origin`, for bound(): `near` gets the segments of the cells
  // within kNearCellVoxels of the leaf's box; the returned sum bounds the rest over the whole box
  // (before the 1/4π).
  double prepareLeaf(const openvdb::Coord& origin, std::vector<std::uint32_t>& near) const {
    constexpr int kDim = openvdb::FloatTree::LeafNodeType::DIM;
    const openvdb::Vec3d lo = openvdb::Vec3d(origin.asVec3d()) - openvdb::Vec3d(0.5);
    const openvdb::Vec3d hi = lo + openvdb::Vec3d(kDim);
    double far = 0;
    near.clear();
    for (const Cell& c : cells_) {
      double d2 = 0;
      for (int k = 0; k < 3; ++k) {
        const double gap = std::max({0.0, c.lo[k] - hi[k], lo[k] - c.hi[k]});
        d2 += gap * gap;
      }
      if (d2 > kNearCellVoxels * kNearCellVoxels) {
        // Each segment on its own: ∫ |dl × r| / |r|³ is at most its length over d² and π/d.
        double bound = std::min(c.weighted_length / d2, std::numbers::pi * c.weight / std::sqrt(d2));
        // The cell as a whole, about the centre m of its box (radius ρ): with r = p − m and x = m + y,
        // r − y differs from r by at most ρ, so K(r − y) = (r − y)/|r − y|³ differs from K(r) by at most
        // 2ρ/(|r| − ρ)³ (‖∇K(z)‖ = 2/|z|³), and Σ ∫ dl × K(r − y) is at most |Σ dl| / |r|² + 2ρ Σ|dl|
        // / (|r| − ρ)³. The chain of a surface is closed loops: where a cell holds whole loops, Σ dl
        // cancels, and the many open leaves of a plant no longer add up edge by edge.
        const mesh::Vec3 m = 0.5 * (c.lo + c.hi);
        const double rho = 0.5 * (c.hi - c.lo).norm();
        double r2 = 0;
        for (int k = 0; k < 3; ++k) {
          const double gap = std::max({0.0, m[k] - hi[k], lo[k] - m[k]});
          r2 += gap * gap;
        }
        if (const double r = std::sqrt(r2); r > rho) {
          const double d = r - rho;
          bound = std::min(bound, c.chord.norm() / r2 + 2 * rho * c.weighted_length / (d * d * d));
        }
        far += bound;
      } else
        for (std::size_t i = c.begin; i < c.end; ++i) near.push_back(order_[i]);
    }
    return far;
  }

  // A bound on |∇w| (per voxel) over the ball of `radius` voxels about the index-space point `p` in
  // the leaf that prepareLeaf gave `far` and `near` for; infinite where an edge comes within
  // kMinEdgeDistanceVoxels of that ball. The sum stops, returning infinity, as soon as it reaches
  // `limit`: its terms are not negative, so the whole sum would reach it too.
  double bound(const mesh::Vec3& p, double radius, double far, const std::vector<std::uint32_t>& near,
               double limit = std::numeric_limits<double>::infinity()) const {
    double sum = far;
    for (std::uint32_t i : near) {
      if (sum / (4 * std::numbers::pi) >= limit) return std::numeric_limits<double>::infinity();
      const Segment& s = segments_[i];
      const double d = std::sqrt(squaredDistanceToSegment(p, s.a, s.b)) - radius;
      if (!(d > kMinEdgeDistanceVoxels)) return std::numeric_limits<double>::infinity();
      sum += s.surplus * std::min(s.length / (d * d), std::numbers::pi / d);
    }
    return sum / (4 * std::numbers::pi);
  }

private:
  struct Segment {
    mesh::Vec3 a, b;
    double surplus, length;
  };
  struct Cell {
    mesh::Vec3 lo, hi;
    mesh::Vec3 chord; // Σ surplus · (b − a): the segments' vector sum, zero for whole loops
    double weighted_length, weight;
    std::size_t begin, end; // into order_
  };
  // Cells of this many voxels bucket the segments; a cell farther than kNearCellVoxels from a leaf is
  // bounded as a whole, a nearer one segment by segment against each voxel's ball.
  static constexpr int kCell = 16;
  static constexpr double kNearCellVoxels = 8;
  // A ball that comes within this of an edge (voxels) gets no bound.
  static constexpr double kMinEdgeDistanceVoxels = 0.25;

  std::vector<Segment> segments_;
  std::vector<Cell> cells_;
  std::vector<std::uint32_t> order_;
};

// Squared distance (length units squared) from p to the triangle abc, by the region of the triangle's
// plane that p projects into (a vertex, an edge or the face). A degenerate triangle falls back to its
// three edges.
double squaredDistanceToTriangle(const mesh::Vec3& p, const mesh::Vec3& a, const mesh::Vec3& b, const mesh::Vec3& c) {
  auto toSegment = [&p](const mesh::Vec3& u, const mesh::Vec3& v) { return squaredDistanceToSegment(p, u, v); };
  const mesh::Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.squaredNorm();
  const mesh::Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.squaredNorm();
  const mesh::Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.squaredNorm();
  // Barycentric-like areas opposite each vertex; a negative one puts p beyond that edge.
  const double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return toSegment(a, b);
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return toSegment(a, c);
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return toSegment(b, c);
  const double sum = va + vb + vc;
  if (!(sum > 0)) return std::min({toSegment(a, b), toSegment(b, c), toSegment(a, c)});
  const double v = vb / sum, w = vc / sum;
  return (ap - v * ab - w * ac).squaredNorm();
}

// The unsigned distance band of a triangle soup: every voxel whose centre (index i at i·voxel) lies
// within half_width voxels of a triangle is active and holds that distance (length units); every other
// voxel is inactive at the background half_width·voxel. Triangles are bucketed by the leaves their
// grown boxes reach (leaves whose centre is too far from a triangle's plane are skipped), then each leaf
// takes the minimum over its triangles on its own, so the result does not depend on the thread count.
// Replaces OpenVDB's meshToUnsignedDistanceField, which spends most of its time on per-triangle
// bookkeeping when triangles are small against voxels (bunny00 at 128 voxels per diagonal).
// Each leaf's triangles are handed back too: every triangle that meets a segment between two voxel
// centres of the leaf is among them (it passes within half a voxel of one of them, inside the leaf).
struct LeafTriangles {
  std::vector<openvdb::Coord> origins; // sorted
  std::vector<std::size_t> starts;     // origins.size() + 1 offsets into triangles
  std::vector<std::uint32_t> triangles;

  std::span<const std::uint32_t> of(const openvdb::Coord& origin) const {
    const auto it = std::lower_bound(origins.begin(), origins.end(), origin);
    if (it == origins.end() || *it != origin) return {};
    const std::size_t g = std::size_t(it - origins.begin());
    return {triangles.data() + starts[g], starts[g + 1] - starts[g]};
  }
};

openvdb::FloatGrid::Ptr unsignedBand(const mesh::TriangleMesh& m, const openvdb::math::Transform::Ptr& xform,
                                     double voxel, double half_width, LeafTriangles& lists,
                                     const openvdb::CoordBBox* domain = nullptr) {
  using Leaf = openvdb::FloatTree::LeafNodeType;
  constexpr int kDim = Leaf::DIM;
  const double reach = half_width * voxel, reach2 = reach * reach;
  const double leaf_radius = 0.5 * std::sqrt(3.0) * kDim * voxel;
  struct Entry {
    openvdb::Coord leaf;
    std::uint32_t triangle;
    bool operator<(const Entry& o) const { return leaf != o.leaf ? leaf < o.leaf : triangle < o.triangle; }
  };
  std::vector<Entry> entries;
  entries.reserve(2 * m.triangleCount());
  auto indexBox = [&](std::uint32_t t) {
    const mesh::Triangle& tri = m.triangles[t];
    mesh::Vec3 lo = m.vertices[tri[0]], hi = lo;
    for (int k = 1; k < 3; ++k) lo = lo.cwiseMin(m.vertices[tri[k]]), hi = hi.cwiseMax(m.vertices[tri[k]]);
    const mesh::Vec3 a = (lo / voxel).array() - half_width, b = (hi / voxel).array() + half_width;
    return openvdb::CoordBBox(openvdb::Coord(int(std::ceil(a.x())), int(std::ceil(a.y())), int(std::ceil(a.z()))),
                              openvdb::Coord(int(std::floor(b.x())), int(std::floor(b.y())), int(std::floor(b.z()))));
  };
  for (std::uint32_t t = 0; t < m.triangleCount(); ++t) {
    openvdb::CoordBBox box = indexBox(t);
    if (domain) box.intersect(*domain); // only the voxels asked for
    if (box.empty()) continue;
    const mesh::Triangle& tri = m.triangles[t];
    const mesh::Vec3& a = m.vertices[tri[0]];
    mesh::Vec3 n = (m.vertices[tri[1]] - a).cross(m.vertices[tri[2]] - a);
    const double len = n.norm();
    n = len > 0 ? mesh::Vec3(n / len) : mesh::Vec3::Zero();
    const openvdb::Coord lo = leafOrigin(box.min()), hi = leafOrigin(box.max());
    for (int x = lo.x(); x <= hi.x(); x += kDim)
      for (int y = lo.y(); y <= hi.y(); y += kDim)
        for (int z = lo.z(); z <= hi.z(); z += kDim) {
          const mesh::Vec3 centre =
              voxel * mesh::Vec3(x + 0.5 * (kDim - 1), y + 0.5 * (kDim - 1), z + 0.5 * (kDim - 1));
          if (std::abs(n.dot(centre - a)) > reach + leaf_radius) continue;
          entries.push_back({openvdb::Coord(x, y, z), t});
        }
  }
  std::sort(entries.begin(), entries.end());
  std::vector<std::size_t> starts;
  for (std::size_t i = 0; i < entries.size(); ++i)
    if (i == 0 || entries[i].leaf != entries[i - 1].leaf) starts.push_back(i);
  starts.push_back(entries.size());
  const std::size_t leaves = starts.size() - 1;
  std::vector<std::unique_ptr<Leaf>> made(leaves);
  const float background = float(reach);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves), [&](const tbb::blocked_range<std::size_t>& range) {
    std::array<double, Leaf::SIZE> d2;
    for (std::size_t g = range.begin(); g != range.end(); ++g) {
      const openvdb::Coord origin = entries[starts[g]].leaf;
      const openvdb::CoordBBox leaf_box(origin, origin.offsetBy(kDim - 1));
      d2.fill(reach2);
      bool any = false;
      for (std::size_t e = starts[g]; e < starts[g + 1]; ++e) {
        const std::uint32_t t = entries[e].triangle;
        openvdb::CoordBBox box = indexBox(t);
        box.intersect(leaf_box);
        if (box.empty()) continue;
        const mesh::Triangle& tri = m.triangles[t];
        const mesh::Vec3 &a = m.vertices[tri[0]], &b = m.vertices[tri[1]], &c = m.vertices[tri[2]];
        mesh::Vec3 n = (b - a).cross(c - a);
        const double len = n.norm();
        n = len > 0 ? mesh::Vec3(n / len) : mesh::Vec3::Zero();
        for (int x = box.min().x(); x <= box.max().x(); ++x)
          for (int y = box.min().y(); y <= box.max().y(); ++y)
            for (int z = box.min().z(); z <= box.max().z(); ++z) {
              const mesh::Vec3 p = voxel * mesh::Vec3(x, y, z);
              const double h = n.dot(p - a);
              const int offset = ((x - origin.x()) * kDim + (y - origin.y())) * kDim + (z - origin.z());
              if (h * h >= d2[offset]) continue;
              const double q = squaredDistanceToTriangle(p, a, b, c);
              if (q < d2[offset]) d2[offset] = q, any = true;
            }
      }
      if (!any) continue;
      auto leaf = std::make_unique<Leaf>(origin, background, false);
      for (int k = 0; k < int(Leaf::SIZE); ++k)
        if (d2[k] < reach2) leaf->setValueOn(k, float(std::sqrt(d2[k])));
      made[g] = std::move(leaf);
    }
  });
  openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(background);
  grid->setTransform(xform);
  lists = {};
  lists.starts.push_back(0);
  for (std::size_t g = 0; g < leaves; ++g) {
    if (!made[g]) continue;
    lists.origins.push_back(entries[starts[g]].leaf);
    for (std::size_t e = starts[g]; e < starts[g + 1]; ++e) lists.triangles.push_back(entries[e].triangle);
    lists.starts.push_back(lists.triangles.size());
    grid->tree().addLeaf(made[g].release());
  }
  return grid;
}

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// Smoothed Heaviside of -f over one voxel on each side: the fraction of a voxel with signed value f
// (length units) that lies inside. 1 for f <= -eps, 0 for f >= eps.
double insideFraction(double f, double eps) {
  if (f <= -eps) return 1.0;
  if (f >= eps) return 0.0;
  const double x = -f / eps;
  return 0.5 * (1.0 + x + std::sin(std::numbers::pi * x) / std::numbers::pi);
}

// Whether a face neighbour of voxel ijk (value phi) lies on the other side of the solid's surface.
template <typename Accessor> bool acrossInterface(Accessor& acc, const openvdb::Coord& ijk, double phi) {
  const bool inside = phi < 0;
  for (int k = 0; k < 3; ++k)
    for (const int step : {-1, 1}) {
      openvdb::Coord n = ijk;
      n[k] += step;
      if ((acc.getValue(n) < 0) != inside) return true;
    }
  return false;
}

// The tree's depth of its leaves (root 0, then the two internal levels), and log2 of the side of
// the region a value held at `depth` stands for: a leaf's voxel, a tile of an internal node, a tile
// of the root, or (depth -1) the background across a missing child of the root.
constexpr int kLeafDepth = 3;
constexpr int tileLog2Dim(int depth) {
  using Leaf = openvdb::FloatTree::LeafNodeType;
  using Lower = openvdb::FloatTree::RootNodeType::ChildNodeType::ChildNodeType;
  using Upper = openvdb::FloatTree::RootNodeType::ChildNodeType;
  return depth >= kLeafDepth ? 0 : depth == 2 ? Leaf::TOTAL : depth == 1 ? Lower::TOTAL : Upper::TOTAL;
}
static_assert(openvdb::FloatTree::DEPTH == kLeafDepth + 1);

} // namespace

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;
  std::optional<WindingNumber> winding;
  LevelSetReport report;
  double background = 0;
  // The grid's frame: grid = (world − origin) · scale, scale a power of two. Identity (origin 0,
  // scale 1) unless the mesh is too small for OpenVDB's transforms or too far from the origin.
  mesh::Vec3 origin = mesh::Vec3::Zero();
  double scale = 1;
  double voxel = 0; // in the grid's frame

  bool identity() const { return scale == 1 && origin.isZero(); }
  mesh::Vec3 toGrid(const mesh::Vec3& p) const { return identity() ? p : mesh::Vec3((p - origin) * scale); }
  mesh::Vec3 toWorld(const mesh::Vec3& q) const { return identity() ? q : mesh::Vec3(q / scale + origin); }
  mesh::ConvexCell toGrid(const mesh::ConvexCell& c) const {
    if (identity()) return c;
    mesh::ConvexCell out = c;
    for (mesh::Plane& pl : out.planes) pl.offset = scale * (pl.offset - pl.normal.dot(origin));
    return out;
  }
  mesh::Aabb toGrid(const mesh::Aabb& b) const {
    if (identity() || b.empty()) return b;
    mesh::Aabb out;
    out.extend(toGrid(b.min));
    out.extend(toGrid(b.max));
    return out;
  }

  // Index-space box holding every voxel whose value is not the exterior background, grown by one.
  openvdb::CoordBBox region() const {
    openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
    box.expand(1);
    return box;
  }

  // region() cut to the voxels of `bounds` grown by two (all of region() for an empty box).
  openvdb::CoordBBox regionWithin(const mesh::Aabb& bounds) const {
    openvdb::CoordBBox box = region();
    if (bounds.empty()) return box;
    const auto& x = grid->transform();
    openvdb::CoordBBox b(x.worldToIndexCellCentered(openvdb::Vec3d(bounds.min.data())),
                         x.worldToIndexCellCentered(openvdb::Vec3d(bounds.max.data())));
    b.expand(2);
    box.intersect(b);
    return box;
  }
};

LevelSet::LevelSet(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LevelSet::LevelSet(LevelSet&&) noexcept = default;
LevelSet& LevelSet::operator=(LevelSet&&) noexcept = default;
LevelSet::~LevelSet() = default;

Result<LevelSet> LevelSet::fromMesh(const mesh::TriangleMesh& input, const LevelSetOptions& options) {
  if (options.threads < 0) return {ErrorCode::InvalidArgument, "level set with a negative thread count"};
  if (options.threads > 0) { // the same build, in an arena of that many workers
    LevelSetOptions here = options;
    here.threads = 0;
    tbb::task_arena arena(options.threads);
    return arena.execute([&] { return fromMesh(input, here); });
  }
  if (input.triangles.empty()) return {ErrorCode::EmptyMesh, "level set of a mesh without triangles"};
  if (!mesh::isStructurallyValid(input)) {
    for (const mesh::Vec3& p : input.vertices)
      if (!p.allFinite()) return {ErrorCode::NonFiniteInput, "level set of a mesh with NaN or infinite coordinates"};
    return {ErrorCode::InvalidArgument, "level set of a mesh with out-of-range vertex indices"};
  }
  const mesh::Aabb world_box = mesh::referencedBounds(input);
  const double world_voxel =
      options.voxel_size > 0 ? options.voxel_size : world_box.diagonal() / std::max(1, options.resolution);
  if (!(world_voxel > 0) || !std::isfinite(world_voxel))
    return {ErrorCode::InvalidArgument,
            "level set voxel size must be positive (got " + std::to_string(world_voxel) + ")"};
  if (world_box.extent().maxCoeff() / world_voxel > 1 << 20)
    return {ErrorCode::InvalidArgument, "level set would have more than 2^20 voxels along an axis; use a larger voxel"};
  auto impl = std::make_unique<Impl>();
  // The grid's frame (Impl::toGrid): the mesh scaled up by a power of two where its voxel is below
  // what OpenVDB takes, and moved to the origin where it lies too far for 32-bit voxel indices.
  if (world_voxel < kMinGridVoxel) impl->scale = std::exp2(std::ceil(std::log2(kMinGridVoxel / world_voxel)));
  if (std::max(world_box.min.cwiseAbs().maxCoeff(), world_box.max.cwiseAbs().maxCoeff()) / world_voxel >
      kFarFromOriginVoxels)
    impl->origin = world_box.center();
  std::optional<mesh::TriangleMesh> moved;
  if (!impl->identity()) {
    moved = input;
    for (mesh::Vec3& v : moved->vertices) v = impl->toGrid(v);
  }
  const mesh::TriangleMesh& m = moved ? *moved : input;
  const mesh::Aabb box = moved ? mesh::referencedBounds(m) : world_box;
  const double voxel = world_voxel * impl->scale;
  impl->voxel = voxel;
  const double half_width = std::max(2.0, options.half_width);
  const double area = mesh::surfaceArea(m);
  const double estimate = (area / (voxel * voxel) * 2 * half_width + 1) * kBytesPerBandVoxel;
  if (estimate > options.memory_budget_bytes) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "level set at voxel size %.6g would need about %.3g GiB, over the budget of %.3g GiB; use a larger "
                  "voxel size",
                  world_voxel, estimate / (1ull << 30), options.memory_budget_bytes / (1ull << 30));
    return {ErrorCode::InvalidArgument, text};
  }
  initializeOpenVdb();
  if (!reportProgress(options.progress, "level set", 0)) return cancelled();

  impl->report.voxel_size = world_voxel;
  impl->report.estimated_bytes = estimate;
  const openvdb::math::Transform::Ptr xform = openvdb::math::Transform::createLinearTransform(voxel);
  // The unsigned band (threaded) and the winding-number tree (sequential) are independent:
  // build them side by side.
  openvdb::FloatGrid::Ptr grid;
  LeafTriangles lists;
  std::optional<WindingNumber>& tree = impl->winding;
  tbb::parallel_invoke(
      [&] {
        const auto start = Clock::now();
        grid = unsignedBand(m, xform, voxel, half_width, lists);
        impl->report.seconds_band = since(start);
      },
      [&] {
        const auto start = Clock::now();
        WindingNumberOptions wo = options.winding;
        if (!(wo.max_edge > 0)) wo.max_edge = kWindingPieceVoxels * voxel;
        tree.emplace(m, wo);
        impl->report.seconds_winding_tree = since(start);
      });
  const WindingNumber& winding = *tree;
  if (!reportProgress(options.progress, "level set", kBandShare)) return cancelled();

  // Sign every voxel of every leaf, leaf by leaf. The winding number is evaluated at one voxel and
  // carried to the others along shortest paths of face steps: along a step between two voxel centres it rises by
  // the step's exact signed count of triangle crossings, and changes otherwise by at most the
  // boundary's gradient bound (zero for a closed surface). A value is carried while that keeps it
  // clear of 1/2 by more than its slack (its evaluation's error plus the bounds along the way); where
  // it is not, or where a triangle touches the step other than through its interior, the neighbour is
  // evaluated itself and carries on from there. Near a hole the bound grows without limit, so no sign
  // is carried through it. Each evaluation is a coarse pass (sign_beta), repeated at full accuracy
  // when it lands near 1/2.
  const auto t = Clock::now();
  const auto chain = mesh::detail::boundaryChain(m);
  impl->report.boundary_edges = chain.size();
  const float far = float(kFarVoxelFactor * voxel);
  const double sign_beta = std::max(0.1, std::min(options.sign_beta, options.winding.beta));
  const double margin = std::clamp(options.sign_margin, 0.0, 0.5);
  std::atomic<std::size_t> evaluations{0}, refined{0}, near_boundary{0}, carried_total{0};
  // The gradient bound takes the chain of the surface as it lies in space: vertices at the same point
  // merged, so that the edges of a soup whose triangles each have their own corners cancel.
  std::optional<BoundaryGradient> gradient;
  if (!chain.empty()) {
    mesh::TriangleMesh welded = m;
    const std::vector<std::uint32_t> same = mesh::detail::weldMap(m.vertices, 0.0);
    for (mesh::Triangle& tri : welded.triangles)
      for (std::uint32_t& v : tri) v = same[v];
    if (const auto spatial = mesh::detail::boundaryChain(welded); !spatial.empty())
      gradient.emplace(welded, spatial, *xform);
  }
  std::atomic<bool> deep_inside{false};
  double deep_winding = 0; // the largest w seen more than a voxel inside
  std::mutex deep_mutex;
  openvdb::tree::LeafManager<openvdb::FloatTree> leaves(grid->tree());
  ParallelProgress signing(options.progress, "level set", kBandShare, kSignShare, leaves.leafCount());
  leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
    if (signing.cancelled()) return;
    constexpr int kDim = openvdb::FloatTree::LeafNodeType::DIM;
    constexpr int kSize = kDim * kDim * kDim;
    const openvdb::Coord origin = leaf.origin();
    auto centre = [&](int n) { return toVec(xform->indexToWorld(leaf.offsetToGlobalCoord(n))); };
    // Signed crossings of the step from voxel n up axis k (index k·kSize + n), and the steps a
    // triangle touches otherwise.
    std::array<std::int16_t, 3 * kSize> rise{};
    std::array<bool, 3 * kSize> touched{};
    for (const std::uint32_t t : lists.of(origin)) {
      const mesh::Triangle& tri = m.triangles[t];
      const mesh::Vec3 &A = m.vertices[tri[0]], &B = m.vertices[tri[1]], &C = m.vertices[tri[2]];
      const mesh::Vec3 a = A / voxel, b = B / voxel, c = C / voxel; // index space
      const mesh::Vec3 lo = a.cwiseMin(b).cwiseMin(c), hi = a.cwiseMax(b).cwiseMax(c);
      const mesh::Vec3 normal = (b - a).cross(c - a);
      for (int k = 0; k < 3; ++k) {
        const int i = (k + 1) % 3, j = (k + 2) % 3;
        auto clampRange = [](double from, double to, int first, int last) {
          return std::pair<int, int>(std::max(first, int(std::ceil(from))), std::min(last, int(std::floor(to))));
        };
        // The tree below steps along z everywhere, along y only at the leaf's lowest z and along x only
        // at its lowest y and z.
        const int i_last = k == 2 || (k == 1 && i == 0) ? origin[i] + kDim - 1 : origin[i];
        const int j_last = k == 2 || (k == 1 && j == 0) ? origin[j] + kDim - 1 : origin[j];
        const auto [i0, i1] = clampRange(lo[i] - kStepSlack, hi[i] + kStepSlack, origin[i], i_last);
        const auto [j0, j1] = clampRange(lo[j] - kStepSlack, hi[j] + kStepSlack, origin[j], j_last);
        // Step s spans [s, s + 1] along k.
        const auto [s0, s1] = clampRange(lo[k] - 1 - kStepSlack, hi[k] + kStepSlack, origin[k], origin[k] + kDim - 2);
        if (i0 > i1 || j0 > j1 || s0 > s1) continue;
        const bool across = std::abs(normal[k]) > kAxisParallel * normal.norm();
        for (int ci = i0; ci <= i1; ++ci)
          for (int cj = j0; cj <= j1; ++cj) {
            int from = s0, to = s1;
            if (across) {
              // Where the triangle's plane crosses the line of this column of steps.
              const double x = a[k] - (normal[i] * (ci - a[i]) + normal[j] * (cj - a[j])) / normal[k];
              from = std::max(s0, int(std::floor(x - kStepSlack)));
              to = std::min(s1, int(std::floor(x + kStepSlack)));
            }
            for (int st = from; st <= to; ++st) {
              openvdb::Coord v;
              v[k] = st, v[i] = ci, v[j] = cj;
              openvdb::Coord w = v;
              w[k] += 1;
              const int index = k * kSize + int(openvdb::FloatTree::LeafNodeType::coordToOffset(v));
              switch (mesh::segmentCrossing(toVec(xform->indexToWorld(v)), toVec(xform->indexToWorld(w)), A, B, C)) {
              case mesh::Crossing::kFrontToBack:
                ++rise[index];
                break;
              case mesh::Crossing::kBackToFront:
                --rise[index];
                break;
              case mesh::Crossing::kTouches:
                touched[index] = true;
                break;
              case mesh::Crossing::kMisses:
                break;
              }
            }
          }
      }
    }
    // The gradient bound: its far part for the whole leaf, the near segments voxel by voxel (over the
    // half-voxel ball about each centre, so a step is bounded by the larger of its ends' bounds).
    std::vector<std::uint32_t> near;
    const double far_sum = gradient ? gradient->prepareLeaf(origin, near) : 0.0;
    if (!near.empty()) ++near_boundary;
    std::array<double, kSize> w_at, slack, g, g_cut;
    g.fill(-1);
    // Voxel n's gradient bound where it is below `limit`, infinity where it is not: a sum that stopped
    // at a limit (g_cut) answers every query up to that limit; a larger one sums again.
    auto gradientAt = [&](int n, double limit) {
      if (g[n] < 0 || (std::isinf(g[n]) && limit > g_cut[n])) {
        g[n] =
            gradient ? gradient->bound(toVec(leaf.offsetToGlobalCoord(n).asVec3d()), 0.5, far_sum, near, limit) : 0.0;
        g_cut[n] = limit;
      }
      return g[n];
    };
    auto isFar = [&](int n) { return !leaf.isValueOn(n) || leaf.getValue(n) > far; };
    std::array<std::int8_t, kSize> inside;
    inside.fill(-1);
    constexpr int kStride[3] = {kDim * kDim, kDim, 1};
    std::size_t local = 0, local_refined = 0, local_carried = 0;
    double local_deep_w = 0;
    auto settle = [&](int n, double w, double err) {
      w_at[n] = w;
      slack[n] = err;
      inside[n] = w > 0.5 ? 1 : 0;
      if (isFar(n)) local_deep_w = std::max(local_deep_w, w);
    };
    // `near_half`: the voxel it would have been carried from lies within the coarse margin of 1/2,
    // so that this one most likely does too: it goes to full accuracy at once, without the coarse pass
    // it would only repeat (beside an oven's single-sided panels that pass was 26% of the sign's time).
    auto evaluate = [&](int n, bool near_half) {
      const mesh::Vec3 p = centre(n);
      ++local;
      if (near_half) {
        ++local_refined;
        settle(n, winding(p), kFineWindingError);
        return;
      }
      double w = winding.at(p, sign_beta), err = margin;
      if (std::abs(w - 0.5) < margin) w = winding(p), err = kFineWindingError, ++local_refined;
      settle(n, w, err);
    };
    // Voxels in offset order (z fastest), each carried from the one before it along z, or along y at
    // z = 0, or along x at y = z = 0: a tree of shortest paths from the first voxel, which needs
    // only those steps' crossings.
    for (int n = 0; n < kSize; ++n) {
      if (n == 0) {
        evaluate(0, false);
        continue;
      }
      const int k = n % kDim != 0 ? 2 : ((n / kDim) % kDim != 0 ? 1 : 0);
      const int from = n - kStride[k];
      const int step = k * kSize + from;
      if (!touched[step]) {
        // The gradient bounds (a sum over the boundary's nearby segments each) only where the value
        // would clear 1/2 by its slack without them, and the second only where the first leaves room.
        const double w = w_at[from] + rise[step], clearance = std::abs(w - 0.5) - slack[from];
        if (clearance > 0 && clearance > gradientAt(from, clearance) && clearance > gradientAt(n, clearance)) {
          settle(n, w, slack[from] + std::max(gradientAt(from, clearance), gradientAt(n, clearance)));
          ++local_carried;
          continue;
        }
      }
      evaluate(n, std::abs(w_at[from] - 0.5) < margin);
    }
    bool deep = false;
    for (auto it = leaf.beginValueAll(); it; ++it) {
      const int n = static_cast<int>(it.pos());
      deep = deep || (inside[n] == 1 && isFar(n));
      if (inside[n] == 1) it.setValue(-it.getValue());
    }
    evaluations += local;
    refined += local_refined;
    carried_total += local_carried;
    if (deep) deep_inside = true;
    {
      std::lock_guard<std::mutex> lock(deep_mutex);
      deep_winding = std::max(deep_winding, local_deep_w);
    }
    signing.finish();
  });
  if (signing.cancelled()) return cancelled();
  impl->report.boundary_leaves = near_boundary.load();
  impl->report.refined_evaluations = refined.load();
  impl->report.band_voxels_signed = evaluations.load();
  impl->report.voxels_carried = carried_total.load();
  // Tiles hold no surface; each is signed by the winding number at its centre.
  // Outside the mesh's bounding box (hence outside its convex hull) |w| < 1/2 for any surface, open or
  // closed: a separating plane keeps the solid angle below 2π. Such tiles are outside without asking.
  const openvdb::CoordBBox mesh_box(
      xform->worldToIndexCellCentered(openvdb::Vec3d(box.min.x(), box.min.y(), box.min.z())),
      xform->worldToIndexCellCentered(openvdb::Vec3d(box.max.x(), box.max.y(), box.max.z())));
  std::vector<mesh::Vec3> tile_centers;
  for (auto it = grid->tree().cbeginValueOff(); it; ++it) {
    if (!it.isTileValue()) continue;
    openvdb::CoordBBox b;
    it.getBoundingBox(b);
    if (!b.hasOverlap(mesh_box)) continue;
    openvdb::CoordBBox inner = b;
    inner.intersect(mesh_box);
    tile_centers.push_back(toVec(xform->indexToWorld(inner.getCenter())));
  }
  std::vector<double> tile_w(tile_centers.size());
  winding.evaluate(tile_centers, tile_w);
  std::size_t k = 0;
  const float bg = grid->background();
  for (auto it = grid->tree().beginValueOff(); it; ++it) {
    if (!it.isTileValue()) continue;
    openvdb::CoordBBox b;
    it.getBoundingBox(b);
    const bool overlaps = b.hasOverlap(mesh_box);
    const bool inside = overlaps && tile_w[k] > 0.5;
    if (overlaps) deep_winding = std::max(deep_winding, tile_w[k++]);
    it.setValue(inside ? -bg : bg);
    if (inside) deep_inside = true;
  }
  impl->report.tiles_signed = tile_centers.size();
  impl->report.seconds_sign = since(t);
  impl->report.deep_winding = deep_winding;
  if (deep_inside && deep_winding < options.solid_winding) {
    char text[240];
    std::snprintf(text, sizeof text,
                  "no interior: the winding number reaches only %.3g more than a voxel inside (a solid reaches "
                  "%.3g); an open surface with %zu boundary edges bounds no solid",
                  deep_winding, options.solid_winding, chain.size());
    return {ErrorCode::Degenerate, text};
  }
  if (!deep_inside) {
    char text[240];
    if (chain.empty())
      std::snprintf(text, sizeof text,
                    "no interior: the winding number exceeds 1/2 nowhere deeper than one voxel (%.6g) inside; the "
                    "surface has no open edge: it is thinner than two voxels",
                    world_voxel);
    else
      std::snprintf(text, sizeof text,
                    "no interior: the winding number exceeds 1/2 nowhere deeper than one voxel (%.6g) inside; the "
                    "surface is open (%zu boundary edges) or thinner than two voxels",
                    world_voxel, chain.size());
    return {ErrorCode::Degenerate, text};
  }
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  grid->setName("cleave_level_set");
  impl->report.active_voxels = grid->activeVoxelCount();
  impl->background = bg;
  impl->grid = grid;
  if (!reportProgress(options.progress, "level set", 1)) return cancelled();
  return LevelSet(std::move(impl));
}

double LevelSet::voxelSize() const { return impl_->report.voxel_size; }
std::size_t LevelSet::activeVoxelCount() const { return impl_->report.active_voxels; }
const LevelSetReport& LevelSet::report() const { return impl_->report; }

double LevelSet::distance(const mesh::Vec3& p) const {
  const mesh::Vec3 q = impl_->toGrid(p);
  const openvdb::Vec3d index = impl_->grid->transform().worldToIndex(openvdb::Vec3d(q.x(), q.y(), q.z()));
  const double d = openvdb::tools::BoxSampler::sample(impl_->grid->tree(), index);
  return impl_->scale == 1 ? d : d / impl_->scale;
}

bool LevelSet::inside(const mesh::Vec3& p) const { return distance(p) < 0; }

std::vector<mesh::Vec3> LevelSet::insideVoxelCentres() const {
  std::vector<mesh::Vec3> out;
  const openvdb::math::Transform& xf = impl_->grid->transform();
  for (auto it = impl_->grid->tree().cbeginValueOn(); it; ++it) {
    if (!it.isVoxelValue() || !(*it < 0)) continue;
    const openvdb::Vec3d w = xf.indexToWorld(it.getCoord());
    const mesh::Vec3 q(w.x(), w.y(), w.z());
    out.push_back(impl_->identity() ? q : mesh::Vec3(q / impl_->scale + impl_->origin));
  }
  return out;
}

double LevelSet::volume() const { return volumeInside(mesh::ConvexCell{}); }

double LevelSet::winding(const mesh::Vec3& p) const { return (*impl_->winding)(impl_->toGrid(p)); }

double LevelSet::volumeInside(const mesh::ConvexCell& cell) const { return volumeInside(cell, mesh::Aabb{}); }

double LevelSet::volumeInside(const mesh::ConvexCell& world_cell, const mesh::Aabb& bounds) const {
  const openvdb::CoordBBox box = impl_->regionWithin(impl_->toGrid(bounds));
  if (box.empty()) return 0;
  const mesh::ConvexCell cell = impl_->toGrid(world_cell);
  const auto& xform = impl_->grid->transform();
  const double h = impl_->voxel;
  const int z0 = box.min().z(), nz = box.max().z() - z0 + 1;
  std::vector<double> slab(static_cast<std::size_t>(std::max(0, nz)), 0.0);
  // Sparse where the tree is: a run of voxels in y that one tile (or the background) holds is passed
  // over whole where it lies outside the solid by a voxel or more, and counted whole, voxel by voxel
  // as before, where it lies inside the solid and both its ends lie inside the cell by a voxel or
  // more (the cell is convex, so every voxel between them does too). The sum is the dense walk's, bit
  // for bit: every voxel it passes over adds nothing, and every one it counts adds 1.
  const double inner = -h * (1 + kCellInteriorMargin);
  tbb::parallel_for(0, nz, [&](int s) {
    auto acc = impl_->grid->getConstAccessor();
    double sum = 0;
    const int y_end = box.max().y() + 1;
    for (int x = box.min().x(); x <= box.max().x(); ++x)
      for (int y = box.min().y(); y < y_end;) {
        const openvdb::Coord ijk(x, y, z0 + s);
        double phi = acc.getValue(ijk);
        if (const int depth = acc.getValueDepth(ijk); depth < kLeafDepth) {
          // Held by a tile of side 2^bits, or by the background across a child of the root.
          const int bits = tileLog2Dim(depth);
          const int run_end = std::min(y_end, ((y >> bits) + 1) * (1 << bits));
          if (phi >= h) {
            y = run_end;
            continue;
          }
          if (phi <= -h && run_end - y > 1 && cell.signedDistance(toVec(xform.indexToWorld(ijk))) <= inner &&
              cell.signedDistance(toVec(xform.indexToWorld(openvdb::Coord(x, run_end - 1, z0 + s)))) <= inner) {
            for (; y < run_end; ++y) sum += 1.0;
            continue;
          }
        }
        ++y;
        if (phi >= h) continue;
        // Within a voxel of the surface, the smoothing stands for the share of the voxel across an
        // interface of the solid: only where a face neighbour lies on the other side. Beside a sheet
        // (w below 1/2 on both sides, or above it on both: a single-sided panel, an internal wall),
        // no interface: the voxel is wholly out or in. Else a sheet's band would count about a
        // quarter of a voxel per voxel of its area (a plant's leaves, a net's cords).
        if (std::abs(phi) < h && !acrossInterface(acc, ijk, phi)) {
          if (phi >= 0) continue;
          phi = -h;
        }
        const double f = std::max(phi, cell.signedDistance(toVec(xform.indexToWorld(ijk))));
        sum += insideFraction(f, h);
      }
    slab[static_cast<std::size_t>(s)] = sum;
  });
  double total = 0;
  for (double s : slab) total += s; // fixed order: the same sum whatever the thread count
  const double world_h = impl_->report.voxel_size;
  return total * world_h * world_h * world_h;
}

Result<mesh::TriangleMesh> LevelSet::extract(const mesh::ConvexCell& cell, double adaptivity) const {
  return extract(cell, mesh::Aabb{}, adaptivity);
}

Result<mesh::TriangleMesh> LevelSet::extract(const mesh::ConvexCell& world_cell, const mesh::Aabb& bounds,
                                             double adaptivity, double world_grow) const {
  if (!std::isfinite(world_grow) || std::abs(world_grow) > 2 * voxelSize())
    return {ErrorCode::InvalidArgument, "a level-set extraction may grow the surface by at most two voxels"};
  const openvdb::CoordBBox box = impl_->regionWithin(impl_->toGrid(bounds));
  const mesh::ConvexCell cell = impl_->toGrid(world_cell);
  const double grow = world_grow * impl_->scale;
  const auto& xform = impl_->grid->transform();
  const float bg = impl_->background;
  openvdb::FloatGrid::Ptr clipped = openvdb::FloatGrid::create(bg);
  clipped->setTransform(impl_->grid->transform().copy());
  clipped->setGridClass(openvdb::GRID_LEVEL_SET);
  auto in = impl_->grid->getConstAccessor();
  auto out = clipped->getAccessor();
  bool any_inside = false;
  // Every voxel of the solid ∩ cell is active, the deep ones too: across a hole in the mesh the sign
  // changes between voxels far from any triangle (|φ| at the band's clamp), and volumeToMesh only
  // looks for crossings among active voxels.
  for (auto it = box.begin(); box.volume() > 0 && it; ++it) {
    const openvdb::Coord ijk = *it;
    const double raw = in.getValue(ijk);
    if (raw >= bg) continue;
    const double phi = raw - grow;
    const double f = std::max(phi, cell.signedDistance(toVec(xform.indexToWorld(ijk))));
    if (f >= bg) continue;
    const float v = float(std::max(f, -double(bg)));
    if (v < 0) any_inside = true;
    out.setValue(ijk, v);
  }
  if (!any_inside) return {ErrorCode::Degenerate, "the cell holds none of the solid"};
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*clipped, points, tris, quads, 0.0, std::clamp(adaptivity, 0.0, 1.0));
  mesh::TriangleMesh m;
  m.vertices.reserve(points.size());
  for (const auto& p : points) m.vertices.push_back(impl_->toWorld(mesh::Vec3(p.x(), p.y(), p.z())));
  for (const auto& t : tris) m.triangles.push_back({t[0], t[1], t[2]});
  for (const auto& q : quads) {
    m.triangles.push_back({q[0], q[1], q[2]});
    m.triangles.push_back({q[0], q[2], q[3]});
  }
  if (m.triangles.empty()) return {ErrorCode::Degenerate, "the cell's part of the solid is smaller than a voxel"};
  m.source.assign(m.triangles.size(), mesh::kUnknownSource);
  double v6 = 0;
  for (const auto& t : m.triangles) v6 += m.vertices[t[0]].dot(m.vertices[t[1]].cross(m.vertices[t[2]]));
  if (v6 < 0)
    for (auto& t : m.triangles) std::swap(t[1], t[2]);
  return m;
}

std::uint64_t LevelSet::stateHash() const {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  for (auto it = impl_->grid->tree().cbeginValueAll(); it; ++it) {
    const openvdb::Coord c = it.getCoord();
    const float v = it.getValue();
    const int depth = it.getDepth();
    mix(c.data(), sizeof(openvdb::Int32) * 3);
    mix(&v, sizeof v);
    mix(&depth, sizeof depth);
  }
  return h;
}

Status LevelSet::write(const std::string& path) const {
  openvdb::FloatGrid::Ptr grid = impl_->grid;
  if (!impl_->identity()) {
    grid = impl_->grid->copy(); // shares the tree: only the metadata differs
    grid->insertMeta("cleave_world_origin",
                     openvdb::Vec3DMetadata(openvdb::Vec3d(impl_->origin.x(), impl_->origin.y(), impl_->origin.z())));
    grid->insertMeta("cleave_world_scale", openvdb::DoubleMetadata(impl_->scale));
  }
  return mesh::writeFileAtomically(path, [&](std::ostream& os) {
    openvdb::GridPtrVec grids{grid};
    openvdb::io::Stream(os).write(grids);
    return true;
  });
}

} // namespace cleave::volume

namespace cleave::volume {

namespace {
bool within(const mesh::Aabb& b, const mesh::Vec3& p) {
  return (p.array() >= b.min.array()).all() && (p.array() <= b.max.array()).all();
}
} // namespace

struct DistanceField::Impl {
  openvdb::FloatGrid::Ptr grid;
  // The grid's frame: grid = (world − origin) · scale (origin the mesh's box centre, so that voxel
  // indices stay small wherever the collider stands; scale a power of two for voxels below what
  // OpenVDB's transforms take).
  mesh::Vec3 origin = mesh::Vec3::Zero();
  double scale = 1;
  double voxel = 0, reach = 0; // world units
  mesh::Aabb bounds;
  // The exact distance's index: the mesh in the grid's frame and, per leaf of the band, every
  // triangle that comes within the reach of one of its voxel centres (unsignedBand's lists).
  mesh::TriangleMesh moved;
  LeafTriangles lists;
  bool closest(const mesh::Vec3& q, mesh::Vec3& point, mesh::Vec3& normal) const;

  // An accessor that does not register with the tree (the tree never changes after the build, and
  // registering takes a lock per query).
  using Accessor = openvdb::tree::ValueAccessor<const openvdb::FloatTree, false>;
  double sample(const Accessor& acc, const mesh::Vec3& p) const {
    const mesh::Vec3 q = (p - origin) * scale;
    const openvdb::Vec3d index = grid->transform().worldToIndex(openvdb::Vec3d(q.x(), q.y(), q.z()));
    return openvdb::tools::BoxSampler::sample(acc, index) / scale;
  }
};

DistanceField::DistanceField(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DistanceField::DistanceField(DistanceField&&) noexcept = default;
DistanceField& DistanceField::operator=(DistanceField&&) noexcept = default;
DistanceField::~DistanceField() = default;

double DistanceField::bandArea(const mesh::TriangleMesh& m, double reach, const mesh::Aabb& domain) {
  // Within a domain a triangle's band is at most the domain's (grown by the reach) across.
  double across = HUGE_VAL;
  if (!domain.empty()) {
    mesh::Vec3 e = domain.extent() + mesh::Vec3::Constant(2 * reach);
    std::sort(e.data(), e.data() + 3);
    across = e[1] * e[2];
  }
  double area = 0;
  for (const mesh::Triangle& t : m.triangles) {
    const mesh::Vec3 &a = m.vertices[t[0]], &b = m.vertices[t[1]], &c = m.vertices[t[2]];
    area += std::min(0.5 * (b - a).cross(c - a).norm(), across);
  }
  return area;
}

Result<DistanceField> DistanceField::fromMesh(const mesh::TriangleMesh& input, double voxel, double reach,
                                              double budget_voxels, const mesh::Aabb& domain) {
  if (input.triangles.empty()) return {ErrorCode::EmptyMesh, "distance field of a mesh without triangles"};
  if (!mesh::isStructurallyValid(input)) {
    for (const mesh::Vec3& p : input.vertices)
      if (!p.allFinite())
        return {ErrorCode::NonFiniteInput, "distance field of a mesh with NaN or infinite coordinates"};
    return {ErrorCode::InvalidArgument, "distance field of a mesh with out-of-range vertex indices"};
  }
  if (!(voxel > 0) || !std::isfinite(voxel) || !(reach >= 2 * voxel) || !std::isfinite(reach))
    return {ErrorCode::InvalidArgument, "distance field needs a positive voxel and a reach of at least 2 voxels"};
  const mesh::Aabb box = mesh::referencedBounds(input);
  if ((box.extent().maxCoeff() + 2 * reach) / voxel > 1 << 20)
    return {ErrorCode::InvalidArgument, "distance field would have more than 2^20 voxels along an axis"};
  const double estimate = bandArea(input, reach, domain) / (voxel * voxel) * 2 * (reach / voxel) + 1;
  if (estimate > budget_voxels) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "distance field at voxel %.6g with reach %.6g would hold about %.3g voxels, over the budget of %.3g",
                  voxel, reach, estimate, budget_voxels);
    return {ErrorCode::InvalidArgument, text};
  }
  initializeOpenVdb();
  auto impl = std::make_unique<Impl>();
  impl->origin = box.center();
  if (voxel < kMinGridVoxel) impl->scale = std::exp2(std::ceil(std::log2(kMinGridVoxel / voxel)));
  impl->voxel = voxel;
  impl->reach = reach;
  impl->bounds = box;
  impl->bounds.extend(box.min - mesh::Vec3::Constant(reach));
  impl->bounds.extend(box.max + mesh::Vec3::Constant(reach));
  if (!domain.empty())
    for (int k = 0; k < 3; ++k) {
      impl->bounds.min[k] = std::max(impl->bounds.min[k], domain.min[k] - reach);
      impl->bounds.max[k] = std::min(impl->bounds.max[k], domain.max[k] + reach);
    }
  if (impl->bounds.empty()) impl->bounds = mesh::Aabb(); // nothing of the mesh comes near the domain
  impl->moved = input;
  for (mesh::Vec3& v : impl->moved.vertices) v = (v - impl->origin) * impl->scale;
  const double grid_voxel = voxel * impl->scale;
  // The domain in the grid's index space, grown by the reach.
  std::optional<openvdb::CoordBBox> index_domain;
  if (!domain.empty()) {
    const mesh::Vec3 lo = ((domain.min - impl->origin) * impl->scale / grid_voxel).array() - reach / voxel;
    const mesh::Vec3 hi = ((domain.max - impl->origin) * impl->scale / grid_voxel).array() + reach / voxel;
    index_domain =
        openvdb::CoordBBox(openvdb::Coord(int(std::floor(lo.x())), int(std::floor(lo.y())), int(std::floor(lo.z()))),
                           openvdb::Coord(int(std::ceil(hi.x())), int(std::ceil(hi.y())), int(std::ceil(hi.z()))));
  }
  impl->grid = unsignedBand(impl->moved, openvdb::math::Transform::createLinearTransform(grid_voxel), grid_voxel,
                            reach / voxel, impl->lists, index_domain ? &*index_domain : nullptr);
  return DistanceField(std::move(impl));
}

double DistanceField::voxelSize() const { return impl_->voxel; }
double DistanceField::reach() const { return impl_->reach; }
std::size_t DistanceField::activeVoxelCount() const { return std::size_t(impl_->grid->activeVoxelCount()); }
const mesh::Aabb& DistanceField::bounds() const { return impl_->bounds; }

double DistanceField::distance(const mesh::Vec3& p) const {
  if (!within(impl_->bounds, p)) return impl_->reach;
  const Impl::Accessor acc(impl_->grid->tree());
  return std::min(impl_->sample(acc, p), impl_->reach);
}

// The closest point of the triangles the band lists near p (the grid's frame) and, summed over the
// triangles it is closest on (an edge or corner they share: the same point through two triangles
// differs by rounding, so ties are within a relative 1e-9), their unit normals: the pseudo-normal that
// tells a closed surface's sides. False beyond the reach.
bool DistanceField::Impl::closest(const mesh::Vec3& q, mesh::Vec3& point, mesh::Vec3& normal) const {
  const double grid_voxel = voxel * scale;
  const openvdb::Coord nearest(int(std::lround(q.x() / grid_voxel)), int(std::lround(q.y() / grid_voxel)),
                               int(std::lround(q.z() / grid_voxel)));
  const std::span<const std::uint32_t> near = lists.of(leafOrigin(nearest));
  const double far = reach * scale;
  double best = far * far;
  point = q, normal.setZero();
  for (const std::uint32_t t : near) {
    const mesh::Triangle& tri = moved.triangles[t];
    const mesh::Vec3 &a = moved.vertices[tri[0]], &b = moved.vertices[tri[1]], &c = moved.vertices[tri[2]];
    const Eigen::Vector3d w = mesh::closestBarycentric(q, a, b, c);
    const mesh::Vec3 x = w[0] * a + w[1] * b + w[2] * c;
    const mesh::Vec3 face = (b - a).cross(c - a);
    const mesh::Vec3 unit = face.norm() > 0 ? mesh::Vec3(face.normalized()) : mesh::Vec3::Zero();
    const double d2 = (q - x).squaredNorm(), tie = 1e-9 * std::min(best, d2) + 1e-300;
    if (d2 < best - tie)
      normal = unit;
    else if (std::abs(d2 - best) <= tie)
      normal += unit;
    if (d2 < best) best = d2, point = x; // the nearest of all, ties or not
  }
  return best < far * far;
}

double DistanceField::signedDistance(const mesh::Vec3& p, mesh::Vec3& gradient) const {
  gradient.setZero();
  if (!within(impl_->bounds, p)) return impl_->reach;
  const mesh::Vec3 q = (p - impl_->origin) * impl_->scale;
  mesh::Vec3 x, normal;
  if (!impl_->closest(q, x, normal)) return impl_->reach;
  const double d = (q - x).norm(), side = (q - x).dot(normal) < 0 ? -1.0 : 1.0;
  if (d > 0) gradient = side * (q - x) / d;
  return side * d / impl_->scale;
}

double DistanceField::distance(const mesh::Vec3& p, mesh::Vec3& gradient) const {
  gradient.setZero();
  if (!within(impl_->bounds, p)) return impl_->reach;
  const mesh::Vec3 q = (p - impl_->origin) * impl_->scale;
  mesh::Vec3 x, normal;
  if (!impl_->closest(q, x, normal)) return impl_->reach;
  const double d = (q - x).norm();
  if (d > 0) gradient = (q - x) / d;
  return d / impl_->scale;
}

} // namespace cleave::volume

#include <cleave/mesh/io.hpp>
#include <cleave/volume/level_set.hpp>

#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <openvdb/tree/LeafManager.h>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <numbers>
#include <optional>

namespace cleave::volume {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// A band voxel farther than this many voxel sizes from the surface has no surface between it and its
// face neighbours (their centres are one voxel away); 5% above 1 absorbs the float rounding of the
// distances OpenVDB computes.
constexpr double kFarVoxelFactor = 1.05;

void initializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

mesh::Vec3 toVec(const openvdb::Vec3d& v) { return {v.x(), v.y(), v.z()}; }

// Smoothed Heaviside of -f over one voxel on each side: the fraction of a voxel with signed value f
// (length units) that lies inside. 1 for f <= -eps, 0 for f >= eps.
double insideFraction(double f, double eps) {
  if (f <= -eps) return 1.0;
  if (f >= eps) return 0.0;
  const double x = -f / eps;
  return 0.5 * (1.0 + x + std::sin(std::numbers::pi * x) / std::numbers::pi);
}

} // namespace

struct LevelSet::Impl {
  openvdb::FloatGrid::Ptr grid;
  LevelSetReport report;
  double background = 0;

  // Index-space box holding every voxel whose value is not the exterior background, grown by one.
  openvdb::CoordBBox region() const {
    openvdb::CoordBBox box = grid->evalActiveVoxelBoundingBox();
    box.expand(1);
    return box;
  }
};

LevelSet::LevelSet(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LevelSet::LevelSet(LevelSet&&) noexcept = default;
LevelSet& LevelSet::operator=(LevelSet&&) noexcept = default;
LevelSet::~LevelSet() = default;

Result<LevelSet> LevelSet::fromMesh(const mesh::TriangleMesh& m, const LevelSetOptions& options) {
  if (m.triangles.empty()) return {ErrorCode::EmptyMesh, "level set of a mesh without triangles"};
  const mesh::Aabb box = mesh::referencedBounds(m);
  const double diagonal = box.diagonal();
  const double voxel = options.voxel_size > 0 ? options.voxel_size : diagonal / std::max(1, options.resolution);
  if (!(voxel > 0) || !std::isfinite(voxel))
    return {ErrorCode::InvalidArgument, "level set voxel size must be positive (got " + std::to_string(voxel) + ")"};
  if (box.extent().maxCoeff() / voxel > 1 << 20)
    return {ErrorCode::InvalidArgument, "level set would have more than 2^20 voxels along an axis; use a larger voxel"};
  const double half_width = std::max(2.0, options.half_width);
  initializeOpenVdb();

  auto impl = std::make_unique<Impl>();
  impl->report.voxel_size = voxel;
  const openvdb::math::Transform::Ptr xform = openvdb::math::Transform::createLinearTransform(voxel);
  std::vector<openvdb::Vec3I> triangles;
  triangles.reserve(m.triangleCount());
  for (const mesh::Triangle& tri : m.triangles) triangles.emplace_back(tri[0], tri[1], tri[2]);
  std::vector<openvdb::Vec3s> world;
  world.reserve(m.vertexCount());
  for (const mesh::Vec3& p : m.vertices) world.emplace_back(float(p.x()), float(p.y()), float(p.z()));
  // The unsigned band (OpenVDB, threaded) and the winding-number tree (sequential) are independent:
  // build them side by side.
  openvdb::FloatGrid::Ptr grid;
  std::optional<WindingNumber> tree;
  tbb::parallel_invoke(
      [&] {
        const auto start = Clock::now();
        grid = openvdb::tools::meshToUnsignedDistanceField<openvdb::FloatGrid>(*xform, world, triangles, {},
                                                                               float(half_width));
        impl->report.seconds_band = since(start);
      },
      [&] {
        const auto start = Clock::now();
        tree.emplace(m, options.winding);
        impl->report.seconds_winding_tree = since(start);
      });
  const WindingNumber& winding = *tree;

  // Sign every voxel of every leaf by the winding number. A voxel whose unsigned distance exceeds the
  // voxel size (every inactive one does) has no surface within one voxel of it, so it shares its sign
  // with each face neighbour: within a leaf, each connected group of such far voxels needs one
  // evaluation. Voxels nearer the surface get their own. No flood fill: through a hole it would carry
  // the sign from one side to the other.
  const auto t = Clock::now();
  const float far = float(kFarVoxelFactor * voxel);
  std::atomic<std::size_t> evaluations{0};
  openvdb::tree::LeafManager<openvdb::FloatTree> leaves(grid->tree());
  leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
    constexpr int kDim = openvdb::FloatTree::LeafNodeType::DIM;
    constexpr int kSize = kDim * kDim * kDim;
    std::array<std::int16_t, kSize> parent;
    auto find = [&parent](int x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (int n = 0; n < kSize; ++n) parent[n] = static_cast<std::int16_t>(n);
    // Inactive voxels lie beyond the band: far by construction.
    auto isFar = [&](int n) { return !leaf.isValueOn(n) || leaf.getValue(n) > far; };
    for (int n = 0; n < kSize; ++n) {
      if (!isFar(n)) continue;
      const int x = n / (kDim * kDim), y = (n / kDim) % kDim, z = n % kDim;
      const int up[3] = {x + 1 < kDim ? n + kDim * kDim : -1, y + 1 < kDim ? n + kDim : -1, z + 1 < kDim ? n + 1 : -1};
      for (int m : up)
        if (m >= 0 && isFar(m)) {
          const int a = find(n), b = find(m);
          parent[std::max(a, b)] = static_cast<std::int16_t>(std::min(a, b));
        }
    }
    std::array<std::int8_t, kSize> root_inside;
    root_inside.fill(-1);
    std::size_t local = 0;
    for (auto it = leaf.beginValueAll(); it; ++it) {
      const int n = static_cast<int>(it.pos());
      bool inside;
      if (isFar(n)) {
        const int r = find(n);
        if (root_inside[r] < 0) {
          root_inside[r] = winding(toVec(xform->indexToWorld(it.getCoord()))) > 0.5 ? 1 : 0;
          ++local;
        }
        inside = root_inside[r] == 1;
      } else {
        inside = winding(toVec(xform->indexToWorld(it.getCoord()))) > 0.5;
        ++local;
      }
      if (inside) it.setValue(-it.getValue());
    }
    evaluations += local;
  });
  impl->report.band_voxels_signed = evaluations.load();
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
    it.setValue(b.hasOverlap(mesh_box) && tile_w[k++] > 0.5 ? -bg : bg);
  }
  impl->report.tiles_signed = tile_centers.size();
  impl->report.seconds_sign = since(t);
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  grid->setName("cleave_level_set");
  impl->report.active_voxels = grid->activeVoxelCount();
  impl->background = bg;
  impl->grid = grid;
  return LevelSet(std::move(impl));
}

double LevelSet::voxelSize() const { return impl_->report.voxel_size; }
std::size_t LevelSet::activeVoxelCount() const { return impl_->report.active_voxels; }
const LevelSetReport& LevelSet::report() const { return impl_->report; }

double LevelSet::distance(const mesh::Vec3& p) const {
  const openvdb::Vec3d index = impl_->grid->transform().worldToIndex(openvdb::Vec3d(p.x(), p.y(), p.z()));
  return openvdb::tools::BoxSampler::sample(impl_->grid->tree(), index);
}

bool LevelSet::inside(const mesh::Vec3& p) const { return distance(p) < 0; }

double LevelSet::volume() const { return volumeInside(mesh::ConvexCell{}); }

double LevelSet::volumeInside(const mesh::ConvexCell& cell) const {
  const openvdb::CoordBBox box = impl_->region();
  const auto& xform = impl_->grid->transform();
  const double h = impl_->report.voxel_size;
  const int z0 = box.min().z(), nz = box.max().z() - z0 + 1;
  std::vector<double> slab(static_cast<std::size_t>(std::max(0, nz)), 0.0);
  tbb::parallel_for(0, nz, [&](int s) {
    auto acc = impl_->grid->getConstAccessor();
    double sum = 0;
    for (int x = box.min().x(); x <= box.max().x(); ++x)
      for (int y = box.min().y(); y <= box.max().y(); ++y) {
        const openvdb::Coord ijk(x, y, z0 + s);
        const double phi = acc.getValue(ijk);
        if (phi >= h) continue;
        const double f = std::max(phi, cell.signedDistance(toVec(xform.indexToWorld(ijk))));
        sum += insideFraction(f, h);
      }
    slab[static_cast<std::size_t>(s)] = sum;
  });
  double total = 0;
  for (double s : slab) total += s; // fixed order: the same sum whatever the thread count
  return total * h * h * h;
}

Result<mesh::TriangleMesh> LevelSet::extract(const mesh::ConvexCell& cell, double adaptivity) const {
  const openvdb::CoordBBox box = impl_->region();
  const auto& xform = impl_->grid->transform();
  const float bg = impl_->background;
  openvdb::FloatGrid::Ptr clipped = openvdb::FloatGrid::create(bg);
  clipped->setTransform(impl_->grid->transform().copy());
  clipped->setGridClass(openvdb::GRID_LEVEL_SET);
  auto in = impl_->grid->getConstAccessor();
  auto out = clipped->getAccessor();
  bool any_inside = false;
  for (auto it = box.begin(); it; ++it) {
    const openvdb::Coord ijk = *it;
    const double phi = in.getValue(ijk);
    if (phi >= bg) continue;
    const double f = std::max(phi, cell.signedDistance(toVec(xform.indexToWorld(ijk))));
    if (f >= bg) continue;
    const float v = float(std::max(f, -double(bg)));
    if (v < 0) any_inside = true;
    if (v > -bg)
      out.setValue(ijk, v);
    else
      out.setValueOff(ijk, -bg);
  }
  if (!any_inside) return {ErrorCode::Degenerate, "the cell holds none of the solid"};
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> tris;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*clipped, points, tris, quads, 0.0, std::clamp(adaptivity, 0.0, 1.0));
  mesh::TriangleMesh m;
  m.vertices.reserve(points.size());
  for (const auto& p : points) m.vertices.emplace_back(p.x(), p.y(), p.z());
  for (const auto& t : tris) m.triangles.push_back({t[0], t[1], t[2]});
  for (const auto& q : quads) {
    m.triangles.push_back({q[0], q[1], q[2]});
    m.triangles.push_back({q[0], q[2], q[3]});
  }
  if (m.triangles.empty()) return {ErrorCode::Degenerate, "the cell's part of the solid is smaller than a voxel"};
  m.source.assign(m.triangles.size(), 0);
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

Status LevelSet::write(const std::filesystem::path& path) const {
  return mesh::writeFileAtomically(path, [&](std::ostream& os) {
    openvdb::GridPtrVec grids{impl_->grid};
    openvdb::io::Stream(os).write(grids);
    return true;
  });
}

} // namespace cleave::volume

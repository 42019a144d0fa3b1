#include <cleave/sim/bonds.hpp>

#include "memory.hpp"
#include "point_grid.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace cleave::sim {

namespace {

// A standard normal from a 64-bit hash (SplitMix64 twice, then Box-Muller): the same draw for a
// pair (i, j) whichever end asks and whatever the thread.
std::uint64_t splitmix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

double pairNormal(std::uint64_t seed, std::uint32_t a, std::uint32_t b) {
  const std::uint64_t key = (std::uint64_t(std::min(a, b)) << 32) | std::max(a, b);
  const std::uint64_t h1 = splitmix(key ^ splitmix(seed)), h2 = splitmix(h1);
  const double u1 = (double(h1 >> 11) + 1.0) * 0x1.0p-53, u2 = double(h2 >> 11) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * u2);
}

} // namespace

double BondNetwork::bytesPerBond() const {
  if (bonds() == 0) return 0;
  return double(neighbour.size() * sizeof(std::uint32_t) + length.size() * sizeof(double) +
                (strength.size() + stiffness.size()) * sizeof(std::uint16_t)) /
         double(bonds());
}

std::uint32_t BondNetwork::span() const {
  std::uint32_t widest = 0;
  for (std::size_t p = 0; p + 1 < offset.size(); ++p)
    if (offset[p + 1] > offset[p]) widest = std::max(widest, neighbour[offset[p + 1] - 1] - std::uint32_t(p));
  return widest;
}

Result<MaterialPoints> latticeInBox(const Vec3& min, const Vec3& max, double h) {
  if (!(h > 0) || !std::isfinite(h)) return {ErrorCode::InvalidArgument, "lattice spacing must be positive"};
  if (!min.allFinite() || !max.allFinite() || (max.array() <= min.array()).any())
    return {ErrorCode::InvalidArgument, "lattice box is empty or not finite"};
  const Vec3 e = max - min;
  const double nx = std::floor(e.x() / h), ny = std::floor(e.y() / h), nz = std::floor(e.z() / h);
  if (nx * ny * nz > double(1u << 31)) return {ErrorCode::InvalidArgument, "lattice would exceed 2^31 points"};
  MaterialPoints p;
  p.spacing = h;
  // Centre the lattice in the box.
  const Vec3 start = min + 0.5 * (e - h * Vec3(nx, ny, nz)) + 0.5 * h * Vec3::Ones();
  for (int i = 0; i < int(nx); ++i)
    for (int j = 0; j < int(ny); ++j)
      for (int k = 0; k < int(nz); ++k) p.position.push_back(start + h * Vec3(i, j, k));
  p.volume.assign(p.position.size(), h * h * h);
  p.fragment.assign(p.position.size(), 0);
  return p;
}

Result<MaterialPoints> latticeInSphere(const Vec3& center, double radius, double h) {
  if (!(radius > 0)) return {ErrorCode::InvalidArgument, "sphere radius must be positive"};
  auto box = latticeInBox(center - Vec3::Constant(radius), center + Vec3::Constant(radius), h);
  if (!box) return box.status();
  MaterialPoints p;
  p.spacing = h;
  for (std::size_t i = 0; i < box->size(); ++i)
    if ((box->position[i] - center).norm() <= radius) {
      p.position.push_back(box->position[i]);
      p.volume.push_back(box->volume[i]);
      p.fragment.push_back(0);
    }
  return p;
}

Result<MaterialPoints> latticeInCylinder(int axis, double ca, double cb, double radius, double lo, double hi,
                                         double h) {
  if (axis < 0 || axis > 2) return {ErrorCode::InvalidArgument, "cylinder axis must be 0, 1 or 2"};
  if (!(h > 0) || !(radius > 0) || !(hi >= lo) || !std::isfinite(radius + lo + hi + h))
    return {ErrorCode::InvalidArgument, "cylinder lattice needs h > 0, radius > 0 and lo <= hi"};
  const int a = (axis + 1) % 3, b = (axis + 2) % 3;
  const int u = std::min(a, b), w = std::max(a, b); // the two other axes, in increasing order
  const double eps = 1e-9 * h;
  const auto lo_i = std::int64_t(std::ceil((lo - eps) / h)), hi_i = std::int64_t(std::floor((hi + eps) / h));
  const auto u_lo = std::int64_t(std::ceil((ca - radius - eps) / h)),
             u_hi = std::int64_t(std::floor((ca + radius + eps) / h));
  const auto w_lo = std::int64_t(std::ceil((cb - radius - eps) / h)),
             w_hi = std::int64_t(std::floor((cb + radius + eps) / h));
  if (double(hi_i - lo_i + 1) * double(u_hi - u_lo + 1) * double(w_hi - w_lo + 1) > double(1u << 31))
    return {ErrorCode::InvalidArgument, "cylinder lattice would exceed 2^31 points"};
  MaterialPoints p;
  p.spacing = h;
  for (std::int64_t i = u_lo; i <= u_hi; ++i)
    for (std::int64_t j = lo_i; j <= hi_i; ++j)
      for (std::int64_t k = w_lo; k <= w_hi; ++k) {
        const double du = double(i) * h - ca, dw = double(k) * h - cb;
        if (du * du + dw * dw > radius * radius + 2 * eps * radius) continue;
        Vec3 q;
        q[u] = double(i) * h;
        q[axis] = double(j) * h;
        q[w] = double(k) * h;
        p.position.push_back(q);
      }
  p.volume.assign(p.position.size(), h * h * h);
  p.fragment.assign(p.position.size(), 0);
  return p;
}

Result<MaterialPoints> pointsAtCentroids(std::span<const Vec3> centroids, std::span<const double> volumes) {
  if (centroids.size() != volumes.size()) return {ErrorCode::InvalidArgument, "one volume per centroid"};
  MaterialPoints p;
  double total = 0;
  for (std::size_t i = 0; i < centroids.size(); ++i) {
    if (!centroids[i].allFinite()) return {ErrorCode::NonFiniteInput, "fragment centroid is not finite"};
    if (!(volumes[i] > 0) || !std::isfinite(volumes[i]))
      return {ErrorCode::InvalidArgument, "fragment " + std::to_string(i) + " has a non-positive volume"};
    p.position.push_back(centroids[i]);
    p.volume.push_back(volumes[i]);
    p.fragment.push_back(std::uint32_t(i));
    total += volumes[i];
  }
  p.spacing = centroids.empty() ? 0 : std::cbrt(total / double(centroids.size()));
  return p;
}

Result<MaterialPoints> latticeWhere(const mesh::Aabb& box, double h, const std::function<bool(const Vec3&)>& inside,
                                    const std::function<std::uint32_t(const Vec3&)>& owner) {
  auto all = latticeInBox(box.min, box.max, h);
  if (!all) return all.status();
  MaterialPoints p;
  p.spacing = h;
  for (const Vec3& q : all->position)
    if (inside(q)) {
      p.position.push_back(q);
      p.volume.push_back(h * h * h);
      p.fragment.push_back(owner ? owner(q) : 0);
    }
  return p;
}

Result<BondNetwork> buildBonds(const MaterialPoints& pts, const BondOptions& o) {
  if (!(o.horizon > 0) || !std::isfinite(o.horizon)) return {ErrorCode::InvalidArgument, "horizon must be positive"};
  const std::size_t n = pts.size();
  BondNetwork net;
  net.horizon = o.horizon;
  net.spacing = pts.spacing;
  net.complete_within = o.horizon;
  net.offset.assign(n + 1, 0);
  net.initial_bond_volume.assign(n, 0);
  if (n == 0) return net;
  // Cell grid of cell size δ: neighbours lie in the 27 surrounding cells.
  const detail::PointGrid grid(pts.position, o.horizon);
  // Distances up to δ inclusive: below the next double above δ².
  const double d2 = std::nextafter(o.horizon * o.horizon, HUGE_VAL);
  std::vector<std::vector<std::uint32_t>> rows(n);
  // Every neighbour is found from both ends (for the bond volumes); a row keeps the higher ones.
  // About half the lattice points within δ (4π/3 (δ/h)³) go to each row: room for them up front.
  const double per_row = pts.spacing > 0 ? 2.1 * std::pow(o.horizon / pts.spacing, 3) + 8 : 0;
  const std::size_t room = std::size_t(std::min(per_row, 4096.0));
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    auto& row = rows[i];
    row.reserve(room);
    double bond_volume = 0;
    grid.forNearWithin(pts.position[i], d2, pts.position[i], 0, [&](std::uint32_t j) {
      if (j == i) return;
      bond_volume += pts.volume[j];
      if (j > i) row.push_back(j);
    });
    std::sort(row.begin(), row.end());
    net.initial_bond_volume[i] = bond_volume;
  });
  std::size_t total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    total += rows[i].size();
    if (total > std::numeric_limits<std::uint32_t>::max())
      return {ErrorCode::InvalidArgument, "more than 2^32 bonds; use a coarser lattice"};
    net.offset[i + 1] = std::uint32_t(total);
  }
  detail::assignPopulated(net.neighbour, total, 0);
  detail::assignPopulated(net.strength, total, 0);
  detail::assignPopulated(net.stiffness, total, 8192);
  detail::assignPopulated(net.length, total, 0.0);
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    std::uint32_t at = net.offset[i];
    for (std::uint32_t j : rows[i]) {
      net.neighbour[at] = j;
      const bool fixed = o.unbreakable_within_fragment && pts.fragment[i] == pts.fragment[j];
      const double draw = o.spread != 0 ? 1.0 + o.spread * pairNormal(o.seed, std::uint32_t(i), j) : 1.0;
      net.strength[at] = fixed ? BondNetwork::kUnbreakable
                               : std::uint16_t(std::clamp(std::lround(draw / BondNetwork::kStrengthUnit), 1L, 65534L));
      net.length[at] = (pts.position[j] - pts.position[i]).norm();
      ++at;
    }
  });
  if (o.surface_correction) {
    // Per point and axis: Σ_j λ |ξ| n_k⁴ V_j over both ends of every bond, then g_k = (π δ⁴ / 5) / that.
    std::vector<Vec3> sum(n, Vec3::Zero());
    auto direction = [&](std::size_t i, std::uint32_t e) {
      return Vec3((pts.position[net.neighbour[e]] - pts.position[i]) / net.length[e]);
    };
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t e = net.offset[i]; e < net.offset[i + 1]; ++e) {
        const std::uint32_t j = net.neighbour[e];
        const Vec3 q = direction(i, e).array().square().square();
        const double w = partialVolume(net.length[e], o.horizon, pts.spacing) * net.length[e];
        sum[i] += (w * pts.volume[j]) * q;
        sum[j] += (w * pts.volume[i]) * q;
      }
    const double full = 3.14159265358979323846 * std::pow(o.horizon, 4) / 5.0;
    std::vector<Vec3> g(n);
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) g[i][k] = sum[i][k] > 0 ? full / sum[i][k] : 1.0;
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
      for (std::uint32_t e = net.offset[i]; e < net.offset[i + 1]; ++e) {
        const Vec3 u = direction(i, e), mean = 0.5 * (g[i] + g[net.neighbour[e]]);
        const double factor = 1.0 / u.cwiseQuotient(mean).norm();
        net.stiffness[e] = std::uint16_t(std::clamp(std::lround(factor / BondNetwork::kStiffnessUnit), 1L, 65535L));
      }
    });
  }
  return net;
}

} // namespace cleave::sim

// A uniform cell grid over points for fixed-radius neighbour searches (bonds, contact). Internal.
#pragma once

#include <cleave/sim/bonds.hpp>

#include <algorithm>
#include <array>
#include <span>
#include <unordered_map>
#include <vector>

namespace cleave::sim::detail {

/// A grid's slots as columns, for scanSlots.
struct SlotScan {
  const double *x, *y, *z;    ///< positions by slot
  const double *sx, *sy, *sz; ///< second positions by slot
  const std::uint32_t* order; ///< point index by slot
  bool far;                   ///< apply the far test
};
constexpr std::uint32_t kScanChunk = 64;

/// Writes to `out` (room for end − begin + 8) the point indices of slots [begin, end) (at most
/// kScanChunk) nearer than √r2 to p, with index >= lowest, and (when s.far) with a second position
/// farther than √far2 from q, in slot order; returns how many. AVX-512 where the CPU has it.
std::uint32_t scanSlots(const SlotScan& s, std::uint32_t begin, std::uint32_t end, const Vec3& p, double r2,
                        const Vec3& q, double far2, std::uint32_t lowest, std::uint32_t* out);

/// Points bucketed by cell, by increasing index within a cell (deterministic). A grid of up to
/// 16 cells per point (plus 2^16) is a dense table filled by a counting sort (4 bytes per cell); a
/// sparser one (pieces flown far apart) keeps only its occupied cells in a hash map.
class PointGrid {
public:
  /// Precondition: cell > 0, points finite; `second` empty or as long as points (a second position per
  /// point, kept in cell order for the `far` test of the searches).
  PointGrid(std::span<const Vec3> points, double cell, std::span<const Vec3> second = {}) : cell_(cell) {
    for (const Vec3& p : points) box_.extend(p);
    const Vec3 ext = box_.extent();
    g_ = {std::int64_t(ext.x() / cell) + 1, std::int64_t(ext.y() / cell) + 1, std::int64_t(ext.z() / cell) + 1};
    const double cells = double(g_[0]) * double(g_[1]) * double(g_[2]);
    dense_ = cells <= 16.0 * double(points.size()) + 65536.0;
    std::vector<std::int64_t> keys(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) keys[i] = key(cellOf(points[i]));
    order_.resize(points.size());
    if (dense_) {
      start_.assign(std::size_t(cells) + 1, 0);
      for (std::int64_t k : keys) ++start_[std::size_t(k) + 1];
      for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
      std::vector<std::uint32_t> at(start_.begin(), start_.end() - 1);
      for (std::uint32_t i = 0; i < points.size(); ++i) order_[at[std::size_t(keys[i])]++] = i;
      gather(points, second);
      return;
    }
    std::vector<std::pair<std::int64_t, std::uint32_t>> sorted(points.size());
    for (std::uint32_t i = 0; i < points.size(); ++i) sorted[i] = {keys[i], i};
    std::sort(sorted.begin(), sorted.end());
    for (std::uint32_t k = 0; k < sorted.size();) {
      std::uint32_t e = k;
      while (e < sorted.size() && sorted[e].first == sorted[k].first) ++e;
      ranges_[sorted[k].first] = {k, e};
      k = e;
    }
    for (std::size_t k = 0; k < sorted.size(); ++k) order_[k] = sorted[k].second;
    gather(points, second);
  }

  /// Calls f(j) for every grid point j within distance √r2 of p that lies in the same or an adjacent
  /// cell (p itself included if it is one of them) and, when far2 > 0, whose `second` position (the
  /// constructor's) is farther than √far2 from q. Distances are to the positions the grid was built
  /// from, kept in cell order so the scan reads them contiguously. Order: fixed, cell by cell, by
  /// increasing index within a cell.
  template <class F> void forNearWithin(const Vec3& p, double r2, const Vec3& q, double far2, F&& f) const {
    const auto c = cellOf(p);
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy) scanRow(c[0] + dx, c[1] + dy, c[2] - 1, c[2] + 1, p, r2, q, far2, 0, f);
  }

  /// As forNearWithin, for point i (at p, one of the grid's points) over half of the 27-cell stencil:
  /// each pair is met from exactly one of its two ends.
  template <class F>
  void forNearOnceWithin(std::uint32_t i, const Vec3& p, double r2, const Vec3& q, double far2, F&& f) const {
    const auto c = cellOf(p);
    scanRow(c[0], c[1], c[2], c[2], p, r2, q, far2, i + 1, f);
    scanRow(c[0], c[1], c[2] + 1, c[2] + 1, p, r2, q, far2, 0, f);
    scanRow(c[0], c[1] + 1, c[2] - 1, c[2] + 1, p, r2, q, far2, 0, f);
    for (std::int64_t dy = -1; dy <= 1; ++dy) scanRow(c[0] + 1, c[1] + dy, c[2] - 1, c[2] + 1, p, r2, q, far2, 0, f);
  }

private:
  void gather(std::span<const Vec3> points, std::span<const Vec3> second) {
    const std::size_t m = order_.size();
    pos_.resize((second.empty() ? 3 : 6) * m);
    for (std::size_t k = 0; k < m; ++k)
      for (int a = 0; a < 3; ++a) pos_[a * m + k] = points[order_[k]][a];
    has_second_ = !second.empty();
    for (std::size_t k = 0; k < m && has_second_; ++k)
      for (int a = 0; a < 3; ++a) pos_[(3 + a) * m + k] = second[order_[k]][a];
  }
  // The points j >= lowest of cells (x, y, z0..z1) that pass the tests of forNearWithin (scanSlots),
  // handed to f in order (cell by cell, by index within a cell). In a dense grid those cells' slots
  // are contiguous and are scanned as one range.
  template <class F>
  void scanRow(std::int64_t x, std::int64_t y, std::int64_t z0, std::int64_t z1, const Vec3& p, double r2,
               const Vec3& q, double far2, std::uint32_t lowest, F&& f) const {
    if (x < 0 || y < 0 || x >= g_[0] || y >= g_[1]) return;
    z0 = std::max<std::int64_t>(z0, 0), z1 = std::min<std::int64_t>(z1, g_[2] - 1);
    if (dense_) {
      if (z0 <= z1)
        scanSlotRange(start_[std::size_t(key({x, y, z0}))], start_[std::size_t(key({x, y, z1})) + 1], p, r2, q, far2,
                      lowest, f);
      return;
    }
    for (std::int64_t z = z0; z <= z1; ++z) {
      std::uint32_t begin, end;
      if (slots({x, y, z}, begin, end)) scanSlotRange(begin, end, p, r2, q, far2, lowest, f);
    }
  }
  template <class F>
  void scanSlotRange(std::uint32_t begin, std::uint32_t end, const Vec3& p, double r2, const Vec3& q, double far2,
                     std::uint32_t lowest, F&& f) const {
    if (begin >= end) return;
    const std::size_t m = order_.size();
    const double* second = has_second_ ? pos_.data() + 3 * m : nullptr;
    const SlotScan scan{pos_.data(),
                        pos_.data() + m,
                        pos_.data() + 2 * m,
                        second,
                        second ? second + m : nullptr,
                        second ? second + 2 * m : nullptr,
                        order_.data(),
                        second && far2 > 0};
    std::uint32_t hit[kScanChunk + 8];
    for (std::uint32_t k0 = begin; k0 < end; k0 += kScanChunk) {
      const std::uint32_t found = scanSlots(scan, k0, std::min(end, k0 + kScanChunk), p, r2, q, far2, lowest, hit);
      for (std::uint32_t t = 0; t < found; ++t) f(hit[t]);
    }
  }
  // The slots [begin, end) of order_ that cell q holds; false for a cell outside the grid or empty.
  bool slots(const std::array<std::int64_t, 3>& q, std::uint32_t& begin, std::uint32_t& end) const {
    if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= g_[0] || q[1] >= g_[1] || q[2] >= g_[2]) return false;
    if (dense_) {
      begin = start_[std::size_t(key(q))], end = start_[std::size_t(key(q)) + 1];
      return begin < end;
    }
    auto it = ranges_.find(key(q));
    if (it == ranges_.end()) return false;
    begin = it->second.first, end = it->second.second;
    return true;
  }
  std::array<std::int64_t, 3> cellOf(const Vec3& p) const {
    const Vec3 q = (p - box_.min) / cell_;
    return {std::clamp<std::int64_t>(std::int64_t(q.x()), 0, g_[0] - 1),
            std::clamp<std::int64_t>(std::int64_t(q.y()), 0, g_[1] - 1),
            std::clamp<std::int64_t>(std::int64_t(q.z()), 0, g_[2] - 1)};
  }
  std::int64_t key(const std::array<std::int64_t, 3>& c) const { return (c[0] * g_[1] + c[1]) * g_[2] + c[2]; }

  double cell_;
  mesh::Aabb box_;
  std::array<std::int64_t, 3> g_{};
  bool dense_ = false;
  std::vector<std::uint32_t> order_; // point indices by cell
  std::vector<double> pos_;          // their positions as columns x, y, z, then their second ones
  bool has_second_ = false;
  std::vector<std::uint32_t> start_;                                                 // dense: cell -> first slot
  std::unordered_map<std::int64_t, std::pair<std::uint32_t, std::uint32_t>> ranges_; // sparse: cell -> [begin, end)
};

} // namespace cleave::sim::detail

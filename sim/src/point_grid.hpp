// A uniform cell grid over points for fixed-radius neighbour searches (bonds, contact). Internal.
#pragma once

#include <cleave/sim/bonds.hpp>

#include <algorithm>
#include <array>
#include <span>
#include <unordered_map>
#include <vector>

namespace cleave::sim::detail {

/// Points bucketed by cell, by increasing index within a cell (deterministic). A grid of up to
/// 16 cells per point (plus 2^16) is a dense table filled by a counting sort (4 bytes per cell); a
/// sparser one (pieces flown far apart) keeps only its occupied cells in a hash map.
class PointGrid {
public:
  /// Precondition: cell > 0, points finite.
  PointGrid(std::span<const Vec3> points, double cell) : cell_(cell) {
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
      gather(points);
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
    gather(points);
  }

  /// Calls f(j) for every point j in the 27 cells around p (p itself included if it is one of them),
  /// cell by cell in a fixed order, by increasing index within a cell.
  template <class F> void forNear(const Vec3& p, F&& f) const {
    const auto c = cellOf(p);
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          std::uint32_t begin, end;
          if (!slots({c[0] + dx, c[1] + dy, c[2] + dz}, begin, end)) continue;
          for (std::uint32_t k = begin; k < end; ++k) f(order_[k]);
        }
  }

  /// Calls f(j) once for every j within distance √r2 of point i (at p, one of the grid's points) that
  /// lies in the same or an adjacent cell, over half of the 27-cell stencil: each such pair is met
  /// from exactly one of its two ends. Distances are to the positions the grid was built from, kept
  /// in cell order so the scan reads them contiguously. Order: fixed, as forNear.
  template <class F> void forNearOnceWithin(std::uint32_t i, const Vec3& p, double r2, F&& f) const {
    const auto c = cellOf(p);
    for (std::int64_t dx = 0; dx <= 1; ++dx)
      for (std::int64_t dy = dx ? -1 : 0; dy <= 1; ++dy)
        for (std::int64_t dz = (dx || dy) ? -1 : 0; dz <= 1; ++dz) {
          std::uint32_t begin, end;
          if (!slots({c[0] + dx, c[1] + dy, c[2] + dz}, begin, end)) continue;
          const bool own = !dx && !dy && !dz;
          for (std::uint32_t k = begin; k < end; ++k) {
            const double ddx = pos_[3 * k] - p.x(), ddy = pos_[3 * k + 1] - p.y(), ddz = pos_[3 * k + 2] - p.z();
            if (ddx * ddx + ddy * ddy + ddz * ddz < r2 && (!own || order_[k] > i)) f(order_[k]);
          }
        }
  }

private:
  void gather(std::span<const Vec3> points) {
    pos_.resize(3 * order_.size());
    for (std::size_t k = 0; k < order_.size(); ++k)
      for (int a = 0; a < 3; ++a) pos_[3 * k + a] = points[order_[k]][a];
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
  std::vector<std::uint32_t> order_;                                                 // point indices by cell
  std::vector<double> pos_;                                                          // their positions, x y z
  std::vector<std::uint32_t> start_;                                                 // dense: cell -> first slot
  std::unordered_map<std::int64_t, std::pair<std::uint32_t, std::uint32_t>> ranges_; // sparse: cell -> [begin, end)
};

} // namespace cleave::sim::detail

// A uniform cell grid over points for fixed-radius neighbour searches (bonds, contact). Internal.
#pragma once

#include <cleave/sim/bonds.hpp>

#include <algorithm>
#include <array>
#include <span>
#include <unordered_map>
#include <vector>

namespace cleave::sim::detail {

class PointGrid {
public:
  /// Points sorted by cell (ties by index: deterministic). Precondition: cell > 0, points finite.
  PointGrid(std::span<const Vec3> points, double cell) : cell_(cell) {
    for (const Vec3& p : points) box_.extend(p);
    const Vec3 ext = box_.extent();
    g_ = {std::int64_t(ext.x() / cell) + 1, std::int64_t(ext.y() / cell) + 1, std::int64_t(ext.z() / cell) + 1};
    order_.resize(points.size());
    for (std::uint32_t i = 0; i < points.size(); ++i) order_[i] = {key(cellOf(points[i])), i};
    std::sort(order_.begin(), order_.end());
    for (std::uint32_t k = 0; k < order_.size();) {
      std::uint32_t e = k;
      while (e < order_.size() && order_[e].first == order_[k].first) ++e;
      ranges_[order_[k].first] = {k, e};
      k = e;
    }
  }

  /// Calls f(j) for every point j in the 27 cells around p (p itself included if it is one of them),
  /// cell by cell in a fixed order, by increasing index within a cell.
  template <class F> void forNear(const Vec3& p, F&& f) const {
    const auto c = cellOf(p);
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const std::array<std::int64_t, 3> q = {c[0] + dx, c[1] + dy, c[2] + dz};
          if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= g_[0] || q[1] >= g_[1] || q[2] >= g_[2]) continue;
          auto it = ranges_.find(key(q));
          if (it == ranges_.end()) continue;
          for (std::uint32_t k = it->second.first; k < it->second.second; ++k) f(order_[k].second);
        }
  }

private:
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
  std::vector<std::pair<std::int64_t, std::uint32_t>> order_;
  std::unordered_map<std::int64_t, std::pair<std::uint32_t, std::uint32_t>> ranges_; // cell -> [begin, end)
};

} // namespace cleave::sim::detail

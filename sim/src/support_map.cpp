#include "support_map.hpp"

#include <algorithm>
#include <cmath>

namespace cleave::sim::detail {

SupportMap::SupportMap(std::vector<Vec3> points, const std::vector<std::vector<std::uint32_t>>& neighbours)
    : points_(std::move(points)) {
  const std::size_t n = points_.size();
  offset_.assign(n + 1, 0);
  for (std::size_t i = 0; i < n && i < neighbours.size(); ++i) {
    for (std::uint32_t j : neighbours[i])
      if (j < n && j != i) neighbour_.push_back(j);
    offset_[i + 1] = std::uint32_t(neighbour_.size());
  }
  for (std::size_t i = neighbours.size(); i < n; ++i) offset_[i + 1] = offset_[i];
  for (int axis = 0; axis < 3; ++axis)
    for (int negative = 0; negative < 2; ++negative)
      for (int a = 0; a < kCells; ++a)
        for (int b = 0; b < kCells; ++b) {
          Vec3 d = Vec3::Zero();
          d[axis] = negative ? -1 : 1;
          d[(axis + 1) % 3] = (a + 0.5) * 2.0 / kCells - 1;
          d[(axis + 2) % 3] = (b + 0.5) * 2.0 / kCells - 1;
          std::uint32_t best = 0;
          for (std::uint32_t i = 1; i < n; ++i)
            if (points_[i].dot(d) > points_[best].dot(d)) best = i;
          start_[std::size_t(cell(axis, negative, a, b))] = best;
        }
}

std::uint32_t SupportMap::farthest(const Vec3& d) const {
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (std::abs(d[k]) > std::abs(d[axis])) axis = k;
  const double major = std::abs(d[axis]);
  std::uint32_t at = 0;
  if (major > 0) {
    // The cube face the direction leaves through, and its cell there (a NaN lands in a cell too).
    auto slot = [&](double t) {
      const double s = (t / major + 1) * 0.5 * kCells;
      return s >= 1 ? std::min(int(s), kCells - 1) : 0;
    };
    at = start_[std::size_t(cell(axis, d[axis] < 0, slot(d[(axis + 1) % 3]), slot(d[(axis + 2) % 3])))];
  }
  double best = points_[at].dot(d);
  // Steepest ascent: each step strictly increases the distance, so the climb ends.
  for (;;) {
    std::uint32_t next = at;
    for (std::uint32_t k = offset_[at]; k < offset_[at + 1]; ++k) {
      const double t = points_[neighbour_[k]].dot(d);
      if (t > best) best = t, next = neighbour_[k];
    }
    if (next == at) return at;
    at = next;
  }
}

} // namespace cleave::sim::detail

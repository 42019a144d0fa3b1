#include <cleave/volume/winding_number.hpp>
#include <cleave/mesh/solid_angle.hpp>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace cleave::volume {

namespace {

constexpr int kMaxDepth = 64; // median splits of up to 2^32 triangles never get this deep

} // namespace

WindingNumber::WindingNumber(const mesh::TriangleMesh& mesh, const WindingNumberOptions& options)
    : vertices_(mesh.vertices), triangles_(mesh.triangles), options_(options) {
  options_.leaf_size = std::max(1, options_.leaf_size);
  order_.resize(triangles_.size());
  centroid_.resize(triangles_.size());
  for (std::uint32_t t = 0; t < triangles_.size(); ++t) {
    order_[t] = t;
    const auto& tri = triangles_[t];
    centroid_[t] = (vertices_[tri[0]] + vertices_[tri[1]] + vertices_[tri[2]]) / 3.0;
  }
  if (!triangles_.empty()) {
    nodes_.reserve(2 * triangles_.size() / options_.leaf_size + 2);
    build(0, static_cast<std::uint32_t>(triangles_.size()), 0);
  }
}

std::uint32_t WindingNumber::build(std::uint32_t first, std::uint32_t count, int depth) {
  const std::uint32_t id = static_cast<std::uint32_t>(nodes_.size());
  nodes_.emplace_back();
  Node node;
  double area = 0;
  Vec3 weighted = Vec3::Zero();
  mesh::Aabb box;
  for (std::uint32_t k = first; k < first + count; ++k) {
    const auto& tri = triangles_[order_[k]];
    const Vec3 n = 0.5 * (vertices_[tri[1]] - vertices_[tri[0]]).cross(vertices_[tri[2]] - vertices_[tri[0]]);
    const double a = n.norm();
    node.area_normal += n;
    area += a;
    weighted += a * centroid_[order_[k]];
    box.extend(centroid_[order_[k]]);
  }
  node.center = area > 0 ? Vec3(weighted / area) : box.center();
  for (std::uint32_t k = first; k < first + count; ++k)
    for (std::uint32_t v : triangles_[order_[k]]) node.radius = std::max(node.radius, (vertices_[v] - node.center).norm());
  if (count <= static_cast<std::uint32_t>(options_.leaf_size) || depth >= kMaxDepth) {
    node.first = first;
    node.count = count;
    nodes_[id] = node;
    return id;
  }
  int axis = 0;
  box.extent().maxCoeff(&axis);
  const std::uint32_t half = count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + first + half, order_.begin() + first + count,
                   [&](std::uint32_t a, std::uint32_t b) {
                     return centroid_[a][axis] != centroid_[b][axis] ? centroid_[a][axis] < centroid_[b][axis] : a < b;
                   });
  node.left = build(first, half, depth + 1);
  node.right = build(first + half, count - half, depth + 1);
  nodes_[id] = node;
  return id;
}

double WindingNumber::operator()(const Vec3& p) const {
  if (nodes_.empty()) return 0;
  double omega = 0;
  std::uint32_t stack[2 * kMaxDepth + 2];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    const Vec3 d = node.center - p;
    const double dist = d.norm();
    if (dist > options_.beta * node.radius) {
      // Far field: a dipole of moment area_normal at the centre subtends d·N / |d|³ steradians.
      omega += d.dot(node.area_normal) / (dist * dist * dist);
    } else if (node.count > 0) {
      for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
        const auto& tri = triangles_[order_[k]];
        omega += mesh::solidAngle(vertices_[tri[0]] - p, vertices_[tri[1]] - p, vertices_[tri[2]] - p);
      }
    } else {
      stack[top++] = node.left;
      stack[top++] = node.right;
    }
  }
  return omega / (4.0 * std::numbers::pi);
}

void WindingNumber::evaluate(std::span<const Vec3> points, std::span<double> out) const {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) out[i] = (*this)(points[i]);
  });
}

} // namespace cleave::volume

#include <cleave/volume/winding_number.hpp>
#include <cleave/mesh/solid_angle.hpp>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace cleave::volume {

namespace {

// A sum of angles atan2(y, x) kept as the product z of the complex numbers x + i y and the number of
// whole turns its argument has wrapped, so that only total() calls atan2. Each factor's angle is in
// (−π, π]; multiplying by it wraps the product's argument past π exactly when both angles are in
// (0, π] and the product lands below the real axis (or on the positive one), and past −π when both
// are in (−π, 0) and it lands above (or on the negative one). The decision reads the computed product
// itself, so the count agrees with the argument total() takes, and the rounding is that of the
// products (a few ulps per factor). The product is rescaled by powers of two, which keeps its
// argument exactly, whenever it leaves [2^-400, 2^400].
class AngleSum {
public:
  void add(const std::array<double, 2>& f) { // {x, y}: the factor x + i y
    const double x = f[0], y = f[1];
    if (x == 0 && y == 0) return; // atan2(0, 0) = 0
    const double re = re_ * x - im_ * y, im = re_ * y + im_ * x;
    const bool upper = im_ > 0 || (im_ == 0 && re_ < 0), f_upper = y > 0 || (y == 0 && x < 0);
    if (upper && f_upper && (im < 0 || (im == 0 && re > 0)))
      ++turns_;
    else if (im_ < 0 && y < 0 && (im > 0 || (im == 0 && re < 0)))
      --turns_;
    re_ = re, im_ = im;
    const double size = std::max(std::abs(re_), std::abs(im_));
    if (size > 0x1p400 || size < 0x1p-400) {
      const int e = std::ilogb(size);
      re_ = std::scalbn(re_, -e), im_ = std::scalbn(im_, -e);
    }
  }
  double total() const { return std::atan2(im_, re_) + 2.0 * std::numbers::pi * double(turns_); }

private:
  double re_ = 1, im_ = 0;
  long turns_ = 0;
};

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
    moments_.reserve(nodes_.capacity());
    build(0, static_cast<std::uint32_t>(triangles_.size()), 0);
  }
  corners_.resize(triangles_.size());
  for (std::size_t k = 0; k < order_.size(); ++k) {
    const auto& tri = triangles_[order_[k]];
    corners_[k] = {vertices_[tri[0]], vertices_[tri[1]], vertices_[tri[2]]};
  }
  vertices_ = {};
  triangles_ = {};
  order_ = {};
  centroid_ = {};
}

std::uint32_t WindingNumber::build(std::uint32_t first, std::uint32_t count, int depth) {
  const std::uint32_t id = static_cast<std::uint32_t>(nodes_.size());
  nodes_.emplace_back();
  moments_.emplace_back();
  Node node;
  Moments mo;
  double area = 0;
  Vec3 weighted = Vec3::Zero();
  mesh::Aabb box;
  for (std::uint32_t k = first; k < first + count; ++k) {
    const auto& tri = triangles_[order_[k]];
    const Vec3 n = 0.5 * (vertices_[tri[1]] - vertices_[tri[0]]).cross(vertices_[tri[2]] - vertices_[tri[0]]);
    const double a = n.norm();
    mo.area_normal += n;
    area += a;
    weighted += a * centroid_[order_[k]];
    box.extend(centroid_[order_[k]]);
  }
  node.center = area > 0 ? Vec3(weighted / area) : box.center();
  for (std::uint32_t k = first; k < first + count; ++k) {
    const auto& tri = triangles_[order_[k]];
    const Vec3 n = 0.5 * (vertices_[tri[1]] - vertices_[tri[0]]).cross(vertices_[tri[2]] - vertices_[tri[0]]);
    const Vec3 yc = centroid_[order_[k]] - node.center;
    mo.spread += yc * n.transpose();
    // ∫_T y yᵀ dA = A/12 (Σ_corners y_v y_vᵀ + 9 y_c y_cᵀ) for a flat triangle; times the unit normal.
    mesh::Mat3 moment = 9.0 * yc * yc.transpose();
    for (std::uint32_t v : tri) {
      const Vec3 y = vertices_[v] - node.center;
      moment += y * y.transpose();
    }
    for (int i = 0; i < 3; ++i) mo.second[i] += (n[i] / 12.0) * moment;
    for (std::uint32_t v : tri) node.radius = std::max(node.radius, (vertices_[v] - node.center).norm());
  }
  if (count <= static_cast<std::uint32_t>(options_.leaf_size) || depth >= kMaxDepth) {
    node.first = first;
    node.count = count;
    nodes_[id] = node;
    moments_[id] = mo;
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
  moments_[id] = mo;
  return id;
}

double WindingNumber::at(const Vec3& p, double beta) const {
  if (nodes_.empty()) return 0;
  double omega = 0;
  // The near field's solid angles, 2 atan2(num, den) each, summed as the argument of the product of
  // the complex numbers den + i num (one atan2 at the end instead of one per triangle).
  AngleSum near;
  std::uint32_t stack[2 * kMaxDepth + 2];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const std::uint32_t id = stack[--top];
    const Node& node = nodes_[id];
    const Vec3 d = node.center - p;
    const double dist = d.norm();
    if (dist > beta * node.radius) {
      // Far field: expand the kernel K(r) = r / |r|³ of ∫ K(x − p)·n dA about the node centre,
      // K(d + y) ≈ K(d) + J(d) y with J = 1/|d|³ − 3 d dᵀ/|d|⁵; the y-term integrates to tr(J S), S = spread.
      // The second derivative H_ijk = −3 (δ_ij d_k + δ_ik d_j + δ_jk d_i)/|d|⁵ + 15 d_i d_j d_k/|d|⁷
      // contracts with T_ijk = Σ n_i ∫ y_j y_k dA to the next term, with a factor 1/2.
      const Moments& mo = moments_[id];
      const double inv2 = 1.0 / (dist * dist), inv3 = inv2 / dist, inv5 = inv3 * inv2, inv7 = inv5 * inv2;
      double cross_terms = 0, trace_terms = 0, cubic = 0;
      for (int i = 0; i < 3; ++i) {
        cross_terms += mo.second[i].row(i).dot(d);
        trace_terms += d[i] * mo.second[i].trace();
        cubic += d[i] * d.dot(mo.second[i] * d);
      }
      omega += d.dot(mo.area_normal) * inv3 + mo.spread.trace() * inv3 - 3.0 * d.dot(mo.spread * d) * inv5 +
               0.5 * (-3.0 * inv5 * (2.0 * cross_terms + trace_terms) + 15.0 * inv7 * cubic);
    } else if (node.count > 0) {
      for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
        const auto& tri = corners_[k];
        const Vec3 a = tri[0] - p, b = tri[1] - p, c = tri[2] - p;
        near.add(mesh::solidAngleTangent(a, b, c));
      }
    } else {
      stack[top++] = node.left;
      stack[top++] = node.right;
    }
  }
  return (omega + 2.0 * near.total()) / (4.0 * std::numbers::pi);
}

void WindingNumber::evaluate(std::span<const Vec3> points, std::span<double> out) const {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 64),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i) out[i] = (*this)(points[i]);
                    });
}

} // namespace cleave::volume

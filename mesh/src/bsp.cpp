#include <cleave/mesh/clip.hpp>

#include <algorithm>
#include <cmath>

namespace cleave::mesh {

struct TriangleBsp::Impl {
  struct Node {
    Aabb box;
    std::uint32_t first = 0, count = 0; ///< range in `order` (every node, leaf or not)
    std::int32_t left = -1, right = -1; ///< children; -1 for a leaf
  };
  const TriangleMesh* mesh = nullptr;
  std::vector<std::uint32_t> order;
  std::vector<Node> nodes;
  std::vector<Vec3> centroid;
  int leaf_size = 8;

  std::int32_t build(std::uint32_t first, std::uint32_t count, int depth) {
    const std::int32_t id = std::int32_t(nodes.size());
    nodes.emplace_back();
    Node node;
    node.first = first;
    node.count = count;
    Aabb centres;
    for (std::uint32_t k = first; k < first + count; ++k) {
      for (std::uint32_t v : mesh->triangles[order[k]]) node.box.extend(mesh->vertices[v]);
      centres.extend(centroid[order[k]]);
    }
    if (count > std::uint32_t(leaf_size) && depth < 60) {
      int axis = 0;
      centres.extent().maxCoeff(&axis);
      const std::uint32_t half = count / 2;
      std::nth_element(order.begin() + first, order.begin() + first + half, order.begin() + first + count,
                       [&](std::uint32_t a, std::uint32_t b) {
                         return centroid[a][axis] != centroid[b][axis] ? centroid[a][axis] < centroid[b][axis] : a < b;
                       });
      node.left = build(first, half, depth + 1);
      node.right = build(first + half, count - half, depth + 1);
    }
    nodes[id] = node;
    return id;
  }
};

TriangleBsp::TriangleBsp(const TriangleMesh& mesh, int leaf_size) : impl_(std::make_unique<Impl>()) {
  impl_->mesh = &mesh;
  impl_->leaf_size = std::max(1, leaf_size);
  const std::size_t n = mesh.triangleCount();
  impl_->order.resize(n);
  impl_->centroid.resize(n);
  for (std::uint32_t t = 0; t < n; ++t) {
    impl_->order[t] = t;
    const Triangle& tri = mesh.triangles[t];
    impl_->centroid[t] = (mesh.vertices[tri[0]] + mesh.vertices[tri[1]] + mesh.vertices[tri[2]]) / 3.0;
  }
  if (n > 0) impl_->build(0, std::uint32_t(n), 0);
  impl_->centroid = {};
}

TriangleBsp::TriangleBsp(TriangleBsp&&) noexcept = default;
TriangleBsp::~TriangleBsp() = default;
std::size_t TriangleBsp::nodeCount() const { return impl_->nodes.size(); }
const TriangleMesh& TriangleBsp::mesh() const { return *impl_->mesh; }

void TriangleBsp::query(const ConvexCell& cell, double snap, std::vector<std::uint32_t>& whole,
                        std::vector<std::uint32_t>& straddling) const {
  whole.clear();
  straddling.clear();
  if (impl_->nodes.empty()) return;
  const TriangleMesh& m = *impl_->mesh;
  const std::size_t np = cell.planes.size();
  std::vector<std::int32_t> stack{0};
  std::vector<double> d(3 * np);
  while (!stack.empty()) {
    const Impl::Node& node = impl_->nodes[stack.back()];
    stack.pop_back();
    // The node's box against each plane: its farthest corners along the normal.
    const Vec3 c = node.box.center(), e = 0.5 * node.box.extent();
    bool outside = false, inside = true;
    for (const Plane& p : cell.planes) {
      const double dc = p.signedDistance(c), r = p.normal.cwiseAbs().dot(e);
      if (dc - r > snap) {
        outside = true;
        break;
      }
      if (dc + r >= -snap) inside = false;
    }
    if (outside) continue;
    if (inside) {
      whole.insert(whole.end(), impl_->order.begin() + node.first, impl_->order.begin() + node.first + node.count);
      continue;
    }
    if (node.left >= 0) {
      stack.push_back(node.right);
      stack.push_back(node.left);
      continue;
    }
    for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
      const std::uint32_t t = impl_->order[k];
      const Triangle& tri = m.triangles[t];
      bool all_inside = true, out = false;
      for (const Plane& p : cell.planes) {
        int below = 0, above = 0;
        for (std::uint32_t v : tri) {
          const double dv = p.signedDistance(m.vertices[v]);
          below += dv < -snap;
          above += dv > snap;
        }
        if (below == 0 && above > 0) {
          out = true; // at most touching the plane from outside
          break;
        }
        if (below < 3) all_inside = false;
      }
      if (out) continue;
      (all_inside ? whole : straddling).push_back(t);
    }
  }
}

} // namespace cleave::mesh

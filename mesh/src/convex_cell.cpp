#include <cleave/mesh/voronoi.hpp>

#include <Eigen/LU>

#include <cmath>

namespace cleave::mesh {

ConvexCell ConvexCell::box(const Vec3& min, const Vec3& max) {
  ConvexCell c;
  for (int a = 0; a < 3; ++a) {
    c.planes.push_back({Vec3::Unit(a), max[a]});
    c.planes.push_back({-Vec3::Unit(a), -min[a]});
  }
  return c;
}

namespace {

// The point on three planes, from their sorted indices so that every face that meets there computes
// the same bits. Returns false when the planes are (nearly) dependent.
bool corner(const ConvexCell& cell, const std::array<std::uint32_t, 3>& k, Vec3& out) {
  Mat3 a;
  Vec3 b;
  for (int r = 0; r < 3; ++r) {
    a.row(r) = cell.planes[k[r]].normal.transpose();
    b[r] = cell.planes[k[r]].offset;
  }
  const double det = a.determinant();
  if (!(std::abs(det) > 1e-12)) return false;
  out = a.partialPivLu().solve(b);
  return out.allFinite();
}

struct Corner {
  Vec3 p;
  std::array<std::int64_t, 3> planes; // -1 for the initial square's sides
};

} // namespace

CellPolytope makePolytope(const ConvexCell& cell, double snap) {
  CellPolytope out;
  out.cell = cell;
  const std::size_t n = cell.planes.size();
  double reach = 1;
  for (const Plane& p : cell.planes) reach = std::max(reach, std::abs(p.offset));
  reach *= 4;
  for (std::uint32_t j = 0; j < n; ++j) {
    const Plane& pj = cell.planes[j];
    // A square on plane j, larger than any bounded cell of these planes.
    const Vec3 u = pj.normal.unitOrthogonal(), v = pj.normal.cross(u);
    const Vec3 o = pj.normal * pj.offset;
    std::vector<Corner> poly;
    std::vector<std::int64_t> support; // edge i: the plane it lies on besides j (-1: the square)
    const double s[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
    for (auto& c : s) poly.push_back({o + reach * (c[0] * u + c[1] * v), {-1, -1, -1}});
    support.assign(4, -1);
    bool redundant = false;
    for (std::uint32_t k = 0; k < n && !poly.empty(); ++k) {
      if (k == j) continue;
      const Plane& pk = cell.planes[k];
      if (pk.normal.dot(pj.normal) > 1 - 1e-15 && std::abs(pk.offset - pj.offset) <= snap) {
        // The same plane twice: the later copy has no face of its own.
        if (k < j) redundant = true;
        continue;
      }
      std::vector<double> d(poly.size());
      for (std::size_t i = 0; i < poly.size(); ++i) {
        const auto& pl = poly[i].planes;
        d[i] = (pl[0] == k || pl[1] == k || pl[2] == k) ? 0.0 : pk.signedDistance(poly[i].p);
        if (std::abs(d[i]) <= snap) d[i] = 0;
      }
      std::vector<Corner> next;
      std::vector<std::int64_t> next_support;
      for (std::size_t i = 0; i < poly.size(); ++i) {
        const std::size_t i1 = (i + 1) % poly.size();
        if (d[i] <= 0) {
          next.push_back(poly[i]);
          // A corner on k whose edge leaves the cell: the edge to where the polygon comes back runs along k.
          next_support.push_back(d[i] == 0 && d[i1] > 0 ? std::int64_t(k) : support[i]);
        }
        if ((d[i] < 0 && d[i1] > 0) || (d[i] > 0 && d[i1] < 0)) {
          Corner c;
          c.planes = {std::int64_t(j), support[i], std::int64_t(k)};
          bool solved = false;
          if (support[i] >= 0) {
            std::array<std::uint32_t, 3> key = {j, std::uint32_t(support[i]), k};
            std::sort(key.begin(), key.end());
            solved = corner(cell, key, c.p);
          }
          if (!solved) c.p = poly[i].p + (poly[i1].p - poly[i].p) * (d[i] / (d[i] - d[i1]));
          next.push_back(c);
          // Leaving the cell: the new edge runs along k. Coming back: along the old edge's support.
          next_support.push_back(d[i] < 0 ? std::int64_t(k) : support[i]);
        }
      }
      poly = std::move(next);
      support = std::move(next_support);
    }
    if (redundant || poly.size() < 3) continue;
    CellFace face;
    face.plane = j;
    for (std::size_t i = 0; i < poly.size(); ++i) {
      const std::size_t i1 = (i + 1) % poly.size();
      if ((poly[i1].p - poly[i].p).norm() <= snap) continue; // several planes through one corner
      if (support[i] < 0) {
        face.corners.clear();
        break; // an edge of the initial square survived: the cell is unbounded
      }
      std::array<std::uint32_t, 3> key{};
      std::array<std::int64_t, 3> pl = poly[i].planes;
      std::sort(pl.begin(), pl.end());
      for (int r = 0; r < 3; ++r) key[r] = pl[r] < 0 ? std::uint32_t(-1) : std::uint32_t(pl[r]);
      face.corners.push_back(poly[i].p);
      face.corner_planes.push_back(key);
      face.edge_planes.push_back(std::uint32_t(support[i]));
    }
    if (face.corners.size() < 3) continue;
    Vec3 area = Vec3::Zero();
    for (std::size_t i = 0; i < face.corners.size(); ++i)
      area += face.corners[i].cross(face.corners[(i + 1) % face.corners.size()]);
    face.area = 0.5 * area.dot(pj.normal);
    if (!(face.area > snap * snap)) continue;
    for (const Vec3& p : face.corners) out.bounds.extend(p);
    out.faces.push_back(std::move(face));
  }
  double v6 = 0;
  for (const CellFace& f : out.faces)
    for (std::size_t i = 1; i + 1 < f.corners.size(); ++i) v6 += f.corners[0].dot(f.corners[i].cross(f.corners[i + 1]));
  out.volume = v6 / 6.0;
  if (!(out.volume > 0)) {
    out.faces.clear();
    out.volume = 0;
    out.bounds = Aabb{};
  }
  return out;
}

} // namespace cleave::mesh

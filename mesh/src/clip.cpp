#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/tolerances.hpp>

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <Eigen/LU>

#include <algorithm>
#include <string>
#include <cmath>
#include <unordered_map>

namespace cleave::mesh {

ClipTolerances ClipTolerances::forBounds(const Aabb& object) {
  const double d = object.diagonal();
  ClipTolerances t;
  // Far below any feature and far above the rounding of a plane evaluation at this size.
  t.snap = 1e-9 * d;
  // Off the plane only as far as it takes to see a face of the mesh lying on the plane from the right
  // side; any farther and a surface grazing the plane could be crossed.
  t.probe = 1e-11 * d;
  t.weld = 1e-9 * d;
  return t;
}

namespace {

// A symbolic vertex: what it is the intersection of. Equal keys are the same point in every polygon.
enum Kind : std::uint32_t { kVertex, kEdgePlane, kTrianglePlanes, kCorner, kExtra };
struct Key {
  std::uint32_t kind, a, b, c;
  bool operator==(const Key&) const = default;
};
struct KeyHash {
  std::size_t operator()(const Key& k) const {
    std::uint64_t h = k.kind;
    for (std::uint32_t x : {k.a, k.b, k.c}) h = (h ^ x) * 0x9E3779B97F4A7C15ull;
    return std::size_t(h ^ (h >> 29));
  }
};

// An edge of a polygon being clipped lies on a mesh edge (u, v) or on the triangle's cut by a plane.
struct Support {
  std::int32_t plane = -1; ///< >= 0: the triangle ∩ this plane
  std::uint32_t u = 0, v = 0;
};

constexpr std::uint32_t kNoId = 0xffffffffu;
struct VertexInfo {
  std::uint32_t id = kNoId; ///< the symbolic vertex; kNoId for points CGAL adds where constraints cross
};
using K2 = CGAL::Exact_predicates_inexact_constructions_kernel;
using Vb = CGAL::Triangulation_vertex_base_with_info_2<VertexInfo, K2>;
using Fb0 = CGAL::Constrained_triangulation_face_base_2<K2>;
using Fb = CGAL::Triangulation_face_base_with_info_2<std::int32_t, K2, Fb0>;
using Tds2 = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<K2, Tds2, CGAL::Exact_predicates_tag>;

class CellClipper {
public:
  CellClipper(const TriangleBsp& bsp, const CellPolytope& poly, const WindingFunction& winding,
              const ClipTolerances& tol, double uv_scale)
      : m_(bsp.mesh()), bsp_(bsp), poly_(poly), planes_(poly.cell.planes), winding_(winding), tol_(tol),
        uv_scale_(uv_scale > 0 ? uv_scale : 1.0), segments_(planes_.size()) {}

  Fragment run(ClipReport& report) {
    std::vector<std::uint32_t> whole, straddling;
    bsp_.query(poly_.cell, tol_.snap, whole, straddling);
    report.whole_triangles = whole.size();
    for (std::uint32_t t : whole) {
      const Triangle& tri = m_.triangles[t];
      addTriangle({vertexId(tri[0]), vertexId(tri[1]), vertexId(tri[2])}, m_.source[t], false, 0);
    }
    for (std::uint32_t t : straddling)
      if (clipTriangle(t)) ++report.clipped_triangles;
    collectEdgeSplits();
    const std::size_t before_caps = tris_.size();
    for (const CellFace& face : poly_.faces) cap(face);
    report.cap_triangles = tris_.size() - before_caps;
    return assemble(report);
  }

private:
  // --- symbolic vertices -------------------------------------------------------------------------
  std::uint32_t idFor(const Key& key, const Vec3& p, std::array<std::int32_t, 3> on) {
    const auto [it, fresh] = ids_.try_emplace(key, std::uint32_t(pos_.size()));
    if (fresh) {
      pos_.push_back(p);
      on_.push_back(on);
    }
    return it->second;
  }
  std::uint32_t vertexId(std::uint32_t v) { return idFor({kVertex, v, 0, 0}, m_.vertices[v], {-1, -1, -1}); }

  // Signed distance of a vertex to plane k, 0 on the planes that define it and within snap.
  double dist(std::uint32_t id, std::size_t k) const {
    const auto& on = on_[id];
    if (on[0] == std::int32_t(k) || on[1] == std::int32_t(k) || on[2] == std::int32_t(k)) return 0;
    const double d = planes_[k].signedDistance(pos_[id]);
    return std::abs(d) <= tol_.snap ? 0.0 : d;
  }

  std::uint32_t crossing(std::uint32_t t, const Support& s, std::uint32_t k, const Vec3& p0, const Vec3& p1, double d0,
                         double d1) {
    if (s.plane < 0) {
      // The mesh edge (u, v) on plane k, from its own ends in a fixed order.
      const std::uint32_t a = std::min(s.u, s.v), b = std::max(s.u, s.v);
      const Vec3& A = m_.vertices[a];
      const Vec3& B = m_.vertices[b];
      const double da = planes_[k].signedDistance(A), db = planes_[k].signedDistance(B);
      double f = da != db ? da / (da - db) : 0.5;
      f = std::clamp(f, 0.0, 1.0);
      return idFor({kEdgePlane, a, b, k}, A + f * (B - A), {std::int32_t(k), -1, -1});
    }
    // The triangle t on planes j and k.
    const std::uint32_t j = std::uint32_t(s.plane), lo = std::min(j, k), hi = std::max(j, k);
    const Key key{kTrianglePlanes, t, lo, hi};
    if (auto it = ids_.find(key); it != ids_.end()) return it->second;
    const Triangle& tri = m_.triangles[t];
    const Vec3 n = (m_.vertices[tri[1]] - m_.vertices[tri[0]]).cross(m_.vertices[tri[2]] - m_.vertices[tri[0]]);
    Mat3 a;
    a.row(0) = n.transpose();
    a.row(1) = planes_[lo].normal.transpose();
    a.row(2) = planes_[hi].normal.transpose();
    const Vec3 rhs(n.dot(m_.vertices[tri[0]]), planes_[lo].offset, planes_[hi].offset);
    Vec3 p;
    const double det = a.determinant();
    if (std::abs(det) > 1e-12 * n.norm()) p = a.partialPivLu().solve(rhs);
    if (!(std::abs(det) > 1e-12 * n.norm()) || !p.allFinite()) p = p0 + (p1 - p0) * (d0 / (d0 - d1));
    return idFor(key, p, {std::int32_t(lo), std::int32_t(hi), -1});
  }

  // --- surface -----------------------------------------------------------------------------------
  bool clipTriangle(std::uint32_t t) {
    const Triangle& tri = m_.triangles[t];
    std::vector<std::uint32_t> poly = {vertexId(tri[0]), vertexId(tri[1]), vertexId(tri[2])};
    std::vector<Support> sup = {{-1, tri[0], tri[1]}, {-1, tri[1], tri[2]}, {-1, tri[2], tri[0]}};
    std::vector<double> d;
    std::vector<std::uint32_t> next;
    std::vector<Support> next_sup;
    bool cut = false;
    for (std::size_t k = 0; k < planes_.size() && poly.size() >= 3; ++k) {
      d.resize(poly.size());
      bool any_out = false, any_in = false;
      for (std::size_t i = 0; i < poly.size(); ++i) {
        d[i] = dist(poly[i], k);
        any_out |= d[i] > 0;
        any_in |= d[i] < 0;
      }
      if (!any_out) continue;
      if (!any_in) return false; // outside, or touching from outside
      cut = true;
      next.clear();
      next_sup.clear();
      for (std::size_t i = 0; i < poly.size(); ++i) {
        const std::size_t i1 = (i + 1) % poly.size();
        if (d[i] <= 0) {
          next.push_back(poly[i]);
          next_sup.push_back(d[i] == 0 && d[i1] > 0 ? Support{std::int32_t(k), 0, 0} : sup[i]);
        }
        if ((d[i] < 0 && d[i1] > 0) || (d[i] > 0 && d[i1] < 0)) {
          next.push_back(crossing(t, sup[i], std::uint32_t(k), pos_[poly[i]], pos_[poly[i1]], d[i], d[i1]));
          next_sup.push_back(d[i] < 0 ? Support{std::int32_t(k), 0, 0} : sup[i]);
        }
      }
      poly.swap(next);
      sup.swap(next_sup);
    }
    // Drop repeated corners (a crossing that fell on a kept vertex's key cannot happen; duplicates can
    // only come from the same key twice in a row).
    std::vector<std::uint32_t> clean;
    for (std::size_t i = 0; i < poly.size(); ++i)
      if (poly[i] != poly[(i + 1) % poly.size()]) clean.push_back(poly[i]);
    if (clean.size() < 3) return cut;
    // Wholly on one plane: a face of the mesh lying on the cell's face. The cap decides it.
    for (std::size_t k = 0; k < planes_.size(); ++k) {
      bool all_on = true;
      for (std::uint32_t id : clean) all_on = all_on && dist(id, k) == 0;
      if (all_on) return cut;
    }
    fan(clean, m_.source[t], false, 0);
    for (std::size_t i = 0; i < clean.size(); ++i) {
      const std::uint32_t a = clean[i], b = clean[(i + 1) % clean.size()];
      for (std::size_t k = 0; k < planes_.size(); ++k)
        if (dist(a, k) == 0 && dist(b, k) == 0) segments_[k].push_back({a, b});
    }
    return cut;
  }

  // Triangulates a convex polygon as a fan from the corner that keeps the thinnest triangle thickest.
  void fan(const std::vector<std::uint32_t>& poly, std::uint32_t source, bool is_cap, std::uint32_t plane) {
    const std::size_t n = poly.size();
    std::size_t best = 0;
    double best_area = -1;
    if (n > 3)
      for (std::size_t apex = 0; apex < n; ++apex) {
        double worst = std::numeric_limits<double>::infinity();
        for (std::size_t i = 1; i + 1 < n; ++i) {
          const Vec3& a = pos_[poly[apex]];
          const Vec3& b = pos_[poly[(apex + i) % n]];
          const Vec3& c = pos_[poly[(apex + i + 1) % n]];
          worst = std::min(worst, (b - a).cross(c - a).squaredNorm());
        }
        if (worst > best_area) best_area = worst, best = apex;
      }
    for (std::size_t i = 1; i + 1 < n; ++i)
      addTriangle({poly[best], poly[(best + i) % n], poly[(best + i + 1) % n]}, source, is_cap, plane);
  }

  void addTriangle(const Triangle& t, std::uint32_t source, bool is_cap, std::uint32_t plane) {
    tris_.push_back(t);
    src_.push_back(is_cap ? Fragment::kCapSource : source);
    cap_.push_back(is_cap ? 1 : 0);
    cap_plane_.push_back(plane);
  }

  // --- caps --------------------------------------------------------------------------------------
  // Every constraint end that lies on two planes meeting in an edge of the cell splits that edge, in
  // both faces alike.
  void collectEdgeSplits() {
    std::vector<char> seen(pos_.size(), 0);
    for (std::size_t k = 0; k < planes_.size(); ++k)
      for (const auto& [a, b] : segments_[k])
        for (std::uint32_t id : {a, b}) {
          if (seen[id]) continue;
          seen[id] = 1;
          std::vector<std::uint32_t> on;
          for (std::size_t j = 0; j < planes_.size(); ++j)
            if (dist(id, j) == 0) on.push_back(std::uint32_t(j));
          for (std::size_t x = 0; x < on.size(); ++x)
            for (std::size_t y = x + 1; y < on.size(); ++y) splits_[(std::uint64_t(on[x]) << 32) | on[y]].push_back(id);
        }
  }

  std::uint32_t cornerId(const CellFace& f, std::size_t i) {
    const auto& k = f.corner_planes[i];
    return idFor({kCorner, k[0], k[1], k[2]}, f.corners[i],
                 {std::int32_t(k[0]), std::int32_t(k[1]), std::int32_t(k[2])});
  }

  bool insideAt(const Vec3& p, const Plane& plane) const { return winding_(p - tol_.probe * plane.normal) > 0.5; }

  void cap(const CellFace& face) {
    const std::uint32_t j = face.plane;
    const Plane& pl = planes_[j];
    const std::size_t nc = face.corners.size();
    // The boundary of the face, each edge split where the surface crosses the cell's edge.
    std::vector<std::uint32_t> ring;
    bool split = false;
    for (std::size_t i = 0; i < nc; ++i) {
      const std::uint32_t a = cornerId(face, i);
      ring.push_back(a);
      const std::uint32_t k = face.edge_planes[i];
      auto it = splits_.find((std::uint64_t(std::min(j, k)) << 32) | std::max(j, k));
      if (it == splits_.end()) continue;
      const Vec3 p0 = face.corners[i], dir = face.corners[(i + 1) % nc] - p0;
      std::vector<std::pair<double, std::uint32_t>> along;
      for (std::uint32_t id : it->second) {
        const double s = (pos_[id] - p0).dot(dir) / dir.squaredNorm();
        if (s > 0 && s < 1) along.emplace_back(s, id);
      }
      std::sort(along.begin(), along.end());
      for (const auto& [s, id] : along)
        if (ring.back() != id) ring.push_back(id), split = true;
    }
    const auto& segs = segments_[j];
    if (segs.empty() && !split) {
      // No surface on this face: all of it inside the object, or none.
      Vec3 c = Vec3::Zero();
      for (const Vec3& p : face.corners) c += p;
      if (insideAt(c / double(nc), pl)) fan(ring, 0, true, j);
      return;
    }
    const Vec3 u = pl.normal.unitOrthogonal(), v = pl.normal.cross(u), o = face.corners[0];
    auto to2 = [&](std::uint32_t id) {
      const Vec3 q = pos_[id] - o;
      return K2::Point_2(q.dot(u), q.dot(v));
    };
    Cdt cdt;
    std::unordered_map<std::uint32_t, Cdt::Vertex_handle> handle;
    auto vh = [&](std::uint32_t id) {
      auto it = handle.find(id);
      if (it != handle.end()) return it->second;
      Cdt::Vertex_handle h = cdt.insert(to2(id));
      if (h->info().id == kNoId) h->info().id = id;
      handle.emplace(id, h);
      return h;
    };
    auto constrain = [&](std::uint32_t a, std::uint32_t b) {
      Cdt::Vertex_handle ha = vh(a), hb = vh(b);
      if (ha != hb) cdt.insert_constraint(ha, hb);
    };
    for (std::size_t i = 0; i < ring.size(); ++i) constrain(ring[i], ring[(i + 1) % ring.size()]);
    for (const auto& [a, b] : segs) constrain(a, b);
    // Regions: faces connected across unconstrained edges. One winding-number probe per region.
    for (auto f = cdt.all_faces_begin(); f != cdt.all_faces_end(); ++f) f->info() = -1;
    std::vector<char> region_inside;
    std::vector<Cdt::Face_handle> stack;
    for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
      if (f->info() >= 0) continue;
      const std::int32_t r = std::int32_t(region_inside.size());
      // A region that reaches the convex hull through an unconstrained edge lies outside the ring (a
      // sliver between a split point a hair outside the face and the face's edge): never a cap.
      bool outside_ring = false;
      // The probe sits at the centroid of the region's largest triangle, as far from its constraints
      // (the surface) as the region allows.
      Cdt::Face_handle best = f;
      double best_area = -1;
      f->info() = r;
      stack.push_back(f);
      while (!stack.empty()) {
        Cdt::Face_handle g = stack.back();
        stack.pop_back();
        const double a = std::abs(CGAL::area(g->vertex(0)->point(), g->vertex(1)->point(), g->vertex(2)->point()));
        if (a > best_area) best_area = a, best = g;
        for (int e = 0; e < 3; ++e) {
          Cdt::Face_handle h = g->neighbor(e);
          if (g->is_constrained(e)) continue;
          if (cdt.is_infinite(h)) {
            outside_ring = true;
            continue;
          }
          if (h->info() >= 0) continue;
          h->info() = r;
          stack.push_back(h);
        }
      }
      Vec3 probe = Vec3::Zero();
      for (int c = 0; c < 3; ++c) {
        const auto& q = best->vertex(c)->point();
        probe += o + q.x() * u + q.y() * v;
      }
      probe /= 3.0;
      region_inside.push_back(!outside_ring && insideAt(probe, pl));
    }
    for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
      if (!region_inside[f->info()]) continue;
      std::uint32_t t[3];
      for (int c = 0; c < 3; ++c) {
        Cdt::Vertex_handle h = f->vertex(c);
        if (h->info().id == kNoId) {
          // A point CGAL made where two constraints cross (a self-intersecting input).
          const auto& q = h->point();
          h->info().id =
              idFor({kExtra, std::uint32_t(extra_++), 0, 0}, o + q.x() * u + q.y() * v, {std::int32_t(j), -1, -1});
        }
        t[c] = h->info().id;
      }
      addTriangle({t[0], t[1], t[2]}, 0, true, j);
    }
  }

  // --- assembly ----------------------------------------------------------------------------------
  Fragment assemble(ClipReport& report) {
    Fragment out;
    // Weld symbolic vertices that coincide within the weld distance (several planes through one point).
    std::vector<std::uint32_t> rep(pos_.size());
    std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> grid;
    const double cell = tol_.weld > 0 ? 4 * tol_.weld : 1e-300;
    auto keyOf = [&](std::int64_t x, std::int64_t y, std::int64_t z) {
      return std::uint64_t(x * 73856093) ^ std::uint64_t(y * 19349663) ^ std::uint64_t(z * 83492791);
    };
    std::vector<char> used(pos_.size(), 0);
    for (const Triangle& t : tris_)
      for (std::uint32_t id : t) used[id] = 1;
    for (std::uint32_t id = 0; id < pos_.size(); ++id) {
      rep[id] = id;
      if (!used[id]) continue;
      const Vec3 q = pos_[id] / cell;
      const std::int64_t cx = std::int64_t(std::floor(q.x())), cy = std::int64_t(std::floor(q.y())),
                         cz = std::int64_t(std::floor(q.z()));
      bool found = false;
      for (int dx = -1; dx <= 1 && !found; ++dx)
        for (int dy = -1; dy <= 1 && !found; ++dy)
          for (int dz = -1; dz <= 1 && !found; ++dz) {
            auto it = grid.find(keyOf(cx + dx, cy + dy, cz + dz));
            if (it == grid.end()) continue;
            for (std::uint32_t other : it->second)
              if ((pos_[other] - pos_[id]).norm() <= tol_.weld) {
                rep[id] = other;
                found = true;
                break;
              }
          }
      if (found)
        ++report.welded_vertices;
      else
        grid[keyOf(cx, cy, cz)].push_back(id);
    }
    std::vector<std::uint32_t> local(pos_.size(), kNoId);
    for (std::size_t t = 0; t < tris_.size(); ++t) {
      Triangle tri;
      for (int c = 0; c < 3; ++c) tri[c] = rep[tris_[t][c]];
      if (tri[0] == tri[1] || tri[1] == tri[2] || tri[2] == tri[0]) continue;
      for (int c = 0; c < 3; ++c) {
        if (local[tri[c]] == kNoId) {
          local[tri[c]] = std::uint32_t(out.mesh.vertices.size());
          out.mesh.vertices.push_back(pos_[tri[c]]);
        }
        tri[c] = local[tri[c]];
      }
      out.mesh.triangles.push_back(tri);
      out.mesh.source.push_back(src_[t]);
      out.cap.push_back(cap_[t]);
      std::array<float, 6> uv{};
      if (cap_[t]) {
        const Plane& pl = planes_[cap_plane_[t]];
        const Vec3 u = pl.normal.unitOrthogonal(), v = pl.normal.cross(u);
        for (int c = 0; c < 3; ++c) {
          const Vec3& p = out.mesh.vertices[tri[c]];
          uv[2 * c] = float(p.dot(u) / uv_scale_);
          uv[2 * c + 1] = float(p.dot(v) / uv_scale_);
        }
      }
      out.uv.push_back(uv);
    }
    // Topology: every directed edge once, and its reverse once.
    const EdgeTopology topo = edgeTopology(out.mesh);
    report.open_edges = topo.open_edges;
    report.nonmanifold_edges = topo.nonmanifold_edges;
    const Vec3 c = poly_.bounds.empty() ? Vec3::Zero() : poly_.bounds.center();
    double v6 = 0, area2 = 0;
    for (const Triangle& t : out.mesh.triangles) {
      const Vec3 a = out.mesh.vertices[t[0]] - c, b = out.mesh.vertices[t[1]] - c, d = out.mesh.vertices[t[2]] - c;
      v6 += a.dot(b.cross(d));
      const double twice = (b - a).cross(d - a).norm();
      area2 += twice;
      if (!(twice > 0)) ++report.degenerate_triangles;
    }
    report.volume = v6 / 6.0;
    report.area = area2 / 2.0;
    report.closed = !out.mesh.triangles.empty() && report.open_edges == 0 && report.nonmanifold_edges == 0;
    report.balanced = report.closed || (!out.mesh.triangles.empty() && detail::boundaryChain(out.mesh).empty());
    return out;
  }

  const TriangleMesh& m_;
  const TriangleBsp& bsp_;
  const CellPolytope& poly_;
  const std::vector<Plane>& planes_;
  const WindingFunction& winding_;
  ClipTolerances tol_;
  double uv_scale_;
  std::unordered_map<Key, std::uint32_t, KeyHash> ids_;
  std::vector<Vec3> pos_;
  std::vector<std::array<std::int32_t, 3>> on_;
  std::vector<Triangle> tris_;
  std::vector<std::uint32_t> src_;
  std::vector<std::uint8_t> cap_;
  std::vector<std::uint32_t> cap_plane_;
  std::vector<std::vector<std::pair<std::uint32_t, std::uint32_t>>> segments_;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> splits_;
  std::size_t extra_ = 0;
};

} // namespace

Fragment clipToCell(const TriangleBsp& bsp, const CellPolytope& cell, const WindingFunction& winding,
                    const ClipTolerances& tolerances, double uv_scale, ClipReport& report) {
  report = ClipReport{};
  if (cell.faces.empty()) return {};
  CellClipper clipper(bsp, cell, winding, tolerances, uv_scale);
  return clipper.run(report);
}

} // namespace cleave::mesh

// Surface attributes: kept per input face, sampled at the corners of later surfaces.
#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/clip.hpp>
#include <cleave/mesh/tolerances.hpp>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace cleave::mesh {

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CgalTriangle = K::Triangle_3;
using Iterator = std::vector<CgalTriangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<K, Iterator>;
using CgalTree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

K::Point_3 point(const Vec3& p) { return {p.x(), p.y(), p.z()}; }

// Barycentrics of the point of segment (a, b) closest to p, as weights of (a, b).
std::pair<double, double> onSegment(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  if (!(len2 > 0)) return {1.0, 0.0};
  const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
  return {1.0 - t, t};
}

template <std::size_t N>
void interpolate(const std::array<float, 3 * N>& corners, const Eigen::Vector3d& w, float* out) {
  for (std::size_t k = 0; k < N; ++k)
    out[k] = float(w[0] * corners[k] + w[1] * corners[N + k] + w[2] * corners[2 * N + k]);
}

// Normalises the first three of n floats; leaves zero (no value given) as zero.
void normalise3(float* v) {
  const double len = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
  if (!(len > 1e-12) || !std::isfinite(len)) {
    v[0] = v[1] = v[2] = 0;
    return;
  }
  for (int k = 0; k < 3; ++k) v[k] = float(v[k] / len);
}

} // namespace

Eigen::Vector3d closestBarycentric(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  // The Voronoi regions of the corners, then the edges, then the face (Ericson, Real-Time Collision
  // Detection, 5.1.5), each decided by signs of dot products.
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return {0, 0, 1};
  const double vc = d1 * d4 - d3 * d2, vb = d5 * d2 - d1 * d6, va = d3 * d6 - d5 * d4;
  const double denom = va + vb + vc;
  const double scale = ab.squaredNorm() * ac.squaredNorm();
  if (!(denom > 1e-14 * scale) || !std::isfinite(denom)) {
    // A degenerate triangle: the closest point of its longest edge.
    const double lab = ab.squaredNorm(), lbc = (c - b).squaredNorm(), lca = ac.squaredNorm();
    if (lab >= lbc && lab >= lca) {
      auto [wa, wb] = onSegment(p, a, b);
      return {wa, wb, 0};
    }
    if (lbc >= lca) {
      auto [wb, wc] = onSegment(p, b, c);
      return {0, wb, wc};
    }
    auto [wc, wa] = onSegment(p, c, a);
    return {wa, 0, wc};
  }
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {1 - w, 0, w};
  }
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - w, w};
  }
  const double v = vb / denom, w = vc / denom;
  return {std::max(0.0, 1 - v - w), v, w};
}

bool SurfaceAttributes::valid() const {
  const std::size_t n = corners.size();
  for (const auto& set : uv)
    if (set.size() != n) return false;
  if ((!normal.empty() && normal.size() != n) || (!colour.empty() && colour.size() != n) ||
      (!tangent.empty() && tangent.size() != n) || (!material.empty() && material.size() != n))
    return false;
  for (std::uint32_t m : material)
    if (m != kNoMaterial && m >= materials.size()) return false;
  return true;
}

std::size_t appendAttributes(SurfaceAttributes& into, const SurfaceAttributes& from, const TriangleMesh& surface) {
  const std::size_t base = into.faceCount();
  const auto material_base = std::uint32_t(into.materials.size());
  SurfaceAttributes own; // `from`'s faces, or one per source id of the surface
  const SurfaceAttributes* add = &from;
  if (from.faceCount() == 0) {
    std::uint32_t faces = 0;
    for (std::uint32_t id : surface.source)
      if (id < kUnknownSource) faces = std::max(faces, id + 1);
    own.corners.assign(faces, {Vec3::Zero(), Vec3::Zero(), Vec3::Zero()});
    for (std::size_t t = 0; t < surface.triangles.size(); ++t)
      if (surface.source[t] < faces)
        for (int c = 0; c < 3; ++c) own.corners[surface.source[t]][c] = surface.vertices[surface.triangles[t][c]];
    add = &own;
  }
  const std::size_t n = add->faceCount();
  // Each per-face list: into's padded to `base`, then add's (or the filler) for its n faces.
  auto join = [&](auto& mine, const auto& theirs, const auto& filler) {
    if (mine.empty() && theirs.empty()) return;
    mine.resize(base, filler);
    if (theirs.empty())
      mine.resize(base + n, filler);
    else
      mine.insert(mine.end(), theirs.begin(), theirs.end());
  };
  into.corners.insert(into.corners.end(), add->corners.begin(), add->corners.end());
  const std::size_t sets = std::max(into.uv.size(), add->uv.size());
  into.uv.resize(sets, std::vector<std::array<float, 6>>(base, std::array<float, 6>{}));
  for (std::size_t k = 0; k < sets; ++k) {
    into.uv[k].resize(base, std::array<float, 6>{});
    into.uv[k].resize(base + n, std::array<float, 6>{});
    if (k < add->uv.size()) std::copy(add->uv[k].begin(), add->uv[k].end(), into.uv[k].begin() + std::ptrdiff_t(base));
  }
  join(into.normal, add->normal, std::array<float, 9>{});
  std::array<float, 12> white;
  white.fill(1.0f);
  join(into.colour, add->colour, white);
  join(into.tangent, add->tangent, std::array<float, 12>{});
  std::vector<std::uint32_t> materials = add->material;
  for (std::uint32_t& m : materials)
    if (m != SurfaceAttributes::kNoMaterial) m += material_base;
  join(into.material, materials, SurfaceAttributes::kNoMaterial);
  into.materials.insert(into.materials.end(), add->materials.begin(), add->materials.end());
  return base;
}

void SurfaceAttributes::transform(const Eigen::Affine3d& a) {
  const Eigen::Matrix3d l = a.linear(), n = l.inverse().transpose();
  for (auto& face : corners)
    for (Vec3& p : face) p = a * p;
  auto turn = [](const Eigen::Matrix3d& m, float* v) {
    if (v[0] == 0 && v[1] == 0 && v[2] == 0) return;
    const Vec3 r = m * Vec3(v[0], v[1], v[2]);
    for (int k = 0; k < 3; ++k) v[k] = float(r[k]);
    normalise3(v);
  };
  for (auto& face : normal)
    for (int c = 0; c < 3; ++c) turn(n, &face[3 * c]);
  for (auto& face : tangent)
    for (int c = 0; c < 3; ++c) turn(l, &face[4 * c]);
}

const char* imageMime(std::span<const std::uint8_t> b) {
  static const std::uint8_t png[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
  if (b.size() >= 8 && std::equal(png, png + 8, b.begin())) return "image/png";
  if (b.size() >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff) return "image/jpeg";
  return nullptr;
}

std::string describe(const SurfaceAttributes& a) {
  std::vector<std::string> parts;
  if (!a.uv.empty()) parts.push_back(std::to_string(a.uv.size()) + (a.uv.size() == 1 ? " UV set" : " UV sets"));
  if (!a.normal.empty()) parts.push_back("normals");
  if (!a.colour.empty()) parts.push_back("vertex colours");
  if (!a.tangent.empty()) parts.push_back("tangents");
  if (!a.materials.empty()) {
    std::size_t textured = 0;
    for (const SurfaceMaterial& m : a.materials) textured += !m.base_colour_texture.empty();
    parts.push_back(std::to_string(a.materials.size()) + (a.materials.size() == 1 ? " material" : " materials") + " (" +
                    std::to_string(textured) + " textured)");
  }
  if (parts.empty()) return "positions only";
  std::string out;
  for (const std::string& p : parts) out += (out.empty() ? "" : ", ") + p;
  return out;
}

struct AttributeSampler::Tree {
  std::vector<CgalTriangle> triangles;
  std::vector<std::uint32_t> face; // the table's face of each triangle in the tree
  CgalTree tree;
};

AttributeSampler::AttributeSampler(const SurfaceAttributes& table) : table_(table) {}
AttributeSampler::AttributeSampler(AttributeSampler&&) noexcept = default;
AttributeSampler::~AttributeSampler() = default;

CornerAttributes AttributeSampler::sample(const TriangleMesh& m, std::span<const std::uint8_t> cap) {
  const SurfaceAttributes& a = table_;
  const std::size_t nt = m.triangles.size(), nf = a.faceCount();
  CornerAttributes out;
  out.material.assign(nt, SurfaceAttributes::kNoMaterial);
  out.uv.assign(nf > 0 ? a.uv.size() : 0, std::vector<std::array<float, 6>>(nt, std::array<float, 6>{}));
  out.normal.assign(nt, std::array<float, 9>{});
  if (nf > 0 && !a.colour.empty()) out.colour.assign(nt, std::array<float, 12>{});
  if (nf > 0 && !a.tangent.empty()) out.tangent.assign(nt, std::array<float, 12>{});

  // RelativeTolerance::kWeld of the table's box: a corner farther than this from its own face is not on it.
  auto offFace = [&] {
    if (off_face_ < 0) {
      Aabb box;
      for (const auto& c : a.corners)
        for (const Vec3& q : c) box.extend(q);
      off_face_ = RelativeTolerance::kWeld * box.diagonal();
    }
    return off_face_;
  };
  auto isCap = [&](std::size_t t) { return (t < cap.size() && cap[t]) || m.source[t] == Fragment::kCapSource; };
  // A corner's weights in a face: the face's own corner where it is one (a triangle taken whole by the
  // clip: no search), else the closest point's.
  auto weights = [](const Vec3& p, const std::array<Vec3, 3>& fc, int& same) {
    same = p == fc[0] ? 0 : p == fc[1] ? 1 : p == fc[2] ? 2 : -1;
    return same >= 0 ? Eigen::Vector3d(Eigen::Vector3d::Unit(same)) : closestBarycentric(p, fc[0], fc[1], fc[2]);
  };
  // The vertices that need the table's nearest face: every corner of a triangle without a source face
  // (a re-extracted fragment's), and an own face's corner that lies off it. The search runs once per
  // vertex, not per corner, and in parallel: each query reads the tree only, so the answers are the
  // same whatever the thread count.
  constexpr std::uint32_t kUnsearched = UINT32_MAX;
  std::vector<std::uint32_t> nearest_face(m.vertices.size(), kUnsearched);
  std::vector<double> nearest_distance(m.vertices.size(), std::numeric_limits<double>::infinity());
  if (nf > 0) {
    std::vector<char> need(m.vertices.size(), 0);
    for (std::size_t t = 0; t < nt; ++t) {
      if (isCap(t)) continue;
      const std::uint32_t s = m.source[t];
      for (int c = 0; c < 3; ++c) {
        const std::uint32_t v = m.triangles[t][c];
        if (s >= nf) {
          need[v] = 1;
          continue;
        }
        int same = -1;
        const auto& fc = a.corners[s];
        const Eigen::Vector3d w = weights(m.vertices[v], fc, same);
        if (same < 0 && (m.vertices[v] - (w[0] * fc[0] + w[1] * fc[1] + w[2] * fc[2])).norm() > offFace()) need[v] = 1;
      }
    }
    std::vector<std::uint32_t> queries;
    for (std::uint32_t v = 0; v < need.size(); ++v)
      if (need[v]) queries.push_back(v);
    if (!queries.empty() && !tree_) {
      tree_ = std::make_unique<Tree>();
      for (std::uint32_t f = 0; f < nf; ++f) {
        const auto& c = a.corners[f];
        if (!((c[1] - c[0]).cross(c[2] - c[0]).squaredNorm() > 0)) continue; // CGAL wants real triangles
        tree_->triangles.emplace_back(point(c[0]), point(c[1]), point(c[2]));
        tree_->face.push_back(f);
      }
      if (!tree_->triangles.empty()) {
        tree_->tree.insert(tree_->triangles.cbegin(), tree_->triangles.cend());
        tree_->tree.build();
        tree_->tree.accelerate_distance_queries();
        tree_->tree.closest_point(point(m.vertices[queries.front()])); // any lazy construction, on one thread
      }
    }
    if (!queries.empty() && !tree_->triangles.empty()) {
      const Tree& tree = *tree_;
      tbb::parallel_for(
          tbb::blocked_range<std::size_t>(0, queries.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
              const std::uint32_t v = queries[i];
              const auto hit = tree.tree.closest_point_and_primitive(point(m.vertices[v]));
              nearest_distance[v] = std::sqrt(CGAL::to_double(CGAL::squared_distance(hit.first, point(m.vertices[v]))));
              nearest_face[v] = tree.face[std::size_t(hit.second - tree.triangles.cbegin())];
            }
          });
    }
  }

  for (std::size_t t = 0; t < nt; ++t) {
    const std::uint32_t s = m.source[t];
    if (isCap(t)) {
      out.material[t] = CornerAttributes::kCapMaterial;
      continue;
    }
    if (nf == 0) continue;
    const auto& tri = m.triangles[t];
    const Vec3 face_normal = (m.vertices[tri[1]] - m.vertices[tri[0]]).cross(m.vertices[tri[2]] - m.vertices[tri[0]]);
    const bool own = s < nf;
    if (own)
      ++out.from_own_face;
    else
      ++out.from_nearest_face;
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t v = tri[c];
      const Vec3& p = m.vertices[v];
      // A table whose faces are all degenerate gives no nearest face: face 0's attributes, as before.
      const std::uint32_t f = own ? s : (nearest_face[v] == kUnsearched ? 0 : nearest_face[v]);
      double distance = own || nearest_face[v] == kUnsearched ? 0.0 : nearest_distance[v];
      const auto& fc = a.corners[f];
      int same = -1;
      const Eigen::Vector3d w = weights(p, fc, same);
      if (own && same < 0) distance = (p - (w[0] * fc[0] + w[1] * fc[1] + w[2] * fc[2])).norm();
      // A corner off its own face (a sliver's apex moved across a crease onto the face beside it, a
      // needle collapsed into a corner of another face) takes the attributes of the input face it lies
      // on: its own face's, clamped there, would not be the input's at that point where the two maps
      // meet at a seam.
      std::uint32_t g = f;
      Eigen::Vector3d wg = w;
      if (own && same < 0 && distance > offFace()) {
        const double nearest = nearest_distance[v]; // infinite where the tree has no face
        const std::uint32_t h = nearest_face[v];
        if (h != kUnsearched && nearest < distance) {
          g = h;
          const auto& hc = a.corners[h];
          wg = closestBarycentric(p, hc[0], hc[1], hc[2]);
          distance = nearest;
          ++out.from_face_beside;
        }
      }
      out.max_distance_to_face = std::max(out.max_distance_to_face, distance);
      if (c == 0 || own) {
        if (!a.material.empty()) out.material[t] = a.material[f];
      }
      for (std::size_t k = 0; k < a.uv.size(); ++k) interpolate<2>(a.uv[k][g], wg, &out.uv[k][t][2 * c]);
      if (!a.normal.empty()) {
        float* n = &out.normal[t][3 * c];
        interpolate<3>(a.normal[g], wg, n);
        if (same < 0) normalise3(n); // a corner's own normal is unit (or zero) already
        // The solid stage turns faces that had the solid on their wrong side: the normal goes with them.
        if (double(n[0]) * face_normal.x() + double(n[1]) * face_normal.y() + double(n[2]) * face_normal.z() < 0)
          n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
      }
      if (!a.colour.empty()) interpolate<4>(a.colour[g], wg, &out.colour[t][4 * c]);
      if (!a.tangent.empty()) {
        float* tg = &out.tangent[t][4 * c];
        interpolate<4>(a.tangent[g], wg, tg);
        normalise3(tg);
        const float hand = a.tangent[g][3] < 0 ? -1.0f : 1.0f;
        tg[3] = (tg[0] == 0 && tg[1] == 0 && tg[2] == 0) ? 0.0f : hand;
      }
    }
  }
  return out;
}

} // namespace cleave::mesh

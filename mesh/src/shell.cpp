// Open parts given a thickness: two offset copies joined along the boundary.
#include <cleave/mesh/solid.hpp>

#include "edges.hpp"

#include <cmath>

namespace cleave::mesh {

namespace {

// The offset of a corner is never more than this many times half the thickness (a mitre at a corner
// sharper than about 48 degrees is cut back).
constexpr double kMaxMitre = 3.0;

} // namespace

Result<TriangleMesh> shellOpenParts(const TriangleMesh& mesh, double thickness, ShellReport* report) {
  if (!(thickness > 0) || !std::isfinite(thickness))
    return {ErrorCode::InvalidArgument, "shell thickness " + std::to_string(thickness) + " is not positive and finite"};
  if (!isStructurallyValid(mesh)) return {ErrorCode::InvalidArgument, "shell of a structurally invalid mesh"};
  ShellReport rep;
  const std::size_t nt = mesh.triangleCount();
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(mesh.triangles);
  detail::DisjointSets sets(nt);
  detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    for (std::size_t k = first + 1; k < last; ++k) sets.unite(uses[first].triangle, uses[k].triangle);
  });
  // Boundary: directed edges whose uses do not cancel, in the direction of the surplus.
  std::vector<std::array<std::uint32_t, 3>> boundary; // from, to, triangle
  detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
    int surplus = 0;
    for (std::size_t k = first; k < last; ++k) surplus += uses[k].forward ? 1 : -1;
    for (int s = 0; s < std::abs(surplus); ++s) {
      const detail::EdgeUse& u = uses[first];
      if (surplus > 0)
        boundary.push_back({u.lo, u.hi, u.triangle});
      else
        boundary.push_back({u.hi, u.lo, u.triangle});
    }
  });
  std::vector<char> open_root(nt, 0), seen_root(nt, 0);
  for (const auto& b : boundary) open_root[sets.find(b[2])] = 1;
  for (std::uint32_t t = 0; t < nt; ++t) {
    const std::uint32_t r = sets.find(t);
    if (!seen_root[r]) {
      seen_root[r] = 1;
      ++rep.parts;
      rep.open_parts += open_root[r];
    }
  }
  // Vertex normals of the open parts: angle-weighted face normals, mitred by the least cosine.
  const std::size_t nv = mesh.vertexCount();
  std::vector<Vec3> normal(nv, Vec3::Zero());
  std::vector<char> on_open(nv, 0);
  std::vector<Vec3> face_n(nt, Vec3::Zero());
  for (std::uint32_t t = 0; t < nt; ++t) {
    if (!open_root[sets.find(t)] || detail::isCollapsed(mesh.triangles[t])) continue;
    const Vec3 n = doubleAreaVector(mesh, t);
    if (!(n.norm() > 0)) continue;
    face_n[t] = n.normalized();
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = mesh.triangles[t][k];
      const Vec3 e1 = mesh.vertices[mesh.triangles[t][(k + 1) % 3]] - mesh.vertices[v];
      const Vec3 e2 = mesh.vertices[mesh.triangles[t][(k + 2) % 3]] - mesh.vertices[v];
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      normal[v] += angle * face_n[t];
      on_open[v] = 1;
    }
  }
  std::vector<double> reach(nv, 0.5 * thickness);
  for (std::uint32_t v = 0; v < nv; ++v)
    if (on_open[v] && normal[v].norm() > 0) normal[v].normalize();
  std::vector<double> least(nv, 1.0);
  for (std::uint32_t t = 0; t < nt; ++t)
    if (face_n[t].norm() > 0)
      for (std::uint32_t v : mesh.triangles[t]) least[v] = std::min(least[v], normal[v].dot(face_n[t]));
  for (std::uint32_t v = 0; v < nv; ++v) reach[v] = 0.5 * thickness / std::max(least[v], 1.0 / kMaxMitre);

  TriangleMesh out;
  out.vertices = mesh.vertices; // closed parts' vertices, and the outer copy of open ones
  std::vector<std::uint32_t> inner(nv, UINT32_MAX);
  for (std::uint32_t v = 0; v < nv; ++v) {
    if (!on_open[v]) continue;
    out.vertices[v] = mesh.vertices[v] + reach[v] * normal[v];
    inner[v] = std::uint32_t(out.vertices.size());
    out.vertices.push_back(mesh.vertices[v] - reach[v] * normal[v]);
  }
  for (std::uint32_t t = 0; t < nt; ++t) {
    const Triangle& tri = mesh.triangles[t];
    out.triangles.push_back(tri);
    out.source.push_back(mesh.source[t]);
    if (!open_root[sets.find(t)] || inner[tri[0]] == UINT32_MAX || inner[tri[1]] == UINT32_MAX ||
        inner[tri[2]] == UINT32_MAX)
      continue;
    out.triangles.push_back({inner[tri[0]], inner[tri[2]], inner[tri[1]]});
    out.source.push_back(mesh.source[t]);
  }
  for (const auto& [a, b, t] : boundary) {
    if (inner[a] == UINT32_MAX || inner[b] == UINT32_MAX) continue;
    out.triangles.push_back({b, a, inner[a]});
    out.source.push_back(mesh.source[t]);
    out.triangles.push_back({b, inner[a], inner[b]});
    out.source.push_back(mesh.source[t]);
    ++rep.boundary_edges;
  }
  if (report) *report = rep;
  return out;
}

} // namespace cleave::mesh

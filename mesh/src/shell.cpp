// Open parts given a thickness: two offset copies joined along the boundary.
#include <cleave/mesh/solid.hpp>

#include "edges.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

namespace cleave::mesh {

namespace {

// The offset of a corner is never more than this many times half the thickness (a mitre at a corner
// sharper than about 48 degrees is cut back).
constexpr double kMaxMitre = 3.0;

// An open part is judged by the winding number beside this many of its largest triangles.
constexpr std::size_t kOpenPartSamples = 8;

} // namespace

Result<TriangleMesh> shellOpenParts(const TriangleMesh& mesh, double thickness, ShellReport* report) {
  if (!(thickness > 0) || !std::isfinite(thickness))
    return {ErrorCode::InvalidArgument, "shell thickness " + std::to_string(thickness) + " is not positive and finite"};
  if (!isStructurallyValid(mesh)) return {ErrorCode::InvalidArgument, "shell of a structurally invalid mesh"};
  ShellReport rep;
  const std::size_t nt = mesh.triangleCount();
  const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(mesh.triangles);
  // Boundary: directed edges whose uses do not cancel, in the direction of the surplus.
  std::vector<std::array<std::uint32_t, 3>> boundary; // from, to, triangle
  const detail::Parts parts = detail::edgeConnectedParts(mesh, uses, &boundary);
  rep.parts = parts.open.size();
  rep.open_parts = std::size_t(std::count(parts.open.begin(), parts.open.end(), char(1)));
  auto onOpenPart = [&](std::uint32_t t) { return parts.open[parts.of[t]] != 0; };
  // Vertex normals of the open parts: angle-weighted face normals, mitred by the least cosine.
  const std::size_t nv = mesh.vertexCount();
  std::vector<Vec3> normal(nv, Vec3::Zero());
  std::vector<char> on_open(nv, 0);
  std::vector<Vec3> face_n(nt, Vec3::Zero());
  for (std::uint32_t t = 0; t < nt; ++t) {
    if (!onOpenPart(t) || detail::isCollapsed(mesh.triangles[t])) continue;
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
    if (!onOpenPart(t) || inner[tri[0]] == UINT32_MAX || inner[tri[1]] == UINT32_MAX || inner[tri[2]] == UINT32_MAX)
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

OpenPartsReport openPartsOutside(const TriangleMesh& soup, const WindingFunction& winding) {
  OpenPartsReport rep;
  if (!isStructurallyValid(soup) || soup.triangles.empty()) return rep;
  const std::size_t nt = soup.triangleCount();
  const detail::Parts parts = detail::edgeConnectedParts(soup, detail::sortedEdgeUses(soup.triangles));
  rep.parts = parts.open.size();
  std::vector<double> area(nt, 0.0);
  for (std::uint32_t t = 0; t < nt; ++t) {
    area[t] = 0.5 * doubleAreaVector(soup, t).norm();
    if (!std::isfinite(area[t])) area[t] = 0;
    rep.area += area[t];
  }
  // The triangles of each open part, largest first (the first in order among equals).
  std::vector<std::vector<std::uint32_t>> members(rep.parts);
  for (std::uint32_t t = 0; t < nt; ++t)
    if (parts.open[parts.of[t]]) members[parts.of[t]].push_back(t);
  std::vector<std::uint32_t> samples;
  for (auto& m : members) {
    if (m.empty()) continue;
    ++rep.open_parts;
    const std::size_t k = std::min(kOpenPartSamples, m.size());
    std::partial_sort(m.begin(), m.begin() + std::ptrdiff_t(k), m.end(), [&](std::uint32_t x, std::uint32_t y) {
      return area[x] > area[y] || (area[x] == area[y] && x < y);
    });
    for (std::size_t i = 0; i < k; ++i)
      if (area[m[i]] > 0) samples.push_back(m[i]);
  }
  const double probe = SolidTolerances::kProbe * referencedBounds(soup).diagonal();
  std::vector<char> outside(samples.size(), 0);
  tbb::parallel_for(std::size_t(0), samples.size(), [&](std::size_t i) {
    const std::uint32_t t = samples[i];
    const Triangle& c = soup.triangles[t];
    const Vec3 centre = (soup.vertices[c[0]] + soup.vertices[c[1]] + soup.vertices[c[2]]) / 3.0;
    const Vec3 n = doubleAreaVector(soup, t).normalized();
    const double height = detail::triangleHeight(soup.vertices, c);
    const double eps = height > 0 ? std::min(probe, 0.25 * height) : probe;
    outside[i] = !(winding(centre + eps * n) > 0.5) && !(winding(centre - eps * n) > 0.5);
  });
  std::vector<double> sampled(rep.parts, 0.0), sampled_outside(rep.parts, 0.0);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const std::uint32_t p = parts.of[samples[i]];
    sampled[p] += area[samples[i]];
    if (outside[i]) sampled_outside[p] += area[samples[i]];
  }
  for (std::size_t p = 0; p < rep.parts; ++p) {
    if (members[p].empty() || !(sampled_outside[p] > 0.5 * sampled[p])) continue;
    ++rep.outside_parts;
    rep.outside_triangles += members[p].size();
    for (std::uint32_t t : members[p]) rep.outside_area += area[t];
  }
  return rep;
}

} // namespace cleave::mesh

// Edge collapses on a closed surface, within a distance of the planes it started from.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/simplify.hpp>
#include <cleave/mesh/tolerances.hpp>

#include "edges.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/GarlandHeckbert_plane_policies.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/LindstromTurk_placement.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace cleave::mesh {

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Surface = CGAL::Surface_mesh<K::Point_3>;
namespace SMS = CGAL::Surface_mesh_simplification;

// A closed surface is never collapsed below this many edges (a tetrahedron has 6).
constexpr std::size_t kMinEdges = 12;

// Stops where the cheapest collapse left would move the surface farther than the bound from the planes
// it has absorbed: its quadric is the sum of the squared distances to them.
struct ErrorStop {
  double max_cost;
  template <typename Cost, typename Profile>
  bool operator()(const Cost& cost, const Profile&, std::size_t, std::size_t current_edges) const {
    return current_edges <= kMinEdges || !(double(cost) <= max_cost);
  }
};

// No collapse may leave a vertex with more triangles about it than this: on a flat region every
// collapse costs nothing, and without a bound its vertices gather into fans whose every later
// collapse and cost update visits the whole fan (full-bookcase, one re-extraction of 44,220
// triangles: its validation took 4.69 s, 0.65 s with the bound, 0.10 s without simplifying).
constexpr std::size_t kMaxValence = 12;
// No collapse may make a triangle of its star thinner (height over longest edge) than this, or than
// that triangle was before where it was thinner already.
constexpr double kMinShape = 0.05;

// Height of (a, b, c) over its longest edge, divided by that edge (0 for a degenerate triangle).
double shape(const K::Point_3& a, const K::Point_3& b, const K::Point_3& c) {
  const K::Vector_3 ab = b - a, bc = c - b, ca = a - c;
  const double longest2 = std::max({ab.squared_length(), bc.squared_length(), ca.squared_length()});
  if (!(longest2 > 0)) return 0;
  return std::sqrt(CGAL::cross_product(ab, -ca).squared_length()) / longest2;
}

// Refuses a collapse that would exceed kMaxValence, turn a triangle of the star (its normal against
// its old one) or make one thinner than kMinShape (the star of an edge's ends holds the triangles
// about the vertex it becomes, plus the two it removes; in each, the second corner is the one moved).
struct StarFilter {
  template <typename Profile>
  boost::optional<typename Profile::Point> operator()(const Profile& profile,
                                                      boost::optional<typename Profile::Point> placement) const {
    if (!placement) return placement;
    const auto& star = profile.triangles();
    if (star.size() > kMaxValence + 2) return boost::none;
    const auto& points = profile.vertex_point_map();
    auto it = star.begin();
    if (profile.left_face_exists()) ++it;
    if (profile.right_face_exists()) ++it;
    for (; it != star.end(); ++it) {
      const K::Point_3 &p = get(points, it->v0), &q = get(points, it->v1), &r = get(points, it->v2);
      const K::Point_3& moved = *placement;
      const K::Vector_3 before = CGAL::cross_product(p - q, r - q), after = CGAL::cross_product(p - moved, r - moved);
      if (!(before * after > 0)) return boost::none;
      if (shape(p, moved, r) < std::min(kMinShape, shape(p, q, r))) return boost::none;
    }
    return placement;
  }
};

} // namespace

Result<TriangleMesh> simplifyClosed(const TriangleMesh& mesh, double max_error, double max_volume_change,
                                    SimplifyReport* report) {
  if (!isStructurallyValid(mesh)) return {ErrorCode::InvalidArgument, "simplification of a structurally invalid mesh"};
  if (!(max_error > 0) || !std::isfinite(max_error) || !(max_volume_change > 0) || !std::isfinite(max_volume_change))
    return {ErrorCode::InvalidArgument, "simplification bounds must be positive and finite"};
  SimplifyReport rep;
  rep.triangles_before = rep.triangles_after = mesh.triangleCount();
  auto unchanged = [&](const char* why) {
    rep.why = why;
    if (report) *report = rep;
    return mesh;
  };
  const EdgeTopology before = edgeTopology(mesh);
  if (!before.closed || before.nonmanifold_edges > 0) return unchanged("not a closed 2-manifold");
  Surface sm;
  std::vector<Surface::Vertex_index> vertex(mesh.vertexCount());
  for (std::size_t v = 0; v < mesh.vertexCount(); ++v) {
    const Vec3& p = mesh.vertices[v];
    vertex[v] = sm.add_vertex(K::Point_3(p.x(), p.y(), p.z()));
  }
  for (const Triangle& t : mesh.triangles)
    if (sm.add_face(vertex[t[0]], vertex[t[1]], vertex[t[2]]) == Surface::null_face())
      return unchanged("a face the halfedge structure cannot hold (a vertex pinched)");
  try {
    SMS::GarlandHeckbert_plane_policies<Surface, K> quadrics(sm);
    const StarFilter star;
    SMS::edge_collapse(sm, ErrorStop{max_error * max_error},
                       CGAL::parameters::get_cost(quadrics.get_cost())
                           .get_placement(SMS::LindstromTurk_placement<Surface>())
                           .filter(star));
  } catch (const std::exception&) {
    return unchanged("the edge collapse failed");
  }
  TriangleMesh out;
  std::vector<std::uint32_t> index(sm.number_of_vertices() + sm.number_of_removed_vertices(), UINT32_MAX);
  for (const Surface::Vertex_index v : sm.vertices()) {
    const K::Point_3& p = sm.point(v);
    index[std::size_t(v)] = std::uint32_t(out.vertices.size());
    out.vertices.emplace_back(p.x(), p.y(), p.z());
  }
  const std::uint32_t source = mesh.source.empty() ? kUnknownSource : mesh.source.front();
  for (const Surface::Face_index f : sm.faces()) {
    Triangle t{};
    int k = 0;
    for (const Surface::Vertex_index v : sm.vertices_around_face(sm.halfedge(f))) {
      if (k == 3) return unchanged("a face of more than three corners");
      t[k++] = index[std::size_t(v)];
    }
    if (k != 3) return unchanged("a face of fewer than three corners");
    out.triangles.push_back(t);
    out.source.push_back(source);
  }
  for (const Vec3& p : out.vertices)
    if (!p.allFinite()) return unchanged("a corner placed at a non-finite point");
  const EdgeTopology after = edgeTopology(out);
  if (!after.closed || after.nonmanifold_edges > 0) return unchanged("the result is not a closed 2-manifold");
  const double degenerate = Tolerances::forBounds(referencedBounds(mesh)).degenerate_height;
  auto degenerateCount = [degenerate](const TriangleMesh& m) {
    std::size_t n = 0;
    for (const Triangle& t : m.triangles) n += !(detail::triangleHeight(m.vertices, t) > degenerate);
    return n;
  };
  if (degenerateCount(out) > degenerateCount(mesh)) return unchanged("more degenerate triangles than before");
  rep.volume_change = signedVolume(out) - signedVolume(mesh);
  if (!(std::abs(rep.volume_change) <= max_volume_change)) return unchanged("the volume moved too far");
  if (!selfIntersections(out, 0.0).empty()) {
    rep.self_intersecting = true;
    return unchanged("the result intersects itself");
  }
  rep.triangles_after = out.triangleCount();
  rep.simplified = true;
  if (report) *report = rep;
  return out;
}

} // namespace cleave::mesh

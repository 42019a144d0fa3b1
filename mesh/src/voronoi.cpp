#include <cleave/mesh/tolerances.hpp>
#include <cleave/mesh/voronoi.hpp>

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <map>

namespace cleave::mesh {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using VertexBase = CGAL::Triangulation_vertex_base_with_info_3<std::uint32_t, Kernel>;
using Tds = CGAL::Triangulation_data_structure_3<VertexBase>;
using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, Tds>;

// The bisector of a and b, as the half-space on a's side. Computed from the ordered pair so that the
// plane of b's cell toward a is the exact negation (differences and sums commute bit for bit).
Plane bisector(const Vec3& a, const Vec3& b) {
  const Vec3 d = b - a;
  const Vec3 n = d / d.norm();
  const Vec3 mid = 0.5 * (a + b);
  return {n, n.dot(mid)};
}

} // namespace

Result<VoronoiDiagram> voronoiCells(std::span<const Vec3> seeds, const Aabb& box) {
  if (seeds.empty()) return {ErrorCode::InvalidArgument, "Voronoi cells of no seeds"};
  if (box.empty() || !(box.diagonal() > 0)) return {ErrorCode::InvalidArgument, "Voronoi cells in an empty box"};
  for (const Vec3& s : seeds)
    if (!s.allFinite()) return {ErrorCode::NonFiniteInput, "Voronoi seed with a NaN or infinite coordinate"};
  VoronoiDiagram out;
  // Bit-identical seeds are one seed: CGAL would merge them anyway; keep the first.
  std::map<std::array<double, 3>, std::uint32_t> first;
  out.seed_cell.reserve(seeds.size());
  for (const Vec3& s : seeds) {
    const auto [it, fresh] = first.try_emplace({s.x(), s.y(), s.z()}, std::uint32_t(out.seeds.size()));
    if (fresh)
      out.seeds.push_back(s);
    else
      ++out.duplicate_seeds;
    out.seed_cell.push_back(it->second);
  }
  const std::size_t n = out.seeds.size();
  std::vector<std::vector<std::uint32_t>> neighbours(n);
  if (n > 1) {
    std::vector<std::pair<Kernel::Point_3, std::uint32_t>> points;
    points.reserve(n);
    for (std::uint32_t i = 0; i < n; ++i)
      points.emplace_back(Kernel::Point_3(out.seeds[i].x(), out.seeds[i].y(), out.seeds[i].z()), i);
    Delaunay dt(points.begin(), points.end());
    out.delaunay_dimension = dt.dimension();
    std::vector<Delaunay::Vertex_handle> adjacent;
    for (auto v = dt.finite_vertices_begin(); v != dt.finite_vertices_end(); ++v) {
      adjacent.clear();
      dt.finite_adjacent_vertices(v, std::back_inserter(adjacent));
      auto& list = neighbours[v->info()];
      for (const auto& a : adjacent) list.push_back(a->info());
      std::sort(list.begin(), list.end()); // deterministic plane order, whatever CGAL's traversal
      list.erase(std::unique(list.begin(), list.end()), list.end());
    }
  }
  const Tolerances tol = Tolerances::forBounds(box);
  const ConvexCell bounds = ConvexCell::box(box.min, box.max);
  out.cells.resize(n);
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    ConvexCell cell;
    std::vector<std::int64_t> ids;
    for (std::uint32_t j : neighbours[i]) {
      cell.planes.push_back(bisector(out.seeds[i], out.seeds[j]));
      ids.push_back(j);
    }
    for (const Plane& p : bounds.planes) {
      cell.planes.push_back(p);
      ids.push_back(-1);
    }
    VoronoiCell& vc = out.cells[i];
    vc.seed = std::uint32_t(i);
    vc.polytope = makePolytope(cell, 1e-3 * tol.weld);
    vc.neighbours = std::move(ids);
  });
  double sum = 0;
  for (const VoronoiCell& c : out.cells) sum += c.polytope.volume;
  const Vec3 e = box.extent();
  const double box_volume = e.x() * e.y() * e.z();
  out.volume_error = box_volume > 0 ? std::abs(sum - box_volume) / box_volume : 0;
  return out;
}

} // namespace cleave::mesh

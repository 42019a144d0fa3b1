// The solid of a triangle soup: an exact arrangement of its triangles (CGAL's exact constructions),
// labelled by the generalized winding number. Kept in its own translation unit: CGAL compiles slowly.
#include <cleave/mesh/detail/internal.hpp>
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/solid.hpp>

#include "edges.hpp"

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_exact_constructions_kernel.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/intersections.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <map>
#include <optional>
#include <unordered_map>

namespace cleave::mesh {

namespace {

using EK = CGAL::Exact_predicates_exact_constructions_kernel;
using P3 = EK::Point_3;
using P2 = EK::Point_2;
using Vb = CGAL::Triangulation_vertex_base_with_info_2<std::uint32_t, EK>;
using Fb = CGAL::Constrained_triangulation_face_base_2<EK>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<EK, Tds, CGAL::Exact_intersections_tag>;

P3 exactPoint(const Vec3& v) { return P3(v.x(), v.y(), v.z()); }

// The labelling's pilot of the coarse winding number (solidSurface's CoarseWinding): this many groups,
// and the share of them it must decide for the rest to be tried coarse first.
constexpr std::size_t kCoarsePilot = 256;
constexpr double kCoarseKeep = 0.75;

// A segment (or, with a == b, a point) where another triangle meets this one.
struct Cut {
  P3 a, b;
};

// Everything another triangle contributes to `self`'s cuts: its intersection with `self`, exactly.
void intersect(const EK::Triangle_3& self, const EK::Triangle_3& other, std::vector<Cut>& cuts) {
  const auto hit = CGAL::intersection(self, other);
  if (!hit) return;
  if (const P3* p = boost::get<P3>(&*hit)) {
    cuts.push_back({*p, *p});
  } else if (const EK::Segment_3* s = boost::get<EK::Segment_3>(&*hit)) {
    cuts.push_back({s->source(), s->target()});
  } else if (const EK::Triangle_3* t = boost::get<EK::Triangle_3>(&*hit)) {
    for (int k = 0; k < 3; ++k) cuts.push_back({t->vertex(k), t->vertex(k + 1)});
  } else if (const auto* poly = boost::get<std::vector<P3>>(&*hit)) {
    for (std::size_t k = 0; k < poly->size(); ++k) cuts.push_back({(*poly)[k], (*poly)[(k + 1) % poly->size()]});
  }
}

// Exact predicates on the input's doubles (CGAL's static and dynamic filters, exact where they fail).
using IK = CGAL::Exact_predicates_inexact_constructions_kernel;
IK::Point_3 inputPoint(const Vec3& v) { return IK::Point_3(v.x(), v.y(), v.z()); }

// Which side of the plane of (a, b, c) the point d lies on: +1, −1, or 0 on it. Exact.
int side(const IK::Point_3& a, const IK::Point_3& b, const IK::Point_3& c, const IK::Point_3& d) {
  return int(CGAL::orientation(a, b, c, d));
}

// The vertex of three side signs (none zero, not all equal) that lies alone on its side.
int lonely(const std::array<int, 3>& s) { return s[0] == s[1] ? 2 : (s[0] == s[2] ? 1 : 0); }

// Whether the line through u and v meets the triangle (a, b, c) inside: +1 strictly inside, −1
// outside, 0 on an edge or corner (then the general intersection decides). Exact.
int lineThroughInside(const IK::Point_3& u, const IK::Point_3& v, const std::array<IK::Point_3, 3>& t) {
  const int o0 = side(u, v, t[0], t[1]), o1 = side(u, v, t[1], t[2]), o2 = side(u, v, t[2], t[0]);
  if (o0 == 0 || o1 == 0 || o2 == 0) return 0;
  return o0 == o1 && o1 == o2 ? 1 : -1;
}

// A pair in general position meets in a segment whose two ends are each where an edge of one
// triangle crosses the other's plane: found with exact predicates on the input alone, and built as
// such (an edge's point at a ratio of two plane distances), so that an exact evaluation, where a
// filter of the triangulation fails, costs a few rational operations instead of CGAL's whole
// triangle–triangle intersection. End points on an edge of `self` carry the edge (0: corners 0–1,
// 1: 1–2, 2: 2–0); the others lie strictly inside `self`, on an edge of `other` (its corners'
// coordinates, sorted, name the point: the cuts of two triangles that share that edge meet there).
struct GenericEnd {
  int self_edge = -1;             // −1: inside self
  std::array<Vec3, 2> other_edge; // inside self: the edge of other through it, its ends sorted
};
struct GenericCut {
  GenericEnd end[2];
  std::uint32_t other;
};

// Classifies the pair: true and `cut` set where it is in general position (no corner of either on the
// other's plane, no edge through the other's rim); false where the general intersection must decide.
bool genericCut(const std::array<IK::Point_3, 3>& t, const std::array<IK::Point_3, 3>& o, const std::array<Vec3, 3>& ov,
                GenericCut& cut) {
  std::array<int, 3> so{}, st{};
  for (int i = 0; i < 3; ++i) {
    so[i] = side(t[0], t[1], t[2], o[i]);
    st[i] = side(o[0], o[1], o[2], t[i]);
    if (so[i] == 0 || st[i] == 0) return false;
  }
  if ((so[0] == so[1] && so[1] == so[2]) || (st[0] == st[1] && st[1] == st[2])) return false;
  const int k = lonely(so), m = lonely(st);
  int found = 0;
  // The two edges of `other` from its lonely corner cross self's plane: inside self, they end the cut.
  for (const int j : {(k + 1) % 3, (k + 2) % 3}) {
    const int in = lineThroughInside(o[k], o[j], t);
    if (in == 0) return false;
    if (in > 0) {
      if (found == 2) return false;
      GenericEnd& e = cut.end[found++];
      e.self_edge = -1;
      e.other_edge = {ov[k], ov[j]};
      if (std::lexicographical_compare(e.other_edge[1].data(), e.other_edge[1].data() + 3, e.other_edge[0].data(),
                                       e.other_edge[0].data() + 3))
        std::swap(e.other_edge[0], e.other_edge[1]);
    }
  }
  // The two edges of self from its lonely corner cross other's plane: inside other, they end the cut.
  for (const int j : {(m + 1) % 3, (m + 2) % 3}) {
    const int in = lineThroughInside(t[m], t[j], o);
    if (in == 0) return false;
    if (in > 0) {
      if (found == 2) return false;
      // Edge (m, m+1) is edge m; edge (m+2, m) is edge m+2.
      cut.end[found++].self_edge = j == (m + 1) % 3 ? m : j;
    }
  }
  return found == 2;
}

// Triangle `t` of the soup split along its cuts: the pieces' corners rounded to doubles, each piece
// oriented as the triangle is. Everything exact is made and dropped on the calling thread (CGAL's lazy
// numbers are not shared between threads). `generic` counts the partners met in general position.
std::vector<std::array<Vec3, 3>> splitTriangle(const TriangleMesh& soup, std::uint32_t t,
                                               const std::vector<std::uint32_t>& partners, std::size_t& generic) {
  const Triangle& tri = soup.triangles[t];
  const std::array<Vec3, 3> tv{soup.vertices[tri[0]], soup.vertices[tri[1]], soup.vertices[tri[2]]};
  const std::array<IK::Point_3, 3> ti{inputPoint(tv[0]), inputPoint(tv[1]), inputPoint(tv[2])};
  const P3 A = exactPoint(tv[0]), B = exactPoint(tv[1]), C = exactPoint(tv[2]);
  std::optional<EK::Triangle_3> self; // built only for a pair the general intersection decides
  std::vector<Cut> cuts;
  std::vector<GenericCut> generic_cuts;
  for (std::uint32_t o : partners) {
    const Triangle& ot = soup.triangles[o];
    const std::array<Vec3, 3> ov{soup.vertices[ot[0]], soup.vertices[ot[1]], soup.vertices[ot[2]]};
    GenericCut g;
    if (genericCut(ti, {inputPoint(ov[0]), inputPoint(ov[1]), inputPoint(ov[2])}, ov, g)) {
      g.other = o;
      generic_cuts.push_back(g);
      continue;
    }
    if (!self) self.emplace(A, B, C);
    intersect(*self, EK::Triangle_3(exactPoint(ov[0]), exactPoint(ov[1]), exactPoint(ov[2])), cuts);
  }
  generic += generic_cuts.size();
  // Project along the normal's largest component, keeping the plane's handedness: axis a drops, and
  // (a+1, a+2) is counter-clockwise seen from +a.
  const Vec3 nd = (tv[1] - tv[0]).cross(tv[2] - tv[0]);
  const EK::Vector_3 n = CGAL::cross_product(B - A, C - A);
  int a = 0;
  nd.cwiseAbs().maxCoeff(&a);
  const int u = (a + 1) % 3, v = (a + 2) % 3;
  const bool reversed = CGAL::is_negative(n[a]);
  auto flat = [&](const P3& p) { return P2(p[u], p[v]); };
  auto flatInput = [&](const Vec3& p) { return P2(p[u], p[v]); };
  // Where segment (p, q) crosses the plane through `on` with normal `normal`: the ratio d_p / (d_p − d_q)
  // along it from p, d the distances to the plane (scaled by the normal); and that point, seen in
  // self's projection.
  auto ratioTo = [](const Vec3& p, const Vec3& q, const P3& on, const EK::Vector_3& normal) {
    const EK::FT dp = normal * (exactPoint(p) - on), dq = normal * (exactPoint(q) - on);
    return EK::FT(dp / (dp - dq));
  };
  auto pointAt = [&](const Vec3& p, const Vec3& q, const EK::FT& r) {
    const P2 fp = flatInput(p), fq = flatInput(q);
    return P2(fp.x() + (fq.x() - fp.x()) * r, fp.y() + (fq.y() - fp.y()) * r);
  };
  Cdt cdt;
  const Cdt::Vertex_handle corner[3] = {cdt.insert(flatInput(tv[0])), cdt.insert(flatInput(tv[1])),
                                        cdt.insert(flatInput(tv[2]))};
  std::vector<std::pair<Cdt::Vertex_handle, Cdt::Vertex_handle>> generic_edges(generic_cuts.size());
  if (!generic_cuts.empty()) {
    // Ends on self's edges: sorted along each edge by their ratio (exact comparisons, equal ratios one
    // vertex) and inserted into the edge they lie on, so that no point is located through a
    // collinear test.
    struct OnEdge {
      EK::FT ratio; // from the edge's first corner
      P2 point;
      std::size_t cut;
      int end;
    };
    std::array<std::vector<OnEdge>, 3> on_edge;
    std::map<std::array<double, 6>, Cdt::Vertex_handle> inside; // by the edge of other through the point
    for (std::size_t c = 0; c < generic_cuts.size(); ++c) {
      // Other's plane, made only for an end on self's edges (both ends may be).
      std::optional<std::pair<P3, EK::Vector_3>> other_plane;
      for (int e = 0; e < 2; ++e) {
        const GenericEnd& end = generic_cuts[c].end[e];
        if (end.self_edge < 0) {
          std::array<double, 6> key;
          for (int k = 0; k < 3; ++k) key[k] = end.other_edge[0][k], key[3 + k] = end.other_edge[1][k];
          auto [it, added] = inside.emplace(key, Cdt::Vertex_handle());
          if (added)
            it->second = cdt.insert(
                pointAt(end.other_edge[0], end.other_edge[1], ratioTo(end.other_edge[0], end.other_edge[1], A, n)));
          (e == 0 ? generic_edges[c].first : generic_edges[c].second) = it->second;
          continue;
        }
        const int i0 = end.self_edge, i1 = (end.self_edge + 1) % 3;
        if (!other_plane) {
          const Triangle& ot = soup.triangles[generic_cuts[c].other];
          const P3 o0 = exactPoint(soup.vertices[ot[0]]);
          other_plane.emplace(
              o0, CGAL::cross_product(exactPoint(soup.vertices[ot[1]]) - o0, exactPoint(soup.vertices[ot[2]]) - o0));
        }
        const EK::FT r = ratioTo(tv[i0], tv[i1], other_plane->first, other_plane->second);
        on_edge[i0].push_back({r, pointAt(tv[i0], tv[i1], r), c, e});
      }
    }
    for (int e = 0; e < 3; ++e) {
      auto& list = on_edge[e];
      std::stable_sort(list.begin(), list.end(), [](const OnEdge& x, const OnEdge& y) { return x.ratio < y.ratio; });
      Cdt::Vertex_handle prev = corner[e], last;
      const Cdt::Vertex_handle to = corner[(e + 1) % 3];
      for (std::size_t k = 0; k < list.size(); ++k) {
        if (k == 0 || list[k].ratio != list[k - 1].ratio) {
          Cdt::Face_handle f;
          int i = 0;
          // The rest of the edge is always an edge of the triangulation: it lies on the hull.
          if (cdt.is_edge(prev, to, f, i))
            last = cdt.insert(list[k].point, Cdt::EDGE, f, i);
          else
            last = cdt.insert(list[k].point);
          prev = last;
        }
        (list[k].end == 0 ? generic_edges[list[k].cut].first : generic_edges[list[k].cut].second) = last;
      }
    }
  }
  for (const Cut& c : cuts) {
    if (c.a == c.b)
      cdt.insert(flat(c.a));
    else
      cdt.insert_constraint(flat(c.a), flat(c.b));
  }
  // A generic cut that is already an edge of the triangulation is marked as a constraint on both of
  // its faces (what insert_constraint does after testing every edge around its end for collinearity);
  // the others are inserted.
  for (const auto& [x, y] : generic_edges) {
    if (x == y) continue;
    Cdt::Face_handle f;
    int i = 0;
    if (cdt.is_edge(x, y, f, i)) {
      f->set_constraint(i, true);
      f->neighbor(i)->set_constraint(cdt.mirror_index(f, i), true);
    } else {
      cdt.insert_constraint(x, y);
    }
  }
  // Back to the plane: p_a from n · (p − A) = 0, in doubles from the points' interval approximations
  // (a few ulps off the exact point; corners that should be one are welded afterwards). Each vertex
  // once; the triangle's own corners keep their input coordinates.
  const Vec3 a0 = tv[0];
  auto lift = [&](const P2& q) {
    double coord[3];
    coord[u] = CGAL::to_double(q.x());
    coord[v] = CGAL::to_double(q.y());
    coord[a] = a0[a] - (nd[u] * (coord[u] - a0[u]) + nd[v] * (coord[v] - a0[v])) / nd[a];
    return Vec3(coord[0], coord[1], coord[2]);
  };
  std::vector<Vec3> lifted;
  for (auto vh = cdt.finite_vertices_begin(); vh != cdt.finite_vertices_end(); ++vh) {
    vh->info() = std::uint32_t(lifted.size());
    const Cdt::Vertex_handle h = vh;
    lifted.push_back(h == corner[0] ? tv[0] : (h == corner[1] ? tv[1] : (h == corner[2] ? tv[2] : lift(vh->point()))));
  }
  std::vector<std::array<Vec3, 3>> out;
  for (auto f = cdt.finite_faces_begin(); f != cdt.finite_faces_end(); ++f) {
    std::array<Vec3, 3> piece{lifted[f->vertex(0)->info()], lifted[f->vertex(1)->info()], lifted[f->vertex(2)->info()]};
    if (reversed) std::swap(piece[1], piece[2]);
    out.push_back(piece);
  }
  return out;
}

struct VecHash {
  std::size_t operator()(const Vec3& p) const {
    std::uint64_t h = 1469598103934665603ull;
    for (int k = 0; k < 3; ++k) h = (h ^ std::bit_cast<std::uint64_t>(p[k] + 0.0)) * 1099511628211ull;
    return std::size_t(h ^ (h >> 29));
  }
};
struct VecEqual {
  bool operator()(const Vec3& p, const Vec3& q) const { return p.x() == q.x() && p.y() == q.y() && p.z() == q.z(); }
};

// A piece of the arrangement: its corners and the soup triangle it came from.
struct Piece {
  Triangle corners;
  std::uint32_t from;
};

// The corners sorted, for grouping coincident pieces; and +1 when the piece runs the same way round
// as the sorted triple's cyclic order, −1 otherwise.
std::array<std::uint32_t, 3> sortedKey(const Triangle& t) {
  std::array<std::uint32_t, 3> k = t;
  std::sort(k.begin(), k.end());
  return k;
}
int windingSign(const Triangle& t) {
  // Rotate the smallest index to the front; then the order of the other two tells the turn.
  int m = 0;
  for (int k = 1; k < 3; ++k)
    if (t[k] < t[m]) m = k;
  return t[(m + 1) % 3] < t[(m + 2) % 3] ? 1 : -1;
}

} // namespace

Result<TriangleMesh> solidSurface(const TriangleMesh& soup, const WindingFunction& winding, SolidReport* report,
                                  const CoarseWinding* coarse,
                                  const std::vector<std::pair<std::uint32_t, std::uint32_t>>* known_pairs) {
  if (!isStructurallyValid(soup)) return {ErrorCode::InvalidArgument, "solid of a structurally invalid mesh"};
  if (soup.triangles.empty()) return {ErrorCode::EmptyMesh, "solid of a mesh without triangles"};
  SolidReport rep;
  rep.input_triangles = soup.triangleCount();
  auto t0 = std::chrono::steady_clock::now();
  auto lap = [&t0] {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - t0).count();
    t0 = now;
    return s;
  };
  const std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs =
      known_pairs ? *known_pairs : selfIntersections(soup, 0.0);
  rep.intersecting_pairs = pairs.size();
  rep.seconds_pairs = lap();

  // Partners of every cut triangle, in a fixed order.
  const std::size_t nt = soup.triangleCount();
  std::vector<std::vector<std::uint32_t>> partners(nt);
  for (const auto& [s, t] : pairs) {
    partners[s].push_back(t);
    partners[t].push_back(s);
  }
  std::vector<std::uint32_t> cut;
  for (std::uint32_t t = 0; t < nt; ++t)
    if (!partners[t].empty()) cut.push_back(t);
  rep.triangles_split = cut.size();
  std::vector<std::vector<std::array<Vec3, 3>>> split(cut.size());
  std::atomic<std::size_t> generic{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cut.size(), 8), [&](const tbb::blocked_range<std::size_t>& r) {
    std::size_t g = 0;
    for (std::size_t i = r.begin(); i != r.end(); ++i) split[i] = splitTriangle(soup, cut[i], partners[cut[i]], g);
    generic += g;
  });
  rep.generic_pairs = generic / 2;

  rep.seconds_split = lap();
  // One vertex per distinct double point, the soup's own first (uncut triangles keep their corners).
  TriangleMesh all;
  all.vertices = soup.vertices;
  std::unordered_map<Vec3, std::uint32_t, VecHash, VecEqual> index;
  index.reserve(soup.vertices.size() * 2);
  for (std::uint32_t i = 0; i < soup.vertices.size(); ++i) index.emplace(soup.vertices[i], i);
  auto vertexOf = [&](const Vec3& p) {
    auto [it, added] = index.emplace(p, std::uint32_t(all.vertices.size()));
    if (added) all.vertices.push_back(p);
    return it->second;
  };
  std::vector<Piece> pieces;
  pieces.reserve(nt + 4 * cut.size());
  std::size_t next_cut = 0;
  for (std::uint32_t t = 0; t < nt; ++t) {
    const Triangle& tri = soup.triangles[t];
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) continue;
    if (next_cut < cut.size() && cut[next_cut] == t) {
      for (const auto& p : split[next_cut]) pieces.push_back({{vertexOf(p[0]), vertexOf(p[1]), vertexOf(p[2])}, t});
      ++next_cut;
      continue;
    }
    pieces.push_back({tri, t});
  }
  // Points within the weld distance of each other (one exact point rounded from two cuts, cuts that
  // meet a corner a rounding error away) become one vertex: rounding them apart would leave pieces
  // thinner than any double can hold, and edges that no longer pair up.
  // The soup's own vertices come first, so a new point snaps onto a corner of the input.
  if (!cut.empty()) {
    const std::vector<std::uint32_t> weld =
        detail::weldMap(all.vertices, SolidTolerances::kWeld * referencedBounds(soup).diagonal());
    std::size_t kept_pieces = 0;
    for (Piece& p : pieces) {
      for (std::uint32_t& v : p.corners) v = weld[v];
      if (p.corners[0] == p.corners[1] || p.corners[1] == p.corners[2] || p.corners[0] == p.corners[2]) {
        ++rep.rounded_away;
        continue;
      }
      pieces[kept_pieces++] = p;
    }
    pieces.resize(kept_pieces);
  }

  // Coincident pieces form one group; its multiplicity is the sum of their turns against the first's.
  std::vector<std::uint32_t> order(pieces.size());
  for (std::uint32_t i = 0; i < order.size(); ++i) order[i] = i;
  std::vector<std::array<std::uint32_t, 3>> keys(pieces.size());
  for (std::size_t i = 0; i < pieces.size(); ++i) keys[i] = sortedKey(pieces[i].corners);
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) { return keys[x] < keys[y]; });
  struct Group {
    std::uint32_t first;
    int multiplicity;
  };
  std::vector<Group> groups;
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i;
    const std::uint32_t first = order[i];
    const int ref = windingSign(pieces[first].corners);
    int k = 0;
    for (; j < order.size() && keys[order[j]] == keys[first]; ++j) k += windingSign(pieces[order[j]].corners) * ref;
    rep.coincident_pieces += j - i - 1;
    groups.push_back({first, k});
    i = j;
  }
  rep.pieces = groups.size();

  rep.seconds_group = lap();
  // Patches: where the soup is closed in the edge sense (every directed edge balanced by its reverse),
  // its winding number is an integer, constant on either side of the surface between the arrangement's
  // cut lines. Two groups of multiplicity ±1 that alone share an edge, running it in opposite
  // directions (each as its multiplicity turns it), then have the same w behind and in front: the
  // patch they belong to is labelled as a whole. An open soup's w varies along a patch (it depends on
  // the distance to the rim), and every group is evaluated.
  std::vector<std::uint32_t> patch(groups.size());
  for (std::uint32_t g = 0; g < patch.size(); ++g) patch[g] = g;
  if (detail::boundaryChain(soup).empty()) {
    std::vector<Triangle> turned(groups.size(), Triangle{0, 0, 0}); // collapsed: no edges
    for (std::size_t g = 0; g < groups.size(); ++g) {
      if (std::abs(groups[g].multiplicity) != 1) continue;
      turned[g] = pieces[groups[g].first].corners;
      if (groups[g].multiplicity < 0) std::swap(turned[g][1], turned[g][2]);
    }
    detail::DisjointSets sets(groups.size());
    const std::vector<detail::EdgeUse> uses = detail::sortedEdgeUses(turned);
    detail::forEachEdge(uses, [&](std::size_t first, std::size_t last) {
      if (last - first == 2 && uses[first].forward != uses[first + 1].forward)
        sets.unite(uses[first].triangle, uses[first + 1].triangle);
    });
    for (std::uint32_t g = 0; g < patch.size(); ++g) patch[g] = sets.find(g);
  }
  // Label: w just behind the first piece of each group, along its source triangle's normal; in front it
  // is exactly k less. A patch is sampled at its two groups of largest height (the probes farthest from
  // any other surface; the first in group order among equals). Where the two disagree (a cut the
  // arrangement missed, a weld that joined what it should not), every group of the patch is evaluated.
  const double probe = SolidTolerances::kProbe * referencedBounds(soup).diagonal();
  std::vector<double> height(groups.size(), 0.0);
  auto corners = [&](std::size_t g) {
    const Piece& p = pieces[groups[g].first];
    return std::array<Vec3, 3>{all.vertices[p.corners[0]], all.vertices[p.corners[1]], all.vertices[p.corners[2]]};
  };
  for (std::size_t g = 0; g < groups.size(); ++g) {
    const auto [a, b, c] = corners(g);
    const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
    height[g] = longest > 0 ? (b - a).cross(c - a).norm() / longest : 0.0;
  }
  std::vector<std::uint32_t> best(groups.size(), UINT32_MAX), second(groups.size(), UINT32_MAX);
  for (std::uint32_t g = 0; g < groups.size(); ++g) {
    std::uint32_t &b1 = best[patch[g]], &b2 = second[patch[g]];
    if (b1 == UINT32_MAX || height[g] > height[b1]) {
      b2 = b1;
      b1 = g;
    } else if (b2 == UINT32_MAX || height[g] > height[b2]) {
      b2 = g;
    }
  }
  // w behind each evaluated group, as its first piece runs.
  std::vector<double> behind_of(groups.size(), 0.0);
  std::atomic<std::size_t> coarse_taken{0};
  // Where a group's w is sampled: behind its first piece's centroid along its source's normal.
  auto probeOf = [&](std::uint32_t g) {
    const auto [a, b, c] = corners(g);
    Vec3 n = doubleAreaVector(soup, pieces[groups[g].first].from);
    n /= n.norm();
    const double eps = height[g] > 0 ? std::min(probe, 0.25 * height[g]) : probe;
    return Vec3((a + b + c) / 3.0 - eps * n);
  };
  // The coarse value where it is within 1/2 − error of an integer: then on the same side of every
  // half-integer as the true one, and the labels (behind, in front, and across a patch) compare w with
  // half-integers only.
  auto tryCoarse = [&](std::uint32_t g) {
    const double w = coarse->at(probeOf(g));
    if (!(std::abs(w - std::round(w)) < 0.5 - coarse->error)) return false;
    behind_of[g] = w;
    ++coarse_taken;
    return true;
  };
  auto evaluate = [&](const std::vector<std::uint32_t>& which) {
    // A pilot of the first kCoarsePilot groups, in order, says whether the coarse pass pays: it costs
    // about 0.7 of a full evaluation so close to the surface (hammock), so it is kept where it decides
    // at least kCoarseKeep of the pilot (hammock 99.9%, white_lily 79%; table_football's 24% made its
    // labelling 1.36× slower). The labels are the same either way.
    std::size_t first = 0;
    bool use_coarse = false;
    if (coarse) {
      first = std::min(which.size(), kCoarsePilot);
      std::size_t taken = 0;
      for (std::size_t i = 0; i < first; ++i)
        if (tryCoarse(which[i]))
          ++taken;
        else
          behind_of[which[i]] = winding(probeOf(which[i]));
      use_coarse = double(taken) >= kCoarseKeep * double(first);
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(first, which.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        for (std::size_t i = r.begin(); i != r.end(); ++i) {
                          const std::uint32_t g = which[i];
                          if (!(use_coarse && tryCoarse(g))) behind_of[g] = winding(probeOf(g));
                        }
                      });
    rep.evaluations += which.size();
  };
  std::vector<std::uint32_t> samples;
  for (std::uint32_t g = 0; g < groups.size(); ++g)
    for (std::uint32_t s : {best[g], second[g]})
      if (s != UINT32_MAX) samples.push_back(s);
  evaluate(samples);
  // Where a patch is one group or its samples agree, w behind group g (as its first piece runs) follows
  // from the best sample's: behind the patch as the multiplicities turn its groups, one more than behind
  // a group turned against it.
  auto labelOf = [&](std::uint32_t g, double behind) -> signed char {
    const double front = behind - groups[g].multiplicity;
    const bool in_b = behind > 0.5, in_f = front > 0.5;
    return in_b && !in_f ? 1 : (!in_b && in_f ? -1 : (in_b ? 0 : 2));
  };
  auto turnedBehind = [&](std::uint32_t s) { return groups[s].multiplicity < 0 ? behind_of[s] + 1 : behind_of[s]; };
  auto fromPatch = [&](std::uint32_t g, double turned_behind) {
    return groups[g].multiplicity < 0 ? turned_behind - 1 : turned_behind;
  };
  std::vector<char> patch_split(groups.size(), 0);
  std::vector<std::uint32_t> rest;
  for (std::uint32_t r = 0; r < groups.size(); ++r) {
    if (second[r] == UINT32_MAX) continue;
    const std::uint32_t s = best[r];
    if (labelOf(second[r], fromPatch(second[r], turnedBehind(s))) != labelOf(second[r], behind_of[second[r]])) {
      patch_split[r] = 1;
      ++rep.patches_split;
    }
  }
  for (std::uint32_t g = 0; g < groups.size(); ++g)
    if (patch_split[patch[g]] && g != best[patch[g]] && g != second[patch[g]]) rest.push_back(g);
  evaluate(rest);
  std::vector<signed char> label(groups.size(), 0); // +1 keep, -1 keep turned, 0 drop inside, 2 drop outside
  for (std::uint32_t g = 0; g < groups.size(); ++g) {
    const std::uint32_t r = patch[g], s = best[r];
    const bool own = patch_split[r] || g == s || g == second[r];
    label[g] = labelOf(g, own ? behind_of[g] : fromPatch(g, turnedBehind(s)));
  }

  rep.coarse_evaluations = coarse_taken.load();
  rep.seconds_label = lap();
  TriangleMesh out;
  std::vector<std::uint32_t> remap(all.vertices.size(), UINT32_MAX);
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (label[g] == 0) {
      ++rep.inside;
      continue;
    }
    if (label[g] == 2) {
      ++rep.outside;
      continue;
    }
    const Piece& p = pieces[groups[g].first];
    Triangle c = p.corners;
    if (label[g] < 0) {
      std::swap(c[1], c[2]);
      ++rep.flipped;
    } else {
      ++rep.kept;
    }
    for (std::uint32_t& v : c) {
      if (remap[v] == UINT32_MAX) {
        remap[v] = std::uint32_t(out.vertices.size());
        out.vertices.push_back(all.vertices[v]);
      }
      v = remap[v];
    }
    out.triangles.push_back(c);
    out.source.push_back(soup.source[p.from]);
  }
  // Triangles in the input's order (grouping sorted them by corners); vertices renumbered in that order.
  {
    std::vector<std::uint32_t> perm(out.triangles.size());
    for (std::uint32_t i = 0; i < perm.size(); ++i) perm[i] = i;
    // Each output triangle's group's first piece, whose index follows the input triangles' order.
    std::vector<std::uint32_t> piece_of;
    piece_of.reserve(out.triangles.size());
    for (std::size_t g = 0; g < groups.size(); ++g)
      if (label[g] == 1 || label[g] == -1) piece_of.push_back(groups[g].first);
    std::sort(perm.begin(), perm.end(), [&](std::uint32_t x, std::uint32_t y) { return piece_of[x] < piece_of[y]; });
    TriangleMesh sorted;
    std::vector<std::uint32_t> vmap(out.vertices.size(), UINT32_MAX);
    for (std::uint32_t i : perm) {
      Triangle c = out.triangles[i];
      for (std::uint32_t& v : c) {
        if (vmap[v] == UINT32_MAX) {
          vmap[v] = std::uint32_t(sorted.vertices.size());
          sorted.vertices.push_back(out.vertices[v]);
        }
        v = vmap[v];
      }
      sorted.triangles.push_back(c);
      sorted.source.push_back(out.source[i]);
    }
    out = std::move(sorted);
  }
  const EdgeTopology topo = edgeTopology(out);
  rep.boundary_edges = topo.open_edges;
  rep.nonmanifold_edges = topo.nonmanifold_edges;
  rep.closed = topo.closed;
  rep.changed = rep.triangles_split > 0 || rep.inside > 0 || rep.outside > 0 || rep.flipped > 0 ||
                rep.coincident_pieces > 0 || rep.rounded_away > 0;
  if (report) *report = rep;
  return out;
}

} // namespace cleave::mesh

// The rigid phase's world: overlaps between bodies handed over by the PD phase are undone before the
// first step, by translations in the inverse ratio of the masses, with momentum and kinetic energy
// untouched; a piece pressed into a pocket of a cluster goes back to where it fitted.
#include <cleave/mesh/primitives.hpp>
#include <cleave/sim/rigid_world.hpp>

#include "support_map.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <tuple>

using namespace cleave;
using namespace cleave::sim;

namespace {

std::vector<Vec3> corners(const Vec3& lo, const Vec3& hi) {
  std::vector<Vec3> c;
  for (int k = 0; k < 8; ++k) c.emplace_back(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z());
  return c;
}

// A solid box [lo, hi] of the given mass, moving at v.
RigidBodySpec box(double mass, const Vec3& lo, const Vec3& hi, const Vec3& v = Vec3::Zero()) {
  RigidBodySpec b;
  const Vec3 d = hi - lo;
  b.mass = mass;
  b.centroid = 0.5 * (lo + hi);
  b.inertia =
      (mass / 12) *
      Vec3(d.y() * d.y() + d.z() * d.z(), d.x() * d.x() + d.z() * d.z(), d.x() * d.x() + d.y() * d.y()).asDiagonal();
  b.velocity = v;
  b.hulls = {corners(lo, hi)};
  return b;
}

RigidWorld world() {
  RigidWorldOptions o;
  o.ground = RigidGround{};
  return RigidWorld::create(o).value();
}

} // namespace

TEST(RigidWorld, SeparatePushesOverlappingBodiesApartInTheirInverseMassRatio) {
  RigidWorld w = world();
  // A (1 kg) and B (3 kg), 10 cm cubes overlapping by 1 cm along x; C (2 kg) 5 mm into the ground.
  ASSERT_TRUE(w.addBody(box(1, Vec3(-0.05, -0.05, 0.15), Vec3(0.05, 0.05, 0.25), Vec3(1, 0.5, 0))).isOk());
  ASSERT_TRUE(w.addBody(box(3, Vec3(0.04, -0.05, 0.15), Vec3(0.14, 0.05, 0.25), Vec3(-2, 0, 1))).isOk());
  ASSERT_TRUE(w.addBody(box(2, Vec3(0.5, -0.05, -0.005), Vec3(0.6, 0.05, 0.095), Vec3(0, 0, -3))).isOk());
  const Vec3 p0 = w.momentum();
  const double e0 = w.kineticEnergy();
  const double tolerance = 1e-4;
  const RigidWorld::Separation s = w.separate(tolerance);
  EXPECT_LE(s.deepest_left, tolerance);
  EXPECT_LT(s.passes, 10);
  // The centimetre shared 3:1: A moves 7.5 mm, B 2.5 mm; the ground does not move, so C rises 5 mm.
  EXPECT_NEAR(w.pose(0).position.x(), -0.0075, 2 * tolerance);
  EXPECT_NEAR(w.pose(1).position.x(), 0.09 + 0.0025, 2 * tolerance);
  EXPECT_NEAR(w.pose(0).position.z(), 0.2, 1e-6);
  EXPECT_NEAR(w.pose(2).position.z(), 0.05, 2 * tolerance);
  EXPECT_NEAR(s.largest_move, 0.0075, 2 * tolerance);
  // Translations only: velocities, momentum and kinetic energy as they were.
  EXPECT_EQ(w.momentum(), p0);
  EXPECT_EQ(w.kineticEnergy(), e0);
  EXPECT_EQ(w.velocity(0), Vec3(1, 0.5, 0));
  for (std::size_t k = 0; k < 3; ++k) EXPECT_EQ(w.pose(k).rotation.coeffs(), Eigen::Quaterniond::Identity().coeffs());
}

TEST(RigidWorld, APiecePressedIntoAPocketGoesBackToWhereItFitted) {
  // A 10 kg U (a floor and two walls) on the ground, and a 1 kg block that fitted its slot exactly,
  // pressed 1 cm down into the floor and 1 cm into a wall.
  RigidWorld w = world();
  RigidBodySpec u = box(10, Vec3(-0.1, -0.05, 0), Vec3(0.1, 0.05, 0.1));
  u.hulls = {corners(Vec3(-0.1, -0.05, 0), Vec3(0.1, 0.05, 0.02)),
             corners(Vec3(-0.1, -0.05, 0.02), Vec3(-0.05, 0.05, 0.1)),
             corners(Vec3(0.05, -0.05, 0.02), Vec3(0.1, 0.05, 0.1))};
  ASSERT_TRUE(w.addBody(u).isOk());
  const Vec3 slot(0, 0, 0.06), pressed(0.01, 0, -0.01);
  ASSERT_TRUE(
      w.addBody(box(1, slot + pressed - Vec3(0.05, 0.05, 0.04), slot + pressed + Vec3(0.05, 0.05, 0.04))).isOk());
  const std::vector<Pose> homes = {{u.centroid, Eigen::Quaterniond::Identity()},
                                   {slot, Eigen::Quaterniond::Identity()}};
  const double tolerance = 1e-4;
  const RigidWorld::Separation s = w.separate(tolerance, 60, homes);
  EXPECT_LE(s.deepest_left, tolerance);
  // Back in its slot relative to the U, to within the tolerance.
  const Vec3 offset = w.pose(1).position - w.pose(0).position;
  EXPECT_LT((offset - (slot - u.centroid)).norm(), 3 * tolerance) << offset.transpose();
  // Nothing went into the ground.
  EXPECT_GT(w.pose(0).position.z(), u.centroid.z() - tolerance);
}

// Bullet rounds a hull by its collision margin, so the hull is shrunk by it first; at a sharp corner
// the rounding pulls the corner in by several margins. A needle-like tetrahedron (its apex 5.7 degrees
// from its axis), apex down and 1 mm into the ground, is pushed out until its apex itself is at the
// ground, within the allowed shortfall (0.2% of its thinnest extent, 34 um) and the tolerance. With
// the margin at 1% of that extent whatever the corner, the rounded apex lay 1.5 mm above the real one,
// and separate() saw no overlap at all.
TEST(RigidWorld, ANeedlesApexIsPushedOutOfTheGroundAsFarAsTheApexItself) {
  RigidWorld w = world();
  const double depth = 0.001, height = 0.1, half = 0.01;
  const std::vector<Vec3> hull = {Vec3(0, 0, -depth), Vec3(-half, -half, height - depth),
                                  Vec3(half, -half, height - depth), Vec3(0, half, height - depth)};
  RigidBodySpec b;
  b.mass = 0.01;
  b.centroid = Vec3::Zero();
  for (const Vec3& p : hull) b.centroid += p / 4;
  b.inertia = Eigen::Matrix3d::Identity() * 1e-5;
  b.hulls = {hull};
  ASSERT_TRUE(w.addBody(b).isOk());
  const double tolerance = 1e-6;
  const RigidWorld::Separation s = w.separate(tolerance);
  EXPECT_LE(s.deepest_left, tolerance);
  const Pose p = w.pose(0);
  const double apex = (p.rotation * (hull[0] - b.centroid) + p.position).z();
  const double thinnest = 1.5 * half; // the base triangle's height along y
  EXPECT_GT(apex, -(0.002 * thinnest + 2 * tolerance)) << "the apex was left in the ground";
  EXPECT_LT(apex, 1e-4) << "pushed out by far more than it was in";
}

// A thin shard thrown along the ground slides on it, not in it. Bullet found one contact point per
// step between a hull and the ground plane; sliding, each was dropped the next step, and the one left,
// under a corner far from the centre, was pushed out mostly by a turn that split impulse applies only
// in part: the ball-through-pane demo's 68 g shard slid 30 m with its centre 7 mm below the ground.
TEST(RigidWorld, AShardThrownAlongTheGroundSlidesOnItNotInIt) {
  RigidWorldOptions o;
  o.ground = RigidGround{};
  o.ground->friction = 0.6;
  o.ground->restitution = 0.15;
  RigidWorld w = RigidWorld::create(o).value();
  // 8 x 5 cm of 6 mm glass (60 g), tilted 15 degrees about its long side, its low edge 2 cm up,
  // thrown at 20 m/s along the ground and falling at 1 m/s.
  const Vec3 lo(-0.04, -0.025, -0.003), hi(0.04, 0.025, 0.003);
  RigidBodySpec b = box(0.06, lo, hi, Vec3(20, 0, -1));
  const Eigen::Quaterniond tilt(Eigen::AngleAxisd(15 * M_PI / 180, Vec3::UnitX()));
  const Vec3 at(0, 0, 0.02 + 0.025 * std::sin(15 * M_PI / 180) + 0.003);
  for (Vec3& c : b.hulls[0]) c = tilt * c + at;
  b.centroid = at;
  b.inertia = tilt.toRotationMatrix() * b.inertia * tilt.toRotationMatrix().transpose();
  ASSERT_TRUE(w.addBody(b).isOk());
  // Its deepest corner once it has landed (a step's fall, 5 mm, can be in the ground as it lands).
  double deepest = 0, travelled = 0;
  for (int i = 0; i < 240 * 3; ++i) {
    w.step();
    const Pose p = w.pose(0);
    if (i >= 24)
      for (const Vec3& c : b.hulls[0]) deepest = std::min(deepest, (p.rotation * (c - b.centroid) + p.position).z());
    travelled = p.position.x();
  }
  EXPECT_GT(travelled, 20.0) << "it slid";
  // With one contact point per step it slid 8 mm deep.
  EXPECT_GT(deepest, -0.0005) << "a corner went half a millimetre into the ground";
}

// A ball that rolls on along a row of still boxes keeps Bullet's whole island awake: the boxes touch
// each other and the ball touches the box under it. Sleeping by the body fixes the boxes far from the
// ball while it rolls, frees each box before the ball reaches it, and the run ends as Bullet's own
// sleeping would have it: every box where it was, the ball rolled across.
TEST(RigidWorld, OneMovingBodyDoesNotKeepAStillPileAwake) {
  auto run = [](bool by_body) {
    RigidWorldOptions o;
    o.ground = RigidGround{};
    o.ground->friction = 0.8;
    o.rolling_resistance = 0, o.angular_damping = 0, o.linear_damping = 0;
    o.sleep_by_body = by_body;
    RigidWorld w = RigidWorld::create(o).value();
    for (int k = 0; k < 24; ++k)
      EXPECT_TRUE(w.addBody(box(1.0, Vec3(0.1 * k, 0, 0), Vec3(0.1 * k + 0.1, 0.1, 0.1))).isOk());
    // A 5 cm ball on the first box, rolling along the row at 0.6 m/s.
    EXPECT_TRUE(w.addSphere(0.025, 0.05, Vec3(0.05, 0.05, 0.125), Vec3(0.6, 0, 0), 0.8, 0.0).isOk());
    std::size_t most_fixed = 0;
    for (int i = 0; i < 240 * 3; ++i) {
      w.step();
      most_fixed = std::max(most_fixed, w.sleepCounts().fixed_now);
    }
    std::vector<Vec3> at;
    for (std::size_t k = 0; k < w.bodies(); ++k) at.push_back(w.pose(k).position);
    return std::make_tuple(most_fixed, w.sleepCounts(), at);
  };
  const auto [fixed_island, counts_island, at_island] = run(false);
  const auto [fixed_body, counts_body, at_body] = run(true);
  EXPECT_EQ(fixed_island, 0u);
  EXPECT_EQ(counts_island.fixings, 0u);
  // Most of the row is fixed at some point while the ball rolls on, and boxes ahead of it are freed.
  EXPECT_GE(fixed_body, 16u);
  EXPECT_GT(counts_body.freeings, 5u);
  // The ball rolled well along the row in both runs (0.6 m/s for 3 s, less its start), and no box moved
  // by more than a millimetre.
  EXPECT_GT(at_island.back().x(), 1.2);
  EXPECT_GT(at_body.back().x(), 1.2);
  EXPECT_NEAR(at_body.back().x(), at_island.back().x(), 0.05);
  for (int k = 0; k < 24; ++k) {
    EXPECT_LT((at_body[k] - Vec3(0.1 * k + 0.05, 0.05, 0.05)).norm(), 1e-3) << k;
    EXPECT_LT((at_island[k] - Vec3(0.1 * k + 0.05, 0.05, 0.05)).norm(), 1e-3) << k;
  }
}

// A fixed body is a body again before a moving one reaches it: a box at rest long enough to be fixed,
// hit by a ball at 3 m/s, takes the ball's momentum as a free box does.
TEST(RigidWorld, AFixedBodyHitByAMovingOneMovesAsIfItHadNeverSlept) {
  auto run = [](bool by_body) {
    RigidWorldOptions o;
    o.ground = RigidGround{};
    o.sleep_by_body = by_body;
    RigidWorld w = RigidWorld::create(o).value();
    EXPECT_TRUE(w.addBody(box(0.5, Vec3(0, 0, 0), Vec3(0.1, 0.1, 0.1))).isOk());
    // A far ball that sits still, so that Bullet's island sleeping is not what is tested.
    EXPECT_TRUE(w.addSphere(0.03, 0.1, Vec3(5, 0, 0.03), Vec3::Zero()).isOk());
    for (int i = 0; i < 240; ++i) w.step();
    const bool fixed = w.sleepCounts().fixed_now == 2;
    EXPECT_TRUE(w.addSphere(0.03, 0.5, Vec3(-0.5, 0.05, 0.05), Vec3(3, 0, 0), 0.5, 0.5).isOk());
    double fastest = 0;
    for (int i = 0; i < 60; ++i) {
      w.step();
      fastest = std::max(fastest, w.velocity(0).x());
    }
    return std::make_tuple(fixed, fastest, w.pose(0).position.x());
  };
  const auto [fixed_body, fastest_body, x_body] = run(true);
  const auto [fixed_island, fastest_island, x_island] = run(false);
  EXPECT_TRUE(fixed_body);
  EXPECT_FALSE(fixed_island);
  EXPECT_GT(fastest_island, 1.0);
  EXPECT_NEAR(fastest_body, fastest_island, 0.05 * fastest_island);
  EXPECT_NEAR(x_body, x_island, 0.01);
}

namespace {

// A convex polytope as the support map takes it: the mesh's vertices, and its triangles' edges as the
// neighbours (each edge from both ends).
detail::SupportMap mapOf(const mesh::TriangleMesh& m) {
  std::vector<std::vector<std::uint32_t>> nb(m.vertices.size());
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) nb[t[k]].push_back(t[(k + 1) % 3]), nb[t[(k + 1) % 3]].push_back(t[k]);
  return detail::SupportMap(m.vertices, nb);
}

double scan(const detail::SupportMap& s, const Vec3& d) {
  double best = -HUGE_VAL;
  for (std::uint32_t i = 0; i < s.size(); ++i) best = std::max(best, s.point(i).dot(d));
  return best;
}

} // namespace

// The climb reaches as far as a scan of every vertex, in every direction: on a stretched and sheared
// 642-vertex sphere (an affine image keeps it convex, its edges those of its triangles), and on a box,
// whose faces across the axes tie four vertices each.
TEST(SupportMap, ClimbingTheEdgesReachesAsFarAsAScanOfEveryVertex) {
  mesh::TriangleMesh ball = mesh::makeIcosphere(1.0, 3), box = mesh::makeBox(Vec3(0.3, 2.0, 0.05));
  ASSERT_EQ(ball.vertices.size(), 642u);
  Eigen::Matrix3d affine;
  affine << 3.0, 0.4, 0.0, 0.0, 1.0, 0.7, 0.2, 0.0, 0.25;
  for (Vec3& v : ball.vertices) v = affine * v + Vec3(5, -2, 1);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  for (const mesh::TriangleMesh* m : {&ball, &box}) {
    const detail::SupportMap s = mapOf(*m);
    std::vector<Vec3> dirs;
    for (int k = 0; k < 20000; ++k) dirs.emplace_back(g(rng), g(rng), g(rng));
    for (int a = 0; a < 3; ++a)
      for (double sign : {-1.0, 1.0}) dirs.push_back(sign * Vec3::Unit(a)); // the ties
    dirs.emplace_back(1, 1, 0), dirs.emplace_back(-1, 1, 1);                // cube-cell corners
    int worse = 0;
    for (const Vec3& d : dirs) {
      const std::uint32_t i = s.farthest(d);
      ASSERT_LT(i, s.size());
      const double want = scan(s, d), got = s.point(i).dot(d);
      if (got < want - 1e-12 * (1 + std::abs(want))) ++worse;
    }
    EXPECT_EQ(worse, 0) << m->vertices.size() << " vertices";
  }
}

// Zero, NaN and infinite directions give a vertex of the hull; a map whose neighbour lists are empty
// (a wrong input) stops at its start vertex instead of looping.
TEST(SupportMap, DegenerateDirectionsAndMissingNeighboursStillGiveAVertex) {
  const detail::SupportMap s = mapOf(mesh::makeIcosphere(1.0, 1));
  for (const Vec3& d : {Vec3(0, 0, 0), Vec3(NAN, 1, 0), Vec3(HUGE_VAL, 0, 1), Vec3(1e-300, -1e-300, 0)})
    EXPECT_LT(s.farthest(d), s.size()) << d.transpose();
  const mesh::TriangleMesh ball = mesh::makeIcosphere(1.0, 1);
  const detail::SupportMap lonely(ball.vertices, {});
  const Vec3 d(0.3, -0.2, 0.9);
  const std::uint32_t i = lonely.farthest(d);
  ASSERT_LT(i, lonely.size());
  // The start cell's vertex is the farthest along the cell's centre, so it is close to the best.
  EXPECT_GT(lonely.point(i).dot(d.normalized()), 0.8);
}

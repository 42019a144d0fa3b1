// The rigid phase's world: overlaps between bodies handed over by the PD phase are undone before the
// first step, by translations in the inverse ratio of the masses, with momentum and kinetic energy
// untouched; a piece pressed into a pocket of a cluster goes back to where it fitted.
#include <cleave/sim/rigid_world.hpp>

#include <gtest/gtest.h>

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

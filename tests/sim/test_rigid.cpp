// Rigid motion from material points: the least-squares rigid fit recovers known rotations (also of
// flat and collinear sets, never as a reflection), and the rigid body of a cluster carries exactly
// the points' mass, momentum and angular momentum.
#include <cleave/sim/bonds.hpp>
#include <cleave/sim/rigid.hpp>

#include <gtest/gtest.h>

#include <random>

using namespace cleave;
using namespace cleave::sim;

namespace {

std::vector<Vec3> moved(const std::vector<Vec3>& X, const Eigen::Quaterniond& q, const Vec3& t) {
  std::vector<Vec3> x;
  for (const Vec3& p : X) x.push_back(q * p + t);
  return x;
}

} // namespace

TEST(RigidFit, RecoversAKnownRotationAndTranslation) {
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(0.05, 0.03, 0.02), 0.005).value();
  std::vector<double> w(pts.size());
  for (std::size_t i = 0; i < w.size(); ++i) w[i] = 1.0 + double(i % 7);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(2.5, Vec3(1, -2, 0.5).normalized()));
  const Vec3 t(0.3, -1.2, 4.0);
  const auto x = moved(pts.position, q, t);
  auto fit = fitRigidTransform(pts.position, x, w);
  ASSERT_TRUE(fit.isOk());
  EXPECT_NEAR(std::abs(fit->rotation.dot(q)), 1.0, 1e-12);
  EXPECT_LT(fit->rms_error, 1e-12);
  for (std::size_t i = 0; i < x.size(); ++i) EXPECT_LT((fit->apply(pts.position[i]) - x[i]).norm(), 1e-12);
  // With noise of 1e-4 m the fit's error is the noise's, not more.
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1e-4);
  auto noisy = x;
  for (Vec3& p : noisy) p += Vec3(g(rng), g(rng), g(rng));
  auto rough = fitRigidTransform(pts.position, noisy, w);
  ASSERT_TRUE(rough.isOk());
  EXPECT_LT(rough->rms_error, 2.5e-4);
  EXPECT_GT(std::abs(rough->rotation.dot(q)), 1.0 - 1e-5);
}

TEST(RigidFit, FlatSingleAndCollinearSetsAndBadInput) {
  // A flat set turned over: a proper rotation, never the mirror image.
  std::vector<Vec3> flat;
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 4; ++j) flat.emplace_back(0.01 * i, 0.01 * j, 0);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(3.0, Vec3(0.2, 1, 0.1).normalized()));
  const std::vector<double> w(flat.size(), 1.0);
  auto fit = fitRigidTransform(flat, moved(flat, q, Vec3(1, 2, 3)), w);
  ASSERT_TRUE(fit.isOk());
  EXPECT_NEAR(fit->rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(fit->rotation.dot(q)), 1.0, 1e-10);
  // One point: it moves, it does not turn.
  const std::vector<Vec3> one = {Vec3(1, 1, 1)}, there = {Vec3(2, 0, 5)};
  auto single = fitRigidTransform(one, there, std::vector<double>{2.0});
  ASSERT_TRUE(single.isOk());
  EXPECT_LT((single->apply(one[0]) - there[0]).norm(), 1e-15);
  EXPECT_EQ(single->rotation.angularDistance(Eigen::Quaterniond::Identity()), 0.0);
  // Also where the weighted mean is not exactly the point (x̄ = (w x) / w rounds): the noise left in
  // the covariance has an arbitrary SVD, which must not turn the point's fragment. Such points are
  // common; the loop finds ones (seeded) and checks that it did.
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> coord(-2, 2), weight(1e-6, 5);
  int rounded = 0;
  for (int trial = 0; trial < 200 && rounded < 20; ++trial) {
    const double w = weight(rng);
    const std::vector<Vec3> p = {Vec3(coord(rng), coord(rng), coord(rng))},
                            p2 = {Vec3(coord(rng), coord(rng), coord(rng))};
    const Vec3 mean = Vec3(w * p[0]) / w, mean2 = Vec3(w * p2[0]) / w;
    if (mean == p[0] && mean2 == p2[0]) continue;
    ++rounded;
    auto fit1 = fitRigidTransform(p, p2, std::vector<double>{w});
    ASSERT_TRUE(fit1.isOk());
    EXPECT_EQ(fit1->rotation.angularDistance(Eigen::Quaterniond::Identity()), 0.0) << w;
  }
  EXPECT_EQ(rounded, 20);
  // Collinear points: the line lands where it went.
  const std::vector<Vec3> line = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(3, 0, 0)};
  const auto line_moved = moved(line, q, Vec3(0, 1, 0));
  auto along = fitRigidTransform(line, line_moved, std::vector<double>(3, 1.0));
  ASSERT_TRUE(along.isOk());
  for (std::size_t i = 0; i < 3; ++i) EXPECT_LT((along->apply(line[i]) - line_moved[i]).norm(), 1e-12);
  // ... by the least rotation: no twist about the line, which the points cannot show. Two points that
  // only moved apart along their line do not turn at all (the SVD alone returned an arbitrary twist,
  // which turned a two-fragment cluster's hulls into its neighbours at the PD-to-rigid switch).
  const Vec3 a = line[2] - line[0], b = line_moved[2] - line_moved[0];
  EXPECT_NEAR(along->rotation.angularDistance(Eigen::Quaterniond::FromTwoVectors(a, b)), 0.0, 1e-9);
  const std::vector<Vec3> pair = {Vec3(0.1, 0.2, 0.3), Vec3(0.15, 0.18, 0.31)};
  const std::vector<Vec3> stretched = {Vec3(0.1, 0.2, 0.3) - 1e-4 * (pair[1] - pair[0]),
                                       Vec3(0.15, 0.18, 0.31) + 1e-4 * (pair[1] - pair[0])};
  auto still = fitRigidTransform(pair, stretched, std::vector<double>{1.0, 3.0});
  ASSERT_TRUE(still.isOk());
  EXPECT_LT(still->rotation.angularDistance(Eigen::Quaterniond::Identity()), 1e-9);
  EXPECT_FALSE(fitRigidTransform(line, one, std::vector<double>(3, 1.0)).isOk());
  EXPECT_FALSE(fitRigidTransform(line, line, std::vector<double>(3, 0.0)).isOk());
  EXPECT_FALSE(fitRigidTransform(line, line, std::vector<double>{1, NAN, 1}).isOk());
}

TEST(RigidBodyFromPoints, CarriesThePointsMassAndMomenta) {
  const MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3(0.04, 0.02, 0.03), 0.004).value();
  std::vector<double> m(pts.size());
  for (std::size_t i = 0; i < m.size(); ++i) m[i] = 0.01 * (1.0 + double(i % 5));
  // A rigidly spinning, flying block: the body recovers the same velocity and spin.
  const Vec3 v0(1, -2, 0.5), w0(3, 1, -4);
  double mass = 0;
  Vec3 c = Vec3::Zero();
  for (std::size_t i = 0; i < m.size(); ++i) mass += m[i], c += m[i] * pts.position[i];
  c /= mass;
  std::vector<Vec3> v;
  for (const Vec3& p : pts.position) v.push_back(v0 + w0.cross(p - c));
  auto body = rigidBodyFromPoints(pts.position, v, m);
  ASSERT_TRUE(body.isOk());
  EXPECT_NEAR(body->mass, mass, 1e-15);
  EXPECT_LT((body->centroid - c).norm(), 1e-15);
  EXPECT_LT((body->velocity - v0).norm(), 1e-12);
  EXPECT_LT((body->angular_velocity - w0).norm(), 1e-10);
  // Any velocity field: the rigid motion has exactly the points' momentum and angular momentum.
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 1);
  for (Vec3& u : v) u = Vec3(g(rng), g(rng), g(rng));
  auto random = rigidBodyFromPoints(pts.position, v, m);
  ASSERT_TRUE(random.isOk());
  Vec3 p = Vec3::Zero(), L = Vec3::Zero(), p_rigid = Vec3::Zero(), L_rigid = Vec3::Zero();
  for (std::size_t i = 0; i < m.size(); ++i) {
    const Vec3 r = pts.position[i] - random->centroid, u = random->velocityAt(pts.position[i]);
    p += m[i] * v[i], L += m[i] * r.cross(v[i]), p_rigid += m[i] * u, L_rigid += m[i] * r.cross(u);
  }
  EXPECT_LT((random->momentum - p).norm(), 1e-12 * p.norm());
  EXPECT_LT((p_rigid - p).norm(), 1e-12 * (p.norm() + 1));
  EXPECT_LT((L_rigid - L).norm(), 1e-10 * (L.norm() + 1e-12));
  // One point with its own spread (a lattice cell) has an invertible inertia; without it, it cannot turn.
  const std::vector<Vec3> one = {Vec3(0, 0, 0)}, u = {Vec3(1, 0, 0)};
  auto cell = rigidBodyFromPoints(one, u, std::vector<double>{2.0}, 0.01 * 0.01 / 12);
  ASSERT_TRUE(cell.isOk());
  EXPECT_NEAR(cell->inertia(0, 0), 2.0 * 0.01 * 0.01 / 6, 1e-18);
  EXPECT_FALSE(rigidBodyFromPoints(one, u, std::vector<double>{0.0}).isOk());
  EXPECT_FALSE(rigidBodyFromPoints(one, std::vector<Vec3>{Vec3(NAN, 0, 0)}, std::vector<double>{1.0}).isOk());
}

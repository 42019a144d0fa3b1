// Mass properties against analytic solids.
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>

#include "test_support.hpp"

#include <Eigen/Geometry>
#include <numbers>

using namespace cleave;
using namespace cleave::mesh;

TEST(MassProperties, UnitCube) {
  auto m = massProperties(makeBox(Vec3(1, 1, 1)), 3.0);
  ASSERT_TRUE(m.isOk());
  EXPECT_NEAR(m->volume, 1.0, 1e-14);
  EXPECT_NEAR(m->mass, 3.0, 1e-14);
  EXPECT_LT(m->centroid.norm(), 1e-15);
  // Solid cube of side 1: I = m (1² + 1²) / 12 on the diagonal, no products of inertia.
  EXPECT_LT((m->inertia - Mat3::Identity() * (3.0 * 2.0 / 12.0)).norm(), 1e-14);
}

TEST(MassProperties, CornerTetrahedron) {
  // Tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1), density 1: V = 1/6, centroid (1/4, 1/4, 1/4);
  // ∫x² dV = 1/60, ∫xy dV = 1/120, so about the centroid I_xx = 1/30 − V/8 = 1/80 and
  // I_xy = −(1/120 − V/16) = 1/480.
  auto m = massProperties(makeCornerTetrahedron(1.0), 1.0);
  ASSERT_TRUE(m.isOk());
  EXPECT_NEAR(m->volume, 1.0 / 6.0, 1e-15);
  EXPECT_LT((m->centroid - Vec3::Constant(0.25)).norm(), 1e-15);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(m->inertia(i, j), i == j ? 1.0 / 80.0 : 1.0 / 480.0, 1e-15) << i << j;
}

TEST(MassProperties, SphereConvergesToAnalytic) {
  const double r = 0.3, rho = 2500;
  double previous_error = std::numeric_limits<double>::infinity();
  for (int s = 2; s <= 6; ++s) {
    auto m = massProperties(makeIcosphere(r, s), rho);
    ASSERT_TRUE(m.isOk());
    const double v = 4.0 / 3.0 * std::numbers::pi * r * r * r;
    const double error = std::abs(m->volume - v) / v;
    EXPECT_LT(error, previous_error) << "subdivision " << s;
    previous_error = error;
    if (s == 6) {
      EXPECT_LT(error, 2e-4);
      const double i_expected = 0.4 * m->mass * r * r;
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(m->inertia(k, k), i_expected, 5e-4 * i_expected);
      EXPECT_LT(m->centroid.norm(), 1e-12);
    }
  }
}

TEST(MassProperties, RotatedTranslatedBoxTransformsItsInertia) {
  const Vec3 size(1.0, 2.0, 3.0);
  const TriangleMesh box = makeBox(size);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  const Vec3 shift(5, -2, 1);
  TriangleMesh moved = box;
  for (Vec3& p : moved.vertices) p = R * p + shift;
  auto a = massProperties(box, 1.0);
  auto b = massProperties(moved, 1.0);
  ASSERT_TRUE(a.isOk() && b.isOk());
  const double m = 6.0;
  const Mat3 analytic = (Vec3(size.y() * size.y() + size.z() * size.z(), size.x() * size.x() + size.z() * size.z(),
                              size.x() * size.x() + size.y() * size.y()) *
                         (m / 12.0))
                            .asDiagonal();
  EXPECT_LT((a->inertia - analytic).norm(), 1e-13);
  EXPECT_LT((b->centroid - shift).norm(), 1e-13);
  EXPECT_LT((b->inertia - R * analytic * R.transpose()).norm(), 1e-12);
  EXPECT_NEAR(b->volume, 6.0, 1e-13);
}

TEST(MassProperties, RefusesInvertedAndBadDensity) {
  TriangleMesh box = makeBox(Vec3(1, 1, 1));
  EXPECT_EQ(massProperties(box, 0.0).status().code(), ErrorCode::InvalidArgument);
  EXPECT_EQ(massProperties(box, std::nan("")).status().code(), ErrorCode::InvalidArgument);
  for (Triangle& t : box.triangles) std::swap(t[1], t[2]);
  EXPECT_EQ(massProperties(box, 1.0).status().code(), ErrorCode::Degenerate);
  EXPECT_EQ(massProperties(TriangleMesh{}, 1.0).status().code(), ErrorCode::EmptyMesh);
}

TEST(WindingNumber, ExactInsideOutsideAndHalfAtAnOpenFace) {
  const TriangleMesh box = makeBox(Vec3(2, 2, 2));
  EXPECT_NEAR(windingNumber(box, Vec3(0.1, 0.2, -0.3)), 1.0, 1e-12);
  EXPECT_NEAR(windingNumber(box, Vec3(3, 0, 0)), 0.0, 1e-12);
  TriangleMesh open = box;
  open.triangles.resize(10); // the +x face (last two triangles) removed
  open.source.resize(10);
  EXPECT_NEAR(windingNumber(open, Vec3(0, 0, 0)), 5.0 / 6.0, 1e-12); // five of six faces seen from the centre
}

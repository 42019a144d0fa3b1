// The event's phases as stage functions, each on its own: the rigid phase from clusters handed to it,
// against closed-form motion (free flight, a block sliding to a stop under Coulomb friction) and the
// ground it lands on.
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/sim/event.hpp>
#include <cleave/sim/material.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <set>

using namespace cleave;
using namespace cleave::sim;

namespace {

// Glass blocks as event fragments, owning their meshes (a deque keeps the pointers valid).
struct Blocks {
  std::deque<mesh::TriangleMesh> meshes;
  std::vector<EventFragment> fragments;

  // A block of `size` (m) with its centre at `centre`.
  void add(const Vec3& size, const Vec3& centre) {
    mesh::TriangleMesh m = mesh::makeBox(size);
    for (Vec3& v : m.vertices) v += centre;
    meshes.push_back(std::move(m));
    const mesh::MassProperties mp = mesh::massProperties(meshes.back(), 2500).value();
    fragments.push_back({&meshes.back(), mp.volume, mp.mass, mp.centroid, mp.inertia});
  }

  // The blocks as one object: every block's triangles, from source face 0.
  mesh::TriangleMesh whole() const {
    mesh::TriangleMesh object;
    for (const mesh::TriangleMesh& m : meshes) {
      const auto base = std::uint32_t(object.vertices.size());
      object.vertices.insert(object.vertices.end(), m.vertices.begin(), m.vertices.end());
      for (mesh::Triangle t : m.triangles) {
        for (auto& v : t) v += base;
        object.triangles.push_back(t);
        object.source.push_back(0);
      }
    }
    return object;
  }
};

// One cluster per fragment, at its rest pose, moving at v.
std::vector<EventCluster> alone(const Blocks& b, const Vec3& v = Vec3::Zero()) {
  std::vector<EventCluster> out;
  for (std::uint32_t f = 0; f < b.fragments.size(); ++f) {
    EventCluster c;
    c.members = {f};
    c.placed = {b.fragments[f].centroid};
    c.velocity = v;
    out.push_back(c);
  }
  return out;
}

// How many pieces fragments [from, to) ended in.
std::size_t piecesAmong(const EventResult& r, std::uint32_t from, std::uint32_t to) {
  std::set<std::uint32_t> of;
  for (std::uint32_t f = from; f < to; ++f) of.insert(r.piece[f]);
  return of.size();
}

// Every switch of the event booked momentum and energy to 1e-9.
void expectSwitchesBooked(const EventResult& r) {
  for (const PhaseSwitch& s : r.switches) {
    EXPECT_LT(s.momentum_error, 1e-9) << s.name;
    EXPECT_LT(s.energy_error, 1e-9) << s.name;
  }
}

double lowest(const Blocks& b, const EventResult& r) {
  double low = HUGE_VAL;
  for (std::size_t f = 0; f < b.fragments.size(); ++f)
    for (const Vec3& p : b.meshes[f].vertices)
      low = std::min(low, (r.final_pose[f].rotation * (p - b.fragments[f].centroid) + r.final_pose[f].position).z());
  return low;
}

} // namespace

// Without a ground or balls the pieces fly on in closed form: p + v t + ½ g t², frame by frame.
TEST(RigidPhase, WithNothingToHitThePiecesFlyInClosedForm) {
  Blocks b;
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 1));
  b.add(Vec3(0.1, 0.2, 0.1), Vec3(0.5, 0, 1));
  EventOptions o;
  o.duration = 1, o.frame_rate = 10;
  const Vec3 v(1, 0, 2);
  EventResult r;
  r.frames.resize(3); // three frames already made by an earlier phase: the phase starts at 0.2 s
  r.impactor_paths.resize(3);
  ASSERT_TRUE(simulateRigidPhase(b.fragments, alone(b, v), {}, 0.2, o, r).isOk());
  ASSERT_EQ(r.frames.size(), 11u);
  for (std::size_t k = 3; k < r.frames.size(); ++k) {
    const double t = 0.1 * double(k) - 0.2;
    for (std::size_t f = 0; f < 2; ++f) {
      const Vec3 want = b.fragments[f].centroid + v * t + 0.5 * o.gravity * t * t;
      EXPECT_LT((r.frames[k][f].position - want).norm(), 1e-12) << k << " " << f;
    }
  }
  ASSERT_FALSE(r.phases.empty());
  EXPECT_EQ(r.phases.back().name, "rigid");
  EXPECT_FALSE(r.phases.back().ran);
  EXPECT_FALSE(r.at_rest);
}

// Two blocks let go 2 cm above the ground land, settle on it (not in it), and are at rest well before
// the end; the phase's error is the deepest any piece ends in the ground.
TEST(RigidPhase, BlocksLetGoAboveTheGroundSettleOnIt) {
  Blocks b;
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 0.07));
  b.add(Vec3(0.2, 0.1, 0.05), Vec3(0.3, 0, 0.045));
  EventOptions o;
  o.ground = EventGround{0, 0.6, 0.1};
  o.duration = 1.5;
  EventResult r;
  ASSERT_TRUE(simulateRigidPhase(b.fragments, alone(b), {}, 0, o, r).isOk());
  EXPECT_EQ(r.frames.size(), 91u);
  EXPECT_TRUE(r.at_rest);
  EXPECT_GE(r.rest_time, 0.05); // it fell first
  EXPECT_LT(r.rest_time, 1.0);
  EXPECT_NEAR(lowest(b, r), 0, 1e-3);
  EXPECT_NEAR(r.final_pose[0].position.z(), 0.05, 1e-3);
  EXPECT_NEAR(r.final_pose[1].position.z(), 0.025, 1e-3);
  // The blocks land flat: no turn.
  for (const Pose& p : r.final_pose) EXPECT_LT(p.rotation.angularDistance(Eigen::Quaterniond::Identity()), 0.01);
  ASSERT_FALSE(r.phases.empty());
  EXPECT_TRUE(r.phases.back().ran);
  EXPECT_LT(r.phases.back().error, 0.01);
}

// A block sliding on the ground at v stops after v² / (2 μ g), Coulomb's law (Bullet's friction is
// the product of the two objects' square roots: μ itself).
TEST(RigidPhase, ASlidingBlockStopsWhereCoulombFrictionSays) {
  Blocks b;
  b.add(Vec3(0.2, 0.2, 0.1), Vec3(0, 0, 0.05));
  EventOptions o;
  const double mu = 0.5, v = 2.0;
  o.ground = EventGround{0, mu, 0.0};
  o.duration = 2;
  EventResult r;
  ASSERT_TRUE(simulateRigidPhase(b.fragments, alone(b, Vec3(v, 0, 0)), {}, 0, o, r).isOk());
  const double want = v * v / (2 * mu * 9.81);
  EXPECT_NEAR(r.final_pose[0].position.x(), want, 0.05 * want);
  EXPECT_NEAR(r.final_pose[0].position.y(), 0, 1e-3); // (Bullet's contact points: a quarter millimetre aside)
  EXPECT_TRUE(r.at_rest);
  // It slid for v / (μ g) = 0.41 s, then stood still.
  EXPECT_NEAR(r.rest_time, v / (mu * 9.81), 0.1);
}

// Clusters that leave a fragment out, hold one twice, or lack a place for a member are refused, and so
// are a start, gravity or frame rate that no phase can use (by the rigid phase and the flight alike).
TEST(RigidPhase, ClustersThatDoNotCoverTheFragmentsOnceAreRefused) {
  Blocks b;
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 1));
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(1, 0, 1));
  EventOptions o;
  o.ground = EventGround{};
  std::vector<EventCluster> c = alone(b);
  EventResult r;
  std::vector<EventCluster> missing(c.begin(), c.begin() + 1);
  EXPECT_EQ(simulateRigidPhase(b.fragments, missing, {}, 0, o, r).code(), ErrorCode::InvalidArgument);
  std::vector<EventCluster> twice = c;
  twice[1].members = {0};
  EXPECT_EQ(simulateRigidPhase(b.fragments, twice, {}, 0, o, r).code(), ErrorCode::InvalidArgument);
  std::vector<EventCluster> unplaced = c;
  unplaced[0].placed.clear();
  EXPECT_EQ(simulateRigidPhase(b.fragments, unplaced, {}, 0, o, r).code(), ErrorCode::InvalidArgument);
  EXPECT_EQ(simulateRigidPhase(b.fragments, c, {}, NAN, o, r).code(), ErrorCode::InvalidArgument);
  EventOptions bad = o;
  bad.gravity = Vec3(0, 0, NAN);
  EXPECT_EQ(simulateRigidPhase(b.fragments, c, {}, 0, bad, r).code(), ErrorCode::InvalidArgument);
  EXPECT_EQ(simulateFlight(b.fragments, b.meshes[0], bad, r).status().code(), ErrorCode::InvalidArgument);
  bad = o;
  bad.frame_rate = 0;
  EXPECT_EQ(simulateRigidPhase(b.fragments, c, {}, 0, bad, r).code(), ErrorCode::InvalidArgument);
  EXPECT_EQ(simulateFlight(b.fragments, b.meshes[0], bad, r).status().code(), ErrorCode::InvalidArgument);
  EXPECT_TRUE(r.frames.empty());
}

// The flight: a block dropped from 2 m (its lowest face) meets the ground after √(2h/g), moving at
// g t; every frame before that is the closed form, and the fragments are handed on where it says.
TEST(Flight, ADropMeetsTheGroundWhenTheClosedFormSays) {
  Blocks b;
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 2.05));
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0.1, 0, 2.05));
  mesh::TriangleMesh object = b.meshes[0]; // the two blocks as one mesh
  const auto base = std::uint32_t(object.vertices.size());
  object.vertices.insert(object.vertices.end(), b.meshes[1].vertices.begin(), b.meshes[1].vertices.end());
  for (mesh::Triangle t : b.meshes[1].triangles) {
    for (auto& v : t) v += base;
    object.triangles.push_back(t);
    object.source.push_back(object.source.empty() ? 0 : object.source.back());
  }
  EventOptions o;
  o.ground = EventGround{};
  o.duration = 3, o.frame_rate = 60;
  EventResult r;
  auto end = simulateFlight(b.fragments, object, o, r);
  ASSERT_TRUE(end.isOk()) << end.status().message();
  const double t = std::sqrt(2 * 2.0 / 9.81);
  EXPECT_NEAR(r.contact_time, t, 1e-12);
  EXPECT_NEAR(end->end, t, 1e-12);
  EXPECT_EQ(end->contact.impactor, -1);
  EXPECT_NEAR(end->velocity.z(), -9.81 * t, 1e-9);
  EXPECT_NEAR(r.contact_speed, 9.81 * t, 1e-9);
  EXPECT_EQ(r.frames.size(), std::size_t(std::floor(t * 60)) + 1); // the frames before the contact
  for (std::size_t k = 0; k < r.frames.size(); ++k) {
    const double tk = double(k) / 60;
    EXPECT_NEAR(r.frames[k][1].position.z(), 2.05 - 0.5 * 9.81 * tk * tk, 1e-12) << k;
    EXPECT_EQ(r.frames[k][1].position.x(), 0.1);
  }
  ASSERT_EQ(end->centroids.size(), 2u);
  EXPECT_NEAR(end->centroids[0].z(), 0.05, 1e-9); // the lowest face on the ground
  EXPECT_NEAR(end->shift.z(), -2.0, 1e-9);
  ASSERT_EQ(r.phases.size(), 1u);
  EXPECT_EQ(r.phases[0].name, "flight");
}

// An object standing on the ground does not fall (the ground carries it) while a ball flies at it
// under gravity; the ball is what it meets, and with nothing to meet every frame is flight.
TEST(Flight, AStandingObjectWaitsForItsBallAndWithoutOneFliesThroughout) {
  Blocks b;
  b.add(Vec3(0.2, 0.2, 0.2), Vec3(0, 0, 0.1));
  EventOptions o;
  o.ground = EventGround{};
  o.duration = 1, o.frame_rate = 50;
  o.impactors.push_back({0.05, 0.5, Vec3(-1.0, 0, 0.15), Vec3(5, 0, 0)});
  EventResult r;
  auto end = simulateFlight(b.fragments, b.meshes[0], o, r);
  ASSERT_TRUE(end.isOk()) << end.status().message();
  EXPECT_EQ(end->contact.impactor, 0);
  EXPECT_GT(end->end, 0.1);
  EXPECT_LT(end->end, 0.2); // 0.85 m at 5 m/s, less the drop's curve
  for (std::size_t k = 0; k < r.frames.size(); ++k) {
    EXPECT_EQ(r.frames[k][0].position, Vec3(0, 0, 0.1)) << k;
    const double tk = double(k) / 50;
    EXPECT_NEAR(r.impactor_paths[k][0].z(), 0.15 - 0.5 * 9.81 * tk * tk, 1e-12) << k;
  }
  EXPECT_EQ(end->velocity, Vec3::Zero());
  // No ground and no ball: nothing is hit, every frame is flight.
  EventOptions free;
  free.duration = 1, free.frame_rate = 50;
  EventResult rf;
  auto all = simulateFlight(b.fragments, b.meshes[0], free, rf);
  ASSERT_TRUE(all.isOk());
  EXPECT_LT(rf.contact_time, 0);
  EXPECT_EQ(all->end, 1.0);
  EXPECT_EQ(rf.frames.size(), 51u);
  EXPECT_NEAR(rf.frames.back()[0].position.z(), 0.1 - 0.5 * 9.81, 1e-12);
}

// A ball let go at rest above a standing block falls onto its top face when the closed form says,
// at the speed it has gained; a ball lobbed upward, whose straight line passes above the block, comes
// down on it along its parabola; one thrown the other way misses.
TEST(Flight, ABallLetGoAboveAStandingBlockOrLobbedOntoItFollowsItsParabola) {
  Blocks b;
  b.add(Vec3(0.2, 0.2, 0.2), Vec3(0, 0, 0.1)); // the top face at 0.2 m
  EventOptions o;
  o.ground = EventGround{};
  o.duration = 2, o.frame_rate = 50;
  o.impactors.push_back({0.05, 0.5, Vec3(0.02, -0.03, 1.25), Vec3::Zero()});
  auto hit = firstContact(b.meshes[0], o);
  ASSERT_TRUE(hit.isOk()) << hit.status().message();
  ASSERT_EQ(hit->impactor, 0);
  const double fall = 1.25 - 0.05 - 0.2, t = std::sqrt(2 * fall / 9.81);
  EXPECT_NEAR(hit->time, t, 1e-9);
  EXPECT_NEAR(hit->speed, 9.81 * t, 1e-6);
  EXPECT_NEAR(hit->point.z(), 0.2, 1e-9);
  EXPECT_NEAR(hit->normal.z(), 1.0, 1e-9);
  // Lobbed from 1 m to the side, 45° up at √(g · 1 m): its tangent passes 1 m over the block, and the
  // parabola comes back to z = 0.25 m at x = 0, on the top face.
  const double v = std::sqrt(9.81 / 2);
  o.impactors[0] = {0.05, 0.5, Vec3(-1.0, 0, 0.25), Vec3(v, 0, v)};
  hit = firstContact(b.meshes[0], o);
  ASSERT_TRUE(hit.isOk()) << hit.status().message();
  ASSERT_EQ(hit->impactor, 0);
  const double land = 2 * v / 9.81; // back at z = 0.25 m, over the middle of the top
  EXPECT_GT(hit->time, 0.8 * land);
  EXPECT_LE(hit->time, land + 1e-9);
  const double x = -1.0 + v * hit->time, z = 0.25 + v * hit->time - 0.5 * 9.81 * hit->time * hit->time;
  // The ball's centre at the hit lies one radius from the contact point, which is on the block.
  EXPECT_NEAR((Vec3(x, 0, z) - hit->point).norm(), 0.05, 1e-7);
  EXPECT_NEAR(hit->point.z(), 0.2, 1e-9);
  EXPECT_NEAR(hit->normal.z(), 1.0, 1e-9);
  EXPECT_NEAR(hit->speed, -(v - 9.81 * hit->time), 1e-6); // falling onto the top face
  // Thrown away from the block, it never comes near.
  o.impactors[0] = {0.05, 0.5, Vec3(-1.0, 0, 0.25), Vec3(-v, 0, v)};
  hit = firstContact(b.meshes[0], o);
  ASSERT_TRUE(hit.isOk()) << hit.status().message();
  EXPECT_EQ(hit->impactor, -1);
  EXPECT_LT(hit->time, 0); // a standing block meets nothing else
}

// A restitution below what a penalty contact can take (kMinContactRestitution) is raised to it, and
// the event says so for the ground and for each ball: no silent adjustment.
TEST(PdPhase, ARestitutionTooLowForAPenaltyContactIsRaisedAndSaid) {
  Blocks b;
  for (int k = 0; k < 2; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 0.025));
  const mesh::TriangleMesh object = b.whole();
  EventOptions o;
  o.material = materialPreset("glass").value();
  o.ground = EventGround{0, 0.6, 0.0};
  o.duration = 0.3, o.frame_rate = 100;
  o.impactors.push_back({0.02, 0.5, Vec3(-0.045 - 0.2, 0, 0.025 + 0.5 * 9.81 * 0.01), Vec3(1, 0, 0), 0.01});
  o.impactors.push_back({0.02, 0.5, Vec3(0.5, 0, 1.0), Vec3(0, 0, 0), 0.5});
  FlightEnd flown;
  flown.end = 0.1;
  for (const EventFragment& f : b.fragments) flown.centroids.push_back(f.centroid);
  EventResult r;
  r.frames.assign(11, std::vector<Pose>(2));
  r.impactor_paths.assign(11, {});
  auto ended = simulatePdPhase(b.fragments, object, flown, o, r);
  ASSERT_TRUE(ended.isOk()) << ended.status().message();
  std::size_t ground = 0, ball0 = 0, ball1 = 0;
  for (const std::string& n : r.notes) {
    ground += n.find("the ground's restitution 0.000000 is taken as 0.050000") != n.npos;
    ball0 += n.find("impactor 0's restitution 0.010000 is taken as 0.050000") != n.npos;
    ball1 += n.find("impactor 1's") != n.npos;
  }
  EXPECT_EQ(ground, 1u);
  EXPECT_EQ(ball0, 1u);
  EXPECT_EQ(ball1, 0u); // 0.5 is kept as it is
}

// The PD phase on its own: a row of four glass cubes bonded face to face stands on the ground and a
// ball hits its end along the row. Slowly the row stays one piece; fast, its bonds break and it leaves
// in several. Either way both switches book momentum and energy, the phase's frames continue the
// flight's, and no piece leaves faster than the ball came.
TEST(PdPhase, ARowOfCubesHitSlowlyStaysWholeAndHitFastBreaksWithEverySwitchBooked) {
  auto land = [](double speed, EventResult& r) {
    Blocks b;
    for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 0.025));
    const mesh::TriangleMesh object = b.whole();
    EventOptions o;
    o.material = materialPreset("glass").value();
    o.ground = EventGround{0, 0.6, 0.15};
    o.duration = 1, o.frame_rate = 1000;
    // The ball touches the first cube's outer face at 0.2 s, moving along the row.
    const double t = 0.2, fall = 0.5 * 9.81 * t * t;
    o.impactors.push_back({0.02, 0.5, Vec3(-0.045 - speed * t, 0, 0.025 + fall), Vec3(speed, 0, 0)});
    FlightEnd flown;
    flown.end = t;
    for (const EventFragment& f : b.fragments) flown.centroids.push_back(f.centroid);
    r.frames.assign(201, std::vector<Pose>(4)); // the flight's frames, to 0.2 s
    r.impactor_paths.assign(201, {});
    auto ended = simulatePdPhase(b.fragments, object, flown, o, r);
    EXPECT_TRUE(ended.isOk()) << ended.status().message();
    if (!ended) return PdPhaseEnd{};
    EXPECT_GT(ended->end, flown.end);
    EXPECT_EQ(r.frames.size(), std::size_t(std::floor(ended->end * 1000 + 1e-9)) + 1);
    EXPECT_EQ(r.points, 4u);
    EXPECT_EQ(r.bonds, 6u); // every pair within the horizon
    EXPECT_EQ(r.switches.size(), 2u);
    for (const PhaseSwitch& s : r.switches) {
      EXPECT_LT(s.momentum_error, 1e-9) << s.name;
      EXPECT_LT(s.energy_error, 1e-9) << s.name;
    }
    std::size_t members = 0;
    for (const EventCluster& c : ended->clusters) {
      members += c.members.size();
      EXPECT_LT(c.velocity.norm(), speed);
    }
    EXPECT_EQ(members, 4u);
    EXPECT_EQ(r.phases.back().name, "peridynamics");
    return std::move(ended).value();
  };
  EventResult slow_r, fast_r;
  const PdPhaseEnd slow = land(0.5, slow_r), fast = land(40, fast_r);
  EXPECT_EQ(slow.clusters.size(), 1u);
  EXPECT_EQ(slow_r.broken_bonds, 0u);
  EXPECT_GT(fast.clusters.size(), 1u);
  EXPECT_GT(fast_r.broken_bonds, 0u);
  // The phase's energy account: the cracks took energy only where bonds broke, and the contacts' losses
  // (the ball's and the ground's restitution, the frictions) are booked beside them; together with what
  // is left they are at most the ball's energy (0.5 kg at 40 m/s: 400 J) and the row's fall.
  EXPECT_EQ(slow_r.pd_energy.released, 0.0);
  EXPECT_GT(fast_r.pd_energy.released, 0.0);
  EXPECT_GT(fast_r.pd_energy.damped, 0.0);
  const EnergyAccount& e = fast_r.pd_energy;
  EXPECT_LT(e.released + e.damped + e.kinetic + e.elastic + e.contact + e.ground + e.impactor, 400.0 + 1.0);
  EXPECT_NE(fast_r.phases.back().summary.find("J into the cracks"), std::string::npos) << fast_r.phases.back().summary;
  // No fragment without a place and none in two clusters.
  for (const PdPhaseEnd* e : {&slow, &fast})
    for (const EventCluster& c : e->clusters) EXPECT_EQ(c.placed.size(), c.members.size());
}

namespace {

// A flat open sheet (two triangles, no inside: the kind of single-sided part a table top is in real
// assets) of half-width `half` at height z.
mesh::TriangleMesh sheet(double half, double z) {
  mesh::TriangleMesh m;
  m.vertices = {Vec3(-half, -half, z), Vec3(half, -half, z), Vec3(half, half, z), Vec3(-half, half, z)};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  m.source = {0, 1};
  return m;
}

} // namespace

// A drop onto a static sheet meets it when the closed form says, early by at most the contact gap's
// travel (a voxel and a half of kColliderVoxelsPerDiagonal), never late; the sheet's normal is the
// contact's. Resting on the sheet, the object is held there: it does not fall through it.
TEST(Flight, ADropMeetsAStaticSheetWhenTheClosedFormSaysAndRestingOnItIsHeld) {
  Blocks b;
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 2.05));
  b.add(Vec3(0.1, 0.1, 0.1), Vec3(0.1, 0, 2.05));
  const mesh::TriangleMesh object = b.whole(), table = sheet(0.5, 0.5);
  EventOptions o;
  o.colliders.push_back({&table, 0.5, 0.2});
  o.duration = 3, o.frame_rate = 60;
  EventResult r;
  auto end = simulateFlight(b.fragments, object, o, r);
  ASSERT_TRUE(end.isOk()) << end.status().message();
  EXPECT_EQ(end->contact.collider, 0);
  EXPECT_EQ(end->contact.impactor, -1);
  const double t = std::sqrt(2 * 1.5 / 9.81), speed = 9.81 * t;
  const double voxel = mesh::vertexBounds(object).diagonal() / kColliderVoxelsPerDiagonal;
  EXPECT_LE(r.contact_time, t);
  EXPECT_GT(r.contact_time, t - 2 * voxel / speed);
  EXPECT_NEAR(end->contact.normal.z(), -1, 1e-6);
  EXPECT_NEAR(r.contact_speed, speed, 2 * voxel / t);
  EXPECT_NEAR(end->contact.point.z(), 0.5, 2 * voxel);
  // A floor 100 m across under the 25 cm object: only its band near the object's path is built.
  const mesh::TriangleMesh floor = sheet(50, 0.5);
  EventOptions wide = o;
  wide.colliders = {{&floor, 0.5, 0.2}};
  EventResult rw;
  auto onto_floor = simulateFlight(b.fragments, object, wide, rw);
  ASSERT_TRUE(onto_floor.isOk()) << onto_floor.status().message();
  EXPECT_EQ(onto_floor->contact.collider, 0);
  EXPECT_LE(rw.contact_time, t);
  EXPECT_GT(rw.contact_time, t - 2 * voxel / speed);
  // Without the sheet, nothing is hit before the end.
  EventOptions bare = o;
  bare.colliders.clear();
  EventResult rb;
  ASSERT_TRUE(simulateFlight(b.fragments, object, bare, rb).isOk());
  EXPECT_LT(rb.contact_time, 0);
  // Standing on the sheet at rest: held, nothing is hit, every frame is where it started.
  Blocks s;
  s.add(Vec3(0.1, 0.1, 0.1), Vec3(0, 0, 0.55));
  EventResult rs;
  auto held = simulateFlight(s.fragments, s.meshes[0], o, rs);
  ASSERT_TRUE(held.isOk()) << held.status().message();
  EXPECT_EQ(held->contact.resting_on, 0);
  EXPECT_LT(rs.contact_time, 0);
  EXPECT_EQ(rs.frames.back()[0].position, Vec3(0, 0, 0.55));
  // Touching it while moving is refused, by name.
  EventOptions moving = o;
  moving.velocity = Vec3(1, 0, 0);
  EventResult rm;
  auto refused = simulateFlight(s.fragments, s.meshes[0], moving, rm);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("static collider 0"), std::string::npos) << refused.status().message();
}

// A row of glass cubes dropped 30 cm onto a static table (a closed box mesh, its top at 0.5 m, no
// ground at all) lands on it and comes to rest on its top, as onto a ground at that height: the PD
// phase's penalty pushes along the table's normal, the rigid phase collides with its triangles.
TEST(Event, ARowDroppedOntoAStaticMeshRestsOnItAsOnAGroundAtItsHeight) {
  Blocks b;
  for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k - 0.075, 0, 0.825));
  const mesh::TriangleMesh object = b.whole();
  mesh::TriangleMesh table = mesh::makeBox(Vec3(1.0, 0.6, 0.1));
  for (Vec3& v : table.vertices) v.z() += 0.45;
  EventOptions o;
  o.material = materialPreset("glass").value();
  o.colliders.push_back({&table, 0.6, 0.15});
  o.duration = 1.5, o.frame_rate = 60;
  auto on_table = simulateEvent(b.fragments, object, o);
  ASSERT_TRUE(on_table.isOk()) << on_table.status().message();
  EventOptions g = o;
  g.colliders.clear();
  g.ground = EventGround{0.5, 0.6, 0.15};
  auto on_ground = simulateEvent(b.fragments, object, g);
  ASSERT_TRUE(on_ground.isOk()) << on_ground.status().message();
  const double voxel = mesh::vertexBounds(object).diagonal() / kColliderVoxelsPerDiagonal;
  EXPECT_NEAR(on_table->contact_time, on_ground->contact_time, 2 * voxel / on_ground->contact_speed);
  EXPECT_TRUE(on_table->at_rest);
  EXPECT_NEAR(lowest(b, *on_table), 0.5, 3e-3);
  EXPECT_NEAR(lowest(b, *on_ground), 0.5, 3e-3);
  // The PD phase saw the table: the pieces leave it no faster than off the ground, give or take.
  EXPECT_LT(on_table->fastest_speed, 1.5 * on_ground->fastest_speed + 0.1);
  for (const PhaseSwitch& s : on_table->switches) {
    EXPECT_LT(s.momentum_error, 1e-9) << s.name;
    EXPECT_LT(s.energy_error, 1e-9) << s.name;
  }
  EXPECT_LT(on_table->pd_energy_error, 0.05);
  // The rigid phase's error is the deepest any piece ends inside the (closed) table: under 0.3% of
  // the row's size.
  ASSERT_EQ(on_table->phases.back().name, "rigid");
  EXPECT_GE(on_table->phases.back().error, 0.0);
  EXPECT_LT(on_table->phases.back().error, 0.003);
  EXPECT_NE(on_table->phases.back().error_kind.find("closed static collider"), std::string::npos);
  // Every piece ends on the table's top, within its footprint.
  for (const Pose& p : on_table->final_pose) EXPECT_LT(std::abs(p.position.x()), 0.5);
}

// Secondary fracture: a row of four glass cubes dropped 20 cm lands whole (the drop is far too soft to
// break it) and rests; a 0.5 kg ball lobbed from 24 m away then strikes its end at 40 m/s. Without
// refracture_speed the rigid row only bounces off; with it, the strike sends the event back to
// peridynamics from the step before it, and the row breaks: more pieces after the second contact
// than before it, every switch booked.
TEST(Event, ARowThatLandedWholeBreaksWhenABallStrikesItAgain) {
  Blocks b;
  for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 0.225));
  const mesh::TriangleMesh object = b.whole();
  EventOptions o;
  o.material = materialPreset("glass").value();
  o.ground = EventGround{0, 0.6, 0.15};
  o.duration = 1.2, o.frame_rate = 60;
  // The ball reaches the row's first face (x = -0.025, z = 0.025) at t = 0.8 s.
  const double t = 0.8, speed = 40, fall = 0.5 * 9.81 * t * t;
  o.impactors.push_back({0.02, 0.5, Vec3(-0.045 - speed * t, 0, 0.025 + fall), Vec3(speed, 0, 0)});
  auto whole = simulateEvent(b.fragments, object, o);
  ASSERT_TRUE(whole.isOk()) << whole.status().message();
  EXPECT_EQ(whole->refractures, 0u);
  EXPECT_EQ(whole->clusters, 1u) << "the ball only bounces off a rigid row";
  o.refracture_speed = 1.0;
  auto again = simulateEvent(b.fragments, object, o);
  ASSERT_TRUE(again.isOk()) << again.status().message();
  EXPECT_GE(again->refractures, 1u);
  EXPECT_GT(again->clusters, 1u) << "the strike broke the row";
  // The first PD phase (the landing) left it whole; the phases say where the strike came.
  std::size_t pd_phases = 0, struck = 0;
  for (const PhaseRecord& ph : again->phases) {
    pd_phases += ph.name.rfind("peridynamics", 0) == 0;
    if (ph.name == "rigid, until struck") {
      ++struck;
      EXPECT_GT(ph.end, 0.7);
      EXPECT_LT(ph.end, 0.81);
    }
  }
  EXPECT_EQ(pd_phases, 2u);
  EXPECT_EQ(struck, 1u);
  ASSERT_EQ(again->switches.size(), 4u);
  EXPECT_EQ(again->switches[2].name, "rigid to peridynamics");
  // (The return lifts a piece that Bullet's tolerance left pressed into the ground out of the PD
  // penalty, which would otherwise hold energy the bodies did not have.)
  for (const PhaseSwitch& s : again->switches) {
    EXPECT_LT(s.momentum_error, 1e-9) << s.name;
    EXPECT_LT(s.energy_error, 1e-9) << s.name;
  }
  EXPECT_EQ(again->frames.size(), whole->frames.size());
  // Until the strike both runs are the same event.
  EXPECT_EQ(again->frames[40][0].position, whole->frames[40][0].position);
}

// A thrown mesh instead of a ball: a 4 cm steel cube (0.5 kg) flying at 40 m/s along a row of four
// glass cubes, both falling freely (no ground: their relative motion is a straight line). Its face
// meets the row's end face when the closed form says (early by at most the contact gap's travel);
// the PD phase pushes the row with it as a moving obstacle and the row breaks, with the momentum of
// cubes and impactor booked at both switches; the rigid phase carries it on as a body of its hull.
TEST(Event, AThrownCubeMeshMeetsARowWhenTheClosedFormSaysAndBreaksIt) {
  Blocks b;
  for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 1));
  const mesh::TriangleMesh object = b.whole();
  mesh::TriangleMesh brick = mesh::makeBox(Vec3(0.04, 0.04, 0.04));
  const double t = 0.05, speed = 40;
  const Vec3 start(-0.025 - 0.02 - speed * t, 0, 1);
  for (Vec3& v : brick.vertices) v += start;
  EventOptions o;
  o.material = materialPreset("glass").value();
  o.duration = 0.3, o.frame_rate = 100;
  EventImpactor thrown;
  thrown.mass = 0.5, thrown.position = start, thrown.velocity = Vec3(speed, 0, 0), thrown.mesh = &brick;
  o.impactors.push_back(thrown);
  auto contact = firstContact(object, o);
  ASSERT_TRUE(contact.isOk()) << contact.status().message();
  EXPECT_EQ(contact->impactor, 0);
  const double voxel = mesh::vertexBounds(object).diagonal() / kColliderVoxelsPerDiagonal;
  EXPECT_LE(contact->time, t + 1e-12);
  EXPECT_GT(contact->time, t - 2 * voxel / speed);
  EXPECT_NEAR(contact->normal.x(), -1, 1e-6);
  EXPECT_NEAR(contact->speed, speed, 1e-6);
  auto r = simulateEvent(b.fragments, object, o);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_GT(r->broken_bonds, 0u);
  EXPECT_GT(r->clusters, 1u);
  ASSERT_EQ(r->switches.size(), 2u);
  for (const PhaseSwitch& s : r->switches) {
    EXPECT_LT(s.momentum_error, 1e-9) << s.name;
    EXPECT_LT(s.energy_error, 1e-9) << s.name;
  }
  // The impactor gave up speed to the row (0.5 kg against 1.25 kg of glass, restitution 0.9: it
  // rebounds), and its path runs on through every frame.
  ASSERT_EQ(r->impactor_paths.size(), r->frames.size());
  ASSERT_EQ(r->impactor_turns.size(), r->frames.size());
  const Vec3 last = r->impactor_paths.back()[0], before = r->impactor_paths[r->frames.size() - 2][0];
  const double v_end = (last - before).x() * o.frame_rate;
  EXPECT_LT(std::abs(v_end), 0.8 * speed);
  for (std::size_t k = 1; k < r->frames.size(); ++k)
    EXPECT_LT((r->impactor_paths[k][0] - r->impactor_paths[k - 1][0]).norm(), 1.1 * speed / o.frame_rate) << k;
  // The row took the momentum the impactor lost: the pieces move along +x on the whole.
  double px = 0;
  for (std::size_t f = 0; f < b.fragments.size(); ++f) px += b.fragments[f].mass * r->final_velocity[f].x();
  EXPECT_GT(px, 0);
}

// A world of three breakable bodies (EventOptions::bodies): a row of four glass cubes on the ground, a
// second row across it, 0.5 m above, thrown down at 20 m/s, and a pair of cubes 10 m away that
// nothing hits. The falling row flies whole as a rigid body until it strikes the lower one (its
// frames until then the closed form's), the strike sends the world into peridynamics, and both rows
// break; the pair stays one piece, never bonded to the others. Every switch books momentum and
// energy, and the frames are bit-identical on one thread.
TEST(Event, TwoRowsOfAWorldStrikeEachOtherAndBothBreakWhileWhatNothingHitsStaysWhole) {
  Blocks b;
  EventOptions o;
  for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 0.025));
  const double z0 = 0.075 + 0.5, v0 = 20;
  for (int k = 0; k < 4; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.075, 0.05 * k - 0.075, z0));
  for (int k = 0; k < 2; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(10.0 + 0.05 * k, 0, 0.025));
  o.bodies.push_back({{0, 1, 2, 3}, Vec3::Zero(), Vec3::Zero()});
  o.bodies.push_back({{4, 5, 6, 7}, Vec3(0, 0, -v0), Vec3::Zero()});
  o.bodies.push_back({{8, 9}, Vec3::Zero(), Vec3::Zero()});
  const mesh::TriangleMesh object = b.whole();
  o.material = materialPreset("glass").value();
  o.ground = EventGround{0, 0.6, 0.15};
  o.duration = 1.0, o.frame_rate = 240;
  auto r = simulateEvent(b.fragments, object, o);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  // The strike: the upper row's bottom (z0 - 0.025) meets the lower row's top (0.05).
  const double gap = z0 - 0.025 - 0.05, t_hit = (-v0 + std::sqrt(v0 * v0 + 2 * 9.81 * gap)) / 9.81;
  ASSERT_GE(r->contact_time, 0.0);
  EXPECT_NEAR(r->contact_time, t_hit, 2 * o.rigid_step);
  EXPECT_NEAR(r->contact_speed, v0 + 9.81 * t_hit, 0.1);
  EXPECT_GE(r->refractures, 1u);
  // Before it, the upper row falls as the closed form says, to the first-order error of Bullet's
  // semi-implicit Euler steps (g t Δt, and as much again for its first step).
  for (std::size_t k = 0; double(k) / o.frame_rate < t_hit - o.rigid_step; ++k) {
    const double t = double(k) / o.frame_rate, error = 9.81 * (t + 2 * o.rigid_step) * o.rigid_step;
    EXPECT_NEAR(r->frames[k][5].position.z(), z0 - v0 * t - 0.5 * 9.81 * t * t, error) << "frame " << k;
    EXPECT_NEAR(r->frames[k][5].position.x(), 0.075, 1e-12) << "frame " << k;
  }
  EXPECT_GT(piecesAmong(*r, 0, 4), 1u) << "the lower row broke";
  EXPECT_GT(piecesAmong(*r, 4, 8), 1u) << "the upper row broke";
  EXPECT_EQ(piecesAmong(*r, 8, 10), 1u) << "the pair nothing hit stays whole";
  EXPECT_GE(r->piece[8], 8u) << "and joined to nothing else";
  expectSwitchesBooked(*r);
  // The two bodies' points meet as spheres of their fragments' volumes, on a step that resolves the
  // contact (without, the step of the bonds alone let the strike make energy: a balance error of 1.8).
  EXPECT_LT(r->pd_energy_error, 0.01);
  EXPECT_EQ(r->phases.front().name, "flight");
  EXPECT_FALSE(r->phases.front().ran);
  EXPECT_EQ(r->frames.size(), std::size_t(o.duration * o.frame_rate) + 1);
  // The pair never moved.
  EXPECT_NEAR(r->final_pose[8].position.z(), 0.025, 1e-3);
  EventOptions one = o;
  one.threads = 1;
  auto alone = simulateEvent(b.fragments, object, one);
  ASSERT_TRUE(alone.isOk()) << alone.status().message();
  ASSERT_EQ(alone->frames.size(), r->frames.size());
  for (std::size_t k = 0; k < r->frames.size(); ++k)
    for (std::size_t f = 0; f < r->frames[k].size(); ++f) {
      ASSERT_EQ(alone->frames[k][f].position, r->frames[k][f].position) << "frame " << k << ", fragment " << f;
      ASSERT_EQ(alone->frames[k][f].rotation.coeffs(), r->frames[k][f].rotation.coeffs());
    }
  // Every fragment in one body, once: a fragment in two is refused.
  EventOptions twice = o;
  twice.bodies[2].members.push_back(0);
  auto refused = simulateEvent(b.fragments, object, twice);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("two bodies"), std::string::npos) << refused.status().message();
}

// Lazy cutting (EventBody::whole, EventOptions::cut): the same world with every body given whole, one
// fragment of its whole box. Nothing is cut until a body is struck; then the cutter gets the strike's
// point on the body where it stood at time 0 and the strike's direction into it, and its fragments take
// the body's place, in every frame so far too. The two rows are cut (where they meet: the lower row's
// top, the upper row's bottom) and break as before; the pair that nothing hits is never cut. The result
// lists the fragments body by body.
TEST(Event, BodiesGivenWholeAreCutWhereTheyAreFirstStruckAndOnlyThen) {
  Blocks parts; // the fragments the cutter hands out: rows of four cubes, and the pair
  for (int k = 0; k < 4; ++k) parts.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 0, 0.025));
  const double z0 = 0.075 + 0.5, v0 = 20;
  for (int k = 0; k < 4; ++k) parts.add(Vec3(0.05, 0.05, 0.05), Vec3(0.075, 0.05 * k - 0.075, z0));
  Blocks whole; // each body's whole box
  whole.add(Vec3(0.2, 0.05, 0.05), Vec3(0.075, 0, 0.025));
  whole.add(Vec3(0.05, 0.2, 0.05), Vec3(0.075, 0, z0));
  whole.add(Vec3(0.1, 0.05, 0.05), Vec3(10.025, 0, 0.025));
  EventOptions o;
  o.bodies.push_back({{0}, Vec3::Zero(), Vec3::Zero(), true});
  o.bodies.push_back({{1}, Vec3(0, 0, -v0), Vec3::Zero(), true});
  o.bodies.push_back({{2}, Vec3::Zero(), Vec3::Zero(), true});
  std::vector<std::size_t> cut_bodies;
  std::vector<Vec3> points, normals;
  o.cut = [&](std::size_t body, const Vec3& point, const Vec3& normal,
              double speed) -> Result<std::vector<EventFragment>> {
    EXPECT_GT(speed, v0);
    cut_bodies.push_back(body);
    points.push_back(point);
    normals.push_back(normal);
    if (body > 1) return Status(ErrorCode::InvalidArgument, "the pair is never struck");
    return std::vector<EventFragment>(parts.fragments.begin() + std::ptrdiff_t(4 * body),
                                      parts.fragments.begin() + std::ptrdiff_t(4 * body + 4));
  };
  o.material = materialPreset("glass").value();
  o.ground = EventGround{0, 0.6, 0.15};
  o.duration = 1.0, o.frame_rate = 240;
  auto r = simulateEvent(whole.fragments, whole.whole(), o);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  ASSERT_EQ(cut_bodies.size(), 2u) << "the two rows, once each";
  EXPECT_EQ(std::set<std::size_t>(cut_bodies.begin(), cut_bodies.end()), (std::set<std::size_t>{0, 1}));
  for (std::size_t k = 0; k < 2; ++k) {
    // The lower row is struck on its top (z = 0.05) from above, the upper row on its bottom from below.
    const bool lower = cut_bodies[k] == 0;
    EXPECT_NEAR(points[k].z(), lower ? 0.05 : z0 - 0.025, 0.01) << "body " << cut_bodies[k];
    EXPECT_NEAR(normals[k].z(), lower ? -1.0 : 1.0, 0.05) << "body " << cut_bodies[k];
  }
  EXPECT_EQ(r->body_fragments, (std::vector<std::size_t>{4, 4, 1}));
  ASSERT_EQ(r->final_pose.size(), 9u);
  for (const std::vector<Pose>& frame : r->frames) ASSERT_EQ(frame.size(), 9u);
  // Before the strike the lower row's cubes stand where they were cut from, and the upper row's fall
  // as its whole box did.
  const double t_hit = r->contact_time;
  for (std::size_t k = 0; double(k) / o.frame_rate < t_hit - o.rigid_step; ++k) {
    const double t = double(k) / o.frame_rate, error = 9.81 * (t + 2 * o.rigid_step) * o.rigid_step;
    for (std::size_t f = 0; f < 4; ++f)
      EXPECT_NEAR((r->frames[k][f].position - parts.fragments[f].centroid).norm(), 0.0, 1e-3) << k << ", " << f;
    EXPECT_NEAR(r->frames[k][5].position.z(), z0 - v0 * t - 0.5 * 9.81 * t * t, error) << "frame " << k;
    EXPECT_NEAR(r->frames[k][5].position.y(), parts.fragments[5].centroid.y(), 1e-9) << "frame " << k;
  }
  EXPECT_GT(piecesAmong(*r, 0, 4), 1u) << "the lower row broke";
  EXPECT_GT(piecesAmong(*r, 4, 8), 1u) << "the upper row broke";
  EXPECT_EQ(r->piece[8], 8u) << "the pair, whole, is its own piece";
  expectSwitchesBooked(*r);
  EXPECT_LT(r->pd_energy_error, 0.01);
  // The same on one thread, to the bit.
  EventOptions one = o;
  one.threads = 1;
  cut_bodies.clear(), points.clear(), normals.clear();
  auto alone = simulateEvent(whole.fragments, whole.whole(), one);
  ASSERT_TRUE(alone.isOk()) << alone.status().message();
  ASSERT_EQ(alone->frames.size(), r->frames.size());
  for (std::size_t k = 0; k < r->frames.size(); ++k)
    for (std::size_t f = 0; f < 9; ++f)
      ASSERT_EQ(alone->frames[k][f].position, r->frames[k][f].position) << "frame " << k << ", fragment " << f;
  // A body given whole needs a cutter.
  EventOptions uncut = o;
  uncut.cut = nullptr;
  EXPECT_FALSE(simulateEvent(whole.fragments, whole.whole(), uncut).isOk());
}

// A thrown mesh in a world (EventImpactor::mesh with EventOptions::bodies): a 4 cm brick thrown at
// 10 m/s at the top of a column of two cubes on the ground; a second column stands 3 m further on.
// The brick strikes the first column (found by the rigid phase, whose step the brick's speed divides:
// at 1/240 s it passed over the cube) and breaks it, tumbles on and strikes the second; each PD phase
// pushes with it as a moving obstacle, turned as it came, and hands its turn and spin to the rigid
// phase after it. Its turn is the same through each PD phase's frames, runs on from each phase to the
// next without a jump (one that dropped it would snap the brick back to its first pose, over 0.3 rad
// away by the second strike), every switch books momentum and energy, and the frames are the same to
// the bit on one thread.
TEST(Event, AThrownMeshInAWorldBreaksWhatItStrikesAndKeepsItsTurnThroughEveryPhase) {
  Blocks b;
  for (int column = 0; column < 2; ++column)
    for (int k = 0; k < 2; ++k) b.add(Vec3(0.05, 0.05, 0.05), Vec3(3.0 * column, 0, 0.025 + 0.05 * k));
  mesh::TriangleMesh brick = mesh::makeBox(Vec3(0.04, 0.04, 0.04));
  const Vec3 start(-0.3, 0.01, 0.09);
  for (Vec3& v : brick.vertices) v += start;
  EventOptions o;
  o.material = materialPreset("glass").value();
  o.ground = EventGround{0, 0.6, 0.15};
  o.duration = 0.8, o.frame_rate = 240;
  o.bodies.push_back({{0, 1}, Vec3::Zero(), Vec3::Zero()});
  o.bodies.push_back({{2, 3}, Vec3::Zero(), Vec3::Zero()});
  EventImpactor thrown;
  thrown.mass = 0.3, thrown.position = start, thrown.velocity = Vec3(10, 0, 0), thrown.mesh = &brick;
  thrown.restitution = 0.5;
  o.impactors.push_back(thrown);
  auto r = simulateEvent(b.fragments, b.whole(), o);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  // The first strike when the brick's face reaches the cube's (0.255 m at 10 m/s), within a step.
  ASSERT_GE(r->contact_time, 0.0);
  EXPECT_NEAR(r->contact_time, 0.255 / 10, o.rigid_step);
  EXPECT_GE(r->refractures, 2u);
  EXPECT_GT(piecesAmong(*r, 0, 2), 1u) << "the first column broke";
  EXPECT_GT(piecesAmong(*r, 2, 4), 1u) << "the second column broke";
  expectSwitchesBooked(*r);
  ASSERT_EQ(r->impactor_turns.size(), r->frames.size());
  ASSERT_EQ(r->impactor_paths.size(), r->frames.size());
  auto turnAt = [&](std::size_t k) { return r->impactor_turns[k][0]; };
  for (std::size_t k = 1; k < r->frames.size(); ++k) {
    EXPECT_LT(turnAt(k).angularDistance(turnAt(k - 1)), 0.3) << "frame " << k;
    EXPECT_LT((r->impactor_paths[k][0] - r->impactor_paths[k - 1][0]).norm(), 1.01 * 10 / o.frame_rate) << k;
  }
  std::size_t pd_phases = 0;
  double carried = 0; // the brick's turn through the last PD phase, from its first pose
  for (const PhaseRecord& ph : r->phases) {
    if (ph.name.rfind("peridynamics", 0) != 0) continue;
    ++pd_phases;
    const auto first = std::size_t(std::ceil(ph.start * o.frame_rate - 1e-9));
    for (std::size_t k = first + 1; k < r->frames.size() && double(k) / o.frame_rate <= ph.end; ++k)
      EXPECT_EQ(turnAt(k).coeffs(), turnAt(first).coeffs()) << ph.name << ", frame " << k;
    if (first < r->frames.size()) carried = turnAt(first).angularDistance(Eigen::Quaterniond::Identity());
  }
  EXPECT_GE(pd_phases, 2u);
  EXPECT_GT(carried, 0.3) << "the brick had turned before its second strike";
  EventOptions one = o;
  one.threads = 1;
  auto alone = simulateEvent(b.fragments, b.whole(), one);
  ASSERT_TRUE(alone.isOk()) << alone.status().message();
  ASSERT_EQ(alone->frames.size(), r->frames.size());
  for (std::size_t k = 0; k < r->frames.size(); ++k) {
    ASSERT_EQ(alone->impactor_paths[k][0], r->impactor_paths[k][0]) << "frame " << k;
    for (std::size_t f = 0; f < r->frames[k].size(); ++f)
      ASSERT_EQ(alone->frames[k][f].position, r->frames[k][f].position) << "frame " << k << ", fragment " << f;
  }
}

// Each body its own material (EventBody::material): two rows of four cubes on the ground, 1 m apart,
// each struck from above by a ball at 15 m/s in the same instant, so that one PD phase holds both.
// One row is glass; the other is half as stiff, a hundred thousand times tougher (s00 × 447) and twice as
// dense (its fragments weigh twice as much, as the caller gives them). The glass row breaks and the
// tough one holds; with the materials swapped, the other way round. Every switch books momentum and
// energy, which it does only where the PD points weigh what their fragments do. A body more than
// kWorldStiffnessRange softer than another is refused, by name.
TEST(Event, EachBodyOfAWorldBreaksAsItsOwnMaterialSays) {
  Material glass = materialPreset("glass").value(), tough = glass;
  tough.name = "tough";
  tough.bulk_modulus *= 0.5, tough.fracture_energy *= 1e5, tough.density *= 2;
  struct Run {
    Blocks b;
    EventOptions o;
  };
  auto world = [&](bool first_tough) {
    auto run = std::make_unique<Run>();
    for (int row = 0; row < 2; ++row) {
      const bool is_tough = (row == 0) == first_tough;
      for (int k = 0; k < 4; ++k) {
        run->b.add(Vec3(0.05, 0.05, 0.05), Vec3(0.05 * k, 1.0 * row, 0.025));
        if (is_tough) run->b.fragments.back().mass *= 2, run->b.fragments.back().inertia *= 2;
      }
      EventBody body{
          {std::uint32_t(4 * row), std::uint32_t(4 * row + 1), std::uint32_t(4 * row + 2), std::uint32_t(4 * row + 3)}};
      body.name = "row " + std::to_string(row);
      if (is_tough) body.material = tough; // (the other takes the options' glass)
      run->o.bodies.push_back(body);
      EventImpactor ball;
      ball.radius = 0.02, ball.mass = 0.2, ball.position = Vec3(0.075, 1.0 * row, 0.2);
      ball.velocity = Vec3(0, 0, -15);
      run->o.impactors.push_back(ball);
    }
    run->o.material = glass;
    run->o.ground = EventGround{0, 0.6, 0.15};
    run->o.duration = 0.3, run->o.frame_rate = 120;
    return run;
  };
  for (bool first_tough : {false, true}) {
    auto run = world(first_tough);
    auto r = simulateEvent(run->b.fragments, run->b.whole(), run->o);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    const std::uint32_t glass_row = first_tough ? 4 : 0, tough_row = first_tough ? 0 : 4;
    EXPECT_GT(piecesAmong(*r, glass_row, glass_row + 4), 1u) << "the glass row broke";
    EXPECT_EQ(piecesAmong(*r, tough_row, tough_row + 4), 1u) << "the tough row held";
    ASSERT_FALSE(r->switches.empty());
    expectSwitchesBooked(*r);
  }
  // Both rows glass, the second given glass as its own: the same event, to the bit.
  auto plain = world(false);
  plain->o.bodies[1].material.reset();
  auto own = world(false);
  own->o.bodies[1].material = glass;
  auto a = simulateEvent(plain->b.fragments, plain->b.whole(), plain->o);
  auto c = simulateEvent(own->b.fragments, own->b.whole(), own->o);
  ASSERT_TRUE(a.isOk() && c.isOk());
  ASSERT_EQ(a->frames.size(), c->frames.size());
  for (std::size_t f = 0; f < a->final_pose.size(); ++f)
    EXPECT_EQ(a->final_pose[f].position, c->final_pose[f].position) << f;
  // The artistic preset (1 MPa) beside glass (42 GPa): refused, naming the softer body.
  auto soft = world(false);
  soft->o.bodies[1].material = materialPreset("artistic").value();
  auto refused = simulateEvent(soft->b.fragments, soft->b.whole(), soft->o);
  ASSERT_FALSE(refused.isOk());
  EXPECT_NE(refused.status().message().find("row 1's bulk modulus"), std::string::npos) << refused.status().message();
}

namespace {

// Σ m (|r|² I − r rᵀ) about `c`: the points' inertia, written out here for the test.
Eigen::Matrix3d inertiaOf(const std::vector<Vec3>& x, const std::vector<double>& m, const Vec3& c) {
  Eigen::Matrix3d I = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < x.size(); ++i) {
    const Vec3 r = x[i] - c;
    I += m[i] * (r.squaredNorm() * Eigen::Matrix3d::Identity() - r * r.transpose());
  }
  return I;
}

} // namespace

// The switch accounting on its own: a piece's rigid motion passes to its body whole; a vibration (no
// momentum, no angular momentum) is booked as exactly its kinetic energy; a body whose inertia is
// twice the points' turns at half their rate with the same angular momentum, and half the spin energy
// is booked as dropped rotation; a body whose centroid is not the points' takes the moment of their
// momentum about its own.
TEST(Switch, APiecesRigidMotionPassesToItsBodyAndOnlyTheRestIsBooked) {
  std::vector<Vec3> x;
  std::vector<double> m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) {
        x.emplace_back(0.1 * i + 0.013 * j, 0.1 * j, 0.1 * k - 0.02 * i);
        m.push_back(0.5 + 0.1 * ((i * 9 + j * 3 + k) % 5));
      }
  double M = 0;
  Vec3 c = Vec3::Zero();
  for (std::size_t i = 0; i < x.size(); ++i) M += m[i], c += m[i] * x[i];
  c /= M;
  const Eigen::Matrix3d I = inertiaOf(x, m, c);
  const Vec3 V(1.5, -0.4, 2.0), w(3.0, -1.0, 0.5);
  std::vector<Vec3> v;
  for (const Vec3& p : x) v.push_back(V + w.cross(p - c));
  const double rigid = 0.5 * M * V.squaredNorm() + 0.5 * w.dot(I * w);

  auto same = switchToBody(x, v, m, 0.0, PointSpins{}, M, c, I);
  ASSERT_TRUE(same.isOk()) << same.status().message();
  EXPECT_LT((same->velocity - V).norm(), 1e-12);
  EXPECT_LT((same->angular_velocity - w).norm(), 1e-12);
  EXPECT_NEAR(same->points_kinetic, rigid, 1e-12 * rigid);
  EXPECT_NEAR(same->points_rigid, rigid, 1e-12 * rigid);
  EXPECT_NEAR(same->body_kinetic, rigid, 1e-12 * rigid);

  // A vibration: a field with its momentum and its angular momentum about c taken out.
  std::vector<Vec3> dv(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) dv[i] = Vec3(std::sin(3.0 * i), std::cos(5.0 * i), std::sin(7.0 * i + 1));
  Vec3 p = Vec3::Zero();
  for (std::size_t i = 0; i < x.size(); ++i) p += m[i] * dv[i];
  for (Vec3& d : dv) d -= p / M;
  Vec3 L = Vec3::Zero();
  for (std::size_t i = 0; i < x.size(); ++i) L += m[i] * (x[i] - c).cross(dv[i]);
  const Vec3 spin = I.inverse() * L;
  double shaking = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    dv[i] -= spin.cross(x[i] - c);
    shaking += 0.5 * m[i] * dv[i].squaredNorm();
  }
  std::vector<Vec3> vv = v;
  for (std::size_t i = 0; i < x.size(); ++i) vv[i] += dv[i];
  auto shaken = switchToBody(x, vv, m, 0.0, PointSpins{}, M, c, I);
  ASSERT_TRUE(shaken.isOk());
  EXPECT_LT((shaken->velocity - V).norm(), 1e-12);
  EXPECT_LT((shaken->angular_velocity - w).norm(), 1e-12);
  EXPECT_GT(shaking, 0.1);
  EXPECT_NEAR(shaken->points_kinetic - shaken->points_rigid, shaking, 1e-10 * rigid);
  EXPECT_NEAR(shaken->body_kinetic, rigid, 1e-12 * rigid);

  // A body of twice the points' inertia (its meshes reach farther than its points).
  auto heavier = switchToBody(x, v, m, 0.0, PointSpins{}, M, c, 2 * I);
  ASSERT_TRUE(heavier.isOk());
  EXPECT_LT((heavier->angular_velocity - 0.5 * w).norm(), 1e-12);
  EXPECT_NEAR(heavier->points_rigid - heavier->body_kinetic, 0.25 * w.dot(I * w), 1e-12 * rigid);

  // A body centred elsewhere keeps the points' angular momentum about its own centroid.
  const Vec3 off(0.03, -0.02, 0.01);
  auto moved = switchToBody(x, v, m, 0.0, PointSpins{}, M, c + off, I);
  ASSERT_TRUE(moved.isOk());
  EXPECT_LT((I * moved->angular_velocity - (I * w + (c - (c + off)).cross(M * V))).norm(), 1e-12);

  // The points' own spins count in both the points' energy and their rigid motion.
  const PointSpins spins{Vec3(0.01, 0.0, 0.0), 0.5 * 0.01 * 0.01 / 1e-3, Eigen::Matrix3d::Identity() * 1e-3};
  auto spun = switchToBody(x, v, m, 0.0, spins, M, c, I + spins.inertia);
  ASSERT_TRUE(spun.isOk());
  EXPECT_NEAR(spun->points_kinetic, rigid + spins.energy, 1e-12 * rigid);
  EXPECT_LT((spun->angular_velocity - (I + spins.inertia).inverse() * (I * w + spins.momentum)).norm(), 1e-12);

  // Refusals.
  EXPECT_FALSE(switchToBody(x, v, m, 0.0, PointSpins{}, 0.0, c, I).isOk());
  EXPECT_FALSE(switchToBody(x, v, m, 0.0, PointSpins{}, M, c, Eigen::Matrix3d::Zero()).isOk());
  EXPECT_FALSE(switchToBody(x, std::vector<Vec3>(2), m, 0.0, PointSpins{}, M, c, I).isOk());
}

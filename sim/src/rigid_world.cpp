#include <cleave/mesh/primitives.hpp>
#include <cleave/sim/rigid_world.hpp>

#include "support_map.hpp"

#include <Eigen/Eigenvalues>

#include <LinearMath/btConvexHullComputer.h>
#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

namespace cleave::sim {

namespace {

bool closedConvex(const RigidStaticMesh& sm);

// The vertices of a twice-subdivided icosahedron: 162 directions, evenly spread.
const std::vector<Vec3>& directions() {
  static const std::vector<Vec3> dirs = [] {
    std::vector<Vec3> d = mesh::makeIcosphere(1.0, 2).vertices;
    for (Vec3& v : d) v.normalize();
    return d;
  }();
  return dirs;
}

// A hull is shrunk by at most this fraction of its inner radius before Bullet's margin is added back.
constexpr double kMaxShrinkOfInnerRadius = 0.5;
// Bullet's collision margin as a fraction of a hull's thinnest extent.
constexpr double kMarginOfExtent = 0.01;
// The most a shrunk hull with its margin added back may fall short of the hull along any direction,
// as a fraction of the hull's thinnest extent. Shrinking by m and rounding back by m pulls a corner of
// angle θ in by about m (1 / sin(θ/2) − 1): a Voronoi piece resting on a sharp corner sank by three
// margins (a 5 cm piece of the 20 cm glass box, 0.67 mm into the ground: 0.33% of the box).
constexpr double kMaxCornerLossOfExtent = 0.002;
// Bullet's turns of a hull about its contact with the ground plane per step, each a contact point
// more, up to its manifold's four.
constexpr int kPlaneContactPerturbations = 3;
// How far a hull's bounds reach past it, as a fraction of its largest extent. Bullet keeps a pair of
// hulls of two bodies, with its contact points from step to step, while their bounds overlap: with
// bounds that end at the hull, pieces resting on each other lost their contacts whenever they parted
// by a hair, and the cube from 20 m settled at 4.56 s against 3.84 s with this pad.
constexpr double kContactPadOfExtent = 0.1;
// A body whose pose stays this close to where it was for RigidWorldOptions::rest_time is still, whatever
// its velocity does from step to step: its centre within this fraction of its size, its turn within
// this angle (rad). A sliding or rolling piece leaves both within a few steps.
constexpr double kStillShiftOfSize = 0.03;
constexpr double kStillTurn = 0.03;

btVector3 bt(const Vec3& v) { return btVector3(v.x(), v.y(), v.z()); }
Vec3 eig(const btVector3& v) { return Vec3(v.x(), v.y(), v.z()); }

// The hull of `points` (x, y, z each) shrunk into `computer` by Bullet's margin for a hull of thinnest
// extent `extent`: kMarginOfExtent of it (at most Bullet's usual 4 cm), less where the shrunk hull with
// the margin added back would fall short of the points' hull by more than kMaxCornerLossOfExtent of
// it along one of directions() (the shortfall grows with the margin, nearly in proportion). Returns
// the margin to give Bullet, or a negative number where the hull is flat.
double shrinkHull(const std::vector<double>& points, double extent, btConvexHullComputer& computer) {
  const int n = int(points.size() / 3);
  auto support = [](const double* p, int count, const Vec3& d) {
    double best = -HUGE_VAL;
    for (int i = 0; i < count; ++i)
      best = std::max(best, d.x() * p[3 * i] + d.y() * p[3 * i + 1] + d.z() * p[3 * i + 2]);
    return best;
  };
  const double allowed = kMaxCornerLossOfExtent * extent;
  double margin = std::min(0.04, kMarginOfExtent * extent);
  double shrunk = -1;
  for (int attempt = 0; attempt < 4; ++attempt) {
    shrunk = computer.compute(points.data(), 3 * sizeof(double), n, margin, kMaxShrinkOfInnerRadius);
    if (computer.vertices.size() < 4 || !(shrunk > 0)) return shrunk;
    std::vector<double> kept;
    kept.reserve(3 * computer.vertices.size());
    for (int q = 0; q < computer.vertices.size(); ++q)
      kept.insert(kept.end(), {computer.vertices[q].x(), computer.vertices[q].y(), computer.vertices[q].z()});
    double loss = 0;
    for (const Vec3& d : directions())
      loss = std::max(loss, support(points.data(), n, d) - support(kept.data(), int(kept.size() / 3), d) - shrunk);
    if (!(loss > allowed)) break;
    margin = shrunk * 0.9 * allowed / loss;
  }
  return shrunk;
}

btMatrix3x3 bt(const Eigen::Matrix3d& m) {
  return btMatrix3x3(m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2));
}
Eigen::Matrix3d eig(const btMatrix3x3& m) {
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = m[i][j];
  return r;
}

// A convex hull whose support map climbs its edges (detail::SupportMap) instead of scanning every
// vertex: GJK asks each hull of a pair for a few support points per step, and with about a hundred
// vertices per hull the scan was half the rigid phase. Bullet's own support code switches on the shape
// type and scans a CONVEX_HULL_SHAPE_PROXYTYPE itself: this one reports the custom polyhedral type,
// for which Bullet calls the virtual functions below. The points it keeps in its base are the same as
// the map's (its AABB and Bullet's debug queries read them).
ATTRIBUTE_ALIGNED16(class) ClimbingHull : public btConvexHullShape {
public:
  BT_DECLARE_ALIGNED_ALLOCATOR();

  // margin: Bullet's collision margin, m. Set before the bounds are cached: Bullet's setMargin does not
  // recompute them, and bounds cached with its default margin (4 cm) had made every 3 cm fragment's
  // bounds 11 cm wide, so that each piece's bounds overlapped dozens of others. pad: how far the
  // bounds reach past the hull and its margin, m.
  ClimbingHull(const btConvexHullComputer& hull, double margin, double pad) : pad_(pad) {
    m_shapeType = CUSTOM_POLYHEDRAL_SHAPE_TYPE;
    setMargin(margin);
    const int n = hull.vertices.size();
    std::vector<Vec3> points;
    for (int i = 0; i < n; ++i) {
      addPoint(hull.vertices[i], false);
      points.push_back(eig(hull.vertices[i]));
    }
    // Each of the hull's edges is stored once per direction: listed by its source vertex, every vertex
    // gets all its neighbours.
    std::vector<std::vector<std::uint32_t>> neighbours(static_cast<std::size_t>(n));
    for (int e = 0; e < hull.edges.size(); ++e)
      neighbours[std::size_t(hull.edges[e].getSourceVertex())].push_back(
          std::uint32_t(hull.edges[e].getTargetVertex()));
    map_ = detail::SupportMap(std::move(points), neighbours);
    recalcLocalAabb(); // (through the support map: after it is made)
  }

  btVector3 localGetSupportingVertexWithoutMargin(const btVector3& d) const override {
    const std::uint32_t i = map_.farthest(eig(d));
    btVector3 out = m_unscaledPoints[int(i)];
    out[3] = out.dot(d); // as Bullet's own scan leaves it
    return out;
  }

  void batchedUnitVectorGetSupportingVertexWithoutMargin(const btVector3* d, btVector3* out, int n) const override {
    for (int i = 0; i < n; ++i) out[i] = localGetSupportingVertexWithoutMargin(d[i]);
  }

  void setLocalScaling(const btVector3&) override {} // the hull is built at its size: no scaling

  void getAabb(const btTransform& t, btVector3& lo, btVector3& hi) const override {
    btConvexHullShape::getAabb(t, lo, hi);
    lo -= btVector3(pad_, pad_, pad_);
    hi += btVector3(pad_, pad_, pad_);
  }

private:
  detail::SupportMap map_;
  double pad_ = 0;
};

} // namespace

struct RigidWorld::Impl {
  RigidWorldOptions options;
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld world{&dispatcher, &broadphase, &solver, &config};
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btDefaultMotionState>> states;
  std::unique_ptr<btRigidBody> ground;
  // The static meshes: their triangles (Bullet's shapes point into them) and bodies.
  std::vector<std::unique_ptr<btTriangleMesh>> triangle_meshes;
  std::vector<std::unique_ptr<btRigidBody>> statics;
  struct Entry {
    std::unique_ptr<btRigidBody> body;
    Eigen::Matrix3d principal; // body axes in world axes at creation
    double mass = 0;
    Vec3 inertia = Vec3::Zero(); // principal moments
    bool fixed = false;          // a fixed collider for now (sleep_by_body)
    double size = 0;             // m, the piece's size (as given to add)
    // Where the body was when it last moved by more than the stillness bounds, and since when (s).
    btTransform still_pose = btTransform::getIdentity();
    double still_since = 0;
  };
  std::vector<Entry> entries;
  double time = 0;
  RigidWorld::SleepCounts sleep;

  // An entry's index, or -1 for the ground (Bullet's user index; entries set theirs when added).
  static int entryOf(const btCollisionObject* o) { return o->getUserIndex(); }

  // Asleep (Bullet's or fixed, which is asleep too) or below the rest speed and spin.
  bool atRest(const Entry& e) const {
    const btRigidBody& b = *e.body;
    if (b.getActivationState() == ISLAND_SLEEPING) return true;
    return b.getLinearVelocity().length() < options.rest_speed && b.getAngularVelocity().length() < options.rest_spin;
  }

  // For each entry, whether a moving entry's bounds overlap its own (Bullet's broadphase pairs, as of
  // the last collision pass). Flags, not a list, so that the pairs' order in Bullet's cache is moot.
  std::vector<char> nearMotion() {
    std::vector<char> out(entries.size(), 0);
    btBroadphasePairArray& pairs = world.getPairCache()->getOverlappingPairArray();
    for (int i = 0; i < pairs.size(); ++i) {
      const int a = entryOf(static_cast<const btCollisionObject*>(pairs[i].m_pProxy0->m_clientObject));
      const int b = entryOf(static_cast<const btCollisionObject*>(pairs[i].m_pProxy1->m_clientObject));
      if (a < 0 || b < 0) continue;
      if (!atRest(entries[std::size_t(b)])) out[std::size_t(a)] = 1;
      if (!atRest(entries[std::size_t(a)])) out[std::size_t(b)] = 1;
    }
    return out;
  }

  // A body becomes a fixed collider at its pose, or a body again, in place: with no mass it is one of
  // Bullet's static objects (no gravity, no motion, no island), and its broadphase filter is a static
  // object's, so that no new pair with another static object is made; a pair of two fixed bodies is
  // asleep on both sides, which Bullet's dispatcher skips. (Removing the body and adding it back does
  // the same at a cost of every pair in the cache per call: quadratic in a heap.)
  void fix(Entry& e) {
    btRigidBody* b = e.body.get();
    b->setLinearVelocity(btVector3(0, 0, 0));
    b->setAngularVelocity(btVector3(0, 0, 0));
    b->setMassProps(0, btVector3(0, 0, 0)); // (sets CF_STATIC_OBJECT)
    b->updateInertiaTensor();
    b->getBroadphaseHandle()->m_collisionFilterGroup = int(btBroadphaseProxy::StaticFilter);
    b->getBroadphaseHandle()->m_collisionFilterMask =
        int(btBroadphaseProxy::AllFilter ^ btBroadphaseProxy::StaticFilter);
    b->forceActivationState(ISLAND_SLEEPING);
    e.fixed = true;
    ++sleep.fixings;
  }
  void free(Entry& e) {
    btRigidBody* b = e.body.get();
    b->setMassProps(e.mass, bt(e.inertia)); // (clears CF_STATIC_OBJECT)
    b->updateInertiaTensor();
    b->setGravity(world.getGravity());
    b->getBroadphaseHandle()->m_collisionFilterGroup = int(btBroadphaseProxy::DefaultFilter);
    b->getBroadphaseHandle()->m_collisionFilterMask = int(btBroadphaseProxy::AllFilter);
    b->forceActivationState(ACTIVE_TAG);
    b->setDeactivationTime(0);
    e.still_pose = b->getWorldTransform();
    e.still_since = time;
    e.fixed = false;
    ++sleep.freeings;
  }

  // After a step, from one look at the bounds that overlap: a fixed body that a moving body nears is
  // freed (before the next step, in which they could touch), and a body still for rest_time that no
  // moving body nears is fixed; both in the entries' order.
  //
  // Still is either of two things: Bullet's time below its sleeping thresholds (which one step above
  // them restarts), or a pose that has stayed within kStillShiftOfSize of the body's size and
  // kStillTurn for rest_time. The second is for a small piece the contact solver keeps rattling in
  // place: a camel's 1 cm shard from 20 m, lifted a tenth of a millimetre out of the ground and
  // dropped back every 0.14 s with a one-step spin of 2 rad/s, kept every piece of the scene awake
  // for 3.5 s more.
  void sleepByBody() {
    const std::vector<char> near = nearMotion();
    for (std::size_t k = 0; k < entries.size(); ++k) {
      Entry& e = entries[k];
      const btRigidBody& b = *e.body;
      if (!e.fixed) {
        const btTransform& now = b.getWorldTransform();
        const btQuaternion turn = e.still_pose.getRotation().inverse() * now.getRotation();
        if ((now.getOrigin() - e.still_pose.getOrigin()).length() > kStillShiftOfSize * e.size ||
            std::abs(turn.getAngle()) > kStillTurn) {
          e.still_pose = now;
          e.still_since = time;
        }
      }
      const bool still = b.getDeactivationTime() > options.rest_time || time - e.still_since >= options.rest_time;
      // (Bullet counts a body's time below its sleeping thresholds, and restarts it when it moves.)
      if (e.fixed && near[k])
        free(e);
      else if (!e.fixed && !near[k] && b.getActivationState() != ISLAND_SLEEPING && still && atRest(e))
        fix(e);
    }
  }

  ~Impl() {
    for (Entry& e : entries) world.removeRigidBody(e.body.get());
    if (ground) world.removeRigidBody(ground.get());
    for (auto& b : statics) world.removeRigidBody(b.get());
  }

  btRigidBody* add(btCollisionShape* shape, double mass, const Eigen::Matrix3d& principal, const Vec3& moments,
                   const Vec3& centre, const Vec3& v, const Vec3& w, double friction, double restitution, double size) {
    btTransform start;
    start.setBasis(bt(principal));
    start.setOrigin(bt(centre));
    states.push_back(std::make_unique<btDefaultMotionState>(start));
    btRigidBody::btRigidBodyConstructionInfo info(mass, states.back().get(), shape, bt(moments));
    // Bullet combines two objects' coefficients by their product: each gets the square root, so that
    // a pair of the same material, the ground's included, gets exactly the value asked for.
    info.m_friction = std::sqrt(std::max(friction, 0.0));
    info.m_restitution = std::sqrt(std::clamp(restitution, 0.0, 1.0));
    info.m_linearSleepingThreshold = options.rest_speed;
    info.m_angularSleepingThreshold = options.rest_spin;
    info.m_angularDamping = std::clamp(options.angular_damping, 0.0, 1.0);
    // Rolling and spinning resistance as lengths (torque = length × normal force): a tenth of the
    // piece's size, so that rubble stops rolling the way broken shards do.
    info.m_rollingFriction = options.rolling_resistance * size;
    info.m_spinningFriction = options.rolling_resistance * size;
    info.m_linearDamping = std::clamp(options.linear_damping, 0.0, 1.0);
    auto body = std::make_unique<btRigidBody>(info);
    body->setLinearVelocity(bt(v));
    body->setAngularVelocity(bt(w));
    // Continuous collision for pieces that move more than half their size in one step.
    body->setCcdMotionThreshold(0.5 * size);
    body->setCcdSweptSphereRadius(0.25 * size);
    body->setUserIndex(int(entries.size()));
    world.addRigidBody(body.get());
    btRigidBody* raw = body.get();
    entries.push_back({std::move(body), principal, mass, moments, false, size, start, time});
    return raw;
  }
};

namespace {
// Bullet's hull of `points`; false when they span no volume (fewer than 4, or flat).
bool hullOf(std::span<const Vec3> points, btConvexHullComputer& hull) {
  if (points.size() < 4) return false;
  std::vector<btScalar> flat;
  flat.reserve(3 * points.size());
  for (const Vec3& p : points) flat.insert(flat.end(), {btScalar(p.x()), btScalar(p.y()), btScalar(p.z())});
  return hull.compute(flat.data(), 3 * int(sizeof(btScalar)), int(points.size()), 0, 0) >= 0 &&
         hull.vertices.size() >= 4;
}
} // namespace

std::vector<Vec3> convexHullCorners(std::span<const Vec3> points) {
  btConvexHullComputer hull;
  if (!hullOf(points, hull)) return {points.begin(), points.end()};
  std::vector<Vec3> out;
  for (int q = 0; q < hull.vertices.size(); ++q) out.push_back(eig(hull.vertices[q]));
  return out;
}

std::vector<Eigen::Vector4d> convexHullPlanes(std::span<const Vec3> points) {
  std::vector<Eigen::Vector4d> out;
  btConvexHullComputer hull;
  if (!hullOf(points, hull)) return out;
  Vec3 centre = Vec3::Zero();
  for (int q = 0; q < hull.vertices.size(); ++q) centre += eig(hull.vertices[q]);
  centre /= double(hull.vertices.size());
  for (int f = 0; f < hull.faces.size(); ++f) {
    // Newell's normal over the face's corners (counter-clockwise seen from outside).
    const btConvexHullComputer::Edge* first = &hull.edges[hull.faces[f]];
    const btConvexHullComputer::Edge* e = first;
    Vec3 n = Vec3::Zero(), mid = Vec3::Zero();
    int corners = 0;
    do {
      const Vec3 a = eig(hull.vertices[e->getSourceVertex()]), b = eig(hull.vertices[e->getTargetVertex()]);
      n += a.cross(b);
      mid += a;
      ++corners;
      e = e->getNextEdgeOfFace();
    } while (e != first && corners < hull.vertices.size() + 1);
    if (!(n.norm() > 0)) continue;
    n.normalize();
    mid /= double(corners);
    if (n.dot(mid - centre) < 0) n = -n; // out of the hull whatever Bullet's winding
    double h = -HUGE_VAL;
    for (int q = 0; q < hull.vertices.size(); ++q) h = std::max(h, n.dot(eig(hull.vertices[q])));
    out.emplace_back(n.x(), n.y(), n.z(), h);
  }
  return out;
}

Result<RigidWorld> RigidWorld::create(const RigidWorldOptions& options) {
  if (!(options.step > 0) || !std::isfinite(options.step))
    return {ErrorCode::InvalidArgument, "the rigid step must be positive"};
  if (!options.gravity.allFinite()) return {ErrorCode::InvalidArgument, "gravity is not finite"};
  if (options.ground && (std::abs(options.ground->normal.norm() - 1) > 1e-9 || !std::isfinite(options.ground->offset)))
    return {ErrorCode::InvalidArgument, "the ground normal must be a unit vector"};
  RigidWorld w;
  w.impl_ = std::make_unique<Impl>();
  Impl& m = *w.impl_;
  m.options = options;
  // Bullet keeps the sleep delay in a global; every world here uses the same value.
  gDeactivationTime = options.rest_time;
  m.world.setGravity(bt(options.gravity));
  // Several contact points per step between a hull and the ground plane (Bullet finds them by turning
  // the hull slightly about the contact), where it found one, the deepest: a sliding piece's points
  // were then each dropped the next step, and the one left, under a corner far from the centre, was
  // pushed out mostly by a turn, which split impulse applies only in part. A 68 g shard of the ball
  // through the pane slid 30 m with its centre 7 mm below the ground.
  m.config.setPlaneConvexMultipointIterations(kPlaneContactPerturbations, kPlaneContactPerturbations);
  btContactSolverInfo& si = m.world.getSolverInfo();
  si.m_numIterations = options.solver_iterations;
  si.m_splitImpulse = 1; // push out of penetration without adding energy
  // ... at every depth: Bullet's default uses it only beyond 4 cm of penetration and corrects shallower
  // ones by a velocity bias (Baumgarte) that adds energy, which keeps centimetre pieces rocking.
  si.m_splitImpulsePenetrationThreshold = 0;
  if (options.ground) {
    m.shapes.push_back(std::make_unique<btStaticPlaneShape>(bt(options.ground->normal), options.ground->offset));
    m.states.push_back(std::make_unique<btDefaultMotionState>());
    btRigidBody::btRigidBodyConstructionInfo info(0, m.states.back().get(), m.shapes.back().get());
    info.m_friction = std::sqrt(std::max(options.ground->friction, 0.0));
    info.m_restitution = std::sqrt(std::clamp(options.ground->restitution, 0.0, 1.0));
    info.m_rollingFriction = 0;
    m.ground = std::make_unique<btRigidBody>(info);
    m.world.addRigidBody(m.ground.get());
  }
  // Static meshes: a bounding-volume tree of their triangles each, with the user index of the ground
  // (-1: nothing of theirs moves, and separate() pushes only the body off them).
  for (const RigidStaticMesh& sm : options.meshes) {
    if (sm.triangles.empty()) return {ErrorCode::InvalidArgument, "a static mesh has no triangle"};
    auto tm = std::make_unique<btTriangleMesh>(true, false);
    for (const auto& t : sm.triangles) {
      for (std::uint32_t i : t)
        if (i >= sm.vertices.size() || !sm.vertices[i].allFinite())
          return {ErrorCode::InvalidArgument, "a static mesh's triangle names a missing or non-finite vertex"};
      tm->addTriangle(bt(sm.vertices[t[0]]), bt(sm.vertices[t[1]]), bt(sm.vertices[t[2]]), false);
    }
    double margin = 0;
    if (closedConvex(sm)) {
      // Shrunk by Bullet's margin, which Bullet adds back, as a piece's hull is (addBody).
      mesh::Aabb box;
      std::vector<double> points;
      for (const Vec3& v : sm.vertices) box.extend(v), points.insert(points.end(), {v.x(), v.y(), v.z()});
      btConvexHullComputer computer;
      margin = shrinkHull(points, (box.max - box.min).minCoeff(), computer);
      if (computer.vertices.size() >= 4 && margin >= 0) {
        auto hull = std::make_unique<btConvexHullShape>();
        for (int i = 0; i < computer.vertices.size(); ++i) hull->addPoint(computer.vertices[i], false);
        hull->recalcLocalAabb();
        m.shapes.push_back(std::move(hull));
      } else {
        margin = 0;
        m.shapes.push_back(std::make_unique<btBvhTriangleMeshShape>(tm.get(), true));
      }
    } else {
      m.shapes.push_back(std::make_unique<btBvhTriangleMeshShape>(tm.get(), true));
    }
    m.shapes.back()->setMargin(btScalar(margin));
    m.triangle_meshes.push_back(std::move(tm));
    m.states.push_back(std::make_unique<btDefaultMotionState>());
    btRigidBody::btRigidBodyConstructionInfo info(0, m.states.back().get(), m.shapes.back().get());
    info.m_friction = std::sqrt(std::max(sm.friction, 0.0));
    info.m_restitution = std::sqrt(std::clamp(sm.restitution, 0.0, 1.0));
    info.m_rollingFriction = 0;
    m.statics.push_back(std::make_unique<btRigidBody>(info));
    m.world.addRigidBody(m.statics.back().get());
  }
  return w;
}

RigidWorld::RigidWorld(RigidWorld&&) noexcept = default;

namespace {

// Whether a static mesh is closed (every edge used once each way) and convex (every vertex on or
// behind every triangle's plane, to a billionth of its size).
bool closedConvex(const RigidStaticMesh& sm) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  for (const auto& t : sm.triangles)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = t[k], b = t[(k + 1) % 3];
      edges[{std::min(a, b), std::max(a, b)}] += a < b ? 1 : -1;
    }
  for (const auto& [edge, balance] : edges)
    if (balance != 0) return false;
  mesh::Aabb box;
  for (const Vec3& v : sm.vertices) box.extend(v);
  const double tolerance = 1e-9 * box.diagonal();
  for (const auto& t : sm.triangles) {
    const Vec3 &a = sm.vertices[t[0]], &b = sm.vertices[t[1]], &c = sm.vertices[t[2]];
    const Vec3 n = (b - a).cross(c - a);
    if (!(n.norm() > 0)) continue;
    const Vec3 u = n.normalized();
    for (const Vec3& v : sm.vertices)
      if (u.dot(v - a) > tolerance) return false;
  }
  return true;
}

} // namespace
RigidWorld& RigidWorld::operator=(RigidWorld&&) noexcept = default;
RigidWorld::~RigidWorld() = default;

Result<std::size_t> RigidWorld::addBody(const RigidBodySpec& b) {
  if (!(b.mass > 0) || !std::isfinite(b.mass) || !b.centroid.allFinite() || !b.velocity.allFinite() ||
      !b.angular_velocity.allFinite() || !b.inertia.allFinite())
    return {ErrorCode::InvalidArgument, "a rigid body needs a positive mass and finite state"};
  if (b.hulls.empty()) return {ErrorCode::InvalidArgument, "a rigid body needs at least one hull"};
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (b.inertia + b.inertia.transpose()));
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() > 0))
    return {ErrorCode::InvalidArgument, "a rigid body's inertia is not positive definite"};
  Eigen::Matrix3d axes = es.eigenvectors();
  if (axes.determinant() < 0) axes.col(2) = -axes.col(2);
  Impl& m = *impl_;
  // Each hull, in body axes, shrunk by the collision margin so that hull plus margin is the piece.
  auto compound = std::make_unique<btCompoundShape>();
  double size = HUGE_VAL;
  for (const auto& hull : b.hulls) {
    std::vector<double> local;
    local.reserve(3 * hull.size());
    mesh::Aabb box;
    for (const Vec3& p : hull) {
      if (!p.allFinite()) return {ErrorCode::InvalidArgument, "a hull point is not finite"};
      const Vec3 q = axes.transpose() * (p - b.centroid);
      local.insert(local.end(), {q.x(), q.y(), q.z()});
      box.extend(q);
    }
    const double extent = (box.max - box.min).minCoeff();
    if (hull.size() < 4 || !(extent > 0)) return {ErrorCode::InvalidArgument, "a hull is flat"};
    // Bullet's margin (shrinkHull): the hull is shrunk by it and Bullet rounds it back out, so corners
    // are rounded by the margin, which is kept small enough that a piece standing on a sharp corner
    // sinks by at most kMaxCornerLossOfExtent of its thinnest extent.
    // A fragment of a fine mesh has thousands of vertices; its hull, hundreds, and every contact query
    // walks them all. Keep the points that are extreme along 162 directions and take the hull of those
    // (at most 162 vertices; a subset, so the collision shape can only shrink: pieces may sink into
    // each other by the difference, under 1% of their size at rounded corners). With 42 directions
    // the 10 m bunny ended 3.1 mm (1% of it) in the ground; with 162, above it.
    // (A hull of no more points than that keeps them all: the subset would only cut its corners, and a
    // box's fragment standing on one ended 0.7% of the box in the ground.)
    const bool all = hull.size() <= directions().size();
    std::vector<char> keep(hull.size(), all ? 1 : 0);
    for (const Vec3& d : all ? std::span<const Vec3>() : std::span<const Vec3>(directions())) {
      std::size_t best = 0;
      double best_dot = -HUGE_VAL;
      for (std::size_t i = 0; i < hull.size(); ++i) {
        const double t = d.x() * local[3 * i] + d.y() * local[3 * i + 1] + d.z() * local[3 * i + 2];
        if (t > best_dot) best_dot = t, best = i;
      }
      keep[best] = 1;
    }
    std::vector<double> extreme;
    for (std::size_t i = 0; i < hull.size(); ++i)
      if (keep[i]) extreme.insert(extreme.end(), {local[3 * i], local[3 * i + 1], local[3 * i + 2]});
    // Shrunk by the margin (at most half the hull's inner radius: the clamp is a fraction of it), so
    // that the margin Bullet adds back gives the piece's own faces. Without the shrink every two
    // neighbours of the unbroken object overlap by two margins, and the contact solver, pushing them
    // apart, keeps them jittering.
    btConvexHullComputer computer;
    const double shrunk = shrinkHull(extreme, extent, computer);
    if (computer.vertices.size() < 4 || !(shrunk > 0)) return {ErrorCode::InvalidArgument, "a hull is flat"};
    auto shape = std::make_unique<ClimbingHull>(computer, shrunk, kContactPadOfExtent * (box.max - box.min).maxCoeff());
    compound->addChildShape(btTransform::getIdentity(), shape.get());
    m.shapes.push_back(std::move(shape));
    size = std::min(size, (box.max - box.min).maxCoeff());
  }
  btCollisionShape* shape = compound.get();
  m.shapes.push_back(std::move(compound));
  m.add(shape, b.mass, axes, es.eigenvalues(), b.centroid, b.velocity, b.angular_velocity, b.friction, b.restitution,
        size);
  return m.entries.size() - 1;
}

Result<std::size_t> RigidWorld::addSphere(double radius, double mass, const Vec3& center, const Vec3& velocity,
                                          double friction, double restitution) {
  if (!(radius > 0) || !(mass > 0) || !std::isfinite(radius) || !std::isfinite(mass) || !center.allFinite() ||
      !velocity.allFinite())
    return {ErrorCode::InvalidArgument, "a sphere needs a positive radius and mass and a finite state"};
  Impl& m = *impl_;
  m.shapes.push_back(std::make_unique<btSphereShape>(radius));
  const double moment = 0.4 * mass * radius * radius;
  m.add(m.shapes.back().get(), mass, Eigen::Matrix3d::Identity(), Vec3::Constant(moment), center, velocity,
        Vec3::Zero(), friction, restitution, 2 * radius);
  return m.entries.size() - 1;
}

RigidWorld::Separation RigidWorld::separate(double tolerance, int max_passes, std::span<const Pose> homes,
                                            int push_passes, std::span<const std::uint32_t> groups) {
  Impl& m = *impl_;
  Separation out;
  std::vector<btVector3> start(m.entries.size());
  for (std::size_t k = 0; k < m.entries.size(); ++k) start[k] = m.entries[k].body->getCenterOfMassPosition();
  auto shift = [](btRigidBody* b, const btVector3& d) {
    btTransform t = b->getCenterOfMassTransform();
    t.setOrigin(t.getOrigin() + d);
    b->setCenterOfMassTransform(t);
    b->getMotionState()->setWorldTransform(t);
  };
  // Pairs are fixed in the order of the first body's index, then the second's (deterministic, not by
  // address); the ground, not an entry, ranks last.
  std::map<const btCollisionObject*, std::size_t> index;
  for (std::size_t k = 0; k < m.entries.size(); ++k) index[m.entries[k].body.get()] = k;
  auto rank = [&](const btCollisionObject* o) {
    const auto it = index.find(o);
    return it == index.end() ? m.entries.size() : it->second;
  };
  struct Deepest {
    btRigidBody *a, *b;
    const btManifoldPoint* point;
  };
  // Positions only: the bounds are not swept along the bodies' velocities (Bullet's default, for the
  // step that follows), which right after the PD phase made every body's bounds overlap every other's.
  btDispatcherInfo& info = m.world.getDispatchInfo();
  const bool swept = info.m_useContinuous;
  info.m_useContinuous = false;
  for (; out.passes < max_passes; ++out.passes) {
    m.world.performDiscreteCollisionDetection();
    // The deepest contact of each pair of bodies (a compound pair has a manifold per pair of hulls).
    std::map<std::pair<std::size_t, std::size_t>, Deepest> deepest;
    btDispatcher* d = m.world.getDispatcher();
    for (int i = 0; i < d->getNumManifolds(); ++i) {
      btPersistentManifold* pm = d->getManifoldByIndexInternal(i);
      auto* a = const_cast<btRigidBody*>(btRigidBody::upcast(pm->getBody0()));
      auto* b = const_cast<btRigidBody*>(btRigidBody::upcast(pm->getBody1()));
      if (!a || !b || a->getInvMass() + b->getInvMass() == 0) continue;
      for (int c = 0; c < pm->getNumContacts(); ++c) {
        const btManifoldPoint& p = pm->getContactPoint(c);
        auto [it, fresh] = deepest.try_emplace({rank(a), rank(b)}, Deepest{a, b, &p});
        if (!fresh && p.getDistance() < it->second.point->getDistance()) it->second.point = &p;
      }
    }
    std::vector<std::tuple<std::size_t, std::size_t, btRigidBody*, btRigidBody*, btVector3, double>> fixes;
    double worst = 0;
    for (const auto& [ranks, deep] : deepest) {
      const double depth = -deep.point->getDistance();
      worst = std::max(worst, depth);
      if (depth > tolerance)
        fixes.emplace_back(ranks.first, ranks.second, deep.a, deep.b, deep.point->m_normalWorldOnB, depth);
    }
    out.deepest_left = worst;
    if (fixes.empty()) break;
    // Only the bodies that move need their pairs tested again (a pair is tested when one of its bodies
    // is active): the others are put to sleep until the end. Every body of a fix is woken below.
    for (Impl::Entry& e : m.entries) e.body->forceActivationState(ISLAND_SLEEPING);
    // The normal is on B, pointing toward A: A moves along it, B against it. Or, for a pair that stays
    // stuck and has homes, the pair's offset goes halfway back to its home offset.
    for (const auto& [ia, ib, a, b, n, depth] : fixes) {
      const double wa = a->getInvMass(), wb = b->getInvMass();
      btVector3 move = n * depth; // of A relative to B
      const bool together = groups.empty() || (ia < groups.size() && ib < groups.size() && groups[ia] == groups[ib]);
      if (out.passes >= push_passes && ia < homes.size() && ib < homes.size() && together) {
        const Pose& turn = wa <= wb ? homes[ia] : homes[ib];
        const Vec3 home = turn.rotation * (homes[ia].position - homes[ib].position);
        move = 0.5 * (bt(home) - (a->getCenterOfMassPosition() - b->getCenterOfMassPosition()));
      }
      if (wa > 0) shift(a, move * (wa / (wa + wb)));
      if (wb > 0) shift(b, -move * (wb / (wa + wb)));
      a->activate(true);
      b->activate(true);
    }
  }
  for (std::size_t k = 0; k < m.entries.size(); ++k)
    out.largest_move =
        std::max(out.largest_move, double((m.entries[k].body->getCenterOfMassPosition() - start[k]).length()));
  info.m_useContinuous = swept;
  for (Impl::Entry& e : m.entries) {
    e.body->forceActivationState(ACTIVE_TAG);
    e.body->setDeactivationTime(0);
    e.still_pose = e.body->getWorldTransform();
    e.still_since = m.time;
  }
  // Contacts found while separating are of the old positions: let the first step find its own.
  for (int i = m.world.getDispatcher()->getNumManifolds() - 1; i >= 0; --i)
    m.world.getDispatcher()->getManifoldByIndexInternal(i)->clearManifold();
  return out;
}

void RigidWorld::step() {
  Impl& m = *impl_;
  m.world.stepSimulation(m.options.step, 0);
  m.time += m.options.step;
  if (m.options.sleep_by_body) m.sleepByBody();
}

RigidWorld::SleepCounts RigidWorld::sleepCounts() const {
  SleepCounts out = impl_->sleep;
  for (const Impl::Entry& e : impl_->entries) out.fixed_now += e.fixed;
  return out;
}

std::vector<RigidWorld::Contact> RigidWorld::contacts() const {
  std::vector<Contact> out;
  btDispatcher* d = impl_->world.getDispatcher();
  for (int i = 0; i < d->getNumManifolds(); ++i) {
    const btPersistentManifold* pm = d->getManifoldByIndexInternal(i);
    const int a = Impl::entryOf(pm->getBody0()), b = Impl::entryOf(pm->getBody1());
    for (int c = 0; c < pm->getNumContacts(); ++c) {
      const btManifoldPoint& p = pm->getContactPoint(c);
      if (!(p.getAppliedImpulse() > 0)) continue;
      out.push_back({a, b, eig(p.getPositionWorldOnB()), eig(p.m_normalWorldOnB), double(p.getAppliedImpulse())});
    }
  }
  // Bullet's manifolds are in the order their pairs were found: sort by the entries (stable, so a
  // pair's points keep Bullet's order) for an order that depends on nothing else.
  std::stable_sort(out.begin(), out.end(), [](const Contact& x, const Contact& y) {
    return std::make_pair(std::min(x.a, x.b), std::max(x.a, x.b)) <
           std::make_pair(std::min(y.a, y.b), std::max(y.a, y.b));
  });
  return out;
}

double RigidWorld::time() const { return impl_->time; }
std::size_t RigidWorld::bodies() const { return impl_->entries.size(); }

Pose RigidWorld::pose(std::size_t k) const {
  const Impl::Entry& e = impl_->entries[k];
  const btTransform& t = e.body->getCenterOfMassTransform();
  Pose p;
  p.position = eig(t.getOrigin());
  p.rotation = Eigen::Quaterniond(eig(t.getBasis()) * e.principal.transpose()).normalized();
  return p;
}

Vec3 RigidWorld::velocity(std::size_t k) const { return eig(impl_->entries[k].body->getLinearVelocity()); }
Vec3 RigidWorld::angularVelocity(std::size_t k) const { return eig(impl_->entries[k].body->getAngularVelocity()); }

double RigidWorld::kineticEnergy() const {
  double e = 0;
  for (const Impl::Entry& en : impl_->entries) {
    const Vec3 v = eig(en.body->getLinearVelocity());
    const Eigen::Matrix3d basis = eig(en.body->getCenterOfMassTransform().getBasis());
    const Vec3 w = basis.transpose() * eig(en.body->getAngularVelocity()); // in body axes
    e += 0.5 * en.mass * v.squaredNorm() + 0.5 * w.dot(en.inertia.cwiseProduct(w));
  }
  return e;
}

Vec3 RigidWorld::momentum() const {
  Vec3 p = Vec3::Zero();
  for (const Impl::Entry& en : impl_->entries) p += en.mass * eig(en.body->getLinearVelocity());
  return p;
}

bool RigidWorld::asleep(std::size_t k) const {
  return impl_->entries[k].fixed || impl_->entries[k].body->getActivationState() == ISLAND_SLEEPING;
}

bool RigidWorld::atRest(std::size_t k) const { return impl_->atRest(impl_->entries[k]); }

} // namespace cleave::sim

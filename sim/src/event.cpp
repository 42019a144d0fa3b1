#include "bond_kernel.hpp"

#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/impact.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/sim/event.hpp>
#include <cleave/sim/rigid_world.hpp>
#include <cleave/volume/level_set.hpp>

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <Eigen/LU>
#include <Eigen/QR>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <chrono>
#include <cmath>
#include <numbers>
#include <map>
#include <optional>

namespace cleave::sim {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Mass properties of a set of fragments placed by one rigid motion (rotation R, fragment centroids
// already placed): total mass, centroid and inertia about it in world axes.
struct Lump {
  double mass = 0;
  Vec3 centroid = Vec3::Zero();
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
};

// `placed[k]` is where members[k]'s centroid is.
Lump lump(std::span<const EventFragment> fragments, std::span<const std::uint32_t> members,
          std::span<const Vec3> placed, const Eigen::Matrix3d& R) {
  Lump l;
  for (std::size_t k = 0; k < members.size(); ++k) {
    l.mass += fragments[members[k]].mass;
    l.centroid += fragments[members[k]].mass * placed[k];
  }
  l.centroid /= l.mass;
  for (std::size_t k = 0; k < members.size(); ++k) {
    const std::uint32_t f = members[k];
    const Vec3 d = placed[k] - l.centroid;
    l.inertia += R * fragments[f].inertia * R.transpose() +
                 fragments[f].mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose());
  }
  return l;
}

// The smallest t >= 0 with ½ a t² + b t + d = 0 (d > 0: the gap; b, a: its rate and acceleration), or
// −1 when the gap never closes.
double closingTime(double d, double b, double a) {
  if (d <= 0) return 0;
  if (std::abs(a) < 1e-300) return b < 0 ? -d / b : -1;
  const double disc = b * b - 2 * a * d;
  if (disc < 0) return -1;
  const double s = std::sqrt(disc);
  // Roots of ½ a t² + b t + d: (−b ± s) / a; the stable form avoids cancellation.
  const double q = -(b + std::copysign(s, b));
  double r1 = q / a, r2 = q != 0 ? 2 * d / q : -1;
  if (r1 > r2) std::swap(r1, r2);
  if (r1 >= 0) return r1;
  if (r2 >= 0) return r2;
  return -1;
}

// A collider's distance field holds at most about this many voxels: beyond it the voxel is coarsened
// (a large floor under a small object).
constexpr double kColliderFieldVoxels = 4e6;
// The flight's field reaches this many voxels from the collider, and a contact is found when the
// nearest vertex comes within kContactGapVoxels of it.
constexpr double kFlightReachVoxels = 4;
constexpr double kContactGapVoxels = 1;
// Conservative advancement gives up (and takes the contact as found) after this many steps.
constexpr int kMaxAdvanceSteps = 200000;
// In the PD phase (one point per fragment), the field's voxel is at least the largest fragment's
// reach over this.
constexpr double kFieldVoxelsPerReach = 8;
// A ball handed over by the rigid phase inside the piece it struck is set back along its path in at
// most this many passes, to this fraction of its radius clear of every point.
constexpr int kBallSetBackPasses = 8;
constexpr double kBallSetBackSlack = 1e-6;
// A thrown mesh's set-back is bisected this many times (to 2^-30 of the first bracket).
constexpr int kMeshSetBackHalvings = 30;

// The distance field of the triangles of `mesh` whose boxes come within `reach` (m) of `region`, at
// `voxel` (m), coarsened until the band holds at most kColliderFieldVoxels voxels; nullopt when no
// triangle comes that near.
Result<std::optional<volume::DistanceField>> colliderField(const mesh::TriangleMesh& mesh, const mesh::Aabb& region,
                                                           double voxel, double reach) {
  mesh::TriangleMesh near;
  std::vector<std::uint32_t> index(mesh.vertices.size(), UINT32_MAX);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const mesh::Triangle& tri = mesh.triangles[t];
    bool far = false;
    for (int k = 0; k < 3 && !far; ++k) {
      double lo = HUGE_VAL, hi = -HUGE_VAL;
      for (int c = 0; c < 3; ++c) {
        if (tri[c] >= mesh.vertices.size())
          return {ErrorCode::InvalidArgument, "a collider's triangle is out of range"};
        lo = std::min(lo, mesh.vertices[tri[c]][k]), hi = std::max(hi, mesh.vertices[tri[c]][k]);
      }
      far = lo > region.max[k] + reach || hi < region.min[k] - reach;
    }
    if (far) continue;
    mesh::Triangle out;
    for (int c = 0; c < 3; ++c) {
      std::uint32_t& i = index[tri[c]];
      if (i == UINT32_MAX) i = std::uint32_t(near.vertices.size()), near.vertices.push_back(mesh.vertices[tri[c]]);
      out[c] = i;
    }
    near.triangles.push_back(out);
    near.source.push_back(std::uint32_t(t));
  }
  if (near.triangles.empty()) return std::optional<volume::DistanceField>();
  // The band holds about 2 · area · reach / voxel³ voxels, of the triangles' area within the region
  // (each at most the region's cross-section: a floor far wider than the object).
  const double area = volume::DistanceField::bandArea(near, reach, region);
  voxel = std::max(voxel, std::cbrt(2 * area * reach / kColliderFieldVoxels));
  reach = std::max(reach, 2 * voxel);
  auto field = volume::DistanceField::fromMesh(near, voxel, reach, 4 * kColliderFieldVoxels, region);
  if (!field) return field.status();
  return std::optional<volume::DistanceField>(std::move(field).value());
}

// The box that `box` sweeps when moved by v t + ½ g t² for t in [0, T].
mesh::Aabb sweptBox(const mesh::Aabb& box, const Vec3& v, const Vec3& g, double T) {
  mesh::Aabb out = box;
  for (int k = 0; k < 3; ++k) {
    auto at = [&](double t) { return v[k] * t + 0.5 * g[k] * t * t; };
    double lo = std::min(0.0, at(T)), hi = std::max(0.0, at(T));
    if (g[k] != 0) {
      const double turn = -v[k] / g[k];
      if (turn > 0 && turn < T) lo = std::min(lo, at(turn)), hi = std::max(hi, at(turn));
    }
    out.min[k] += lo, out.max[k] += hi;
  }
  return out;
}

// The gap between two boxes (0 when they overlap), m.
double boxGap(const mesh::Aabb& a, const mesh::Aabb& b) {
  Vec3 d = Vec3::Zero();
  for (int k = 0; k < 3; ++k) d[k] = std::max({0.0, a.min[k] - b.max[k], b.min[k] - a.max[k]});
  return d.norm();
}

// The widest gap between two boxes along one axis (0 when they overlap), m.
double axisGap(const mesh::Aabb& a, const mesh::Aabb& b) {
  double gap = 0;
  for (int k = 0; k < 3; ++k) gap = std::max({gap, a.min[k] - b.max[k], b.min[k] - a.max[k]});
  return gap;
}

// The nearest vertex of `object` moved by `shift` to the field: its distance and index (the lowest
// index among equals, so that the answer does not depend on the threads).
std::pair<double, std::size_t> nearestVertex(const mesh::TriangleMesh& object, const volume::DistanceField& field,
                                             const Vec3& shift) {
  using Best = std::pair<double, std::size_t>;
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, object.vertices.size(), 1024), Best{HUGE_VAL, SIZE_MAX},
      [&](const tbb::blocked_range<std::size_t>& r, Best best) {
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          const double d = field.distance(object.vertices[i] + shift);
          if (d < best.first) best = {d, i};
        }
        return best;
      },
      [](const Best& a, const Best& b) {
        return b.first < a.first || (b.first == a.first && b.second < a.second) ? b : a;
      });
}

// One collider's first contact with the object moving by v t + ½ g t² from time 0 to `until`, by
// conservative advancement: at each step no vertex can travel farther than the nearest one's distance
// less the gap, so none passes the collider. Negative time: none. `touching` says the object is
// within the gap of it at time 0 (the time is then 0).
struct ColliderHit {
  double time = -1;
  std::size_t vertex = 0;
  Vec3 normal = Vec3::Zero(); // out of the object, toward the collider
  bool touching = false;
};
Result<ColliderHit> colliderContact(const mesh::TriangleMesh& object, const mesh::TriangleMesh& collider, const Vec3& v,
                                    const Vec3& g, double until) {
  ColliderHit hit;
  const mesh::Aabb box = mesh::vertexBounds(object);
  const double voxel = box.diagonal() / kColliderVoxelsPerDiagonal;
  auto made = colliderField(collider, sweptBox(box, v, g, until), voxel, kFlightReachVoxels * voxel);
  if (!made) return made.status();
  if (!made->has_value()) return hit;
  const volume::DistanceField& field = **made;
  const double gap = kContactGapVoxels * field.voxelSize();
  double t = 0;
  for (int step = 0; step < kMaxAdvanceSteps; ++step) {
    const Vec3 shift = v * t + 0.5 * g * t * t;
    mesh::Aabb moved = box;
    moved.min += shift, moved.max += shift;
    double d = boxGap(moved, field.bounds());
    std::size_t nearest = 0;
    if (d > 0) {
      d += field.reach();
    } else {
      std::tie(d, nearest) = nearestVertex(object, field, shift);
      if (d <= gap || step + 1 == kMaxAdvanceSteps) {
        hit.time = t;
        hit.vertex = nearest;
        Vec3 grad;
        field.distance(object.vertices[nearest] + shift, grad);
        hit.normal = -grad;
        hit.touching = step == 0;
        return hit;
      }
    }
    // No vertex moves farther than d − gap/2 in the next Δ: |v + g t| Δ + ½ |g| Δ² = d − gap/2.
    const double speed = (v + g * t).norm();
    const double dt = closingTime(d - 0.5 * gap, -speed, -g.norm());
    if (!(dt > 0)) return hit; // not moving: never closer
    t += dt;
    if (t > until) return hit;
  }
  return hit;
}

// A mesh impactor's first contact with the object, which moves relative to it by w t + ½ a t² (m/s,
// m/s²) up to `until`: both ways, the object's vertices in the impactor's field and the impactor's in
// the object's (a corner that strikes a face between the face's vertices), the earlier. As
// sweepUnderGravity: nullopt when nothing moves, Degenerate when it misses; the point is on the object
// at time 0 and the normal out of it toward the impactor.
std::optional<Result<mesh::Impact>> meshImpactorContact(const mesh::TriangleMesh& object,
                                                        const mesh::TriangleMesh& impactor, const Vec3& w,
                                                        const Vec3& a, double until) {
  auto forward = colliderContact(object, impactor, w, a, until);
  if (!forward) return Result<mesh::Impact>(forward.status());
  auto backward = colliderContact(impactor, object, -w, -a, until);
  if (!backward) return Result<mesh::Impact>(backward.status());
  mesh::Impact out;
  if (forward->touching || backward->touching) {
    out.overlapping = true;
    return Result<mesh::Impact>(out);
  }
  if (!(w.squaredNorm() > 0) && !(a.squaredNorm() > 0)) return std::nullopt; // apart, and they stay so
  const bool fore = forward->time >= 0 && (backward->time < 0 || forward->time <= backward->time);
  const ColliderHit& hit = fore ? *forward : *backward;
  if (hit.time < 0) return Result<mesh::Impact>(Status{ErrorCode::Degenerate, "the impactor misses the object"});
  const double t = hit.time;
  out.time = t;
  if (fore) {
    out.point = object.vertices[hit.vertex];
    out.normal = hit.normal;
  } else { // the impactor's vertex, where it meets the object (which stands still in this frame)
    out.point = impactor.vertices[hit.vertex] - w * t - 0.5 * a * t * t;
    out.normal = -hit.normal;
  }
  out.normal_speed = std::max(0.0, out.normal.dot(w + a * t));
  out.travel = (w * t + 0.5 * a * t * t).norm();
  return Result<mesh::Impact>(out);
}

// Whether the object stands on the ground at time 0 (touching it and not moving into or away from
// it): the ground then carries its weight, and only an impactor can start the event.
bool standing(const mesh::TriangleMesh& object, const EventOptions& o) {
  if (!o.ground || object.vertices.empty()) return false;
  const Vec3 u = o.up.normalized();
  mesh::Aabb box;
  double low = HUGE_VAL;
  for (const Vec3& p : object.vertices) low = std::min(low, u.dot(p)), box.extend(p);
  return std::abs(low - o.ground->height) <= 1e-6 * box.diagonal() && std::abs(u.dot(o.velocity)) <= 1e-12;
}

// The object's acceleration in flight: gravity, less what the ground carries when it stands on it.
Vec3 objectGravity(const mesh::TriangleMesh& object, const EventOptions& o) {
  const Vec3 u = o.up.normalized();
  return standing(object, o) ? Vec3(o.gravity - u * u.dot(o.gravity)) : o.gravity;
}

// The options every phase needs: a positive, finite duration and frame rate, and a finite up (not
// zero), gravity and velocity.
Status checkTimingAndMotion(const EventOptions& o) {
  if (!(o.duration > 0) || !(o.frame_rate > 0) || !std::isfinite(o.duration) || !std::isfinite(o.frame_rate))
    return {ErrorCode::InvalidArgument, "duration and frame rate must be positive"};
  if (!(o.up.norm() > 0) || !o.gravity.allFinite() || !o.velocity.allFinite())
    return {ErrorCode::InvalidArgument, "up, gravity and velocity must be finite (up non-zero)"};
  return Status::ok();
}

// The event's frames: frame k at k / frame_rate, up to the duration.
std::size_t frameCount(const EventOptions& o) { return std::size_t(std::floor(o.duration * o.frame_rate + 1e-9)) + 1; }

// A phase's progress, as a fraction (clamped to [0, 1]); false: the caller asks to stop.
bool reportPhase(const Progress& progress, const char* phase, double f) {
  return reportProgress(progress, phase, std::clamp(f, 0.0, 1.0));
}
Status cancelledIn(const char* phase) {
  return Status(ErrorCode::Cancelled, std::string("event cancelled in the ") + phase + " phase");
}

} // namespace

EventFragments toEventFragments(volume::ShatterResult shattered) {
  EventFragments out;
  const std::size_t n = shattered.fragments.size();
  out.meshes.reserve(n);
  out.fragments.reserve(n);
  for (volume::ShatterFragment& f : shattered.fragments) {
    out.meshes.push_back(std::move(f.fragment.mesh));
    out.fragments.push_back({&out.meshes.back(), f.volume, f.mass.mass, f.mass.centroid, f.mass.inertia});
  }
  return out;
}

namespace {

// A ball (`b`: at b.position, m, at time 0) moving at w (m/s) and falling at g_rel (m/s²) relative to the object, swept
// against it up to `until` (s): its path is cut into chords short enough that the parabola strays from
// each by at most a quarter of the ball's radius. A chord that passes within the object's bounding
// sphere (centre, reach) is swept with the ball grown by that sag, and a hit on it is then found
// again along the true path: from the chord's start, along the chord to where the ball is at the
// time of the hit, until that time settles. nullopt: the path never comes near; Degenerate: it misses.
std::optional<Result<mesh::Impact>> sweepUnderGravity(const mesh::SphereImpactTarget& object, const Vec3& centre,
                                                      double reach, const EventImpactor& b, const Vec3& w,
                                                      const Vec3& g_rel, double until) {
  const double r = b.radius, g = g_rel.norm();
  auto at = [&](double t) { return Vec3(b.position + w * t + 0.5 * g_rel * t * t); };
  const double longest = std::sqrt(2 * r / g); // the sag g Δt² / 8 of a chord this long is r / 4
  const auto chords = std::size_t(std::clamp(std::ceil(until / longest), 1.0, 1e6));
  const double dt = until / double(chords), sag = g * dt * dt / 8;
  bool near = false;
  for (std::size_t c = 0; c < chords; ++c) {
    const double ta = dt * double(c);
    const Vec3 a = at(ta), chord = (at(ta + dt) - a) / dt;
    // The chord's nearest approach to the bounding sphere's centre.
    const double len2 = chord.squaredNorm() * dt * dt;
    const double s = len2 > 0 ? std::clamp((centre - a).dot(chord * dt) / len2, 0.0, 1.0) : 0.0;
    if ((a + s * dt * chord - centre).norm() > reach + r + sag) continue;
    near = true;
    if (!(chord.norm() > 0)) continue;
    // Only the first chord can start inside the object: a later one starts where the one before it
    // hit nothing.
    auto coarse = object.predict(a, r + sag, chord, c == 0);
    if (!coarse) {
      if (coarse.status().code() == ErrorCode::Degenerate) continue;
      return coarse;
    }
    if (c == 0 && coarse->overlapping) {
      auto exact = object.predict(a, r, chord);
      if (exact ? exact->overlapping : exact.status().code() != ErrorCode::Degenerate) return exact;
    }
    if (coarse->time > dt) continue;
    // Along the true path from the chord's start: the chord to where the ball is at the hit's time.
    const Vec3 va = w + g_rel * ta;
    double tau = std::max(coarse->time, 1e-9 * dt);
    std::optional<mesh::Impact> found;
    for (int pass = 0; pass < 16; ++pass) {
      const Vec3 toward = va + 0.5 * g_rel * tau;
      if (!(toward.norm() > 0)) break;
      auto again = object.predict(a, r, toward, false);
      if (!again || again->overlapping) break;
      const bool settled = std::abs(again->time - tau) <= 1e-9 * std::max(tau, 1e-300);
      tau = again->time;
      found = *again;
      if (settled) break;
    }
    if (!found || tau > 2 * dt) continue; // the grown ball grazed it; the ball itself passes
    found->time = ta + tau;
    found->normal_speed = -found->normal.dot(va + g_rel * tau); // the ball's speed at the hit
    return Result<mesh::Impact>(*found);
  }
  if (!near) return std::nullopt;
  return Result<mesh::Impact>(Status{ErrorCode::Degenerate, "the ball's path misses the object"});
}

} // namespace

Result<FirstContact> firstContact(const mesh::TriangleMesh& object, const EventOptions& o) {
  FirstContact best;
  if (object.vertices.empty()) return {ErrorCode::InvalidArgument, "the object has no vertices"};
  const Vec3 u = o.up.normalized();
  // The static colliders first: one the object rests on holds it still.
  std::vector<ColliderHit> collider_hits(o.colliders.size());
  const Vec3 falling = objectGravity(object, o);
  for (std::size_t k = 0; k < o.colliders.size(); ++k) {
    const std::string name = "static collider " + std::to_string(k);
    if (!o.colliders[k].mesh) return {ErrorCode::InvalidArgument, name + " has no mesh"};
    auto hit = colliderContact(object, *o.colliders[k].mesh, o.velocity, falling, o.duration);
    if (!hit) return Status(hit.status().code(), name + ": " + hit.status().message());
    collider_hits[k] = hit.value();
    if (hit->touching) {
      if (!o.velocity.isZero())
        return {ErrorCode::InvalidArgument, "the object starts touching " + name + " while it moves"};
      if (best.resting_on < 0) best.resting_on = int(k);
    }
  }
  const Vec3 g = best.resting_on >= 0 ? Vec3::Zero() : falling;
  if (o.ground && !standing(object, o) && best.resting_on < 0) {
    std::size_t low = 0;
    for (std::size_t i = 1; i < object.vertices.size(); ++i)
      if (u.dot(object.vertices[i]) < u.dot(object.vertices[low])) low = i;
    const double gap = u.dot(object.vertices[low]) - o.ground->height;
    const double t = closingTime(gap, u.dot(o.velocity), u.dot(g));
    if (t >= 0) {
      best.time = t;
      best.point_on_object = object.vertices[low];
      best.point = object.vertices[low] + o.velocity * t + 0.5 * g * t * t;
      best.normal = -u;
      best.speed = -(u.dot(o.velocity) + u.dot(g) * t);
    }
  }
  // Each impactor's hit on its own (in parallel: each scans every triangle of the object), then the
  // earliest, in the impactors' order, so that the answer does not depend on the threads.
  std::vector<std::optional<Result<mesh::Impact>>> hits(o.impactors.size());
  const Vec3 centre = mesh::vertexBounds(object).center();
  double reach = 0; // the object's bounding sphere (about its box's centre), m
  for (const Vec3& p : object.vertices) reach = std::max(reach, (p - centre).norm());
  const mesh::SphereImpactTarget target(object);
  tbb::parallel_for(std::size_t(0), o.impactors.size(), [&](std::size_t k) {
    const EventImpactor& b = o.impactors[k];
    // Relative motion is a straight line when both feel gravity. For an object standing on the ground
    // the ball also drops relative to it, by ½ g_rel t²: see sweepUnderGravity.
    const Vec3 w = b.velocity - o.velocity, g_rel = o.gravity - g;
    if (b.mesh) // the object relative to the impactor: −w, −g_rel
      hits[k] = meshImpactorContact(object, *b.mesh, -w, -g_rel, o.duration);
    else if (g_rel.squaredNorm() > 0)
      hits[k] = sweepUnderGravity(target, centre, reach, b, w, g_rel, o.duration);
    else if (w.norm() > 0)
      hits[k] = target.predict(b.position, b.radius, w);
  });
  for (std::size_t k = 0; k < o.impactors.size(); ++k) {
    if (!hits[k]) continue; // it does not move relative to the object
    Result<mesh::Impact>& hit = *hits[k];
    if (!hit) {
      if (hit.status().code() == ErrorCode::Degenerate) continue; // its path misses the object
      return hit.status();
    }
    if (hit->overlapping)
      return {ErrorCode::InvalidArgument, "impactor " + std::to_string(k) + " already touches the object"};
    if (best.time >= 0 && hit->time >= best.time) continue;
    best.time = hit->time;
    best.point_on_object = hit->point;
    best.point = hit->point + o.velocity * hit->time + 0.5 * g * hit->time * hit->time;
    best.normal = hit->normal;
    best.speed = hit->normal_speed;
    best.impactor = int(k);
  }
  if (best.resting_on < 0)
    for (std::size_t k = 0; k < o.colliders.size(); ++k) {
      const ColliderHit& hit = collider_hits[k];
      if (hit.time < 0 || (best.time >= 0 && hit.time >= best.time)) continue;
      best.time = hit.time;
      best.point_on_object = object.vertices[hit.vertex];
      best.point = best.point_on_object + o.velocity * hit.time + 0.5 * g * hit.time * hit.time;
      best.normal = hit.normal;
      best.speed = std::max(0.0, hit.normal.dot(o.velocity + g * hit.time));
      best.impactor = -1;
      best.collider = int(k);
    }
  return best;
}

Result<FlightEnd> simulateFlight(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                 const EventOptions& o, EventResult& r, const Progress& progress) {
  if (Status bad = checkTimingAndMotion(o); !bad) return bad;
  for (const EventFragment& f : fragments)
    if (!f.centroid.allFinite()) return {ErrorCode::InvalidArgument, "a fragment's centroid is not finite"};
  const std::size_t n = fragments.size();
  const Vec3 g = o.gravity;
  const std::size_t frame_count = frameCount(o);
  auto frameTime = [&](std::size_t k) { return double(k) / o.frame_rate; };
  auto flight = [&](const Vec3& p, const Vec3& v, double t) -> Vec3 { return p + v * t + 0.5 * g * t * t; };
  auto contact = firstContact(object, o);
  if (!contact) return contact.status();
  const Vec3 g_obj = contact->resting_on >= 0 ? Vec3::Zero() : objectGravity(object, o);
  auto carried = [&](const Vec3& p, double t) -> Vec3 { return p + o.velocity * t + 0.5 * g_obj * t * t; };

  FlightEnd out;
  out.contact = contact.value();
  r.contact_time = contact->time < o.duration ? contact->time : -1;
  r.contact_point = contact->point;
  r.contact_speed = contact->speed;
  const double t_flight_end = r.contact_time >= 0 ? r.contact_time : o.duration;
  auto t0 = Clock::now();
  std::size_t next_frame = r.frames.size();
  auto flightFrame = [&](double t) {
    std::vector<Pose> poses(n);
    for (std::size_t f = 0; f < n; ++f) poses[f].position = carried(fragments[f].centroid, t);
    std::vector<Vec3> balls;
    for (const EventImpactor& b : o.impactors) balls.push_back(flight(b.position, b.velocity, t));
    r.frames.push_back(std::move(poses));
    r.impactor_paths.push_back(std::move(balls));
    r.impactor_turns.emplace_back(o.impactors.size(), Eigen::Quaterniond::Identity());
  };
  while (next_frame < frame_count && (frameTime(next_frame) < t_flight_end || r.contact_time < 0))
    flightFrame(frameTime(next_frame++));
  {
    PhaseRecord ph{"flight", true, 0, t_flight_end, since(t0), 0, 0, "exact (closed form)", ""};
    ph.summary = r.contact_time >= 0
                     ? "rigid flight in closed form until the first contact at " + std::to_string(r.contact_time) +
                           " s (" +
                           (contact->collider >= 0  ? "static collider " + std::to_string(contact->collider)
                            : contact->impactor < 0 ? std::string("the ground")
                                                    : "impactor " + std::to_string(contact->impactor)) +
                           ", " + std::to_string(r.contact_speed) + " m/s)"
                     : "nothing is hit before the end: rigid flight throughout";
    r.phases.push_back(ph);
  }
  if (!reportPhase(progress, "flight", 1)) return cancelledIn("flight");
  out.end = t_flight_end;
  out.velocity = o.velocity + g_obj * t_flight_end;
  out.shift = carried(Vec3::Zero(), t_flight_end);
  out.centroids.resize(n);
  for (std::size_t f = 0; f < n; ++f) out.centroids[f] = carried(fragments[f].centroid, t_flight_end);
  return out;
}

namespace {

// Drops the bonds between fragments of different pieces (`piece`, per fragment): a return to
// peridynamics joins only what was still joined. The network then promises no completeness (pairs
// within the horizon may have no bond), so the solver lists unbonded pairs for contact.
void keepBondsWithinPieces(BondNetwork& b, const MaterialPoints& points, std::span<const std::uint32_t> piece) {
  BondNetwork kept;
  kept.horizon = b.horizon;
  kept.spacing = b.spacing;
  kept.offset.push_back(0);
  kept.initial_bond_volume.assign(points.size(), 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::uint32_t e = b.offset[i]; e < b.offset[i + 1]; ++e) {
      const std::uint32_t j = b.neighbour[e];
      if (piece[points.fragment[i]] != piece[points.fragment[j]]) continue;
      kept.neighbour.push_back(j);
      kept.length.push_back(b.length[e]);
      kept.strength.push_back(b.strength[e]);
      kept.stiffness.push_back(b.stiffness[e]);
      kept.initial_bond_volume[i] += points.volume[j];
      kept.initial_bond_volume[j] += points.volume[i];
    }
    kept.offset.push_back(std::uint32_t(kept.neighbour.size()));
  }
  b = std::move(kept);
}

// The time a P-wave takes to cross the object's box diagonal, s: the speed of the bond-based solid's
// (ν = 1/4: M = 9K(1 − ν)/(3(1 + ν))·... = 1.8 K).
double waveCrossing(const mesh::TriangleMesh& object, const Material& material) {
  return mesh::vertexBounds(object).diagonal() / std::sqrt(1.8 * material.bulk_modulus / material.density);
}

// The switch from the PD points (spacing h, m) to rigid bodies: the fragments whose bonds still join them make one
// cluster each, placed by the rigid fit of its points and moving with their momentum and angular
// momentum (spins included); a cluster the ground's penalty pressed in is lifted onto it. The
// balls go on as they are. The energy the bodies cannot hold (vibration, the stored energy, the
// points' rotation a body's inertia does not take) is named in the switch's record.
} // namespace

Result<SwitchedBody> switchToBody(std::span<const Vec3> x, std::span<const Vec3> v, std::span<const double> m,
                                  double point_spread, const PointSpins& spins, double mass, const Vec3& centroid,
                                  const Eigen::Matrix3d& inertia) {
  auto points = rigidBodyFromPoints(x, v, m, point_spread);
  if (!points) return points.status();
  if (!(mass > 0) || !std::isfinite(mass) || !centroid.allFinite() || !inertia.allFinite())
    return {ErrorCode::InvalidArgument, "the body's mass, centroid or inertia is not positive and finite"};
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(inertia);
  if (!lu.isInvertible()) return {ErrorCode::InvalidArgument, "the body's inertia cannot be inverted"};
  SwitchedBody out;
  // The body keeps the points' momentum and angular momentum (about its own centroid).
  out.velocity = points->momentum / mass;
  const Vec3 L = points->angular_momentum + spins.momentum + (points->centroid - centroid).cross(points->momentum);
  out.angular_velocity = inertia.inverse() * L;
  out.body_kinetic =
      0.5 * mass * out.velocity.squaredNorm() + 0.5 * out.angular_velocity.dot(inertia * out.angular_velocity);
  // The points' kinetic energy splits exactly into their own rigid motion and the rest (vibration).
  out.points_kinetic = spins.energy;
  for (std::size_t i = 0; i < x.size(); ++i) out.points_kinetic += 0.5 * m[i] * v[i].squaredNorm();
  // (Least squares: a single point or a line of points has a singular inertia, and no spin about it.)
  const Eigen::Matrix3d points_inertia = points->inertia + spins.inertia;
  const Vec3 w_points =
      points_inertia.completeOrthogonalDecomposition().solve(Vec3(points->angular_momentum + spins.momentum));
  out.points_rigid =
      0.5 * points->momentum.squaredNorm() / points->mass + 0.5 * w_points.dot(points_inertia * w_points);
  return out;
}

namespace {

// Each point's material in a PD phase (MixedMaterials), from its fragment's body.
struct MixedMaterials {
  std::vector<const Material*> of_point;
  const Material* reference = nullptr; ///< the stiffest: the phase's c
  bool several = false;                ///< not all the same
  bool own = false;                    ///< some point's is not EventOptions::material
};

// The materials a PD phase's points take (EventBody::material), the options' where a body has none.
// InvalidArgument where two differ in what one phase holds for all (horizon factor, spread, α) or in
// bulk modulus by more than kWorldStiffnessRange.
Result<MixedMaterials> pointMaterials(const MaterialPoints& points, const EventOptions& o) {
  MixedMaterials mm;
  std::vector<const Material*> of_fragment;
  std::vector<std::string> name_of;
  for (std::size_t b = 0; b < o.bodies.size(); ++b)
    for (std::uint32_t f : o.bodies[b].members) {
      if (f >= of_fragment.size()) of_fragment.resize(f + 1, &o.material), name_of.resize(f + 1);
      if (o.bodies[b].material) of_fragment[f] = &*o.bodies[b].material;
      name_of[f] = o.bodies[b].name.empty() ? "body " + std::to_string(b) : o.bodies[b].name;
    }
  mm.of_point.assign(points.size(), &o.material);
  std::size_t stiffest = 0, softest = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const std::uint32_t f = points.fragment[i];
    if (f < of_fragment.size()) mm.of_point[i] = of_fragment[f];
    const Material& m = *mm.of_point[i];
    if (Status st = validate(m); !st)
      return Status(st.code(), (f < name_of.size() ? name_of[f] : "a body") + "'s material: " + st.message());
    if (m.bulk_modulus > mm.of_point[stiffest]->bulk_modulus) stiffest = i;
    if (m.bulk_modulus < mm.of_point[softest]->bulk_modulus) softest = i;
  }
  mm.reference = points.size() ? mm.of_point[stiffest] : &o.material;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Material& m = *mm.of_point[i];
    const Material& r = *mm.reference;
    mm.own = mm.own || &m != &o.material;
    mm.several = mm.several || m.bulk_modulus != r.bulk_modulus || m.fracture_energy != r.fracture_energy ||
                 m.density != r.density || m.fragment_friction != r.fragment_friction;
    if (m.horizon_factor != r.horizon_factor || m.stretch_spread != r.stretch_spread ||
        m.compression_alpha != r.compression_alpha) {
      const std::uint32_t f = points.fragment[i];
      return {ErrorCode::InvalidArgument,
              (f < name_of.size() ? name_of[f] : "a body") +
                  "'s material differs from another's in its horizon factor, stretch spread or compression alpha, "
                  "which one peridynamic phase holds for all its bodies"};
    }
  }
  if (points.size() &&
      mm.of_point[softest]->bulk_modulus * kWorldStiffnessRange < mm.of_point[stiffest]->bulk_modulus) {
    auto nameAt = [&](std::size_t i) {
      const std::uint32_t f = points.fragment[i];
      return f < name_of.size() ? name_of[f] : std::string("a body");
    };
    char text[300];
    std::snprintf(text, sizeof text,
                  "%s's bulk modulus (%.3g Pa) is more than %.0f times softer than %s's (%.3g Pa): one peridynamic "
                  "phase steps both at the stiffer's step; give them materials within that range",
                  nameAt(softest).c_str(), mm.of_point[softest]->bulk_modulus, kWorldStiffnessRange,
                  nameAt(stiffest).c_str(), mm.of_point[stiffest]->bulk_modulus);
    return {ErrorCode::InvalidArgument, text};
  }
  return mm;
}

// The material whose waves cross slowest (the smallest K / ρ) among the options' and the bodies'
// own: a PD phase's quiet time counts in its crossings.
const Material& slowestMaterial(const EventOptions& o) {
  const Material* slow = nullptr;
  auto consider = [&](const Material& m) {
    if (!slow || m.bulk_modulus / m.density < slow->bulk_modulus / slow->density) slow = &m;
  };
  for (const EventBody& b : o.bodies)
    if (b.material) consider(*b.material);
  if (o.bodies.empty() || std::any_of(o.bodies.begin(), o.bodies.end(), [](const EventBody& b) { return !b.material; }))
    consider(o.material);
  return *slow;
}

Status switchToRigid(const PdSolver& solver, std::span<const EventFragment> fragments,
                     const std::vector<std::vector<std::uint32_t>>& members, const std::vector<double>& weight,
                     const std::vector<double>& density, const std::vector<Vec3>& shifted,
                     std::span<const Eigen::Matrix3d> turns, std::span<const double> obstacle_mass, double h,
                     double t_rigid, const EventOptions& o, PdPhaseEnd& ended, EventResult& r) {
  const std::size_t n = fragments.size();
  const Vec3 u = o.up.normalized();
  const std::vector<Vec3> reference(solver.referencePositions().begin(), solver.referencePositions().end());
  std::vector<EventCluster>& clusters = ended.clusters;
  std::vector<DynamicSphere>& balls_after = ended.balls;
  const std::vector<std::uint32_t> groups = solver.fragmentGroups();
  std::map<std::uint32_t, std::size_t> index;
  for (std::uint32_t f = 0; f < n; ++f) {
    auto [it, fresh] = index.try_emplace(groups[f], clusters.size());
    if (fresh) clusters.emplace_back();
    clusters[it->second].members.push_back(f);
  }
  PhaseSwitch out{"peridynamics to rigid", t_rigid};
  const EnergyAccount e = solver.energy();
  out.momentum_before = solver.momentum();
  out.energy_before = e.kinetic + e.elastic + e.contact + e.ground + e.impactor;
  out.stored = e.elastic + e.contact + e.ground + e.impactor;
  const auto x = solver.positions();
  const auto v = solver.velocities();
  const auto spins = solver.spins();
  const auto spin_inertia = solver.spinInertia();
  for (EventCluster& c : clusters) {
    std::vector<Vec3> ref, cur, vel;
    std::vector<double> w, m;
    // The points' own spins (pair friction): their angular momentum, energy and inertia.
    Vec3 spin_L = Vec3::Zero();
    double spin_energy = 0;
    Eigen::Matrix3d spin_I = Eigen::Matrix3d::Zero();
    for (std::uint32_t f : c.members)
      for (std::uint32_t i : members[f]) {
        ref.push_back(reference[i]);
        cur.push_back(x[i]);
        vel.push_back(v[i]);
        w.push_back(weight[i]);
        m.push_back(weight[i] * (density.empty() ? o.material.density : density[i]));
        if (!spins.empty()) {
          spin_L += spin_inertia[i] * spins[i];
          spin_energy += 0.5 * spins[i].dot(spin_inertia[i] * spins[i]);
          spin_I += spin_inertia[i];
        }
      }
    auto fit = fitRigidTransform(ref, cur, w);
    if (!fit) return fit.status();
    // (Its fragments turned together before, when this is a return to peridynamics: they were one piece.)
    c.rotation = fit->rotation.toRotationMatrix() *
                 (turns.empty() ? Eigen::Matrix3d(Eigen::Matrix3d::Identity()) : turns[c.members.front()]);
    for (std::uint32_t f : c.members) c.placed.push_back(fit->apply(shifted[f]));
    const Lump l = lump(fragments, c.members, c.placed, c.rotation);
    auto body = switchToBody(cur, vel, m, o.mode == PdMode::Volumetric ? h * h / 12 : 0.0,
                             PointSpins{spin_L, spin_energy, spin_I}, l.mass, l.centroid, l.inertia);
    if (!body) return body.status();
    c.velocity = body->velocity;
    c.angular_velocity = body->angular_velocity;
    out.momentum_after += l.mass * c.velocity;
    out.energy_after += body->body_kinetic;
    out.vibration += body->points_kinetic - body->points_rigid;
    out.rotation_dropped += body->points_rigid - body->body_kinetic;
    // A piece pressed into the ground by the PD penalty starts the rigid phase on it, not in it.
    if (o.ground) {
      double low = HUGE_VAL;
      for (std::size_t j = 0; j < c.members.size(); ++j)
        for (const Vec3& p : fragments[c.members[j]].mesh->vertices)
          low = std::min(low, u.dot(c.rotation * (p - fragments[c.members[j]].centroid) + c.placed[j]));
      const double depth = o.ground->height - low;
      if (depth > 0) {
        for (Vec3& p : c.placed) p += depth * u;
        r.ground_lift = std::max(r.ground_lift, depth);
      }
    }
  }
  double fastest = 0;
  for (const EventCluster& c : clusters) fastest = std::max(fastest, c.velocity.norm());
  r.fastest_speed = std::max(r.fastest_speed, fastest);
  r.phases.back().summary += "; the fastest piece leaves at " + std::to_string(fastest) + " m/s";
  for (const DynamicSphere& b : solver.spheres()) {
    out.momentum_after += b.mass * b.velocity;
    out.energy_after += 0.5 * b.mass * b.velocity.squaredNorm();
    balls_after.push_back(b);
  }
  for (std::size_t k = 0; k < obstacle_mass.size(); ++k) { // the mesh impactors go on as they are
    const Vec3& v = solver.obstacleVelocities()[k];
    out.momentum_after += obstacle_mass[k] * v;
    out.energy_after += 0.5 * obstacle_mass[k] * v.squaredNorm();
  }
  out.momentum_error = (out.momentum_before - out.momentum_after).norm() / std::max(out.momentum_before.norm(), 1e-300);
  out.energy_error =
      std::abs(out.energy_before - out.energy_after - out.vibration - out.stored - out.rotation_dropped) /
      std::max(out.energy_before, 1e-300);
  r.switches.push_back(out);
  return {};
}

} // namespace

Result<PdPhaseEnd> simulatePdPhase(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                   const FlightEnd& flown, const EventOptions& o, EventResult& r,
                                   const Progress& progress) {
  const std::size_t n = fragments.size();
  if (n == 0) return {ErrorCode::InvalidArgument, "no fragments"};
  for (const EventFragment& f : fragments)
    if (!f.mesh || f.mesh->vertices.empty() || !(f.mass > 0) || !(f.volume > 0) || !f.centroid.allFinite())
      return {ErrorCode::InvalidArgument, "a fragment has no mesh or a non-positive mass"};
  if (flown.centroids.size() != n)
    return {ErrorCode::InvalidArgument, "the flight's end does not place every fragment"};
  if (Status bad = checkTimingAndMotion(o); !bad) return bad;
  if (auto s = validate(o.material); !s) return s;
  // A return from the rigid phase: the pieces have turned and move apart, each its own way.
  const bool again = !flown.velocities.empty();
  if (again) {
    if (flown.velocities.size() != n || flown.rotations.size() != n || flown.angular_velocities.size() != n ||
        flown.piece.size() != n || flown.balls.size() != o.impactors.size())
      return {ErrorCode::InvalidArgument, "the rigid phase's hand-over does not place every fragment and ball"};
    if (o.mode != PdMode::PerFragment)
      return {ErrorCode::InvalidArgument, "a return to peridynamics needs one point per fragment"};
  }
  auto turn = [&](std::size_t f) -> Eigen::Matrix3d {
    return again ? flown.rotations[f] : Eigen::Matrix3d(Eigen::Matrix3d::Identity());
  };
  // The thrown meshes' turns and spins: carried through the phase as they came.
  const ImpactorTurns impactor_turns = again ? flown.impactor_turns : ImpactorTurns();
  const Vec3 u = o.up.normalized();
  const Vec3 g = o.gravity;
  const std::size_t frame_count = frameCount(o);
  auto frameTime = [&](std::size_t k) { return double(k) / o.frame_rate; };
  auto flight = [&](const Vec3& p, const Vec3& v, double t) -> Vec3 { return p + v * t + 0.5 * g * t * t; };
  double total_mass = 0;
  for (const EventFragment& f : fragments) total_mass += f.mass;
  r.wave_crossing = waveCrossing(object, slowestMaterial(o));
  const double t_flight_end = flown.end;
  const Vec3 v_contact = flown.velocity;
  std::vector<Vec3> shifted = flown.centroids; // (a return lifts the pieces pressed into a contact)
  const Vec3 shift = flown.shift;
  std::size_t next_frame = r.frames.size();
  PdPhaseEnd ended;
  std::string ball_touches; // what the phase's summary says of the balls' first touches
  double t_rigid = t_flight_end;
  const auto t0 = Clock::now();
  MaterialPoints points;
  double horizon = 0;
  if (o.mode == PdMode::PerFragment) {
    std::vector<double> volumes(n);
    for (std::size_t f = 0; f < n; ++f) volumes[f] = fragments[f].volume;
    auto made = pointsAtCentroids(shifted, volumes);
    if (!made) return made.status();
    points = std::move(made).value();
    // In a world, the spacing is that of the bodies that are cut: one that is still whole is a single
    // point of its whole volume, which says nothing of the fragments' size.
    if (again && !o.bodies.empty()) {
      double cut_volume = 0;
      std::size_t cut_count = 0;
      for (const EventBody& body : o.bodies)
        if (body.members.size() > 1)
          for (std::uint32_t f : body.members)
            if (f < n) cut_volume += fragments[f].volume, ++cut_count;
      if (cut_count > 0) points.spacing = std::cbrt(cut_volume / double(cut_count));
    }
    // Each point reaches down to its fragment's lowest vertex.
    points.contact_radius.resize(n);
    for (std::size_t f = 0; f < n; ++f) {
      double reach = 0;
      const Eigen::Matrix3d R = turn(f);
      for (const Vec3& p : fragments[f].mesh->vertices) reach = std::max(reach, u.dot(R * (fragments[f].centroid - p)));
      // Clear of every impactor at the start: the reach is downward, a ball may come from the side.
      for (std::size_t k = 0; k < o.impactors.size(); ++k) {
        const EventImpactor& b = o.impactors[k];
        const Vec3 ball = again ? flown.balls[k].center : flight(b.position, b.velocity, t_flight_end);
        reach = std::min(reach, std::max(0.0, (ball - shifted[f]).norm() - b.radius - 1e-9));
      }
      points.contact_radius[f] = reach;
    }
    // δ = m·h with h the cube root of the mean volume, but never so small that a point has no bond.
    horizon = o.material.horizon_factor * points.spacing;
    // (In a world, within its own piece: the bodies may stand far apart, and bonds join no two.)
    const bool world = !o.bodies.empty() && again;
    double widest = 0;
    for (std::size_t i = 0; i < n; ++i) {
      double nearest = HUGE_VAL;
      for (std::size_t j = 0; j < n; ++j)
        if (j != i && (!world || flown.piece[i] == flown.piece[j]))
          nearest = std::min(nearest, (shifted[i] - shifted[j]).norm());
      if (std::isfinite(nearest)) widest = std::max(widest, nearest);
    }
    if (1.05 * widest > horizon) {
      r.notes.push_back("per-fragment horizon widened from " + std::to_string(horizon) + " m to " +
                        std::to_string(1.05 * widest) + " m so that every fragment has a bond");
      horizon = 1.05 * widest;
    }
  } else {
    points = o.points;
    if (!(points.spacing > 0) || points.size() == 0 || points.volume.size() != points.size() ||
        points.fragment.size() != points.size())
      return {ErrorCode::InvalidArgument, "volumetric mode needs points with a spacing"};
    std::vector<double> held(n, 0);
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (points.fragment[i] >= n) return {ErrorCode::InvalidArgument, "a point's fragment does not exist"};
      held[points.fragment[i]] += points.volume[i];
      points.position[i] += shift;
    }
    std::size_t added = 0;
    for (std::uint32_t f = 0; f < n; ++f)
      if (held[f] == 0) {
        points.position.push_back(shifted[f]);
        points.volume.push_back(fragments[f].volume);
        points.fragment.push_back(f);
        held[f] = fragments[f].volume;
        ++added;
      }
    for (std::size_t i = 0; i < points.size(); ++i)
      points.volume[i] *= fragments[points.fragment[i]].volume / held[points.fragment[i]];
    if (added)
      r.notes.push_back(std::to_string(added) + " fragments smaller than the lattice got one point at their centroid");
    points.contact_radius.assign(points.size(), 0.5 * points.spacing);
    horizon = o.material.horizon_factor * points.spacing;
  }
  // Each point's material: its body's in a world (EventBody::material), else the options'. The phase
  // runs with the stiffest's c; the others' bonds, densities, s00 and friction are their own.
  auto mixed = pointMaterials(points, o);
  if (!mixed) return mixed.status();
  const Material& ref = *mixed->reference;
  auto pmb = pmbConstants(ref.bulk_modulus, ref.fracture_energy, horizon);
  if (!pmb) return pmb.status();
  if (mixed->own) {
    points.density.resize(points.size());
    points.critical_stretch.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      const Material& m = *mixed->of_point[i];
      auto own = pmbConstants(m.bulk_modulus, m.fracture_energy, horizon);
      if (!own) return own.status();
      points.density[i] = m.density;
      points.critical_stretch[i] = own->critical_stretch;
    }
  }
  BondOptions bo;
  bo.horizon = horizon;
  bo.spread = ref.stretch_spread;
  bo.seed = o.seed;
  bo.unbreakable_within_fragment = true;
  bo.surface_correction = o.mode == PdMode::Volumetric;
  auto bonds = buildBonds(points, bo);
  if (!bonds) return bonds.status();
  if (again) keepBondsWithinPieces(bonds.value(), points, flown.piece);
  if (mixed->several) // a softer body's bonds: c K_i / K_ref (bonds join points of one body only)
    for (std::size_t i = 0; i < points.size(); ++i)
      for (std::uint32_t e = bonds->offset[i]; e < bonds->offset[i + 1]; ++e) {
        const double ratio =
            std::min(mixed->of_point[i]->bulk_modulus, mixed->of_point[bonds->neighbour[e]]->bulk_modulus) /
            ref.bulk_modulus;
        bonds->stiffness[e] = std::uint16_t(std::lround(double(bonds->stiffness[e]) * ratio));
      }
  // The event's counts are its first PD phase's (a world's first strike's); a return's are in its
  // phase record.
  const bool first = !again || r.points == 0;
  if (first) {
    r.points = points.size();
    r.bonds = bonds->bonds();
  }
  const double h = points.spacing;
  const double ground_k = detail::kContactStiffness * pmb->micromodulus / horizon * h * h * h;
  SolverOptions so;
  so.safety = o.safety;
  so.alpha = ref.compression_alpha;
  so.gravity = g;
  if (o.mode == PdMode::PerFragment) {
    // The points stand for space-filling cells: two whose centroids come nearer than at rest overlap.
    // Broken and never-bonded pairs repel from their rest distance (within the horizon); an intact
    // bond resists compression by itself.
    so.contact_shrink = 1.0;
    so.contact_reach = horizon / points.spacing;
    so.contact_bonded_pairs = false;
    // Pieces that were never bonded (of two bodies, or two pieces of a return) touch where spheres of
    // their volumes would: their distance at the return says only where they were.
    if (again) {
      for (std::size_t f = 0; f < n; ++f)
        so.near_contact_radius.push_back(std::cbrt(3 * fragments[f].volume / (4 * std::numbers::pi)));
      so.step_for_contact_list = true;
    }
    // Fragments pressed together resist sliding (PairFriction), each spinning with its own inertia.
    so.pair_friction.coefficient = ref.fragment_friction;
    if (mixed->several) {
      for (std::size_t i = 0; i < points.size(); ++i)
        so.pair_friction.coefficients.push_back(mixed->of_point[i]->fragment_friction);
      so.pair_friction.coefficient =
          *std::max_element(so.pair_friction.coefficients.begin(), so.pair_friction.coefficients.end());
    }
    if (so.pair_friction.coefficient > 0)
      for (std::size_t f = 0; f < n; ++f)
        so.pair_friction.inertia.push_back(turn(f) * fragments[f].inertia * turn(f).transpose());
  }
  if (o.ground)
    so.ground = Ground{u, o.ground->height, o.ground_compliance * ground_k, o.ground->restitution, o.ground->friction};
  // A restitution below what a penalty contact can take is raised to it: said, not silent.
  auto raised = [&](double e, const std::string& what) {
    if (e < kMinContactRestitution)
      r.notes.push_back(what + " restitution " + std::to_string(e) + " is taken as " +
                        std::to_string(kMinContactRestitution) +
                        " in the peridynamic phase (a penalty contact unloads at 1/e² its stiffness)");
  };
  if (o.ground) raised(o.ground->restitution, "the ground's");
  // Static colliders: each a distance field over the region the pieces can reach in the phase (the
  // object's box at the contact grown by half its diagonal), reaching as far as the largest fragment does
  // from its point; each fragment meets it with its hull's corners (SolverOptions::probes).
  std::vector<std::shared_ptr<const volume::DistanceField>> fields;
  const bool meshes =
      std::any_of(o.impactors.begin(), o.impactors.end(), [](const EventImpactor& b) { return b.mesh != nullptr; });
  // Per impactor: its DynamicSphere (a ball) or its Obstacle (a mesh), -1 for the other.
  std::vector<int> sphere_of(o.impactors.size(), -1), obstacle_of(o.impactors.size(), -1);
  // A thrown mesh handed over inside a piece is set back along its path by this much (m; see below).
  std::vector<Vec3> mesh_set_back(o.impactors.size(), Vec3::Zero());
  std::vector<double> obstacle_mass;
  if (!o.colliders.empty() || meshes) {
    mesh::Aabb region = mesh::vertexBounds(object);
    const double diagonal = region.diagonal();
    region.min += shift - Vec3::Constant(0.5 * diagonal), region.max += shift + Vec3::Constant(0.5 * diagonal);
    if (again) { // the pieces where they are, each as far as it reaches
      region = mesh::Aabb();
      for (std::size_t f = 0; f < n; ++f) {
        double far = 0;
        for (const Vec3& p : fragments[f].mesh->vertices) far = std::max(far, (p - fragments[f].centroid).norm());
        region.extend(shifted[f] - Vec3::Constant(far + 0.5 * diagonal));
        region.extend(shifted[f] + Vec3::Constant(far + 0.5 * diagonal));
      }
    }
    double voxel = diagonal / kColliderVoxelsPerDiagonal;
    double reach = 0;
    if (o.mode == PdMode::Volumetric) {
      voxel = std::min(voxel, 0.25 * points.spacing);
      reach = 0.5 * points.spacing;
    } else {
      so.probe_offset.push_back(0);
      if (meshes) so.plane_offset.push_back(0);
      for (std::size_t f = 0; f < n; ++f) {
        for (const Vec3& c : convexHullCorners(fragments[f].mesh->vertices))
          so.probes.push_back(turn(f) * (c - fragments[f].centroid));
        if (meshes) { // the hull's faces, for a thrown mesh's corners
          std::vector<Vec3> turned;
          for (const Vec3& p : fragments[f].mesh->vertices) turned.push_back(turn(f) * (p - fragments[f].centroid));
          for (const Eigen::Vector4d& pl : convexHullPlanes(turned)) so.probe_planes.push_back(pl);
          so.plane_offset.push_back(std::uint32_t(so.probe_planes.size()));
        }
        for (std::size_t q = so.probe_offset.back(); q < so.probes.size(); ++q)
          reach = std::max(reach, so.probes[q].norm());
        so.probe_offset.push_back(std::uint32_t(so.probes.size()));
      }
    }
    // A point meets the collider at its centre's distance, as far off as its fragment reaches: there
    // the field is smooth (its half-voxel error is at the surface), so the voxel can grow with the
    // reach, and the band holds 2 · area · 16 / (reach / 8)² voxels whatever the fragment's size.
    if (o.mode == PdMode::PerFragment) voxel = std::max(voxel, reach / kFieldVoxelsPerReach);
    for (std::size_t k = 0; k < o.colliders.size(); ++k) {
      if (!o.colliders[k].mesh) return {ErrorCode::InvalidArgument, "a static collider has no mesh"};
      auto field = colliderField(*o.colliders[k].mesh, region, voxel, reach + 3 * voxel);
      if (!field)
        return Status(field.status().code(), "static collider " + std::to_string(k) + ": " + field.status().message());
      if (!field->has_value()) continue;
      auto shared = std::make_shared<const volume::DistanceField>(std::move(**field));
      fields.push_back(shared);
      Obstacle ob;
      // A closed collider by its signed distance at each point (its fragment reaching toward it as
      // far as its hull's corners do): a piece whose centroid the soft penalty lets in (a shard driven
      // into a board) is pushed back out, where an unsigned distance's gradient, reversed inside,
      // pushes it on through. An open one (a soup) is met from either side.
      if (mesh::edgeTopology(*o.colliders[k].mesh).closed)
        ob.distance = [shared](const Vec3& p, Vec3& gradient) { return shared->signedDistance(p, gradient); };
      else
        ob.distance = [shared](const Vec3& p, Vec3& gradient) { return shared->distance(p, gradient); };
      ob.stiffness = o.ground_compliance * ground_k;
      ob.restitution = o.colliders[k].restitution;
      ob.friction = o.colliders[k].friction;
      so.obstacles.push_back(std::move(ob));
      obstacle_mass.push_back(0);
      raised(o.colliders[k].restitution, "static collider " + std::to_string(k) + "'s");
    }
    // Mesh impactors: each a moving obstacle of its mass, its field built where it is now.
    for (std::size_t k = 0; k < o.impactors.size(); ++k) {
      const EventImpactor& b = o.impactors[k];
      if (!b.mesh) continue;
      const Vec3 at = again ? flown.balls[k].center : flight(b.position, b.velocity, t_flight_end);
      mesh::TriangleMesh placed = *b.mesh;
      const Eigen::Matrix3d turned = impactor_turns.turnOf(k);
      for (Vec3& v : placed.vertices) v = at + turned * (v - b.position);
      auto field = colliderField(placed, region, voxel, reach + 3 * voxel);
      if (!field)
        return Status(field.status().code(), "impactor " + std::to_string(k) + ": " + field.status().message());
      if (!field->has_value()) continue; // nowhere near the pieces in this phase: it flies on
      auto shared = std::make_shared<const volume::DistanceField>(std::move(**field));
      fields.push_back(shared);
      Obstacle ob;
      // A closed impactor is met by the fragments' deepest corners (signed); an open one as a static
      // collider is, by its nearest point.
      ob.is_signed = mesh::edgeTopology(*b.mesh).closed;
      if (ob.is_signed)
        ob.distance = [shared](const Vec3& p, Vec3& gradient) { return shared->signedDistance(p, gradient); };
      else
        ob.distance = [shared](const Vec3& p, Vec3& gradient) { return shared->distance(p, gradient); };
      if (ob.is_signed) ob.corners = convexHullCorners(placed.vertices);
      // As stiff as a ball is at a penetration of one spacing (K h, K = ground_k / h): a thrown
      // body is hard, not a floor (ground_compliance is the floor's).
      ob.stiffness = ground_k;
      ob.restitution = b.restitution;
      ob.mass = b.mass;
      ob.velocity = again ? flown.balls[k].velocity : Vec3(b.velocity + g * t_flight_end);
      obstacle_of[k] = int(so.obstacles.size());
      so.obstacles.push_back(std::move(ob));
      obstacle_mass.push_back(b.mass);
    }
    if (so.obstacles.empty())
      so.probe_offset.clear(), so.probes.clear(), so.plane_offset.clear(), so.probe_planes.clear();
  }
  for (std::size_t k = 0; k < o.impactors.size(); ++k)
    raised(o.impactors[k].restitution, "impactor " + std::to_string(k) + "'s");
  for (std::size_t k = 0; k < o.impactors.size(); ++k) {
    const EventImpactor& b = o.impactors[k];
    if (b.mesh) continue;
    sphere_of[k] = int(so.spheres.size());
    so.spheres.push_back({again ? flown.balls[k].center : flight(b.position, b.velocity, t_flight_end),
                          again ? flown.balls[k].velocity : Vec3(b.velocity + g * t_flight_end),
                          b.radius,
                          ground_k / h,
                          b.mass,
                          {},
                          {}});
    so.spheres.back().restitution = b.restitution;
  }
  // (A return from the rigid phase meets the balls with each point's reach: the swept touches are of
  // the unbroken object's frame.)
  if (o.mode == PdMode::PerFragment && !again) {
    // Each fragment in a ball's path meets it at the surface point the path touches first (the swept
    // sphere, relative to the object), so the push follows the surface normal there. A fragment out
    // of the path keeps the ball of its reach.
    // Each ball on its own, in parallel (each writes only its own touches).
    std::vector<mesh::SphereImpactTarget> targets;
    std::vector<mesh::Aabb> boxes;
    if (!so.spheres.empty())
      for (std::uint32_t f = 0; f < n; ++f) {
        targets.emplace_back(*fragments[f].mesh);
        boxes.push_back(mesh::vertexBounds(*fragments[f].mesh));
      }
    tbb::parallel_for(std::size_t(0), so.spheres.size(), [&](std::size_t s) {
      DynamicSphere& sp = so.spheres[s];
      sp.touch.assign(n, Vec3::Zero());
      sp.touches.assign(n, 0);
      const Vec3 rel = sp.velocity - v_contact;
      if (!(rel.squaredNorm() > 0)) return;
      const Vec3 dir = rel.normalized();
      // In the frame of time 0, backed off by a radius: the ball touches the first fragment now (and
      // overlaps it by its own drop when the object stands; see firstContact), and the swept test
      // wants it clear. On a straight path the first touches are the same from farther back.
      const Vec3 start = sp.center - shift - sp.radius * dir;
      for (std::uint32_t f = 0; f < n; ++f) {
        const mesh::Aabb& fb = boxes[f];
        const Vec3 c = 0.5 * (fb.min + fb.max), off = (c - start) - (c - start).dot(dir) * dir;
        if ((c - start).dot(dir) < -0.5 * fb.diagonal() || off.norm() > sp.radius + 0.5 * fb.diagonal()) continue;
        auto hit = targets[f].predict(start, sp.radius, rel);
        if (!hit || hit->overlapping) continue;
        // Never inside the ball now (the chord's error in firstContact): on its surface at worst.
        Vec3 at = hit->point;
        const Vec3 from = (sp.center - shift) - at;
        if (from.norm() < sp.radius) at = (sp.center - shift) - sp.radius * from.normalized();
        sp.touch[f] = at - fragments[f].centroid;
        sp.touches[f] = 1;
      }
    });
    std::size_t touching = 0;
    for (const DynamicSphere& sp : so.spheres)
      touching += std::size_t(std::count(sp.touches.begin(), sp.touches.end(), std::uint8_t(1)));
    if (!so.spheres.empty())
      ball_touches =
          "; " + std::to_string(touching) + " fragments meet a ball at the surface point its path touches first";
  }
  if (again) {
    // The rigid bodies rest on the ground and the colliders within Bullet's tolerance, the points
    // meet them by penalty: a piece pressed into one would start with energy the bodies did not
    // have. Each piece is lifted as a whole, along the contact's normal, out of its deepest press.
    std::map<std::uint32_t, std::vector<std::uint32_t>> of_piece;
    for (std::uint32_t f = 0; f < n; ++f) of_piece[flown.piece[f]].push_back(f);
    auto reachToward = [&](std::uint32_t f, const Vec3& normal) {
      double most = 0;
      for (std::uint32_t q = so.probe_offset[f]; q < so.probe_offset[f + 1]; ++q)
        most = std::max(most, -normal.dot(so.probes[q]));
      return most;
    };
    for (const auto& [piece, fs] : of_piece) {
      for (int pass = 0; pass < 2; ++pass) { // the ground, then the colliders from where that left it
        double deepest = 0;
        Vec3 along = u;
        for (std::uint32_t f : fs) {
          if (pass == 0 && so.ground) {
            const double depth = o.ground->height + points.contact_radius[f] - u.dot(shifted[f]);
            if (depth > deepest) deepest = depth, along = u;
          }
          if (pass == 1)
            for (const Obstacle& ob : so.obstacles) {
              // (A closed thrown mesh is set back instead, below: lifted off one, the box it struck
              // from the side was pushed 15 mm down into the ground, 14.7 J of the brick's 108 J.)
              if (ob.mass > 0 && ob.is_signed) continue;
              Vec3 normal;
              const double d = ob.distance(shifted[f], normal);
              if (!(normal.squaredNorm() > 0)) continue;
              const double depth = reachToward(f, normal) - d;
              if (depth > deepest) deepest = depth, along = normal;
            }
        }
        if (deepest > 0)
          for (std::uint32_t f : fs) shifted[f] += deepest * along, points.position[f] = shifted[f];
      }
    }
    // A ball that struck in the rigid phase is found there after the step that brought it into the
    // piece, up to a step's travel deep (the 8 m/s ball of the shelf of glasses, 3.3 cm at 1/240 s,
    // with fragments of a glass's wall inside it: 0.2 J of penalty energy that no body had, 2.4% of
    // the switch). It is set back along its path relative to the pieces it holds until no point is
    // inside it (kBallSetBackPasses at most, each from the deepest): it then meets them in this
    // phase. Its velocity, and so the books, are as they were.
    if (o.mode == PdMode::PerFragment)
      for (DynamicSphere& sp : so.spheres)
        for (int pass = 0; pass < kBallSetBackPasses; ++pass) {
          std::uint32_t deepest = n;
          double most = 0;
          for (std::uint32_t f = 0; f < n; ++f)
            if (const double in = sp.radius - (sp.center - shifted[f]).norm(); in > most) most = in, deepest = f;
          if (deepest == n) break;
          const Vec3 rel = sp.velocity - flown.velocities[deepest];
          if (!(rel.squaredNorm() > 0)) break;
          const Vec3 dir = rel.normalized(), d = sp.center - shifted[deepest];
          // The least s > 0 with |d - s dir| = radius (1 + kBallSetBackSlack).
          const double reach = sp.radius * (1 + kBallSetBackSlack), along = d.dot(dir);
          sp.center -= (along + std::sqrt(std::max(0.0, along * along - d.squaredNorm() + reach * reach))) * dir;
        }
    // So is a thrown mesh (a closed one, met by the points' probes and hulls), in the frame of its
    // field: the least set-back along its path relative to the piece it presses deepest with which
    // nothing presses it (bisected, kMeshSetBackHalvings times). The 1.5 kg brick of
    // Scene.AThrownMeshBreaksAnObjectOfAWorld started 14.7 J of its 108 J inside a box.
    if (o.mode == PdMode::PerFragment && !so.probe_offset.empty())
      for (std::size_t k = 0; k < o.impactors.size(); ++k) {
        if (obstacle_of[k] < 0) continue;
        Obstacle& ob = so.obstacles[std::size_t(obstacle_of[k])];
        if (!ob.is_signed) continue;
        auto deepestAt = [&](const Vec3& back) {
          std::pair<double, std::uint32_t> most{0.0, std::uint32_t(n)};
          Vec3 normal;
          for (std::uint32_t f = 0; f < n; ++f)
            if (const double d = signedObstacleDepth(ob, so, f, shifted[f] + back, normal); d > most.first)
              most = {d, f};
          return most;
        };
        const auto [depth, pressed] = deepestAt(Vec3::Zero());
        if (pressed == n) continue;
        const Vec3 rel = ob.velocity - flown.velocities[pressed];
        if (!(rel.squaredNorm() > 0)) continue;
        const Vec3 dir = rel.normalized();
        const double size = mesh::vertexBounds(*o.impactors[k].mesh).diagonal();
        double lo = 0, hi = depth;
        while (hi < size && deepestAt(hi * dir).second != n) lo = hi, hi *= 2;
        if (deepestAt(hi * dir).second != n) continue; // (pressed whatever the set-back: left as it is)
        for (int i = 0; i < kMeshSetBackHalvings; ++i) {
          const double mid = 0.5 * (lo + hi);
          (deepestAt(mid * dir).second == n ? hi : lo) = mid;
        }
        const Vec3 back = hi * dir;
        mesh_set_back[k] = back;
        ob.distance = [d = ob.distance, back](const Vec3& p, Vec3& g) { return d(p + back, g); };
        for (Vec3& c : ob.corners) c -= back;
      }
    // A lifted piece may have come nearer a ball: each point's reach stays clear of every ball as it
    // is now (else the phase would start with the ball's penalty energy, which no body had).
    if (o.mode == PdMode::PerFragment)
      for (std::size_t f = 0; f < n; ++f)
        for (std::size_t k = 0; k < o.impactors.size(); ++k)
          if (sphere_of[k] >= 0)
            points.contact_radius[f] =
                std::min(points.contact_radius[f],
                         std::max(0.0, (so.spheres[std::size_t(sphere_of[k])].center - shifted[f]).norm() -
                                           o.impactors[k].radius - 1e-9));
  }
  std::vector<std::vector<std::uint32_t>> members(n);
  for (std::uint32_t i = 0; i < points.size(); ++i) members[points.fragment[i]].push_back(i);
  auto made = PdSolver::create(points, std::move(bonds).value(), pmb.value(), ref.density, so);
  if (!made) return made.status();
  PdSolver solver = std::move(made).value();
  for (std::size_t i = 0; i < solver.velocities().size(); ++i)
    solver.velocities()[i] = again ? flown.velocities[points.fragment[i]] : v_contact;
  r.pd_time_step = solver.timeStep();

  PhaseSwitch in{again ? "rigid to peridynamics" : "flight to peridynamics", t_flight_end};
  in.momentum_before = total_mass * v_contact;
  in.energy_before = 0.5 * total_mass * v_contact.squaredNorm();
  if (again) {
    // The bodies' momentum and energy, fragment by fragment: each centroid's motion, and its spin
    // about its own centroid, which a point does not hold (booked as dropped rotation).
    in.momentum_before = Vec3::Zero();
    in.energy_before = 0;
    for (std::size_t f = 0; f < n; ++f) {
      const Vec3& w = flown.angular_velocities[f];
      const double spin = 0.5 * w.dot(turn(f) * fragments[f].inertia * turn(f).transpose() * w);
      in.momentum_before += fragments[f].mass * flown.velocities[f];
      in.energy_before += 0.5 * fragments[f].mass * flown.velocities[f].squaredNorm() + spin;
      in.rotation_dropped += spin;
    }
  }
  for (const DynamicSphere& b : so.spheres) {
    in.momentum_before += b.mass * b.velocity;
    in.energy_before += 0.5 * b.mass * b.velocity.squaredNorm();
  }
  for (const Obstacle& ob : so.obstacles) {
    in.momentum_before += ob.mass * ob.velocity;
    in.energy_before += 0.5 * ob.mass * ob.velocity.squaredNorm();
  }
  {
    const EnergyAccount e = solver.energy();
    in.momentum_after = solver.momentum();
    in.energy_after = e.kinetic;
    in.stored = e.elastic + e.contact + e.ground + e.impactor;
    in.momentum_error = (in.momentum_before - in.momentum_after).norm() / std::max(in.momentum_before.norm(), 1e-300);
    in.energy_error = std::abs(in.energy_before - in.energy_after - in.stored - in.rotation_dropped) /
                      std::max(in.energy_before, 1e-300);
  }
  r.switches.push_back(in);

  // Each impactor's point now, in their order: a ball's centre, a mesh's point moved with it (a mesh
  // that no piece comes near in this phase flies on under gravity).
  const double t_start = t_flight_end;
  auto impactorsNow = [&]() {
    std::vector<Vec3> at;
    for (std::size_t k = 0; k < o.impactors.size(); ++k) {
      const EventImpactor& b = o.impactors[k];
      const Vec3 start = again ? flown.balls[k].center : flight(b.position, b.velocity, t_start);
      const Vec3 v0 = again ? flown.balls[k].velocity : Vec3(b.velocity + g * t_start);
      if (sphere_of[k] >= 0)
        at.push_back(solver.spheres()[std::size_t(sphere_of[k])].center);
      else if (obstacle_of[k] >= 0)
        at.push_back(start - mesh_set_back[k] + solver.obstacleShifts()[std::size_t(obstacle_of[k])]);
      else
        at.push_back(start + v0 * solver.time() + 0.5 * g * solver.time() * solver.time());
    }
    return at;
  };
  // Fragment poses from their points.
  const std::vector<Vec3> reference(solver.referencePositions().begin(), solver.referencePositions().end());
  std::vector<double> weight(points.volume);
  auto fragmentPose = [&](std::uint32_t f) -> Result<RigidTransform> {
    std::vector<Vec3> ref, cur;
    std::vector<double> w;
    for (std::uint32_t i : members[f]) {
      ref.push_back(reference[i]);
      cur.push_back(solver.positions()[i]);
      w.push_back(weight[i]);
    }
    return fitRigidTransform(ref, cur, w);
  };
  auto pdFrame = [&]() -> Status {
    std::vector<Pose> poses(n);
    for (std::uint32_t f = 0; f < n; ++f) {
      auto fit = fragmentPose(f);
      if (!fit) return fit.status();
      poses[f].rotation = (fit->rotation * Eigen::Quaterniond(turn(f))).normalized();
      poses[f].position = fit->apply(shifted[f]);
    }
    r.frames.push_back(std::move(poses));
    r.impactor_paths.push_back(impactorsNow());
    r.impactor_turns.emplace_back();
    for (std::size_t k = 0; k < o.impactors.size(); ++k)
      r.impactor_turns.back().push_back(Eigen::Quaterniond(impactor_turns.turnOf(k)).normalized());
    return {};
  };

  const double crossing = r.wave_crossing;
  const double t_end_max = std::min(o.duration - t_flight_end, o.max_pd_crossings * crossing);
  double peak = 0, last_break = 0;
  std::size_t broken = 0;
  std::string why_end = "the PD time limit (" + std::to_string(o.max_pd_crossings) + " wave crossings)";
  const std::size_t chunk = 32;
  while (solver.time() < t_end_max) {
    if (auto s = solver.step(chunk); !s) return s;
    const double t = solver.time();
    while (next_frame < frame_count && frameTime(next_frame) <= t_flight_end + t)
      if (auto s = pdFrame(); !s)
        return s;
      else
        ++next_frame;
    if (solver.brokenBonds() != broken) {
      broken = solver.brokenBonds();
      last_break = t;
    }
    const EnergyAccount e = solver.energy();
    if (!std::isfinite(e.kinetic) || !std::isfinite(e.elastic))
      return {ErrorCode::Degenerate, "the PD phase went non-finite at t = " + std::to_string(t_flight_end + t) + " s"};
    r.pd_energy_error = std::max(r.pd_energy_error, e.balance_error);
    const double stored = e.elastic + e.contact + e.ground + e.impactor;
    peak = std::max(peak, stored);
    if (!reportPhase(progress, "peridynamics", t / t_end_max)) return cancelledIn("peridynamics");
    if (peak > 0 && t >= flown.hold && t - last_break >= o.quiet_crossings * crossing &&
        stored <= o.quiet_energy_fraction * peak) {
      why_end = "no bond broke for " + std::to_string(o.quiet_crossings) +
                " wave crossings and the stored energy fell below " + std::to_string(o.quiet_energy_fraction) +
                " of its peak";
      break;
    }
  }
  if (first) r.pd_energy = solver.energy();
  if (again)
    r.broken_bonds += solver.brokenBonds();
  else
    r.broken_bonds = solver.brokenBonds();
  t_rigid = t_flight_end + solver.time();
  {
    PhaseRecord ph{!again             ? "peridynamics"
                   : o.bodies.empty() ? "peridynamics, struck again"
                                      : "peridynamics, struck",
                   true,
                   t_flight_end,
                   t_rigid,
                   since(t0),
                   solver.steps(),
                   r.pd_energy_error,
                   "worst energy balance error",
                   ""};
    char step[64]; // std::to_string's six decimals print a lattice's step of 6e-7 s as 0.000001
    std::snprintf(step, sizeof step, "%.4g s (%zu steps)", r.pd_time_step, solver.steps());
    char energy[160];
    const EnergyAccount account = solver.energy();
    std::snprintf(energy, sizeof energy, "; %.4g J into the cracks, %.4g J lost in the contacts, %.4g J kinetic left",
                  account.released, account.damped, account.kinetic);
    ph.summary = std::to_string(points.size()) + " points, " + std::to_string(solver.bonds().bonds()) + " bonds, " +
                 std::to_string(solver.brokenBonds()) + " broken; step " + step + ball_touches + energy +
                 "; ended by " + why_end;
    r.phases.push_back(ph);
  }

  // The switch to rigid bodies: clusters of still-joined fragments.
  std::vector<Eigen::Matrix3d> turns;
  if (again) turns = flown.rotations;
  if (Status st = switchToRigid(solver, fragments, members, weight, points.density, shifted, turns, obstacle_mass, h,
                                t_rigid, o, ended, r);
      !st)
    return st;
  // The impactors in their order for the rigid phase: a mesh's point and velocity as a sphere's.
  {
    std::vector<DynamicSphere> ordered;
    const std::vector<Vec3> at = impactorsNow();
    for (std::size_t k = 0; k < o.impactors.size(); ++k) {
      const EventImpactor& b = o.impactors[k];
      if (sphere_of[k] >= 0) {
        ordered.push_back(ended.balls[std::size_t(sphere_of[k])]);
        continue;
      }
      DynamicSphere d;
      d.center = at[k];
      d.velocity = obstacle_of[k] >= 0
                       ? solver.obstacleVelocities()[std::size_t(obstacle_of[k])]
                       : Vec3((again ? flown.balls[k].velocity : Vec3(b.velocity + g * t_start)) + g * solver.time());
      d.mass = b.mass;
      d.restitution = b.restitution;
      ordered.push_back(std::move(d));
    }
    ended.balls = std::move(ordered);
  }
  ended.impactor_turns = impactor_turns;
  ended.end = t_rigid;
  return ended;
}

namespace {

Status rigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                  std::span<const DynamicSphere> balls_after, double t_rigid, const EventOptions& o, EventResult& r,
                  std::optional<FlightEnd>* struck_out, const Progress& progress, const ImpactorTurns& turns);

// A whole body of a world that comes within this fraction of a struck body's size (the smaller box's
// diagonal) is cut with it: it touches the struck one, and the strike loads it too.
constexpr double kTouchFraction = 0.02;
// A piece at rest of a world joins a strike's PD phase when it is within this fraction of the largest
// body's size (its box's diagonal) of a struck or moving piece or a ball; farther, it is held still.
constexpr double kInvolvedFraction = 0.25;

// A world of breakable bodies (EventOptions::bodies): every body whole in the rigid phase from time 0,
// each strike into peridynamics and back (see EventOptions::bodies), a body given whole cut where it is
// first struck.
Result<EventResult> simulateWorld(std::span<const EventFragment> given, const EventOptions& o,
                                  const Progress& progress) {
  // The fragments and bodies as they are now: a cut replaces a body's whole mesh by its fragments
  // (the first in its place, the others after every fragment so far).
  std::vector<EventFragment> frags(given.begin(), given.end());
  EventOptions cur = o;
  std::vector<int> body_of(frags.size(), -1);
  for (std::size_t b = 0; b < o.bodies.size(); ++b) {
    const EventBody& body = o.bodies[b];
    if (body.members.empty()) return {ErrorCode::InvalidArgument, "body " + std::to_string(b) + " has no fragments"};
    if (!body.velocity.allFinite() || !body.angular_velocity.allFinite())
      return {ErrorCode::InvalidArgument, "body " + std::to_string(b) + "'s motion is not finite"};
    if (body.material)
      if (Status st = validate(*body.material); !st)
        return Status(st.code(), "body " + std::to_string(b) + "'s material: " + st.message());
    if (!(body.strike_speed >= 0) || !std::isfinite(body.strike_speed) || !std::isfinite(body.refracture_speed))
      return {ErrorCode::InvalidArgument, "body " + std::to_string(b) + "'s strike or refracture speed is not finite"};
    if (body.whole && (body.members.size() != 1 || !o.cut))
      return {ErrorCode::InvalidArgument,
              "body " + std::to_string(b) + " is given whole, which needs one fragment (its mesh) and a cutter"};
    for (std::uint32_t f : body.members) {
      if (f >= frags.size() || body_of[f] >= 0)
        return {ErrorCode::InvalidArgument,
                "body " + std::to_string(b) + ": a fragment that does not exist or is in two bodies"};
      body_of[f] = int(b);
    }
  }
  if (std::find(body_of.begin(), body_of.end(), -1) != body_of.end())
    return {ErrorCode::InvalidArgument, "a fragment is in no body"};
  if (o.pd && o.mode != PdMode::PerFragment)
    return {ErrorCode::InvalidArgument, "a world of bodies needs one point per fragment"};
  if (!(o.strike_speed > 0) || !std::isfinite(o.strike_speed))
    return {ErrorCode::InvalidArgument, "the strike speed must be positive and finite"};
  EventResult r;
  r.body_cut_time.assign(o.bodies.size(), -1.0);
  // The PD phase's sizes (its wave crossing, the reach of its colliders' fields) are the largest
  // body's: the world's box may be a room.
  mesh::TriangleMesh sizing;
  {
    double largest = -1;
    for (const EventBody& body : o.bodies) {
      mesh::Aabb box;
      for (std::uint32_t f : body.members)
        for (const Vec3& p : frags[f].mesh->vertices) box.extend(p);
      if (box.diagonal() > largest) {
        largest = box.diagonal();
        sizing.vertices = {box.min, box.max};
      }
    }
  }
  r.wave_crossing = waveCrossing(sizing, slowestMaterial(o));
  r.phases.push_back({"flight", false, 0, 0, 0, 0, -1, "",
                      std::to_string(o.bodies.size()) +
                          " bodies: each flies whole as a rigid body from time 0, into peridynamics where struck"});
  // A cluster that is a whole body breaks when struck at strike_speed; a piece of a broken one at
  // the options' refracture speed.
  auto markWhole = [&](std::vector<EventCluster>& clusters) {
    for (EventCluster& c : clusters) {
      const int b = body_of[c.members.front()];
      const bool whole =
          c.members.size() == cur.bodies[std::size_t(b)].members.size() &&
          std::all_of(c.members.begin(), c.members.end(), [&](std::uint32_t f) { return body_of[f] == b; });
      const bool breaks = c.members.size() > 1 || cur.bodies[std::size_t(b)].whole;
      const EventBody& body = cur.bodies[std::size_t(b)];
      c.strike_speed = whole && breaks && o.pd ? (body.strike_speed > 0 ? body.strike_speed : o.strike_speed) : 0.0;
      c.refracture_speed = body.refracture_speed;
    }
  };
  std::vector<EventCluster> clusters;
  for (const EventBody& body : o.bodies) {
    EventCluster c;
    c.members = body.members;
    for (std::uint32_t f : body.members) c.placed.push_back(frags[f].centroid);
    c.velocity = body.velocity;
    c.angular_velocity = body.angular_velocity;
    clusters.push_back(std::move(c));
  }
  markWhole(clusters);
  std::vector<DynamicSphere> balls;
  for (const EventImpactor& b : o.impactors) {
    balls.push_back({b.position, b.velocity, b.radius, 0, b.mass, {}, {}});
    balls.back().restitution = b.restitution;
  }
  // Cuts body b, still whole (its one fragment w), at `point` (m, where it is at the hand-over `at`)
  // struck along `into` (into it) at `speed`: its fragments take its place there, each placed by the
  // body's motion, and in every frame so far (where they moved as the body did).
  auto cutBody = [&](FlightEnd& at, std::size_t b, std::uint32_t w, const Vec3& point, const Vec3& into,
                     double speed) -> Status {
    const Eigen::Matrix3d R = at.rotations[w];
    const Vec3 c_now = at.centroids[w], c_then = frags[w].centroid;
    auto cut = o.cut(b, c_then + R.transpose() * (point - c_now), R.transpose() * into, speed);
    if (!cut) return Status(cut.status().code(), "cutting body " + std::to_string(b) + ": " + cut.status().message());
    if (cut->empty()) return {ErrorCode::Degenerate, "cutting body " + std::to_string(b) + " gave no fragment"};
    for (const EventFragment& f : *cut)
      if (!f.mesh || f.mesh->vertices.empty() || !(f.mass > 0) || !(f.volume > 0) || !f.centroid.allFinite())
        return {ErrorCode::InvalidArgument, "cutting body " + std::to_string(b) + " gave a fragment without mass"};
    std::vector<std::uint32_t> members = {w};
    for (std::size_t j = 1; j < cut->size(); ++j) members.push_back(std::uint32_t(frags.size() + j - 1));
    auto placeAt = [&](const Vec3& p, const Eigen::Matrix3d& turn, const Vec3& f_then) -> Vec3 {
      return p + turn * (f_then - c_then);
    };
    for (std::vector<Pose>& frame : r.frames) {
      const Pose whole_pose = frame[w];
      const Eigen::Matrix3d turn = whole_pose.rotation.toRotationMatrix();
      frame.resize(frags.size() + cut->size() - 1);
      for (std::size_t j = 0; j < cut->size(); ++j)
        frame[members[j]] = {placeAt(whole_pose.position, turn, (*cut)[j].centroid), whole_pose.rotation};
    }
    const Vec3 v = at.velocities[w], spin = at.angular_velocities[w];
    const std::uint32_t piece = at.piece[w];
    for (std::size_t j = 0; j < cut->size(); ++j) {
      const std::uint32_t g = members[j];
      if (j > 0) {
        frags.push_back((*cut)[j]);
        body_of.push_back(int(b));
        at.centroids.emplace_back(), at.rotations.emplace_back(), at.velocities.emplace_back();
        at.angular_velocities.emplace_back(), at.piece.push_back(piece);
      } else {
        frags[w] = (*cut)[0];
      }
      at.centroids[g] = placeAt(c_now, R, (*cut)[j].centroid);
      at.rotations[g] = R;
      at.velocities[g] = v + spin.cross(at.centroids[g] - c_now);
      at.angular_velocities[g] = spin;
    }
    cur.bodies[b].members = members;
    cur.bodies[b].whole = false;
    r.body_cut_time[b] = at.end;
    char text[160];
    std::snprintf(text, sizeof text, " cut into %zu fragments where first struck, at %.4f s (%.3g m/s)", cut->size(),
                  at.end, speed);
    r.notes.push_back((o.bodies[b].name.empty() ? "body " + std::to_string(b) : o.bodies[b].name) + text);
    return Status::ok();
  };
  // Where a whole body's one fragment is at the hand-over: its box.
  auto boxAt = [&](const FlightEnd& at, std::uint32_t w) {
    mesh::Aabb box;
    for (const Vec3& p : frags[w].mesh->vertices)
      box.extend(at.rotations[w] * (p - frags[w].centroid) + at.centroids[w]);
    return box;
  };
  // Cuts the struck bodies that are still whole, and every whole body that touches one of them (a
  // stack of plates: the strike on the lowest loads them all): within kTouchFraction of the smaller
  // box's diagonal, struck where it is nearest the strike's point, at the strike's speed.
  // (Each only where the strike is faster than its own strike speed.)
  auto cutStruck = [&](FlightEnd& at) -> Status {
    auto yields = [&](std::size_t b) {
      const double own = cur.bodies[b].strike_speed;
      return at.contact.speed > (own > 0 ? own : o.strike_speed);
    };
    std::vector<mesh::Aabb> struck_boxes;
    for (std::uint32_t k : at.struck_pieces) {
      if (k >= clusters.size() || clusters[k].members.size() != 1) continue;
      const std::uint32_t w = clusters[k].members.front();
      const auto b = std::size_t(body_of[w]);
      if (!cur.bodies[b].whole || !yields(b)) continue;
      // The normal is out of the struck piece; out of the other one when it is the other.
      const Vec3 out = k == at.struck_pieces.front() ? at.contact.normal : Vec3(-at.contact.normal);
      struck_boxes.push_back(boxAt(at, w));
      if (Status st = cutBody(at, b, w, at.contact.point, -out, at.contact.speed); !st) return st;
    }
    for (bool more = !struck_boxes.empty(); more;) {
      more = false;
      for (std::size_t b = 0; b < cur.bodies.size(); ++b) {
        if (!cur.bodies[b].whole || !yields(b)) continue;
        const std::uint32_t w = cur.bodies[b].members.front();
        const mesh::Aabb box = boxAt(at, w);
        for (const mesh::Aabb& other : struck_boxes) {
          if (axisGap(box, other) > kTouchFraction * std::min(box.diagonal(), other.diagonal())) continue;
          const Vec3 nearest = at.contact.point.cwiseMax(box.min).cwiseMin(box.max);
          const Vec3 into = (box.center() - other.center()).normalized();
          struck_boxes.push_back(box);
          if (Status st = cutBody(at, b, w, nearest, into, at.contact.speed); !st) return st;
          more = true;
          break;
        }
      }
    }
    return Status::ok();
  };
  // The PD phase of a strike, for the pieces in it only: the struck ones, every piece that moves, and
  // those at rest within kInvolvedFraction of the largest body's size of one of them or of a ball.
  // The others are held where they are for the phase (as Bullet holds a sleeping body) and cost
  // nothing; with none to hold, every piece runs.
  auto pdPhaseOfTheStruck = [&](const FlightEnd& at) -> Result<PdPhaseEnd> {
    const std::size_t n = frags.size();
    std::vector<std::vector<std::uint32_t>> of_piece(clusters.size());
    for (std::uint32_t f = 0; f < n; ++f) of_piece[at.piece[f]].push_back(f);
    std::vector<mesh::Aabb> boxes(clusters.size());
    std::vector<char> involved(clusters.size(), 0), moving(clusters.size(), 0);
    for (std::size_t k = 0; k < clusters.size(); ++k)
      for (std::uint32_t f : of_piece[k]) {
        for (const Vec3& p : frags[f].mesh->vertices)
          boxes[k].extend(at.rotations[f] * (p - frags[f].centroid) + at.centroids[f]);
        if (at.velocities[f].norm() >= o.rest_speed) moving[k] = 1;
      }
    for (std::uint32_t k : at.struck_pieces)
      if (k < clusters.size()) involved[k] = 1;
    for (std::size_t k = 0; k < clusters.size(); ++k) involved[k] |= moving[k];
    std::vector<mesh::Aabb> sources;
    for (std::size_t k = 0; k < clusters.size(); ++k)
      if (involved[k]) sources.push_back(boxes[k]);
    for (const DynamicSphere& b : at.balls) {
      mesh::Aabb box;
      box.extend(b.center - Vec3::Constant(b.radius)), box.extend(b.center + Vec3::Constant(b.radius));
      sources.push_back(box);
    }
    const double margin = kInvolvedFraction * mesh::vertexBounds(sizing).diagonal();
    for (std::size_t k = 0; k < clusters.size(); ++k)
      for (const mesh::Aabb& src : sources)
        if (axisGap(boxes[k], src) <= margin) involved[k] = 1;
    if (std::all_of(involved.begin(), involved.end(), [](char c) { return c != 0; }))
      return simulatePdPhase(frags, sizing, at, cur, r, progress);
    // The sub-world: the involved pieces' fragments, in order, and the bodies they belong to.
    std::vector<std::uint32_t> old_of, new_of(n, UINT32_MAX);
    for (std::uint32_t f = 0; f < n; ++f)
      if (involved[at.piece[f]]) new_of[f] = std::uint32_t(old_of.size()), old_of.push_back(f);
    std::vector<EventFragment> sub_frags;
    FlightEnd sub_at = at;
    sub_at.centroids.clear(), sub_at.rotations.clear(), sub_at.velocities.clear();
    sub_at.angular_velocities.clear(), sub_at.piece.clear();
    for (std::uint32_t f : old_of) {
      sub_frags.push_back(frags[f]);
      sub_at.centroids.push_back(at.centroids[f]), sub_at.rotations.push_back(at.rotations[f]);
      sub_at.velocities.push_back(at.velocities[f]), sub_at.angular_velocities.push_back(at.angular_velocities[f]);
      sub_at.piece.push_back(at.piece[f]);
    }
    EventOptions sub_o = cur;
    sub_o.bodies.clear();
    for (const EventBody& body : cur.bodies) {
      EventBody part = body;
      part.members.clear();
      for (std::uint32_t f : body.members)
        if (new_of[f] != UINT32_MAX) part.members.push_back(new_of[f]);
      if (!part.members.empty()) sub_o.bodies.push_back(std::move(part));
    }
    EventResult sub;
    const std::size_t frames_before = r.frames.size();
    sub.frames.resize(frames_before), sub.impactor_paths.resize(frames_before);
    sub.impactor_turns.resize(frames_before);
    sub.points = r.points, sub.bonds = r.bonds, sub.broken_bonds = r.broken_bonds;
    sub.pd_energy_error = r.pd_energy_error, sub.pd_energy = r.pd_energy, sub.pd_time_step = r.pd_time_step;
    sub.refractures = r.refractures;
    auto ended = simulatePdPhase(sub_frags, sizing, sub_at, sub_o, sub, progress);
    if (!ended) return ended.status();
    // Back into the world: the held pieces where they were in every frame of the phase.
    for (std::size_t k = frames_before; k < sub.frames.size(); ++k) {
      std::vector<Pose> poses(n);
      for (std::uint32_t f = 0; f < n; ++f)
        poses[f] = new_of[f] == UINT32_MAX ? Pose{at.centroids[f], Eigen::Quaterniond(at.rotations[f]).normalized()}
                                           : sub.frames[k][new_of[f]];
      r.frames.push_back(std::move(poses));
      r.impactor_paths.push_back(std::move(sub.impactor_paths[k]));
      r.impactor_turns.push_back(std::move(sub.impactor_turns[k]));
    }
    for (PhaseRecord& ph : sub.phases) {
      std::size_t held = 0;
      for (std::size_t k = 0; k < clusters.size(); ++k) held += !involved[k];
      ph.summary += "; " + std::to_string(held) + " pieces at rest away from the strike held where they are";
      r.phases.push_back(std::move(ph));
    }
    for (PhaseSwitch& sw : sub.switches) r.switches.push_back(std::move(sw));
    for (std::string& note : sub.notes) r.notes.push_back(std::move(note));
    r.points = sub.points, r.bonds = sub.bonds, r.broken_bonds = sub.broken_bonds;
    r.pd_energy_error = sub.pd_energy_error, r.pd_energy = sub.pd_energy, r.pd_time_step = sub.pd_time_step;
    r.fastest_speed = sub.fastest_speed, r.ground_lift = std::max(r.ground_lift, sub.ground_lift);
    for (EventCluster& c : ended->clusters)
      for (std::uint32_t& f : c.members) f = old_of[f];
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      if (involved[k]) continue;
      EventCluster c;
      c.members = of_piece[k];
      c.rotation = at.rotations[c.members.front()];
      double mass = 0;
      for (std::uint32_t f : c.members) {
        c.placed.push_back(at.centroids[f]);
        c.velocity += frags[f].mass * at.velocities[f];
        mass += frags[f].mass;
      }
      c.velocity /= mass;
      c.angular_velocity = at.angular_velocities[c.members.front()];
      ended->clusters.push_back(std::move(c));
    }
    return ended;
  };
  std::optional<FlightEnd> struck;
  if (Status s = simulateRigidPhase(frags, clusters, balls, 0.0, cur, r, struck, progress); !s) return s;
  while (struck) {
    if (r.contact_time < 0) {
      r.contact_time = struck->contact.time;
      r.contact_point = struck->contact.point;
      r.contact_speed = struck->contact.speed;
    }
    ++r.refractures;
    if (Status s = cutStruck(*struck); !s) return s;
    const std::size_t before = clusters.size();
    auto ended = pdPhaseOfTheStruck(*struck);
    if (!ended) return ended.status();
    clusters = std::move(ended->clusters);
    markWhole(clusters);
    char text[200];
    std::snprintf(text, sizeof text, "struck at %.4f s (closing at %.3g m/s): to peridynamics, %zu pieces became %zu",
                  struck->end, struck->contact.speed, before, clusters.size());
    r.notes.push_back(text);
    if (Status s = simulateRigidPhase(frags, clusters, ended->balls, ended->end, cur, r, struck, progress,
                                      ended->impactor_turns);
        !s)
      return s;
  }
  if (r.frames.size() != frameCount(o)) return {ErrorCode::Degenerate, "internal: frames missing"};
  // The fragments body by body, each body's in the order it was given or cut into.
  std::vector<std::uint32_t> order, at(frags.size());
  for (const EventBody& body : cur.bodies) {
    r.body_fragments.push_back(body.members.size());
    for (std::uint32_t f : body.members) at[f] = std::uint32_t(order.size()), order.push_back(f);
  }
  auto reorder = [&](auto& list) {
    auto copy = list;
    for (std::size_t i = 0; i < order.size(); ++i) list[i] = copy[order[i]];
  };
  for (std::vector<Pose>& frame : r.frames) reorder(frame);
  reorder(r.final_pose);
  reorder(r.final_velocity);
  r.piece.assign(frags.size(), 0);
  for (const EventCluster& c : clusters) {
    std::uint32_t first = UINT32_MAX;
    for (std::uint32_t f : c.members) first = std::min(first, at[f]);
    for (std::uint32_t f : c.members) r.piece[at[f]] = first;
  }
  r.clusters = clusters.size();
  return r;
}

Result<EventResult> simulateEventHere(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                      const EventOptions& o, const Progress& progress) {
  const std::size_t n = fragments.size();
  if (n == 0) return {ErrorCode::InvalidArgument, "no fragments"};
  for (const EventFragment& f : fragments)
    if (!f.mesh || f.mesh->vertices.empty() || !(f.mass > 0) || !(f.volume > 0) || !f.centroid.allFinite())
      return {ErrorCode::InvalidArgument, "a fragment has no mesh or a non-positive mass"};
  if (Status bad = checkTimingAndMotion(o); !bad) return bad;
  if (auto s = validate(o.material); !s) return s;
  if (!o.bodies.empty()) return simulateWorld(fragments, o, progress);

  const Vec3 g = o.gravity;
  EventResult r;
  const std::size_t frame_count = frameCount(o);
  auto flight = [&](const Vec3& p, const Vec3& v, double t) -> Vec3 { return p + v * t + 0.5 * g * t * t; };
  r.wave_crossing = waveCrossing(object, o.material);

  // Phase 1: flight in closed form.
  auto flown = simulateFlight(fragments, object, o, r, progress);
  if (!flown) return flown.status();
  const bool pd = o.pd && r.contact_time >= 0;
  const double t_flight_end = flown->end;
  const Vec3 v_contact = flown->velocity;
  const std::vector<Vec3>& shifted = flown->centroids; // fragment centroids at the contact

  // State handed to the rigid phase: per cluster, its fragments placed by one rigid motion.
  std::vector<EventCluster> clusters;
  std::vector<DynamicSphere> balls_after;
  ImpactorTurns impactor_turns; // the thrown meshes', from one phase to the next
  double t_rigid = t_flight_end;
  r.piece.assign(n, 0);

  if (!pd) {
    r.phases.push_back({"peridynamics", false, 0, 0, 0, 0, -1, "", o.pd ? "nothing is hit" : "not requested"});
    EventCluster c;
    for (std::uint32_t f = 0; f < n; ++f) c.members.push_back(f);
    c.placed = shifted;
    c.velocity = v_contact;
    clusters.push_back(std::move(c));
    for (const EventImpactor& b : o.impactors) {
      balls_after.push_back(
          {flight(b.position, b.velocity, t_flight_end), b.velocity + g * t_flight_end, b.radius, 0, b.mass, {}, {}});
      balls_after.back().restitution = b.restitution;
    }
  } else {
    // Phase 2: peridynamics from the rigid motion at the contact.
    auto ended = simulatePdPhase(fragments, object, *flown, o, r, progress);
    if (!ended) return ended.status();
    clusters = std::move(ended->clusters);
    balls_after = std::move(ended->balls);
    impactor_turns = std::move(ended->impactor_turns);
    t_rigid = ended->end;
  }
  // Phase 3: rigid bodies, while there is time left and something to collide with; a piece struck
  // hard there goes back to peridynamics, with every other (secondary fracture).
  std::optional<FlightEnd> struck;
  if (Status s = simulateRigidPhase(fragments, clusters, balls_after, t_rigid, o, r, struck, progress, impactor_turns);
      !s)
    return s;
  while (struck) {
    ++r.refractures;
    const std::size_t before = clusters.size();
    auto ended = simulatePdPhase(fragments, object, *struck, o, r, progress);
    if (!ended) return ended.status();
    clusters = std::move(ended->clusters);
    balls_after = std::move(ended->balls);
    impactor_turns = std::move(ended->impactor_turns);
    t_rigid = ended->end;
    r.notes.push_back("struck again at " + std::to_string(struck->end) + " s: back to peridynamics, " +
                      std::to_string(before) + " pieces became " + std::to_string(clusters.size()));
    if (Status s =
            simulateRigidPhase(fragments, clusters, balls_after, t_rigid, o, r, struck, progress, impactor_turns);
        !s)
      return s;
  }
  for (const EventCluster& c : clusters)
    for (std::uint32_t f : c.members) r.piece[f] = c.members.front();
  r.clusters = clusters.size();
  if (r.frames.size() != frame_count) return {ErrorCode::Degenerate, "internal: frames missing"};
  return r;
}

} // namespace

Status simulateRigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                          std::span<const DynamicSphere> balls_after, double t_rigid, const EventOptions& o,
                          EventResult& r, const Progress& progress, const ImpactorTurns& turns) {
  return rigidPhase(fragments, clusters, balls_after, t_rigid, o, r, nullptr, progress, turns);
}

Status simulateRigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                          std::span<const DynamicSphere> balls_after, double t_rigid, const EventOptions& o,
                          EventResult& r, std::optional<FlightEnd>& struck, const Progress& progress,
                          const ImpactorTurns& turns) {
  return rigidPhase(fragments, clusters, balls_after, t_rigid, o, r, &struck, progress, turns);
}

namespace {

// The rigid step of a world with thrown meshes: a world has no closed-form first contact, and a mesh
// that moves more than kThrownTravelOfSize of the smaller of its own size and the thinnest whole body's
// in one step sinks into what it meets so deep that the contact pushes it out sideways (a 4 cm brick at
// 10 m/s passed over a 5 cm cube at 1/240 s). The options' step, divided by the fewest whole numbers
// up to kMostThrownDivisions that keep each thrown mesh within it at its speed when the phase begins.
constexpr double kThrownTravelOfSize = 0.5;
constexpr double kMostThrownDivisions = 16;
double thrownStep(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                  std::span<const DynamicSphere> balls, const EventOptions& o) {
  if (o.bodies.empty()) return o.rigid_step;
  double thinnest = HUGE_VAL;
  for (const EventCluster& c : clusters) {
    if (!(c.strike_speed > 0)) continue; // (a piece of a broken body: its debris is met as it comes)
    mesh::Aabb box;
    for (std::uint32_t f : c.members)
      for (const Vec3& p : fragments[f].mesh->vertices) box.extend(p);
    thinnest = std::min(thinnest, box.extent().minCoeff());
  }
  double divisions = 1;
  for (std::size_t k = 0; k < balls.size() && k < o.impactors.size(); ++k) {
    if (!o.impactors[k].mesh) continue;
    const double size = std::min(thinnest, mesh::vertexBounds(*o.impactors[k].mesh).extent().minCoeff());
    const double travel = balls[k].velocity.norm() * o.rigid_step;
    if (size > 0 && travel > kThrownTravelOfSize * size)
      divisions = std::max(divisions, std::min(kMostThrownDivisions, std::ceil(travel / (kThrownTravelOfSize * size))));
  }
  return o.rigid_step / divisions;
}

// The rigid phase; with `struck`, watching for strikes (simulateRigidPhase's second overload).
Status rigidPhase(std::span<const EventFragment> fragments, std::span<const EventCluster> clusters,
                  std::span<const DynamicSphere> balls_after, double t_rigid, const EventOptions& o, EventResult& r,
                  std::optional<FlightEnd>* struck_out, const Progress& progress, const ImpactorTurns& turns) {
  std::optional<FlightEnd> never;
  std::optional<FlightEnd>& struck = struck_out ? *struck_out : never;
  struck.reset();
  const std::size_t n = fragments.size();
  std::vector<char> seen(n, 0);
  for (const EventCluster& c : clusters) {
    if (c.members.empty() || c.placed.size() != c.members.size())
      return {ErrorCode::InvalidArgument, "a cluster without members, or without a place for each"};
    for (std::uint32_t f : c.members) {
      if (f >= n || seen[f]) return {ErrorCode::InvalidArgument, "a cluster's fragment does not exist or is in two"};
      seen[f] = 1;
    }
  }
  if (std::find(seen.begin(), seen.end(), 0) != seen.end())
    return {ErrorCode::InvalidArgument, "a fragment is in no cluster"};
  if (Status bad = checkTimingAndMotion(o); !bad) return bad;
  if (!std::isfinite(t_rigid)) return {ErrorCode::InvalidArgument, "the rigid phase's start is not finite"};
  const Vec3 u = o.up.normalized();
  const Vec3 g = o.gravity;
  const std::size_t frame_count = frameCount(o);
  auto frameTime = [&](std::size_t k) { return double(k) / o.frame_rate; };
  auto flight = [&](const Vec3& p, const Vec3& v, double t) -> Vec3 { return p + v * t + 0.5 * g * t * t; };
  std::size_t next_frame = r.frames.size();
  // The object's box: that of its fragments at time 0; in a world, the largest body's (the tolerances
  // and the error are of an object's size, not of the room the bodies stand in).
  mesh::Aabb box;
  if (o.bodies.empty()) {
    for (const EventFragment& f : fragments)
      for (const Vec3& p : f.mesh->vertices) box.extend(p);
  } else {
    for (const EventBody& body : o.bodies) {
      mesh::Aabb own;
      for (std::uint32_t f : body.members)
        if (f < n)
          for (const Vec3& p : fragments[f].mesh->vertices) own.extend(p);
      if (own.diagonal() > box.diagonal()) box = own;
    }
  }
  auto t0 = Clock::now();
  std::vector<Vec3> body_centroid(clusters.size());
  std::vector<Pose> last(n);
  std::vector<Vec3> last_v(n, Vec3::Zero());
  // (The bodies of a world can strike each other; the pieces of one object fly apart.)
  const bool rigid = t_rigid < o.duration && (o.ground || !o.impactors.empty() || !o.colliders.empty() ||
                                              (!o.bodies.empty() && clusters.size() > 1));
  if (!rigid) {
    // Nothing left to hit (or no time left): the pieces fly on from the switch in closed form.
    for (; next_frame < frame_count; ++next_frame) {
      const double dt = frameTime(next_frame) - t_rigid;
      std::vector<Pose> poses(n);
      for (const EventCluster& c : clusters)
        for (std::size_t k = 0; k < c.members.size(); ++k) {
          poses[c.members[k]].position = flight(c.placed[k], c.velocity, dt);
          poses[c.members[k]].rotation = Eigen::Quaterniond(c.rotation);
        }
      r.frames.push_back(std::move(poses));
      r.impactor_paths.emplace_back();
      for (const DynamicSphere& b : balls_after) r.impactor_paths.back().push_back(flight(b.center, b.velocity, dt));
      r.impactor_turns.emplace_back();
      for (std::size_t k = 0; k < balls_after.size(); ++k)
        r.impactor_turns.back().push_back(Eigen::Quaterniond(turns.turnOf(k)).normalized());
    }
    last = r.frames.back();
    const double dt = frameTime(frame_count - 1) - t_rigid;
    for (const EventCluster& c : clusters)
      for (std::uint32_t f : c.members) last_v[f] = c.velocity + g * std::max(dt, 0.0);
    // An object standing untouched (or pieces that stopped before the end) is at rest.
    r.at_rest = std::all_of(last_v.begin(), last_v.end(), [&](const Vec3& v) { return v.norm() < o.rest_speed; });
    if (r.at_rest) r.rest_time = r.contact_time < 0 ? 0.0 : t_rigid;
    r.phases.push_back({"rigid", false, 0, 0, 0, 0, -1, "", "nothing left to collide with"});
  } else {
    RigidWorldOptions wo;
    wo.gravity = g;
    if (o.ground) wo.ground = RigidGround{u, o.ground->height, o.ground->friction, o.ground->restitution};
    wo.step = thrownStep(fragments, clusters, balls_after, o);
    wo.rest_speed = o.rest_speed;
    for (const EventCollider& c : o.colliders) {
      if (!c.mesh) return {ErrorCode::InvalidArgument, "a static collider has no mesh"};
      RigidStaticMesh sm;
      sm.vertices = c.mesh->vertices;
      sm.triangles.assign(c.mesh->triangles.begin(), c.mesh->triangles.end());
      sm.friction = c.friction;
      sm.restitution = c.restitution;
      wo.meshes.push_back(std::move(sm));
    }
    auto made = RigidWorld::create(wo);
    if (!made) return made.status();
    RigidWorld world = std::move(made).value();
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      const EventCluster& c = clusters[k];
      const Lump l = lump(fragments, c.members, c.placed, c.rotation);
      RigidBodySpec spec;
      spec.mass = l.mass;
      spec.centroid = l.centroid;
      spec.inertia = l.inertia;
      spec.velocity = c.velocity;
      spec.angular_velocity = c.angular_velocity;
      spec.friction = o.ground ? o.ground->friction : 0.5;
      spec.restitution = o.ground ? o.ground->restitution : 0.2;
      for (std::size_t j = 0; j < c.members.size(); ++j) {
        std::vector<Vec3> hull;
        const EventFragment& fr = fragments[c.members[j]];
        for (const Vec3& p : fr.mesh->vertices) hull.push_back(c.rotation * (p - fr.centroid) + c.placed[j]);
        spec.hulls.push_back(std::move(hull));
      }
      auto added = world.addBody(spec);
      if (!added)
        return Status(added.status().code(),
                      "fragment " + std::to_string(c.members.front()) + ": " + added.status().message());
      body_centroid[k] = l.centroid;
    }
    // The impactors in their order: balls, and meshes as bodies of their convex hulls, whose paths
    // follow their points (`offset`: from the body's centroid to its point, body axes at the start).
    std::vector<Vec3> offset(balls_after.size(), Vec3::Zero());
    for (std::size_t k = 0; k < balls_after.size(); ++k) {
      const DynamicSphere& b = balls_after[k];
      const mesh::TriangleMesh* shape = k < o.impactors.size() ? o.impactors[k].mesh : nullptr;
      if (!shape) {
        if (auto s = world.addSphere(b.radius, b.mass, b.center, b.velocity, 0.5, b.restitution); !s) return s.status();
        continue;
      }
      // (Turned as it came: the phases before may have spun it.)
      mesh::TriangleMesh placed = *shape;
      const Eigen::Matrix3d turn = turns.turnOf(k);
      for (Vec3& v : placed.vertices) v = b.center + turn * (v - o.impactors[k].position);
      RigidBodySpec spec;
      spec.mass = b.mass;
      spec.velocity = b.velocity;
      spec.angular_velocity = turns.spinOf(k);
      spec.friction = o.ground ? o.ground->friction : 0.5;
      spec.restitution = b.restitution;
      spec.hulls.push_back(convexHullCorners(placed.vertices));
      // Its inertia: of the mesh filled at its mass where it is closed, else of its box.
      auto mp = mesh::massProperties(placed, 1.0);
      if (mp && mp->volume > 0) {
        spec.centroid = mp->centroid;
        spec.inertia = mp->inertia * (b.mass / mp->mass);
      } else {
        const mesh::Aabb bb = mesh::vertexBounds(placed);
        const Vec3 e = bb.extent().cwiseMax(Vec3::Constant(1e-6 * bb.diagonal()));
        spec.centroid = bb.center();
        spec.inertia =
            (b.mass / 12.0 *
             Vec3(e.y() * e.y() + e.z() * e.z(), e.x() * e.x() + e.z() * e.z(), e.x() * e.x() + e.y() * e.y()))
                .asDiagonal();
      }
      offset[k] = b.center - spec.centroid;
      auto added = world.addBody(spec);
      if (!added)
        return Status(added.status().code(), "impactor " + std::to_string(k) + ": " + added.status().message());
    }
    // Each cluster's home: its centroid in the unbroken object, where no two fragments overlap.
    std::vector<Pose> homes(clusters.size());
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      std::vector<Vec3> at_rest;
      for (std::uint32_t f : clusters[k].members) at_rest.push_back(fragments[f].centroid);
      homes[k] = {lump(fragments, clusters[k].members, at_rest, Eigen::Matrix3d::Identity()).centroid,
                  Eigen::Quaterniond(clusters[k].rotation)};
    }
    // (In a world, only the pieces of one body were ever fitted together.)
    std::vector<std::uint32_t> groups;
    if (!o.bodies.empty()) {
      std::vector<std::uint32_t> body_of(n, 0);
      for (std::size_t b = 0; b < o.bodies.size(); ++b)
        for (std::uint32_t f : o.bodies[b].members)
          if (f < n) body_of[f] = std::uint32_t(b);
      for (const EventCluster& c : clusters) groups.push_back(body_of[c.members.front()]);
    }
    const RigidWorld::Separation sep = world.separate(o.overlap_tolerance * box.diagonal(), 60, homes, 10, groups);
    r.separation = sep.largest_move;
    r.overlap_left = sep.deepest_left;
    // Where the bodies moved, the pieces' poses come from the world from here on: place() reads them.
    auto place = [&]() {
      for (std::size_t k = 0; k < clusters.size(); ++k) {
        const Pose p = world.pose(k);
        const Vec3 w = world.angularVelocity(k), vb = world.velocity(k);
        const EventCluster& c = clusters[k];
        for (std::size_t j = 0; j < c.members.size(); ++j) {
          const Vec3 arm = p.rotation * (c.placed[j] - body_centroid[k]);
          last[c.members[j]].position = p.position + arm;
          last[c.members[j]].rotation = (p.rotation * Eigen::Quaterniond(c.rotation)).normalized();
          last_v[c.members[j]] = vb + w.cross(arm);
        }
      }
    };
    // The pieces (not the impactors, which may roll on long after) at rest.
    auto allAtRest = [&]() {
      for (std::size_t k = 0; k < clusters.size(); ++k)
        if (!world.atRest(k)) return false;
      return true;
    };
    std::size_t steps = 0;
    double t = t_rigid;
    // Secondary fracture: the pieces of two or more fragments are watched for a strike, and every
    // body's state before each step is kept to go back to.
    // Each cluster's strike speed (0: not watched): its own, else the options' refracture speed.
    std::vector<double> strike(clusters.size(), 0.0);
    // (A whole body of a world, not yet cut, is one fragment with its own strike speed.)
    for (std::size_t k = 0; k < clusters.size(); ++k)
      if (clusters[k].members.size() > 1 || clusters[k].strike_speed > 0)
        strike[k] = clusters[k].strike_speed > 0        ? clusters[k].strike_speed
                    : clusters[k].refracture_speed >= 0 ? clusters[k].refracture_speed
                                                        : o.refracture_speed;
    const bool watch = struck_out && r.refractures < o.max_refractures + o.bodies.size() &&
                       std::any_of(strike.begin(), strike.end(), [](double v) { return v > 0; });
    std::vector<Pose> pose_before(watch ? world.bodies() : 0);
    std::vector<Vec3> v_before(pose_before.size()), w_before(pose_before.size());
    std::string struck_by;
    while (next_frame < frame_count) {
      if (frameTime(next_frame) <= t + 1e-12) {
        place();
        r.frames.push_back(last);
        r.impactor_paths.emplace_back();
        r.impactor_turns.emplace_back();
        for (std::size_t k = clusters.size(); k < world.bodies(); ++k) {
          const Pose p = world.pose(k);
          r.impactor_paths.back().push_back(p.position + p.rotation * offset[k - clusters.size()]);
          r.impactor_turns.back().push_back(
              Eigen::Quaterniond(p.rotation.toRotationMatrix() * turns.turnOf(k - clusters.size())).normalized());
        }
        ++next_frame;
        continue;
      }
      // Everything asleep: nothing moves again (nothing is left to wake it), so the remaining frames
      // repeat the last poses without stepping.
      bool sleeping = true;
      for (std::size_t k = 0; k < world.bodies() && sleeping; ++k) sleeping = world.asleep(k);
      if (sleeping) {
        t = frameTime(next_frame);
        continue;
      }
      for (std::size_t k = 0; k < pose_before.size(); ++k)
        pose_before[k] = world.pose(k), v_before[k] = world.velocity(k), w_before[k] = world.angularVelocity(k);
      world.step();
      ++steps;
      t = t_rigid + world.time();
      if (watch) {
        // A strike: a contact the solver pushed on, on a piece of two or more fragments, closing
        // faster than refracture_speed at its point as the bodies moved before the step.
        std::size_t hit = clusters.size();
        double jump = 0;
        RigidWorld::Contact strike_contact; // (a copy: contacts() returns a temporary list)
        auto pointVelocity = [&](int e, const Vec3& at) -> Vec3 {
          if (e < 0) return Vec3::Zero(); // the ground or a static mesh
          const auto k = std::size_t(e);
          return v_before[k] + w_before[k].cross(at - pose_before[k].position);
        };
        for (const RigidWorld::Contact& c : world.contacts()) {
          auto watched = [&](int e) {
            return e >= 0 && std::size_t(e) < clusters.size() ? strike[std::size_t(e)] : 0.0;
          };
          const double a_speed = watched(c.a), b_speed = watched(c.b);
          if (!(a_speed > 0) && !(b_speed > 0)) continue;
          const double closing = (pointVelocity(c.b, c.point) - pointVelocity(c.a, c.point)).dot(c.normal);
          if (closing <= jump) continue;
          // The piece struck: the one whose strike speed the contact exceeds (the first, if both).
          if (a_speed > 0 && closing > a_speed)
            hit = std::size_t(c.a), jump = closing, strike_contact = c;
          else if (b_speed > 0 && closing > b_speed)
            hit = std::size_t(c.b), jump = closing, strike_contact = c;
        }
        if (hit < clusters.size()) {
          // Back to the step's start: every piece as it was, each fragment placed by its piece's pose.
          FlightEnd back;
          back.end = t - wo.step;
          back.centroids.resize(n);
          back.rotations.resize(n);
          back.velocities.resize(n);
          back.angular_velocities.resize(n);
          back.piece.resize(n);
          for (std::size_t k = 0; k < clusters.size(); ++k) {
            const EventCluster& c = clusters[k];
            for (std::size_t j = 0; j < c.members.size(); ++j) {
              const std::uint32_t f = c.members[j];
              const Vec3 arm = pose_before[k].rotation * (c.placed[j] - body_centroid[k]);
              back.centroids[f] = pose_before[k].position + arm;
              back.rotations[f] = pose_before[k].rotation.toRotationMatrix() * c.rotation;
              back.velocities[f] = v_before[k] + w_before[k].cross(arm);
              back.angular_velocities[f] = w_before[k];
              back.piece[f] = std::uint32_t(k);
            }
          }
          for (std::size_t b = 0; b < balls_after.size(); ++b) {
            DynamicSphere ball = balls_after[b];
            const Pose& p = pose_before[clusters.size() + b];
            // (A mesh's point, which its path follows, moved and turned with its body; its centroid's
            // velocity, which carries its momentum; its turn since time 0 and its spin.)
            ball.center = p.position + p.rotation * offset[b];
            ball.velocity = v_before[clusters.size() + b];
            ball.touch.clear();
            ball.touches.clear();
            back.balls.push_back(std::move(ball));
            back.impactor_turns.turn.push_back(p.rotation.toRotationMatrix() * turns.turnOf(b));
            back.impactor_turns.spin.push_back(w_before[clusters.size() + b]);
          }
          back.velocity = v_before[hit];
          back.struck_pieces = {std::uint32_t(hit)};
          const int other = strike_contact.a == int(hit) ? strike_contact.b : strike_contact.a;
          if (other >= 0 && std::size_t(other) < clusters.size()) back.struck_pieces.push_back(std::uint32_t(other));
          back.contact.time = t - wo.step;
          back.contact.point = strike_contact.point;
          back.contact.speed = jump;
          // (The contact's normal points from b toward a.)
          back.contact.normal = strike_contact.a == int(hit) ? Vec3(-strike_contact.normal) : strike_contact.normal;
          // The strike came within the step: the PD phase runs over it (and a quarter step more), then
          // until it is quiet (no bond broken for quiet_crossings, the stored energy down from its
          // peak). Two steps' hold had each return's phase run 8 ms of steps of 0.4 µs for a glass.
          back.hold = 1.25 * wo.step;
          struck = std::move(back);
          char text[200];
          std::snprintf(text, sizeof text,
                        "; until a piece of %zu fragments was struck at %.4f s (closing at %.3g m/s)",
                        clusters[hit].members.size(), t - wo.step, jump);
          struck_by = text;
          t -= wo.step;
          break;
        }
      }
      if (allAtRest()) {
        if (r.rest_time < 0) r.rest_time = t;
      } else {
        r.rest_time = -1;
      }
      if (!reportPhase(progress, "rigid", (t - t_rigid) / (o.duration - t_rigid))) return cancelledIn("rigid");
    }
    if (struck) {
      // The phase ends at the step before the strike: the PD phase takes it from there.
      PhaseRecord ph{"rigid, until struck", true, t_rigid, t, since(t0), steps, -1, "", ""};
      ph.summary = std::to_string(clusters.size()) + " bodies, " + std::to_string(steps) + " steps" + struck_by;
      r.phases.push_back(ph);
      return Status::ok();
    }
    place();
    r.at_rest = allAtRest();
    // Its error: the deepest any piece ends in the ground or in a closed static collider (by its
    // signed distance, within a tenth of the object's size of its surface), relative to the
    // object's size. An open collider has no inside to end in.
    double sink = 0;
    if (o.ground)
      for (std::size_t f = 0; f < n; ++f)
        for (const Vec3& p : fragments[f].mesh->vertices)
          sink = std::max(sink,
                          o.ground->height - u.dot(last[f].rotation * (p - fragments[f].centroid) + last[f].position));
    std::size_t closed_colliders = 0;
    mesh::Aabb ends; // every fragment's vertices where they end, made once for the closed colliders
    std::vector<Vec3> at;
    for (const EventCollider& c : o.colliders) {
      if (!c.mesh || !mesh::edgeTopology(*c.mesh).closed) continue;
      if (at.empty())
        for (std::size_t f = 0; f < n; ++f)
          for (const Vec3& p : fragments[f].mesh->vertices) {
            at.push_back(last[f].rotation * (p - fragments[f].centroid) + last[f].position);
            ends.extend(at.back());
          }
      const double voxel = box.diagonal() / kColliderVoxelsPerDiagonal;
      auto field = colliderField(*c.mesh, ends, voxel, std::max(0.1 * box.diagonal(), 4 * voxel));
      if (!field) return field.status();
      ++closed_colliders;
      if (!field->has_value()) continue;
      // Each vertex's depth into its own slot, then the largest: the same in any order.
      std::vector<double> depth(at.size(), 0);
      tbb::parallel_for(std::size_t(0), at.size(), [&](std::size_t i) {
        Vec3 g;
        depth[i] = std::max(0.0, -(*field)->signedDistance(at[i], g));
      });
      for (double d : depth) sink = std::max(sink, d);
    }
    const bool measured = o.ground || closed_colliders > 0;
    PhaseRecord ph{"rigid",
                   true,
                   t_rigid,
                   o.duration,
                   since(t0),
                   steps,
                   measured ? sink / box.diagonal() : -1.0,
                   measured ? std::string(o.ground ? "deepest penetration into the ground" : "deepest penetration") +
                                  (closed_colliders ? " or a closed static collider" : "") +
                                  " at the end / the object's size"
                            : "",
                   ""};
    ph.summary = std::to_string(clusters.size()) + " bodies" +
                 (balls_after.empty() ? "" : " and " + std::to_string(balls_after.size()) + " spheres") + ", " +
                 std::to_string(steps) + " steps of " + std::to_string(wo.step) + " s; " +
                 (r.at_rest ? "all pieces at rest from " + std::to_string(r.rest_time) + " s"
                            : "pieces still moving at the end") +
                 "; still bodies fixed " + std::to_string(world.sleepCounts().fixings) + " times, freed " +
                 std::to_string(world.sleepCounts().freeings) + " times by motion near them" +
                 "; overlaps at the start undone by moving bodies up to " + std::to_string(r.separation) + " m (" +
                 std::to_string(sep.passes) + " passes, " + std::to_string(r.overlap_left) + " m left)";
    r.phases.push_back(ph);
  }
  r.final_pose = last;
  r.final_velocity = last_v;
  return Status::ok();
}

} // namespace

Result<EventResult> simulateEvent(std::span<const EventFragment> fragments, const mesh::TriangleMesh& object,
                                  const EventOptions& options, const Progress& progress) {
  if (options.threads < 0) return {ErrorCode::InvalidArgument, "a negative thread count"};
  if (options.threads == 0) return simulateEventHere(fragments, object, options, progress);
  tbb::task_arena arena(options.threads);
  return arena.execute([&] { return simulateEventHere(fragments, object, options, progress); });
}

} // namespace cleave::sim

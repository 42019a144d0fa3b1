#include <cleave/sim/pd_solver.hpp>

#include "point_grid.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <unordered_map>

namespace cleave::sim {

namespace {

template <class F> void forPoints(std::size_t n, F&& f) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) f(i);
  });
}

} // namespace

Result<PdSolver> PdSolver::create(MaterialPoints points, BondNetwork bonds, const PmbConstants& pmb, double density,
                                  const SolverOptions& options) {
  const std::size_t n = points.size();
  if (points.volume.size() != n || points.fragment.size() != n || bonds.offset.size() != n + 1)
    return {ErrorCode::InvalidArgument, "points and bonds do not match"};
  if (!(pmb.micromodulus > 0) || !(pmb.critical_stretch > 0) || !(density > 0) || !std::isfinite(pmb.micromodulus))
    return {ErrorCode::InvalidArgument, "micromodulus, critical stretch and density must be positive"};
  if (!(options.safety > 0 && options.safety <= 1) || !(options.max_move_fraction > 0))
    return {ErrorCode::InvalidArgument, "safety must be in (0, 1] and the move fraction positive"};
  PdSolver s;
  s.points_ = std::move(points);
  s.bonds_ = std::move(bonds);
  s.pmb_ = pmb;
  s.density_ = density;
  s.options_ = options;
  s.x_ = s.points_.position;
  s.v_.assign(n, Vec3::Zero());
  s.a_.assign(n, Vec3::Zero());
  s.mass_.resize(n);
  s.s0_.assign(n, pmb.critical_stretch);
  s.s_min_.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) s.mass_[i] = density * s.points_.volume[i];
  // Stable step: safety · min_i sqrt(2ρ / Σ_j λ V_j c / |ξ|).
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) {
    double k = 0;
    for (std::uint32_t e = s.bonds_.offset[i]; e < s.bonds_.offset[i + 1]; ++e) {
      const std::uint32_t j = s.bonds_.neighbour[e];
      const double r0 = (s.points_.position[j] - s.points_.position[i]).norm();
      k += partialVolume(r0, s.bonds_.horizon, s.bonds_.spacing) * s.points_.volume[j] * pmb.micromodulus / r0;
    }
    worst = std::max(worst, k);
  }
  s.stable_dt_ = worst > 0 ? options.safety * std::sqrt(2 * density / worst) : std::numeric_limits<double>::infinity();
  if (options.time_step > 0 && options.time_step > s.stable_dt_) {
    char text[200];
    std::snprintf(text, sizeof text, "time step %.6g s exceeds the stable step %.6g s (safety %.3g)", options.time_step,
                  s.stable_dt_, options.safety);
    if (!options.clamp_time_step) return {ErrorCode::InvalidArgument, text};
    s.warnings_.push_back(std::string(text) + "; clamped to the stable step");
    s.options_.time_step = s.stable_dt_;
  }
  s.f_ext_.assign(n, Vec3::Zero());
  for (const DynamicSphere& d : options.spheres)
    if (!(d.radius > 0) || !(d.mass > 0) || !(d.stiffness > 0) || !d.center.allFinite() || !d.velocity.allFinite())
      return {ErrorCode::InvalidArgument, "a dynamic sphere needs a positive radius, mass and stiffness"};
  s.spheres_ = options.spheres;
  s.sphere_force_.assign(s.spheres_.size(), Vec3::Zero());
  s.computeForces(false);
  return s;
}

double PdSolver::timeStep() const {
  double dt = options_.time_step > 0 ? options_.time_step : stable_dt_;
  double vmax = 0;
  for (const Vec3& v : v_) vmax = std::max(vmax, v.norm());
  if (vmax > 0 && points_.spacing > 0) dt = std::min(dt, options_.max_move_fraction * points_.spacing / vmax);
  return dt;
}

// Bond forces from the intact bonds at the current positions, then (when asked) the breaking check
// against each point's critical stretch of the previous step, then the new critical stretches: the
// order of LAMMPS's pair peri/pmb, so a bond still pulls in the step it breaks.
void PdSolver::computeForces(bool break_bonds) {
  const double c = pmb_.micromodulus;
  const std::size_t n = x_.size();
  std::vector<double> released(n, 0);
  std::vector<std::size_t> count(n, 0);
  forPoints(n, [&](std::size_t i) {
    Vec3 f = Vec3::Zero();
    double s_min = std::numeric_limits<double>::infinity();
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      const float scale = bonds_.s0_scale[e];
      if (scale < 0) continue;
      const std::uint32_t j = bonds_.neighbour[e];
      const double r0 = (points_.position[j] - points_.position[i]).norm();
      const Vec3 d = x_[j] - x_[i];
      const double r = d.norm();
      const double s = (r - r0) / r0;
      const double lambda = partialVolume(r0, bonds_.horizon, bonds_.spacing);
      if (r > 0) f += (c * s * lambda * points_.volume[j] * points_.volume[i] / r) * d;
      s_min = std::min(s_min, s);
      // The same test from both ends (s, the draw and min(s0_i, s0_j) are symmetric).
      if (break_bonds && !std::isinf(scale) && s > double(scale) * std::min(s0_[i], s0_[j])) {
        bonds_.s0_scale[e] = -1;
        released[i] += 0.25 * c * lambda * s * s * r0 * points_.volume[i] * points_.volume[j];
        ++count[i];
      }
    }
    a_[i] = f;
    s_min_[i] = std::isfinite(s_min) ? s_min : 0;
  });
  for (std::size_t i = 0; i < n; ++i) released_ += released[i], broken_ += count[i];
  const double s00 = pmb_.critical_stretch, alpha = options_.alpha;
  forPoints(n, [&](std::size_t i) {
    s0_[i] = options_.strengthening == Strengthening::Paper ? s00 - alpha * std::min(0.0, s_min_[i])
                                                            : s00 - alpha * s_min_[i];
  });
  if (options_.contact) contactForces();
  // Indenters at the current time, the ground, and gravity.
  const double t = time_;
  const double kg = groundStiffness();
  // Each point's push from each dynamic sphere, kept so the spheres' reactions are its sum.
  std::vector<Vec3> push(spheres_.size() * n, Vec3::Zero());
  forPoints(n, [&](std::size_t i) {
    Vec3 fe = mass_[i] * options_.gravity;
    if (options_.ground) {
      const double depth = options_.ground->offset - options_.ground->normal.dot(x_[i]);
      if (depth > 0) fe += (kg * depth * points_.volume[i]) * options_.ground->normal;
    }
    for (const Indenter& ind : options_.indenters) {
      const Vec3 d = x_[i] - (ind.center + t * ind.velocity);
      const double r = d.norm();
      if (r < ind.radius && r > 0) {
        const double dr = ind.radius - r;
        fe += (ind.stiffness * dr * dr * points_.volume[i] / r) * d;
      }
    }
    for (std::size_t k = 0; k < spheres_.size(); ++k) {
      const DynamicSphere& sp = spheres_[k];
      const Vec3 d = x_[i] - sp.center;
      const double r = d.norm();
      if (r < sp.radius && r > 0) {
        const double dr = sp.radius - r;
        push[k * n + i] = (sp.stiffness * dr * dr * points_.volume[i] / r) * d;
        a_[i] += push[k * n + i]; // internal to the system: not external work
      }
    }
    a_[i] = (a_[i] + fe) / mass_[i];
    // The ground is conservative (its energy is counted apart); the rest is external work.
    if (options_.ground) {
      const double depth = options_.ground->offset - options_.ground->normal.dot(x_[i]);
      if (depth > 0) fe -= (kg * depth * points_.volume[i]) * options_.ground->normal;
    }
    f_ext_[i] = fe;
  });
  // Reactions on the dynamic spheres: summed over points in index order (deterministic).
  for (std::size_t k = 0; k < spheres_.size(); ++k) {
    Vec3 total = Vec3::Zero();
    for (std::size_t i = 0; i < n; ++i) total -= push[k * n + i];
    sphere_force_[k] = total;
  }
}

// Pairs nearer than min(0.9 r0, 1.35 h), found on a grid of cell 1.35 h at the current positions.
void PdSolver::contactForces() {
  const std::size_t n = x_.size();
  const double h = points_.spacing, reach = 1.35 * h, c = pmb_.micromodulus;
  if (!(h > 0) || n < 2) return;
  const detail::PointGrid grid(x_, reach);
  const double delta = bonds_.horizon, reach2 = reach * reach;
  forPoints(n, [&](std::size_t i) {
    Vec3 f = Vec3::Zero();
    grid.forNear(x_[i], [&](std::uint32_t j) {
      if (j == i) return;
      const Vec3 d = x_[i] - x_[j];
      const double r2 = d.squaredNorm();
      if (r2 >= reach2) return;
      const double r0 = (points_.position[i] - points_.position[j]).norm();
      const double dij = std::min(0.9 * r0, reach);
      if (r2 >= dij * dij || !(r2 > 0)) return;
      if (!options_.contact_bonded_pairs) {
        const auto* row = &bonds_.neighbour[bonds_.offset[i]];
        const auto len = bonds_.offset[i + 1] - bonds_.offset[i];
        const auto at = std::lower_bound(row, row + len, j) - row;
        if (at < std::ptrdiff_t(len) && row[at] == j && bonds_.s0_scale[bonds_.offset[i] + at] >= 0) return;
      }
      const double r = std::sqrt(r2);
      f += (15.0 * c * points_.volume[j] * points_.volume[i] * (dij - r) / (delta * r)) * d;
    });
    a_[i] += f;
  });
}

Status PdSolver::step(std::size_t n, const std::function<bool(std::size_t, std::size_t)>& progress) {
  if (steps_ == 0) {
    // The reference of the energy balance: the state the caller set up (velocities included).
    double kinetic = 0;
    for (std::size_t i = 0; i < x_.size(); ++i) kinetic += 0.5 * mass_[i] * v_[i].squaredNorm();
    for (const DynamicSphere& sp : spheres_) kinetic += 0.5 * sp.mass * sp.velocity.squaredNorm();
    initial_energy_ = kinetic + elasticEnergy() + contactEnergy() + groundEnergy() + sphereEnergy();
  }
  for (std::size_t k = 0; k < n; ++k) {
    if (progress && !progress(k, n)) return Status::ok();
    const double dt = timeStep();
    // External forces' work over the drift (gravity exactly, indenters to first order).
    std::vector<double> work(x_.size(), 0);
    forPoints(x_.size(), [&](std::size_t i) {
      v_[i] += 0.5 * dt * a_[i];
      const Vec3 dx = dt * v_[i];
      x_[i] += dx;
      work[i] = f_ext_[i].dot(dx);
    });
    for (double w : work) external_work_ += w;
    for (std::size_t k = 0; k < spheres_.size(); ++k) {
      spheres_[k].velocity += (0.5 * dt / spheres_[k].mass) * sphere_force_[k];
      spheres_[k].center += dt * spheres_[k].velocity;
    }
    time_ += dt;
    ++steps_;
    computeForces(true);
    forPoints(x_.size(), [&](std::size_t i) { v_[i] += 0.5 * dt * a_[i]; });
    for (std::size_t k = 0; k < spheres_.size(); ++k)
      spheres_[k].velocity += (0.5 * dt / spheres_[k].mass) * sphere_force_[k];
    for (const Vec3& p : x_)
      if (!p.allFinite()) return {ErrorCode::NonFiniteInput, "the simulation diverged (a position is not finite)"};
  }
  return Status::ok();
}

double PdSolver::elasticEnergy() const {
  const double c = pmb_.micromodulus;
  std::vector<double> w(x_.size(), 0);
  forPoints(x_.size(), [&](std::size_t i) {
    double sum = 0;
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      if (bonds_.s0_scale[e] < 0) continue;
      const std::uint32_t j = bonds_.neighbour[e];
      const double r0 = (points_.position[j] - points_.position[i]).norm();
      const double s = ((x_[j] - x_[i]).norm() - r0) / r0;
      sum += 0.25 * c * partialVolume(r0, bonds_.horizon, bonds_.spacing) * s * s * r0 * points_.volume[i] *
             points_.volume[j];
    }
    w[i] = sum;
  });
  double total = 0;
  for (double x : w) total += x;
  return total;
}

double PdSolver::contactEnergy() const {
  if (!options_.contact) return 0;
  // ½ · 15 c V_i V_j (d − r)² / (2δ) per directed pair: the potential whose gradient is the contact force.
  // Brute force over bonded neighbours and near pairs is O(N²) in the worst case; use the bonds' rows,
  // which hold every pair within the horizon at rest, plus nothing else (an estimate once points travel).
  const double h = points_.spacing, reach = 1.35 * h, c = pmb_.micromodulus, delta = bonds_.horizon;
  double total = 0;
  for (std::size_t i = 0; i < x_.size(); ++i)
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      const std::uint32_t j = bonds_.neighbour[e];
      const double r = (x_[i] - x_[j]).norm();
      const double dij = std::min(0.9 * (points_.position[i] - points_.position[j]).norm(), reach);
      if (r < dij)
        total += 0.5 * 15.0 * c * points_.volume[i] * points_.volume[j] * (dij - r) * (dij - r) / (2 * delta);
    }
  return total;
}

double PdSolver::groundStiffness() const {
  if (!options_.ground) return 0;
  if (options_.ground->stiffness > 0) return options_.ground->stiffness;
  const double h = points_.spacing;
  return 15.0 * pmb_.micromodulus * h * h * h / bonds_.horizon;
}

double PdSolver::groundEnergy() const {
  if (!options_.ground) return 0;
  const double kg = groundStiffness();
  double total = 0;
  for (std::size_t i = 0; i < x_.size(); ++i) {
    const double depth = options_.ground->offset - options_.ground->normal.dot(x_[i]);
    if (depth > 0) total += 0.5 * kg * depth * depth * points_.volume[i];
  }
  return total;
}

std::vector<std::uint32_t> PdSolver::fragmentGroups() const {
  std::uint32_t count = 0;
  for (std::uint32_t f : points_.fragment) count = std::max(count, f + 1);
  std::vector<std::uint32_t> parent(count);
  for (std::uint32_t f = 0; f < count; ++f) parent[f] = f;
  auto find = [&](std::uint32_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  for (std::size_t i = 0; i < x_.size(); ++i)
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      if (bonds_.s0_scale[e] < 0) continue;
      const std::uint32_t a = find(points_.fragment[i]), b = find(points_.fragment[bonds_.neighbour[e]]);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  for (std::uint32_t f = 0; f < count; ++f) parent[f] = find(f);
  return parent;
}

double PdSolver::sphereEnergy() const {
  double total = 0;
  for (const DynamicSphere& sp : spheres_)
    for (std::size_t i = 0; i < x_.size(); ++i) {
      const double r = (x_[i] - sp.center).norm();
      if (r < sp.radius) total += sp.stiffness * std::pow(sp.radius - r, 3) / 3.0 * points_.volume[i];
    }
  return total;
}

Vec3 PdSolver::momentum() const {
  Vec3 p = Vec3::Zero();
  for (std::size_t i = 0; i < x_.size(); ++i) p += mass_[i] * v_[i];
  for (const DynamicSphere& sp : spheres_) p += sp.mass * sp.velocity;
  return p;
}

EnergyAccount PdSolver::energy() const {
  EnergyAccount e;
  for (std::size_t i = 0; i < x_.size(); ++i) e.kinetic += 0.5 * mass_[i] * v_[i].squaredNorm();
  e.elastic = elasticEnergy();
  e.contact = contactEnergy();
  e.ground = groundEnergy();
  e.impactor = sphereEnergy();
  for (const DynamicSphere& sp : spheres_) e.kinetic += 0.5 * sp.mass * sp.velocity.squaredNorm();
  e.released = released_;
  e.external_work = external_work_;
  const double now = e.kinetic + e.elastic + e.contact + e.ground + e.impactor + e.released - e.external_work;
  const double scale = std::max({std::abs(initial_energy_), std::abs(external_work_), e.kinetic + e.elastic, 1e-300});
  e.balance_error = std::abs(now - initial_energy_) / scale;
  return e;
}

std::vector<double> PdSolver::damage() const {
  std::vector<double> d(x_.size(), 0);
  forPoints(x_.size(), [&](std::size_t i) {
    double intact = 0;
    for (std::uint32_t e = bonds_.offset[i]; e < bonds_.offset[i + 1]; ++e) {
      if (bonds_.s0_scale[e] < 0) continue;
      const std::uint32_t j = bonds_.neighbour[e];
      intact += points_.volume[j];
    }
    const double total = bonds_.initial_bond_volume[i];
    d[i] = total > 0 ? 1.0 - intact / total : 0.0;
  });
  return d;
}

std::uint64_t PdSolver::stateHash() const {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const Vec3& v) {
    unsigned char b[sizeof(double) * 3];
    std::memcpy(b, v.data(), sizeof b);
    for (unsigned char c : b) h = (h ^ c) * 1099511628211ull;
  };
  for (const Vec3& p : x_) mix(p);
  for (const Vec3& v : v_) mix(v);
  return h;
}

} // namespace cleave::sim

#include <cleave/sim/calibration.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/sim/pd_solver.hpp>

#include <chrono>
#include <cmath>
#include <vector>

namespace cleave::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

double since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

} // namespace

Result<BarWave> barWaveSpeed(const BarWaveOptions& o) {
  if (o.length_cells < 40 || o.cross_cells < 1 || !(o.spacing > 0) || !(o.horizon_factor > 0) ||
      !(o.bulk_modulus > 0) || !(o.density > 0) || !(o.safety > 0))
    return {ErrorCode::InvalidArgument, "bar wave: sizes and constants must be positive (at least 40 cells long)"};
  const auto t0 = std::chrono::steady_clock::now();
  const int length = o.length_cells;
  const double h = o.spacing, delta = o.horizon_factor * h;
  auto pts = latticeInBox(Vec3::Zero(), Vec3(length * h, o.cross_cells * h, o.cross_cells * h), h);
  if (!pts) return pts.status();
  BondOptions bo;
  bo.horizon = delta;
  bo.surface_correction = o.surface_correction;
  auto bonds = buildBonds(pts.value(), bo);
  if (!bonds) return bonds.status();
  // c = 18 K / (π δ⁴); a critical stretch of 1: nothing breaks.
  const PmbConstants pmb{delta, 18 * o.bulk_modulus / (kPi * std::pow(delta, 4)), 1.0};
  SolverOptions so;
  so.contact = false;
  so.safety = o.safety;
  BarWave out;
  out.points = pts->size();
  out.bonds = bonds->bonds();
  auto made = PdSolver::create(pts.value(), std::move(bonds).value(), pmb, o.density, so);
  if (!made) return made.status();
  PdSolver s = std::move(made).value();
  const double x0 = 0.5 * length * h, width = 12 * h, c0 = std::sqrt(1.5 * o.bulk_modulus / o.density);
  for (std::size_t i = 0; i < pts->size(); ++i) {
    const double u = (pts->position[i].x() - x0) / width;
    s.velocities()[i] = Vec3(1e-3 * std::exp(-u * u), 0, 0);
  }
  auto peak = [&] {
    std::vector<double> sum(length, 0), count(length, 0);
    for (std::size_t i = 0; i < pts->size(); ++i) {
      const auto k = std::min<std::size_t>(std::size_t(pts->position[i].x() / h), std::size_t(length - 1));
      sum[k] += s.velocities()[i].x(), count[k] += 1;
    }
    std::size_t best = length / 2 + 5;
    for (std::size_t k = best; k + 2 < std::size_t(length); ++k)
      if (sum[k] / count[k] > sum[best] / count[best]) best = k;
    const double a = sum[best - 1] / count[best - 1], b = sum[best] / count[best], c = sum[best + 1] / count[best + 1];
    const double curve = a - 2 * b + c;
    return (double(best) + 0.5 + (curve != 0 ? 0.5 * (a - c) / curve : 0.0)) * h;
  };
  const double quarter = 0.25 * length * h / c0;
  while (s.time() < 0.6 * quarter)
    if (auto st = s.step(1); !st) return st;
  const double t1 = s.time(), p1 = peak();
  while (s.time() < 1.6 * quarter)
    if (auto st = s.step(1); !st) return st;
  out.speed_ratio = (peak() - p1) / (s.time() - t1) / c0;
  out.energy_error = s.energy().balance_error;
  out.steps = s.steps();
  out.seconds = since(t0);
  return out;
}

Result<CrackRelease> notchedBarRelease(const NotchedBarOptions& o) {
  if (o.length_cells < 12 || o.notch_cells < 0 || o.cross_cells <= o.notch_cells || !(o.spacing > 0) ||
      !(o.horizon_factor > 0) || !(o.speed > 0) || !(o.safety > 0))
    return {ErrorCode::InvalidArgument, "notched bar: sizes out of range (12 cells long, wider than the notch)"};
  const auto t0 = std::chrono::steady_clock::now();
  const int length = o.length_cells, n = o.cross_cells;
  const double h = o.spacing, ramp = 20e-6;
  auto made_pts = latticeInBox(Vec3::Zero(), Vec3(length * h, n * h, n * h), h);
  if (!made_pts) return made_pts.status();
  MaterialPoints pts = std::move(made_pts).value();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double x = pts.position[i].x();
    pts.fragment[i] = x < 4 * h ? 1 : x > (length - 4) * h ? 2 : 0;
  }
  BondOptions bo;
  bo.horizon = o.horizon_factor * h;
  bo.surface_correction = o.surface_correction;
  auto built = buildBonds(pts, bo);
  if (!built) return built.status();
  BondNetwork net = std::move(built).value();
  const double middle = 0.5 * length * h;
  for (std::size_t i = 0; i < pts.size(); ++i)
    for (std::uint32_t e = net.offset[i]; e < net.offset[i + 1]; ++e) {
      const std::uint32_t j = net.neighbour[e];
      if (pts.fragment[i] != 0 && pts.fragment[i] == pts.fragment[j]) net.strength[e] = BondNetwork::kUnbreakable;
      const bool across = (pts.position[i].x() - middle) * (pts.position[j].x() - middle) < 0;
      if (across && std::min(pts.position[i].y(), pts.position[j].y()) < o.notch_cells * h)
        net.strength[e] = BondNetwork::kBroken;
    }
  auto pmb = pmbConstants(o.bulk_modulus, o.fracture_energy, bo.horizon);
  if (!pmb) return pmb.status();
  SolverOptions so;
  so.safety = o.safety;
  so.alpha = o.alpha;
  CrackRelease out;
  out.points = pts.size();
  out.bonds = net.bonds();
  auto made = PdSolver::create(pts, std::move(net), pmb.value(), o.density, so);
  if (!made) return made.status();
  PdSolver s = std::move(made).value();
  const double stop = 0.5 * ramp + 0.1 * h / (2 * o.speed);
  while (s.time() < stop) {
    const double v = o.speed * std::min(1.0, s.time() / ramp);
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (pts.fragment[i] != 0) s.velocities()[i] = Vec3(pts.fragment[i] == 1 ? -v : v, 0, 0);
    if (auto st = s.step(1); !st) return st;
  }
  out.released = s.energy().released;
  out.expected = o.fracture_energy * n * (n - o.notch_cells) * h * h;
  out.steps = s.steps();
  out.seconds = since(t0);
  return out;
}

} // namespace cleave::sim

// The PMB engine's throughput: LAMMPS's peri/pmb example (the scene data/scenes/lammps-peri-pmb.json)
// and a 1-million-point block, with 1 and 2 threads, beside the machine's memory bandwidth.
//   build/bin/bench_pd --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// Counters: bonds/s over whole steps (each bond evaluated once per step, its force applied to both
// ends), loop_bonds/s over the bond loop alone, and bond_bytes/s: the network's 16 bytes per bond
// times bonds/s, what the rows stream. Bonds in lattice groups are read from the groups' table instead,
// 56 bytes per entry of up to 8 bonds (about 7 to 8.5 bytes per bond on a lattice: README), so where
// `lattice` is near 1 the loop streams about half of bond_bytes/s.
#include <cleave/sim/pd_solver.hpp>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <memory>
#include <random>

using namespace cleave;
using namespace cleave::sim;

namespace {

// LAMMPS's examples/peri/in.peri.pmb: 3487 points, c = 1.6863e22, δ = 0.0015001, s00 = 5e-4, α = 0.25,
// ρ = 2200, an indenter of R = 1.5 mm, K = 1e17 from y = 1.55 mm at −100 m/s, Δt = 1e-7.
PdSolver lammpsExample(bool vectorise, bool lattice) {
  MaterialPoints pts = latticeInCylinder(1, 0, 0, 0.005, -0.005, 0, 0.0005).value();
  BondOptions bo;
  bo.horizon = 0.0015001;
  bo.spread = 0;
  PmbConstants pmb{0.0015001, 1.6863e22, 5e-4};
  SolverOptions so;
  so.safety = 1;
  so.time_step = 1e-7;
  so.strengthening = Strengthening::Lammps;
  so.vectorise = vectorise;
  so.lattice_groups = lattice;
  so.indenters = {Indenter{Vec3(0, 0.00155, 0), Vec3(0, -100, 0), 0.0015, 1e17}};
  return PdSolver::create(pts, buildBonds(pts, bo).value(), pmb, 2200, so).value();
}

void BM_LammpsExample(benchmark::State& state) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(state.range(0)));
  std::size_t bonds = 0;
  double loop_rate = 0, lattice = 0;
  for (auto _ : state) {
    state.PauseTiming();
    PdSolver solver = lammpsExample(state.range(1) != 0, state.range(2) != 0);
    bonds = solver.bonds().bonds();
    state.ResumeTiming();
    if (!solver.step(1000).isOk()) state.SkipWithError("step failed");
    benchmark::DoNotOptimize(solver.brokenBonds());
    loop_rate = double(solver.bondLoopUpdates()) / solver.bondLoopSeconds();
    lattice = solver.latticeBondFraction();
  }
  state.counters["loop_bonds/s"] = loop_rate;
  state.counters["lattice"] = lattice;
  state.counters["bonds/s"] = benchmark::Counter(double(bonds) * 1000.0, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_LammpsExample)
    ->ArgNames({"threads", "simd", "lattice"})
    ->Args({1, 1, 1})
    ->Args({2, 1, 1})
    ->Args({1, 1, 0})
    ->Args({2, 1, 0})
    ->Args({1, 0, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

// 100³ = 1e6 points, δ = 3.0002 h (about 58 million bonds; just over 3 h, as in LAMMPS's example, so
// that every pair 3 h apart is bonded whatever the rounding), glass-like, breathing gently (nothing
// breaks). One solver with lattice groups, one without.
PdSolver& block(bool lattice) {
  static std::unique_ptr<PdSolver> solvers[2];
  std::unique_ptr<PdSolver>& solver = solvers[lattice ? 1 : 0];
  if (!solver) {
    const double h = 1e-3;
    MaterialPoints pts = latticeInBox(Vec3::Zero(), Vec3::Constant(100 * h), h).value();
    BondOptions bo;
    bo.horizon = 3.0002 * h;
    PmbConstants pmb{bo.horizon, 18 * 65e9 / (3.14159265358979323846 * std::pow(bo.horizon, 4)), 1e-3};
    SolverOptions so;
    so.lattice_groups = lattice;
    auto s = std::make_unique<PdSolver>(PdSolver::create(pts, buildBonds(pts, bo).value(), pmb, 2500, so).value());
    std::mt19937 rng(1);
    std::normal_distribution<double> g(0, 0.01);
    for (auto& v : s->velocities()) v = Vec3(g(rng), g(rng), g(rng));
    // The first step also takes the energy of the initial state (one pass over every bond, once per
    // run): taken here, so that the repetitions time the steps alone (a failure shows in the first).
    (void)s->step(1);
    solver = std::move(s);
  }
  return *solver;
}

void BM_Block1M(benchmark::State& state) {
  PdSolver& solver = block(state.range(1) != 0);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(state.range(0)));
  const double loop_seconds = solver.bondLoopSeconds();
  const std::size_t loop_updates = solver.bondLoopUpdates();
  for (auto _ : state)
    if (!solver.step(5).isOk()) state.SkipWithError("step failed");
  const double bonds = double(solver.bonds().bonds());
  // The bond loop alone (the rest of each step: integration, the other forces, the lists).
  state.counters["loop_bonds/s"] =
      double(solver.bondLoopUpdates() - loop_updates) / (solver.bondLoopSeconds() - loop_seconds);
  state.counters["bonds"] = bonds;
  state.counters["lattice"] = solver.latticeBondFraction();
  state.counters["bonds/s"] = benchmark::Counter(bonds * 5, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["bond_bytes/s"] =
      benchmark::Counter(bonds * 5 * solver.bonds().bytesPerBond(), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Block1M)
    ->ArgNames({"threads", "lattice"})
    ->Args({1, 1})
    ->Args({2, 1})
    ->Args({1, 0})
    ->Args({2, 0})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// STREAM-like triad a = b + s·c over three 128 MiB arrays: the machine's sustainable bandwidth.
void BM_MemoryTriad(benchmark::State& state) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(state.range(0)));
  const std::size_t n = (128u << 20) / sizeof(double);
  std::vector<double> a(n, 0), b(n, 1), c(n, 2);
  for (auto _ : state) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 16), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) a[i] = b[i] + 0.5 * c[i];
    });
    benchmark::ClobberMemory();
  }
  state.counters["bytes/s"] =
      benchmark::Counter(3.0 * double(n) * sizeof(double), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_MemoryTriad)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

} // namespace

BENCHMARK_MAIN();

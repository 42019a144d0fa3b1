// LAMMPS's examples/peri/in.peri.pmb reproduced with cleave's engine: the same lattice (3487 points),
// constants, indenter, step and compression rule; the mean damage at steps 500 and 1000 must agree
// with what LAMMPS prints on this machine (0.1007 and 0.4074, ../shared/peers/README.md) within 10%.
// Where `lmp` is installed the test also runs LAMMPS itself on the same input and compares.
#include <cleave/pd_job.hpp>
#include <cleave/sim/pd_solver.hpp>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>

using namespace cleave;
using namespace cleave::sim;

namespace {

struct Damage {
  double at500 = 0, at1000 = 0;
  std::size_t broken = 0; // bonds broken by step 1000 (cleave's runs)
};

// vectorise: the AVX-512 bond loop with its lattice groups where the CPU has it, or the scalar loop.
Damage runCleave(bool vectorise = true) {
  auto pts = latticeInCylinder(1, 0.0, 0.0, 0.005, -0.005, 0.0, 0.0005);
  EXPECT_TRUE(pts.isOk());
  EXPECT_EQ(pts->size(), 3487u);
  for (double& v : pts->volume) v = 1.25e-10;
  BondOptions bo;
  bo.horizon = 0.0015001;
  bo.spread = 0;
  auto bonds = buildBonds(*pts, bo);
  EXPECT_TRUE(bonds.isOk());
  PmbConstants pmb;
  pmb.horizon = bo.horizon;
  pmb.micromodulus = 1.6863e22;
  pmb.critical_stretch = 0.0005;
  SolverOptions so;
  so.safety = 1.0; // LAMMPS's 1e-7 s is 0.76 of the stable limit
  so.time_step = 1e-7;
  so.strengthening = Strengthening::Lammps;
  so.alpha = 0.25;
  so.max_move_fraction = 1.0;
  so.vectorise = vectorise;
  Indenter ind;
  ind.center = Vec3(0, 0.00155, 0);
  ind.velocity = Vec3(0, -100, 0);
  ind.radius = 0.0015;
  ind.stiffness = 1e17;
  so.indenters = {ind};
  auto solver = PdSolver::create(std::move(pts).value(), std::move(bonds).value(), pmb, 2200, so);
  EXPECT_TRUE(solver.isOk()) << solver.status().message();
  Damage d;
  for (int block = 1; block <= 10; ++block) {
    EXPECT_TRUE(solver->step(100).isOk());
    const auto dmg = solver->damage();
    double mean = 0;
    for (double x : dmg) mean += x;
    mean /= double(dmg.size());
    const auto e = solver->energy();
    std::cout << "step " << solver->steps() << ": mean damage " << mean << ", broken bonds " << solver->brokenBonds()
              << ", kinetic " << e.kinetic << " J, indenter work " << e.external_work << " J\n";
    if (block == 5) d.at500 = mean;
    if (block == 10) d.at1000 = mean;
  }
  d.broken = solver->brokenBonds();
  return d;
}

// Runs lmp on the example from the lammps-examples package, with the mean of damage/atom printed
// every 100 steps. Returns false when LAMMPS or its example is not installed.
// Runs `lmp` (through mpirun with `ranks` ranks when asked) on DIR/INPUT and reads the mean damage it
// prints at steps 500 and 1000.
bool lammpsDamage(const std::filesystem::path& dir, const std::string& input, int ranks, Damage& d) {
  const std::string launcher =
      ranks > 1 ? "mpirun --allow-run-as-root --oversubscribe -np " + std::to_string(ranks) + " " : "";
  const std::string cmd =
      "cd '" + dir.string() + "' && " + launcher + "lmp -in " + input + " -log none -echo none > out.txt 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << test::readText(dir / "out.txt");
  std::istringstream out(test::readText(dir / "out.txt"));
  std::string line;
  const std::regex row(R"(^\s*(\d+)\s+([0-9.eE+-]+)\s*$)");
  std::smatch m;
  while (std::getline(out, line))
    if (std::regex_match(line, m, row)) {
      if (m[1] == "500") d.at500 = std::stod(m[2]);
      if (m[1] == "1000") d.at1000 = std::stod(m[2]);
    }
  return d.at500 > 0 && d.at1000 > 0;
}

bool haveLammps() { return std::system("command -v lmp >/dev/null 2>&1") == 0; }

// The example as the lammps-examples package ships it, with the mean damage printed every 100 steps.
bool runLammps(Damage& d) {
  const std::filesystem::path example = "/usr/share/lammps/examples/peri/in.peri.pmb";
  if (!haveLammps() || !std::filesystem::exists(example)) return false;
  const auto dir = test::scratch("lammps_peri");
  std::string input = test::readText(example);
  const std::string reduce = "compute 2 all reduce ave c_1\nthermo_style custom step c_2\nthermo 100\n";
  const auto at = input.rfind("run");
  EXPECT_NE(at, std::string::npos);
  input.insert(at, reduce);
  test::writeText(dir / "in.peri", input);
  return lammpsDamage(dir, "in.peri", 1, d);
}

} // namespace

TEST(Lammps, ExportedSceneRunsInLammpsOnTwoRanksWithTheSameDamage) {
  if (!haveLammps()) GTEST_SKIP() << "lmp not installed";
  const auto dir = test::scratch("lammps_export");
  auto ex = exportLammps(std::filesystem::path(CLEAVE_SOURCE_DIR) / "data/scenes/lammps-peri-pmb.json", dir);
  ASSERT_TRUE(ex.isOk()) << ex.status().message();
  EXPECT_TRUE(ex->warnings.empty());
  const int ranks = std::system("command -v mpirun >/dev/null 2>&1") == 0 ? 2 : 1;
  Damage lammps;
  ASSERT_TRUE(lammpsDamage(dir, "in.cleave", ranks, lammps));
  auto own = runPdScene(std::filesystem::path(CLEAVE_SOURCE_DIR) / "data/scenes/lammps-peri-pmb.json");
  ASSERT_TRUE(own.isOk());
  const auto j = nlohmann::json::parse(own->report_json);
  std::cout << "exported to LAMMPS (" << ranks << " ranks): mean damage " << lammps.at500 << ", " << lammps.at1000
            << "; cleave " << j["mean_damage"][4][1] << ", " << j["mean_damage"][9][1] << "\n";
  EXPECT_NEAR(j["mean_damage"][4][1].get<double>() / lammps.at500, 1.0, 0.10);
  EXPECT_NEAR(j["mean_damage"][9][1].get<double>() / lammps.at1000, 1.0, 0.10);
}

TEST(Lammps, PeriPmbExampleMeanDamageAgrees) {
  const Damage d = runCleave();
  // LAMMPS's own figures on this machine (../shared/peers/README.md).
  EXPECT_NEAR(d.at500 / 0.1007, 1.0, 0.10);
  EXPECT_NEAR(d.at1000 / 0.4074, 1.0, 0.10);
  Damage lammps;
  if (!runLammps(lammps))
    GTEST_SKIP() << "lmp or lammps-examples not installed: compared with the recorded figures only";
  std::cout << "LAMMPS: mean damage " << lammps.at500 << " at 500, " << lammps.at1000 << " at 1000; cleave " << d.at500
            << ", " << d.at1000 << "\n";
  EXPECT_NEAR(d.at500 / lammps.at500, 1.0, 0.10);
  EXPECT_NEAR(d.at1000 / lammps.at1000, 1.0, 0.10);
}

TEST(Lammps, VectorAndScalarLoopsBreakTheSameBondsOnTheExample) {
  // The two loops round differently (and the fracture amplifies it), but over the whole impact they
  // must break the same bonds to 0.1%: a breaking test that one of them gets wrong in a rare state
  // (LAMMPS's rule drives s0 below zero under strong tension) shows up here as several percent.
  const Damage vector = runCleave(true), scalar = runCleave(false);
  std::cout << "broken bonds: vector loop " << vector.broken << ", scalar loop " << scalar.broken << "\n";
  EXPECT_NEAR(double(vector.broken) / double(scalar.broken), 1.0, 1e-3);
  EXPECT_NEAR(vector.at500 / scalar.at500, 1.0, 1e-4);
  EXPECT_NEAR(vector.at1000 / scalar.at1000, 1.0, 1e-3);
}

TEST(Lammps, ShatteredMeshSceneExportedRunsInLammpsWithTheSameDamage) {
  // The volumetric mode on a real mesh: the bunny's level set sampled on a lattice, its points owned by
  // 20 Voronoi fragments, hit by LAMMPS's indenter. Exported, run by lmp on 2 ranks, compared.
  if (!haveLammps()) GTEST_SKIP() << "lmp not installed";
  const auto scene = std::filesystem::path(CLEAVE_SOURCE_DIR) / "data/scenes/lammps-bunny.json";
  const auto dir = test::scratch("lammps_bunny");
  auto ex = exportLammps(scene, dir);
  ASSERT_TRUE(ex.isOk()) << ex.status().message();
  EXPECT_TRUE(ex->warnings.empty());
  const int ranks = std::system("command -v mpirun >/dev/null 2>&1") == 0 ? 2 : 1;
  Damage lammps;
  ASSERT_TRUE(lammpsDamage(dir, "in.cleave", ranks, lammps));
  auto own = runPdScene(scene);
  ASSERT_TRUE(own.isOk()) << own.status().message();
  const auto j = nlohmann::json::parse(own->report_json);
  std::cout << "bunny, " << j["points"] << " points in " << j["fragments"] << " fragments, exported to LAMMPS ("
            << ranks << " ranks): mean damage " << lammps.at500 << ", " << lammps.at1000 << "; cleave "
            << j["mean_damage"][4][1] << ", " << j["mean_damage"][9][1] << "; clusters left " << j["fragment_groups"]
            << "\n";
  EXPECT_EQ(j["fragments"].get<int>(), 20);
  EXPECT_GT(j["points"].get<int>(), 1000);
  EXPECT_GT(lammps.at1000, 0.1); // the indenter went through
  EXPECT_NEAR(j["mean_damage"][4][1].get<double>() / lammps.at500, 1.0, 0.10);
  EXPECT_NEAR(j["mean_damage"][9][1].get<double>() / lammps.at1000, 1.0, 0.10);
}

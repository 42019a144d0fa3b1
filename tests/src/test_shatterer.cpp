// The Shatterer stage object (cleave/shatterer.hpp): the same fragments as `cleave shatter` for the
// same seeds, one preparation reused by every shatter, results where the object was given, the thread
// count without effect on them, and bad input refused by name.
#include <cleave/mesh/diagnostics.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/shatter_job.hpp>
#include <cleave/shatterer.hpp>
#include <cleave/sim/event.hpp>

#include "test_support.hpp"

#include <algorithm>
#include <cstring>
#include <optional>

using namespace cleave;

namespace {

mesh::TriangleMesh bunny() { return test::loadOrFail(test::cgalMesh("bunny00.off")); }

double volumeSum(const volume::ShatterResult& r) {
  double v = 0;
  for (const auto& f : r.fragments) v += f.volume;
  return v;
}

// Every vertex of every fragment, bit for bit, in order.
bool sameFragments(const volume::ShatterResult& a, const volume::ShatterResult& b) {
  if (a.fragments.size() != b.fragments.size()) return false;
  for (std::size_t i = 0; i < a.fragments.size(); ++i) {
    const auto& ma = a.fragments[i].fragment.mesh;
    const auto& mb = b.fragments[i].fragment.mesh;
    if (ma.vertices.size() != mb.vertices.size() || ma.triangles != mb.triangles) return false;
    if (std::memcmp(ma.vertices.data(), mb.vertices.data(), ma.vertices.size() * sizeof(mesh::Vec3)) != 0) return false;
    if (a.fragments[i].mass.mass != b.fragments[i].mass.mass) return false;
  }
  return true;
}

} // namespace

TEST(Shatterer, GivesTheCommandsFragmentsForTheSameSeeds) {
  // runShatter is the CLI's path: load, then the same policy. Asked for the same seeds, the object
  // gives the same fragments bit for bit.
  ShatterRequest rq;
  rq.mesh = test::cgalMesh("bunny00.off");
  rq.pieces = 40;
  rq.seed = 7;
  auto job = runShatter(rq);
  ASSERT_TRUE(job.isOk()) << job.status().message();

  auto made = Shatterer::create(bunny());
  ASSERT_TRUE(made.isOk()) << made.status().message();
  SeedSettings seeds;
  seeds.count = 40;
  seeds.seed = 7;
  auto r = made->shatter(seeds);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_TRUE(sameFragments(r.value(), job->shatter));
  EXPECT_TRUE(made->exact());
  // Exact: the fragments hold the closed surface's divergence volume.
  EXPECT_NEAR(volumeSum(r.value()) / made->volume(), 1.0, 1e-9);
  EXPECT_NEAR(made->volume(), mesh::signedVolume(made->surface()), 1e-12 * made->volume());
  // The preparation's stages, each with its time and a note.
  std::vector<std::string> names;
  for (const StageRecord& s : made->stages()) names.push_back(s.name);
  EXPECT_EQ(names, (std::vector<std::string>{"repair", "solid", "levelset"}));
  EXPECT_GT(made->bspSeconds(), 0.0);
}

TEST(Shatterer, ShattersAgainWithNewSeedsOnTheSamePreparation) {
  auto made = Shatterer::create(bunny());
  ASSERT_TRUE(made.isOk()) << made.status().message();
  const volume::LevelSet* grid = &made->levelSet();
  std::optional<volume::ShatterResult> last;
  for (std::uint64_t seed : {1, 2, 3}) {
    SeedSettings s;
    s.count = 25;
    s.seed = seed;
    auto r = made->shatter(s);
    ASSERT_TRUE(r.isOk()) << r.status().message();
    // The BSP was built once, by create(); no shatter builds its own.
    EXPECT_EQ(r->report.seconds_bsp, 0.0);
    EXPECT_NEAR(volumeSum(r.value()) / made->volume(), 1.0, 1e-9);
    for (const auto& f : r->fragments) {
      const auto d = mesh::diagnose(f.fragment.mesh);
      EXPECT_TRUE(d.closed && d.nonmanifold_edges == 0) << "seed " << seed << ", cell " << f.cell;
    }
    if (last) EXPECT_FALSE(sameFragments(r.value(), *last)) << "new seeds gave the same fragments";
    last = std::move(r).value();
  }
  EXPECT_EQ(grid, &made->levelSet());
  // Seeds of the caller's own: one fragment per cell that holds material, at those seeds.
  const mesh::Aabb box = mesh::referencedBounds(made->object());
  const std::vector<mesh::Vec3> given = {box.center(),
                                         box.center() + 0.2 * box.extent().cwiseProduct(mesh::Vec3(1, 0, 0))};
  auto two = made->shatter(given);
  ASSERT_TRUE(two.isOk()) << two.status().message();
  ASSERT_EQ(two->cell_seeds.size(), 2u);
  for (const mesh::Vec3& p : two->cell_seeds) EXPECT_TRUE(p == given[0] || p == given[1]) << p.transpose();
  EXPECT_NEAR(volumeSum(two.value()) / made->volume(), 1.0, 1e-9);
}

TEST(Shatterer, AnImpactClustersTheSeedsAndItsSpeedGivesTheirCount) {
  auto made = Shatterer::create(bunny());
  ASSERT_TRUE(made.isOk()) << made.status().message();
  const mesh::Aabb box = mesh::referencedBounds(made->object());
  mesh::Impact impact;
  impact.point = box.center() + mesh::Vec3(0, 0, 0.5 * box.extent().z());
  double slow_count = 0;
  for (double speed : {2.0, 8.0}) {
    impact.normal_speed = speed;
    auto drawn = made->drawSeeds(&impact, {});
    ASSERT_TRUE(drawn.isOk()) << drawn.status().message();
    EXPECT_TRUE(drawn->from_law);
    EXPECT_TRUE(drawn->normal);
    EXPECT_EQ(drawn->asked, drawn->law.count);
    if (speed == 2.0)
      slow_count = double(drawn->asked);
    else
      EXPECT_GT(double(drawn->asked), slow_count) << "Grady: more pieces the faster the impact";
  }
  impact.normal_speed = 2.0;
  auto r = made->shatter(impact);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_NEAR(volumeSum(r.value()) / made->volume(), 1.0, 1e-9);
  // The count is clamped where asked.
  SeedSettings few;
  few.count = 500;
  few.max_count = 12;
  auto clamped = made->drawSeeds(&impact, few);
  ASSERT_TRUE(clamped.isOk());
  EXPECT_TRUE(clamped->clamped);
  EXPECT_EQ(clamped->asked, 12u);
  // So is Grady's count when it exceeds the cap (D7: it was clamped with no sign), and only then.
  impact.normal_speed = 8.0;
  SeedSettings law_capped;
  law_capped.max_count = 3;
  auto capped = made->drawSeeds(&impact, law_capped);
  ASSERT_TRUE(capped.isOk());
  ASSERT_TRUE(capped->from_law);
  ASSERT_GT(capped->law.raw_count, 3.5);
  EXPECT_TRUE(capped->clamped);
  EXPECT_EQ(capped->asked, 3u);
  SeedSettings roomy;
  roomy.max_count = 100000;
  auto free_count = made->drawSeeds(&impact, roomy);
  ASSERT_TRUE(free_count.isOk());
  EXPECT_FALSE(free_count->clamped);
}

TEST(Shatterer, AFarObjectsFragmentsAndSeedsAreWhereItWasGiven) {
  // A 2-unit cube at 1e8: computed at the origin, given back where it is.
  mesh::TriangleMesh cube = mesh::makeBox(mesh::Vec3::Constant(2)); // [-1, 1]^3
  const mesh::Vec3 at(1e8 + 1, 2e8 + 1, -3e8 + 1);
  for (mesh::Vec3& v : cube.vertices) v += at;
  auto made = Shatterer::create(cube);
  ASSERT_TRUE(made.isOk()) << made.status().message();
  EXPECT_FALSE(made->shift().isZero());
  ASSERT_EQ(made->warnings().size(), 1u);
  EXPECT_NE(made->warnings()[0].find("from the origin"), std::string::npos) << made->warnings()[0];
  EXPECT_EQ(made->object().vertices, cube.vertices);
  mesh::Impact impact;
  impact.point = at + mesh::Vec3(0, 0, 1);
  SeedSettings s;
  s.count = 12;
  auto drawn = made->drawSeeds(&impact, s);
  ASSERT_TRUE(drawn.isOk()) << drawn.status().message();
  for (const mesh::Vec3& p : drawn->seeds) EXPECT_LE((p - at).cwiseAbs().maxCoeff(), 1.0 + 1e-6) << p.transpose();
  auto r = made->shatter(drawn->seeds);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_NEAR(volumeSum(r.value()), 8.0, 8e-9);
  for (const auto& f : r->fragments) {
    EXPECT_LT((f.mass.centroid - at).cwiseAbs().maxCoeff(), 1.0) << f.mass.centroid.transpose();
    for (const mesh::Vec3& v : f.fragment.mesh.vertices) ASSERT_LE((v - at).cwiseAbs().maxCoeff(), 1.0 + 1e-6);
  }
  for (const mesh::Vec3& p : r->cell_seeds) EXPECT_LE((p - at).cwiseAbs().maxCoeff(), 1.0 + 1e-6);
}

TEST(Shatterer, TheThreadCountDoesNotChangeTheFragments) {
  ShatterSettings one, two;
  one.threads = 1;
  two.threads = 2;
  auto a = Shatterer::create(bunny(), one);
  auto b = Shatterer::create(bunny(), two);
  ASSERT_TRUE(a.isOk() && b.isOk());
  SeedSettings s;
  s.count = 30;
  auto ra = a->shatter(s), rb = b->shatter(s);
  ASSERT_TRUE(ra.isOk() && rb.isOk());
  EXPECT_TRUE(sameFragments(ra.value(), rb.value()));
}

// One Progress type for the stages: the level set in create(), the shatter in each call, each from 0
// to 1 and never backwards; a false return cancels with ErrorCode::Cancelled, and the same object then
// shatters as if nothing had happened.
TEST(Shatterer, ReportsItsStagesAndStopsWhenTheCallbackSaysSo) {
  std::vector<std::pair<std::string, double>> seen;
  bool stop = false;
  ShatterSettings settings;
  settings.progress = [&](std::string_view stage, double f) {
    seen.emplace_back(std::string(stage), f);
    return !(stop && stage == "shatter" && f >= 0.3);
  };
  auto s = Shatterer::create(bunny(), settings);
  ASSERT_TRUE(s) << s.status().message();
  auto stages = [&](const std::string& name) {
    std::vector<double> f;
    for (const auto& [stage, x] : seen)
      if (stage == name) f.push_back(x);
    return f;
  };
  const std::vector<double> ls = stages("level set");
  ASSERT_GE(ls.size(), 5u) << "the level set should report its signing pass";
  EXPECT_EQ(ls.front(), 0.0);
  EXPECT_EQ(ls.back(), 1.0);
  seen.clear();
  SeedSettings seeds;
  seeds.count = 40;
  auto whole = s->shatter(seeds);
  ASSERT_TRUE(whole) << whole.status().message();
  const std::vector<double> sh = stages("shatter");
  ASSERT_GE(sh.size(), 10u);
  EXPECT_EQ(sh.front(), 0.0);
  EXPECT_EQ(sh.back(), 1.0);
  for (std::size_t i = 1; i < sh.size(); ++i) EXPECT_LE(sh[i - 1], sh[i]) << i;

  stop = true;
  auto cut = s->shatter(seeds);
  ASSERT_FALSE(cut);
  EXPECT_EQ(cut.status().code(), ErrorCode::Cancelled);
  EXPECT_NE(cut.status().message().find("cancelled"), std::string::npos) << cut.status().message();
  stop = false;
  auto again = s->shatter(seeds);
  ASSERT_TRUE(again) << again.status().message();
  EXPECT_TRUE(sameFragments(whole.value(), again.value()));

  // A cancel during create() leaves no object.
  ShatterSettings refuse;
  refuse.progress = [](std::string_view stage, double f) { return !(stage == "level set" && f > 0.5); };
  auto none = Shatterer::create(bunny(), refuse);
  ASSERT_FALSE(none);
  EXPECT_EQ(none.status().code(), ErrorCode::Cancelled);
}

TEST(Shatterer, AnOpenSoupGetsTheCommandsSolidAndIsHeldToItsLevelSet) {
  // An open mesh (a corner of triangles with a hole): its holes are closed for clipping and the
  // fragments held to the level set.
  auto made = Shatterer::create(test::loadOrFail(test::cgalMesh("corner_tris_with_hole.off")));
  ASSERT_TRUE(made.isOk()) << made.status().message();
  SeedSettings s;
  s.count = 20;
  auto r = made->shatter(s);
  ASSERT_TRUE(r.isOk()) << r.status().message();
  EXPECT_NEAR(volumeSum(r.value()) / made->levelSet().volume(), 1.0, 0.01);
  for (const auto& f : r->fragments) EXPECT_TRUE(mesh::diagnose(f.fragment.mesh).closed) << "cell " << f.cell;
}

TEST(Shatterer, OpenPartsLeftOutOfTheSolidAreWarnedOfWithTheirShareOfTheArea) {
  // A unit box and, beside it, a free single-sided 1 x 1 card: the card bounds no solid, so the
  // fragments leave it out, and the user is told so and of --shell.
  mesh::TriangleMesh soup = mesh::makeBox(mesh::Vec3::Ones());
  const auto base = std::uint32_t(soup.vertices.size());
  for (const mesh::Vec3& v : {mesh::Vec3(1, 0, 0), mesh::Vec3(2, 0, 0), mesh::Vec3(2, 1, 0), mesh::Vec3(1, 1, 0)})
    soup.vertices.push_back(v);
  soup.triangles.push_back({base, base + 1, base + 2});
  soup.triangles.push_back({base, base + 2, base + 3});
  soup.source = {};
  ShatterSettings named;
  named.name = "card.obj";
  auto made = Shatterer::create(soup, named);
  ASSERT_TRUE(made.isOk()) << made.status().message();
  const auto& w = made->warnings();
  const auto said = std::find_if(w.begin(), w.end(),
                                 [](const std::string& s) { return s.find("bound no solid") != std::string::npos; });
  ASSERT_NE(said, w.end());
  EXPECT_EQ(said->rfind("card.obj: 1 of 2 parts are open", 0), 0u) << *said;
  EXPECT_NE(said->find("(2 triangles, 14.3% of the surface's area)"), std::string::npos) << *said;
  EXPECT_NE(said->find("--shell"), std::string::npos) << *said;
  // With a shell the card is a solid of its own, and nothing is said.
  ShatterSettings shelled = named;
  shelled.shell = 0.05;
  auto thick = Shatterer::create(soup, shelled);
  ASSERT_TRUE(thick.isOk()) << thick.status().message();
  for (const std::string& s : thick->warnings()) EXPECT_EQ(s.find("bound no solid"), std::string::npos) << s;
  EXPECT_GT(thick->levelSet().volume(), 1.0 + 0.5 * 0.05);
}

TEST(Shatterer, BadInputIsRefusedInOneLineNamingTheObject) {
  ShatterSettings named;
  named.name = "plate.obj";
  auto empty = Shatterer::create(mesh::TriangleMesh{}, named);
  ASSERT_FALSE(empty.isOk());
  EXPECT_EQ(empty.status().code(), ErrorCode::EmptyMesh);
  EXPECT_EQ(empty.status().message().rfind("plate.obj: ", 0), 0u) << empty.status().message();

  ShatterSettings weightless;
  weightless.material.density = 0;
  auto bad = Shatterer::create(mesh::makeBox(mesh::Vec3::Ones()), weightless);
  ASSERT_FALSE(bad.isOk());
  EXPECT_EQ(bad.status().code(), ErrorCode::InvalidArgument);
  EXPECT_NE(bad.status().message().find("object: material glass: density"), std::string::npos)
      << bad.status().message();

  // A flat sheet has no inside without a shell, and says what would give it one.
  mesh::TriangleMesh sheet;
  sheet.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  sheet.triangles = {{0, 1, 2}, {0, 2, 3}};
  auto flat = Shatterer::create(sheet);
  ASSERT_FALSE(flat.isOk());
  EXPECT_EQ(flat.status().code(), ErrorCode::Degenerate);
  EXPECT_NE(flat.status().message().find("shell"), std::string::npos) << flat.status().message();

  auto cube = Shatterer::create(mesh::makeBox(mesh::Vec3::Ones()));
  ASSERT_TRUE(cube.isOk()) << cube.status().message();
  auto none = cube->shatter(std::span<const mesh::Vec3>{});
  ASSERT_FALSE(none.isOk());
  EXPECT_EQ(none.status().code(), ErrorCode::InvalidArgument);
  const std::vector<mesh::Vec3> nan = {mesh::Vec3(0.1, 0.1, NAN)};
  EXPECT_FALSE(cube->shatter(nan).isOk());
  // Seeds that all fall together (W2: a spread of 1e-200) lose the object, and that is refused
  // rather than handed out.
  mesh::Impact centre;
  SeedSettings together;
  together.count = 50;
  together.sigma_relative = 1e-200;
  auto lost = cube->shatter(centre, together);
  ASSERT_FALSE(lost.isOk());
  EXPECT_NE(lost.status().message().find("the fragments hold"), std::string::npos) << lost.status().message();
}

TEST(Shatterer, VolumeShatterRefusesABspBuiltOnAnotherMesh) {
  const mesh::TriangleMesh a = mesh::makeBox(mesh::Vec3::Ones());
  const mesh::TriangleMesh b = a;
  auto ls = volume::LevelSet::fromMesh(a, {});
  ASSERT_TRUE(ls.isOk()) << ls.status().message();
  const mesh::TriangleBsp on_b(b);
  volume::ShatterOptions o;
  o.bsp = &on_b;
  const std::vector<mesh::Vec3> seeds = {mesh::Vec3(-0.2, 0, 0), mesh::Vec3(0.2, 0, 0)};
  auto r = volume::shatter(a, ls.value(), seeds, o);
  ASSERT_FALSE(r.isOk());
  EXPECT_EQ(r.status().code(), ErrorCode::InvalidArgument);
  const mesh::TriangleBsp on_a(a);
  o.bsp = &on_a;
  auto ok = volume::shatter(a, ls.value(), seeds, o);
  ASSERT_TRUE(ok.isOk()) << ok.status().message();
  EXPECT_EQ(ok->fragments.size(), 2u);
  EXPECT_EQ(ok->report.seconds_bsp, 0.0);
}

TEST(Material, TheDefaultIsTheGlassPresetAndValid) {
  const sim::Material d;
  auto glass = sim::materialPreset("glass");
  ASSERT_TRUE(glass.isOk());
  EXPECT_EQ(d.name, glass->name);
  EXPECT_EQ(d.bulk_modulus, glass->bulk_modulus);
  EXPECT_EQ(d.fracture_energy, glass->fracture_energy);
  EXPECT_EQ(d.density, glass->density);
  EXPECT_EQ(d.source, glass->source);
  EXPECT_TRUE(sim::validate(d).isOk());
  // The structs that hold one are valid as they are.
  EXPECT_TRUE(sim::validate(sim::EventOptions{}.material).isOk());
  EXPECT_TRUE(sim::validate(ShatterSettings{}.material).isOk());
  // Handbook: K = E / (3 (1 - 2 nu)) = 70 GPa / 1.68; G = K_Ic^2 (1 - nu^2) / E.
  EXPECT_NEAR(d.bulk_modulus, 70e9 / 1.68, 1.0);
  EXPECT_NEAR(d.fracture_energy, 0.75e6 * 0.75e6 * (1 - 0.22 * 0.22) / 70e9, 1e-9);
}

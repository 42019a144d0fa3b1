// `cleave report --quick` end to end, as CI runs it: every CSV parses with its header's width, every
// plot is a PNG that reads back and an SVG, the page shows each plot, and the numbers in the tables say
// what the sections promise (the level set converges at second order, clipping conserves volume to
// rounding, the PD bar's wave speed converges, LAMMPS and cleave agree on damage, the extreme cases
// either ran with a finite energy balance or were refused with a reason). No timing is asserted.
#include <cleave/render.hpp>

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>

namespace fs = std::filesystem;

namespace {

using Row = std::vector<std::string>;

// RFC 4180 fields: quoted fields may hold commas and doubled quotes.
std::vector<Row> readCsv(const fs::path& p) {
  std::vector<Row> rows;
  const std::string text = cleave::test::readText(p);
  Row row;
  std::string field;
  bool quoted = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"')
        field += '"', ++i;
      else if (c == '"')
        quoted = false;
      else
        field += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      row.push_back(field), field.clear();
    } else if (c == '\n') {
      row.push_back(field), field.clear();
      rows.push_back(row), row.clear();
    } else {
      field += c;
    }
  }
  return rows;
}

// The table as column name -> values, checking every row's width against the header.
std::map<std::string, std::vector<std::string>> columns(const fs::path& p) {
  const auto rows = readCsv(p);
  std::map<std::string, std::vector<std::string>> out;
  EXPECT_GE(rows.size(), 2u) << p;
  if (rows.empty()) return out;
  for (std::size_t r = 1; r < rows.size(); ++r) {
    EXPECT_EQ(rows[r].size(), rows[0].size()) << p << " row " << r;
    for (std::size_t k = 0; k < rows[0].size() && k < rows[r].size(); ++k) out[rows[0][k]].push_back(rows[r][k]);
  }
  return out;
}

double number(const std::string& s) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  EXPECT_TRUE(end && *end == '\0' && !s.empty()) << "'" << s << "' is not a number";
  return v;
}

} // namespace

TEST(Report, QuickReportWritesReadableTablesPlotsAndAPageWhoseNumbersHold) {
  const fs::path dir = cleave::test::scratch("report_quick");
  const std::string cmd = std::string(CLEAVE_BIN) + " report --quick --quiet --source '" + CLEAVE_SOURCE_DIR +
                          "' --out '" + dir.string() + "' > '" + (dir.parent_path() / "report_quick.log").string() +
                          "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cleave::test::readText(dir.parent_path() / "report_quick.log");

  const std::string page = cleave::test::readText(dir / "report.md");
  for (const char* plot : {"scenes", "levelset", "clip", "pd_wave", "pd_crack", "pd_safety", "pd_modes"}) {
    auto png = cleave::readPng(dir / (std::string(plot) + ".png"));
    ASSERT_TRUE(png.isOk()) << plot << ": " << png.status().message();
    EXPECT_GE(png->width, 800) << plot;
    // Not blank: a plot has ink (dark pixels) on a white ground.
    std::size_t dark = 0;
    for (std::size_t i = 0; i + 2 < png->rgb.size(); i += 3)
      dark += png->rgb[i] + png->rgb[i + 1] + png->rgb[i + 2] < 200;
    EXPECT_GT(dark, 500u) << plot;
    const std::string svg = cleave::test::readText(dir / (std::string(plot) + ".svg"));
    EXPECT_NE(svg.find("<svg"), std::string::npos) << plot;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << plot;
    EXPECT_NE(page.find("](" + std::string(plot) + ".png)"), std::string::npos) << plot << " is not on the page";
  }
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_NE(e.path().extension(), ".part") << e.path();

  // Level set: second order in the voxel size on every object, and under 1% at 192 voxels per diagonal.
  {
    auto t = columns(dir / "levelset.csv");
    ASSERT_EQ(t["object"].size(), 16u);
    for (std::size_t i = 0; i < t["object"].size(); ++i)
      if (t["voxels_per_diagonal"][i] == "192") {
        EXPECT_LT(number(t["volume_error"][i]), 0.01) << t["object"][i];
      }
    EXPECT_NE(page.find("p = 2"), std::string::npos) << "the fitted orders are on the page";
  }
  // Clipping: volume conserved to rounding at every piece count; the messy corpus table is there.
  {
    auto t = columns(dir / "clip.csv");
    ASSERT_EQ(t["pieces"].size(), 3u);
    for (std::size_t i = 0; i < t["pieces"].size(); ++i) {
      EXPECT_LT(number(t["volume_error"][i]), 1e-9);
      // Every cell of a closed bunny holds material; a cell cutting two separate bits of it gives a
      // fragment per bit.
      EXPECT_EQ(t["cells_with_material"][i], t["pieces"][i]);
      EXPECT_EQ(number(t["fragments"][i]),
                number(t["pieces"][i]) - number(t["cells_split"][i]) + number(t["split_solids"][i]));
    }
    auto m = columns(dir / "clip_messy.csv");
    EXPECT_GE(m["mesh"].size(), 4u);
  }
  // PD: the wave-speed error at h = 1 mm is under 3%, smaller than at 2 mm; the fracture energy within
  // 10% at the finest spacing; the drift grows with the safety factor, and 1.2 is refused.
  {
    auto t = columns(dir / "pd_wave.csv");
    double coarse = -1, fine = -1;
    for (std::size_t i = 0; i < t["spacing_mm"].size(); ++i) {
      if (t["horizon_factor"][i] != "3") continue;
      if (t["spacing_mm"][i] == "2") coarse = number(t["error"][i]);
      if (t["spacing_mm"][i] == "1") fine = number(t["error"][i]);
    }
    ASSERT_GE(fine, 0);
    EXPECT_LT(fine, 0.03);
    EXPECT_LT(fine, coarse);
    auto c = columns(dir / "pd_crack.csv");
    double finest = HUGE_VAL, err = -1;
    for (std::size_t i = 0; i < c["spacing_mm"].size(); ++i)
      if (c["horizon_factor"][i] == "3" && number(c["spacing_mm"][i]) < finest)
        finest = number(c["spacing_mm"][i]), err = number(c["error"][i]);
    EXPECT_GE(err, 0);
    EXPECT_LT(err, 0.10);
    auto s = columns(dir / "pd_safety.csv");
    ASSERT_EQ(s["safety"].size(), 6u);
    EXPECT_LT(number(s["energy_balance_error"][0]), number(s["energy_balance_error"][4]));
    EXPECT_EQ(s["outcome"][5].rfind("refused", 0), 0u) << s["outcome"][5];
    auto m = columns(dir / "pd_modes.csv");
    ASSERT_EQ(m["mode"].size(), 4u);
    EXPECT_EQ(m["mode"][0], "per fragment");
    EXPECT_EQ(m["piece_mass_ks_distance"].back(), "0"); // the reference against itself
    for (const auto& d : m["piece_mass_ks_distance"]) {
      EXPECT_GE(number(d), 0);
      EXPECT_LE(number(d), 1);
    }
  }
  // Scenes: each has fragments, and its phase switches conserve energy within 1%.
  {
    auto t = columns(dir / "scenes.csv");
    ASSERT_EQ(t["scene"].size(), 4u);
    for (std::size_t i = 0; i < t["scene"].size(); ++i) {
      EXPECT_GT(number(t["fragments"][i]), 1) << t["scene"][i];
      EXPECT_LT(number(t["switch_energy_error"][i]), 0.01) << t["scene"][i];
      EXPECT_GT(number(t["seconds_per_frame"][i]), 0) << t["scene"][i];
    }
  }
  // Peers: LAMMPS (installed by the bootstrap) and cleave agree on the mean damage to 1%.
  {
    auto t = columns(dir / "peers.csv");
    ASSERT_EQ(t["peer"].size(), 1u) << "LAMMPS did not run: " << page;
    EXPECT_NEAR(number(t["cleave_value"][0]), number(t["peer_value"][0]), 0.01 * number(t["peer_value"][0]));
  }
  // Stability: every case either ran with a finite balance or was refused with its reason.
  {
    auto t = columns(dir / "stability.csv");
    std::size_t ran = 0, refused = 0;
    for (std::size_t i = 0; i < t["case"].size(); ++i) {
      const std::string& o = t["outcome"][i];
      if (o.rfind("ran", 0) == 0) {
        ++ran;
        EXPECT_TRUE(std::isfinite(number(t["energy_balance_error"][i]))) << t["case"][i];
        EXPECT_LT(number(t["energy_balance_error"][i]), 0.1) << t["case"][i];
      } else {
        ++refused;
        EXPECT_EQ(o.rfind("refused: ", 0), 0u) << o;
        EXPECT_GT(o.size(), 12u) << "a refusal names its reason";
      }
    }
    EXPECT_GE(ran, 6u);
    EXPECT_GE(refused, 3u);
    auto d = columns(dir / "stability_seeds.csv");
    for (std::size_t i = 0; i < d["seeds"].size(); ++i)
      if (d["outcome"][i] == "ran") {
        EXPECT_LT(number(d["volume_error"][i]), 1e-9) << d["seeds"][i];
      }
  }
}

// `cleave report`: the sweeps, their CSV files, gnuplot plots and the Markdown page. Each section
// measures with the library's own calls (level set, shatter, PD calibration, scenes) and, for the
// peers, runs their programs (LAMMPS's lmp, Blender) as child processes when they are installed.
#include <cleave/mesh/files.hpp>
#include <cleave/mesh/io.hpp>
#include <cleave/mesh/mass_properties.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/mesh/repair.hpp>
#include <cleave/pd_job.hpp>
#include <cleave/scene.hpp>
#include <cleave/shatter_job.hpp>
#include <cleave/sim/calibration.hpp>
#include <cleave/sim/material.hpp>
#include <cleave/sim/pd_solver.hpp>
#include <cleave/volume/level_set.hpp>
#include <cleave/volume/shatter.hpp>

#include "data_paths.hpp"
#include "process.hpp"
#include "report.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

namespace cleave {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using nlohmann::json;

// A mesh of CGAL's corpus, or an empty path (which every loader refuses) when it cannot be had.
fs::path corpusFile(const std::string& name) {
  auto p = detail::cgalMesh(name);
  return p ? p.value() : fs::path();
}

// Values at or below zero cannot sit on a log axis: they are drawn at this floor (below double
// rounding of a relative error) and the page says so.
constexpr double kLogFloor = 1e-17;

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

std::string num(double v, int digits = 4) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);
  return b;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Least-squares slope of log y against log x over the positive pairs (0 with fewer than two).
double logSlope(const std::vector<double>& x, const std::vector<double>& y) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!(x[i] > 0) || !(y[i] > 0)) continue;
    const double a = std::log(x[i]), b = std::log(y[i]);
    sx += a, sy += b, sxx += a * a, sxy += a * b, ++n;
  }
  const double d = n * sxx - sx * sx;
  return n >= 2 && d != 0 ? (n * sxy - sx * sy) / d : 0.0;
}

struct Table {
  std::string name; // the CSV file's stem
  std::vector<std::string> columns;
  std::vector<std::vector<std::string>> rows;
  void add(std::vector<std::string> row) { rows.push_back(std::move(row)); }
};

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string markdownTable(const Table& t) {
  std::ostringstream o;
  o << "|";
  for (const auto& c : t.columns) o << " " << c << " |";
  o << "\n|";
  for (std::size_t k = 0; k < t.columns.size(); ++k) o << "---|";
  o << "\n";
  for (const auto& r : t.rows) {
    o << "|";
    for (const auto& c : r) {
      std::string cell = c;
      std::replace(cell.begin(), cell.end(), '|', '/');
      o << " " << cell << " |";
    }
    o << "\n";
  }
  return o.str();
}

using process::haveProgram;
using process::runLogged;
using process::shellQuote;

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// One series of a plot: points and their labels (drawn beside them).
struct Series {
  std::string title;
  std::vector<double> x, y;
  std::vector<std::string> labels;
  void add(double a, double b, std::string label = {}) {
    x.push_back(a), y.push_back(b), labels.push_back(std::move(label));
  }
};

struct Plot {
  std::string name, title, xlabel, ylabel;
  bool logx = true, logy = true;
  std::vector<Series> series;
  bool bars = false; // clustered bars: series' y by the first series' labels (x is ignored)
};

class Writer {
public:
  Writer(fs::path dir, ReportResult& result) : dir_(std::move(dir)), result_(result) {
    gnuplot_ = haveProgram("gnuplot");
    if (!gnuplot_) result_.warnings.push_back("gnuplot is not installed (apt-get install gnuplot-nox): no plots");
  }
  bool plots() const { return gnuplot_; }

  Status text(const std::string& name, const std::string& body) {
    const fs::path p = dir_ / name;
    if (auto s = mesh::writeFileAtomically(p, [&](std::ostream& o) { return bool(o << body); }); !s) return s;
    result_.files.push_back(p);
    return {};
  }

  Status csv(const Table& t) {
    std::ostringstream o;
    for (std::size_t k = 0; k < t.columns.size(); ++k) o << (k ? "," : "") << csvField(t.columns[k]);
    o << "\n";
    for (const auto& r : t.rows) {
      for (std::size_t k = 0; k < r.size(); ++k) o << (k ? "," : "") << csvField(r[k]);
      o << "\n";
    }
    return text(t.name + ".csv", o.str());
  }

  // Writes NAME.dat and NAME.gp and has gnuplot draw NAME.png and NAME.svg. Returns whether the plot
  // was drawn (false without gnuplot or when it failed, with a warning).
  bool plot(const Plot& p, bool& floored) {
    std::ostringstream dat;
    for (const Series& s : p.series) {
      dat << "# " << s.title << "\n";
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        double x = s.x[i], y = s.y[i];
        if (p.logx && !(x > 0)) x = kLogFloor, floored = true;
        if (p.logy && !(y > 0)) y = kLogFloor, floored = true;
        std::string label = s.labels[i];
        std::replace(label.begin(), label.end(), '"', '\'');
        dat << num(x, 9) << " " << num(y, 9) << " \"" << label << "\"\n";
      }
      dat << "\n\n";
    }
    if (!text(p.name + ".dat", dat.str())) return false;
    // Gnuplot's enhanced text: quotes become apostrophes, and _ ^ @ & are escaped to stand for themselves.
    auto esc = [](const std::string& s) {
      std::string out;
      for (char c : s) {
        if (c == '"')
          out += '\'';
        else if (c == '_' || c == '^' || c == '@' || c == '&')
          out += std::string("\\\\") + c;
        else
          out += c;
      }
      return out;
    };
    std::ostringstream gp;
    gp << "set datafile separator whitespace\nset title \"" << esc(p.title) << "\"\nset xlabel \"" << esc(p.xlabel)
       << "\"\nset ylabel \"" << esc(p.ylabel) << "\"\nset grid\nset key below\n";
    const char* palette[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"};
    if (p.bars) {
      gp << "set logscale y\nset format y \"10^{%L}\"\nset style data histograms\nset style histogram clustered gap 1\n"
            "set style fill solid 0.8 border -1\nset boxwidth 0.9\nset xtics rotate by -35 font \",8\"\n";
      gp << "plot ";
      for (std::size_t k = 0; k < p.series.size(); ++k)
        gp << (k ? ", " : "") << "'" << p.name << ".dat' index " << k << " using 2:xtic(3) lc rgb '" << palette[k % 6]
           << "' title \"" << esc(p.series[k].title) << "\"";
    } else {
      if (p.logx) gp << "set logscale x\nset format x \"10^{%L}\"\n";
      if (p.logy) gp << "set logscale y\nset format y \"10^{%L}\"\n";
      gp << "plot ";
      for (std::size_t k = 0; k < p.series.size(); ++k) {
        gp << (k ? ", " : "") << "'" << p.name << ".dat' index " << k
           << " using 1:2 with linespoints pt 7 ps 1.1 lw 1.5 lc rgb '" << palette[k % 6] << "' title \""
           << esc(p.series[k].title) << "\"";
        gp << ", '' index " << k << " using 1:2:3 with labels offset char 0.6,0.7 font \",8\" tc rgb '"
           << palette[k % 6] << "' notitle";
      }
    }
    gp << "\n";
    const std::string head =
        "set terminal pngcairo size 1000,620 enhanced font \"DejaVu Sans,11\"\nset output '" + p.name + ".png.part'\n";
    const std::string svg = "set terminal svg size 1000,620 dynamic enhanced font \"DejaVu Sans,11\"\nset output '" +
                            p.name + ".svg.part'\nreplot\n";
    if (!text(p.name + ".gp", head + gp.str() + svg)) return false;
    if (!gnuplot_) return false;
    const int rc = runLogged("cd " + shellQuote(dir_.string()) + " && gnuplot " + shellQuote(p.name + ".gp"),
                             dir_ / (p.name + ".gnuplot.log"));
    std::error_code ec;
    fs::remove(dir_ / (p.name + ".gnuplot.log"), ec);
    for (const char* ext : {".png", ".svg"}) {
      const fs::path part = dir_ / (p.name + ext + std::string(".part")), done = dir_ / (p.name + ext);
      if (rc != 0 || !fs::exists(part)) {
        fs::remove(part, ec);
        result_.warnings.push_back("gnuplot failed on " + p.name + ".gp");
        return false;
      }
      fs::rename(part, done, ec);
      if (ec) return false;
      result_.files.push_back(done);
    }
    return true;
  }

private:
  fs::path dir_;
  ReportResult& result_;
  bool gnuplot_ = false;
};

// One section of the page.
struct Section {
  std::string title, intro, reading;
  std::vector<Table> tables;
  std::vector<Plot> plots;
};

using Say = std::function<void(const std::string&)>; // a line for each measurement

Result<mesh::TriangleMesh> loadRepaired(const fs::path& path) {
  auto loaded = mesh::loadMesh(path);
  if (!loaded) return loaded.status();
  auto fixed = mesh::repair(loaded->mesh);
  if (!fixed) return fixed.status();
  return std::move(fixed->mesh);
}

// ---- Level set: voxel size against volume error and seconds ----
Section levelSetSection(bool quick, const Say& say) {
  Section s;
  s.title = "Level set: voxel size, volume error, seconds";
  s.intro = "Each object is converted to an OpenVDB level set signed by the winding number, at voxel sizes from "
            "its bounding-box diagonal / 24 upwards. The error is |V_levelset − V_ref| / V_ref, with V_ref the "
            "analytic volume (box, polyhedral sphere) or the closed mesh's divergence volume.";
  Table t{"levelset", {"object", "voxels_per_diagonal", "voxel_m", "seconds", "volume_error", "active_voxels"}, {}};
  Plot p{"levelset", "Level set: volume error against seconds", "seconds", "|V_ls - V_ref| / V_ref", true, true, {}};
  struct Object {
    std::string name;
    mesh::TriangleMesh mesh;
    double reference;
  };
  std::vector<Object> objects;
  objects.push_back({"box 0.3 m (analytic)", mesh::makeBox(mesh::Vec3(0.3, 0.2, 0.1)), 0.3 * 0.2 * 0.1});
  {
    mesh::TriangleMesh ball = mesh::makeIcosphere(0.1, 5);
    const double v = mesh::signedVolume(ball);
    objects.push_back({"icosphere r 0.1 m (analytic)", std::move(ball), v});
  }
  for (const char* name : {"bunny00.off", "elephant.off"}) {
    auto m = loadRepaired(corpusFile(name));
    if (!m) continue;
    const double v = mesh::signedVolume(m.value());
    objects.push_back({name, std::move(m).value(), v});
  }
  const std::vector<int> resolutions =
      quick ? std::vector<int>{24, 48, 96, 192} : std::vector<int>{24, 48, 96, 192, 384};
  std::map<std::string, std::pair<std::vector<double>, std::vector<double>>> fit; // voxel, error
  std::map<std::string, std::vector<double>> cost;                                // seconds
  for (const Object& o : objects) {
    Series ser{o.name, {}, {}, {}};
    for (int res : resolutions) {
      volume::LevelSetOptions lo;
      lo.resolution = res;
      const auto t0 = Clock::now();
      auto ls = volume::LevelSet::fromMesh(o.mesh, lo);
      const double sec = since(t0);
      if (!ls) continue;
      const double err = std::abs(ls->volume() - o.reference) / o.reference;
      t.add({o.name, std::to_string(res), num(ls->voxelSize()), num(sec), num(err),
             std::to_string(ls->activeVoxelCount())});
      ser.add(sec, err, std::to_string(res));
      fit[o.name].first.push_back(ls->voxelSize());
      fit[o.name].second.push_back(err);
      cost[o.name].push_back(sec);
      say("levelset " + o.name + " 1/" + std::to_string(res) + ": error " + num(err) + " in " + num(sec) + " s");
    }
    p.series.push_back(std::move(ser));
  }
  std::ostringstream r;
  r << "The volume error falls with the voxel size h as h^p, fitted: ";
  bool first = true;
  for (const Object& o : objects) {
    const auto& f = fit[o.name];
    r << (first ? "" : "; ") << o.name << " p = " << num(logSlope(f.first, f.second), 3);
    first = false;
  }
  r << ". The seconds grow as h^-q: ";
  first = true;
  for (const Object& o : objects) {
    r << (first ? "" : "; ") << o.name << " q = " << num(-logSlope(fit[o.name].first, cost[o.name]), 3);
    first = false;
  }
  r << " (a narrow band is a surface: q tends to 2 once the fixed costs, the winding-number tree above all, are "
       "paid).";
  s.reading = r.str();
  s.tables.push_back(std::move(t));
  s.plots.push_back(std::move(p));
  return s;
}

// ---- Clipping: pieces and triangles against seconds; volume conservation; fallbacks on messy meshes ----
Section clipSection(bool quick, const Say& say) {
  Section s;
  s.title = "Clipping: pieces, triangles, seconds, volume conservation";
  s.intro = "Uniform seeds, `cleave shatter`'s pipeline (runShatter). Seconds are the fracture stages (seeds, Voronoi, "
            "BSP, clip, validate); the error is |Σ V_fragment − V_divergence| / V_divergence of the closed input.";
  // fragments = cells with material, each split cell counted as its solids (a cell that cuts both
  // tips of the bunny's ears gives two fragments).
  Table t{"clip",
          {"mesh", "pieces", "cells_with_material", "cells_split", "split_solids", "fragments", "triangles_out",
           "seconds", "volume_error", "fallbacks"},
          {}};
  Plot p{"clip",
         "Clipping: volume conservation error against seconds (labels: pieces)",
         "seconds (fracture stages)",
         "|sum V_f - V| / V",
         true,
         true,
         {}};
  std::vector<std::pair<std::string, std::vector<std::size_t>>> runs = {
      {"bunny00.off",
       quick ? std::vector<std::size_t>{10, 100, 1000} : std::vector<std::size_t>{10, 100, 1000, 10000}}};
  if (!quick) runs.push_back({"armadillo.off", {10, 100, 1000}});
  std::vector<double> pieces_x, seconds_y;
  double worst = 0;
  for (const auto& [name, counts] : runs) {
    Series ser{name, {}, {}, {}};
    for (std::size_t n : counts) {
      ShatterRequest rq;
      rq.mesh = corpusFile(name);
      rq.pieces = n;
      rq.uniform = true;
      auto r = runShatter(rq);
      if (!r) continue;
      double sec = 0;
      for (const StageRecord& st : r->stages)
        if (st.name == "seeds" || st.name == "voronoi" || st.name == "bsp" || st.name == "clip" ||
            st.name == "validate")
          sec += st.seconds;
      std::size_t tris = 0;
      for (const auto& f : r->shatter.fragments) tris += f.fragment.mesh.triangles.size();
      const double ref = mesh::signedVolume(r->object);
      const double err = std::abs(r->shatter.report.volume_sum - ref) / ref;
      worst = std::max(worst, err);
      const volume::ShatterReport& sr = r->shatter.report;
      t.add({name, std::to_string(n), std::to_string(sr.cells_with_material), std::to_string(sr.cells_split),
             std::to_string(sr.split_solids), std::to_string(r->shatter.fragments.size()), std::to_string(tris),
             num(sec), num(err), std::to_string(sr.fallbacks)});
      ser.add(sec, err, std::to_string(n));
      if (name == "bunny00.off") pieces_x.push_back(double(n)), seconds_y.push_back(sec);
      say("clip " + name + " " + std::to_string(n) + " pieces: " + num(sec) + " s, error " + num(err));
    }
    p.series.push_back(std::move(ser));
  }
  // The messy corpus: holes, open patches, shuffled or degenerate faces.
  Table m{
      "clip_messy", {"mesh", "fragments", "levelset_fallbacks", "share", "volume_error_vs_levelset", "seconds"}, {}};
  std::vector<fs::path> messy;
  if (quick) {
    for (const char* n : {"elephant-with-holes.off", "cube-ouvert.off", "blobby-shuffled.off", "corner_with_hole.off",
                          "degtri_sliding.off", "hedra_open.off"})
      messy.push_back(corpusFile(n));
  } else {
    std::error_code ec;
    const auto corpus = detail::cgalCorpus();
    for (const auto& e : fs::directory_iterator(corpus ? corpus.value() : fs::path(), ec))
      if (e.is_regular_file()) messy.push_back(e.path());
    std::sort(messy.begin(), messy.end());
  }
  std::size_t frags = 0, falls = 0, refused = 0;
  for (const fs::path& path : messy) {
    ShatterRequest rq;
    rq.mesh = path;
    rq.pieces = 16;
    const auto t0 = Clock::now();
    auto r = runShatter(rq);
    if (!r) {
      ++refused;
      continue;
    }
    const auto& rep = r->shatter.report;
    frags += r->shatter.fragments.size(), falls += rep.fallbacks;
    m.add({path.filename().string(), std::to_string(r->shatter.fragments.size()), std::to_string(rep.fallbacks),
           num(double(rep.fallbacks) / std::max<std::size_t>(1, r->shatter.fragments.size()), 3),
           num(std::abs(rep.volume_sum / rep.level_set_volume - 1)), num(since(t0))});
  }
  say("clip messy corpus: " + std::to_string(falls) + " of " + std::to_string(frags) + " fragments from the level set");
  std::ostringstream r;
  r << "Fracture time grows as pieces^" << num(logSlope(pieces_x, seconds_y), 3) << " on the bunny (10 to "
    << (pieces_x.empty() ? 0 : std::size_t(pieces_x.back())) << " pieces); the worst volume conservation error is "
    << num(worst, 3) << (worst < 1e-12 ? " (double rounding: the caps close each fragment exactly)" : "") << ". On "
    << (messy.size() - refused) << " messy meshes (" << refused << " refused as having no interior), " << falls
    << " of " << frags << " fragments (" << num(100.0 * double(falls) / std::max<std::size_t>(frags, 1), 3)
    << "%) were re-extracted from the level set.";
  s.reading = r.str();
  s.tables.push_back(std::move(t));
  s.tables.push_back(std::move(m));
  s.plots.push_back(std::move(p));
  return s;
}

// ---- PD: lattice spacing, horizon factor, safety factor; per-fragment against volumetric ----
Section pdSection(bool quick, const fs::path& scenes, const Say& say) {
  Section s;
  s.title = "Peridynamics: lattice spacing, horizon factor and time step against physics and seconds";
  s.intro = "A pulse along a 0.24 m bar of 8 mm square section (wave speed against sqrt(1.5 K/ρ), K = 40 GPa, "
            "with the surface correction), a notched bar about 24 mm long and 8 mm across pulled apart (released "
            "energy against G × new area, "
            "G = 10 J/m²), the same bar wave at several safety factors (energy balance drift), and the 10 m bunny "
            "drop in per-fragment and volumetric mode against a fine volumetric reference.";
  // Wave speed.
  Table tw{
      "pd_wave", {"spacing_mm", "horizon_factor", "points", "bonds", "steps", "seconds", "speed_ratio", "error"}, {}};
  Plot pw{"pd_wave", "PD: wave-speed error against seconds", "seconds", "|c / sqrt(1.5 K / rho) - 1|", true, true, {}};
  auto wave = [&](double h_mm, double m, Series& ser, const std::string& label) {
    sim::BarWaveOptions o;
    o.spacing = h_mm * 1e-3;
    o.length_cells = int(std::lround(240 / h_mm));
    o.cross_cells = int(std::lround(8 / h_mm));
    o.horizon_factor = m;
    auto r = sim::barWaveSpeed(o);
    if (!r) return;
    const double err = std::abs(r->speed_ratio - 1);
    tw.add({num(h_mm), num(m), std::to_string(r->points), std::to_string(r->bonds), std::to_string(r->steps),
            num(r->seconds), num(r->speed_ratio), num(err)});
    ser.add(r->seconds, err, label);
    say("pd wave h " + num(h_mm) + " mm, m " + num(m) + ": ratio " + num(r->speed_ratio) + " in " + num(r->seconds) +
        " s");
  };
  {
    Series hs{"spacing h (m = 3)", {}, {}, {}}, ms{"horizon factor m (h = 2 mm)", {}, {}, {}};
    for (double h : quick ? std::vector<double>{2, 1.6, 1} : std::vector<double>{2, 1.6, 1, 0.8, 0.5})
      wave(h, 3, hs, num(h) + " mm");
    for (double m : {2.0, 3.0, 4.0, 5.0}) wave(2, m, ms, "m " + num(m));
    pw.series.push_back(std::move(hs));
    pw.series.push_back(std::move(ms));
  }
  // Fracture energy.
  Table tc{
      "pd_crack", {"spacing_mm", "horizon_factor", "points", "steps", "seconds", "released_over_G_area", "error"}, {}};
  Plot pc{"pd_crack", "PD: fracture-energy error against seconds", "seconds", "|E_released / (G A) - 1|", true, true,
          {}};
  auto crack = [&](double h_mm, double m, Series& ser, const std::string& label) {
    sim::NotchedBarOptions o;
    o.spacing = h_mm * 1e-3;
    o.length_cells = 2 * int(std::lround(12 / h_mm)); // even: the cut plane falls between two layers
    o.cross_cells = int(std::lround(8 / h_mm));
    o.notch_cells = std::max(1, o.cross_cells / 4);
    o.horizon_factor = m;
    auto r = sim::notchedBarRelease(o);
    if (!r) return;
    const double ratio = r->released / r->expected;
    tc.add({num(h_mm), num(m), std::to_string(r->points), std::to_string(r->steps), num(r->seconds), num(ratio),
            num(std::abs(ratio - 1))});
    ser.add(r->seconds, std::abs(ratio - 1), label);
    say("pd crack h " + num(h_mm) + " mm, m " + num(m) + ": released/GA " + num(ratio) + " in " + num(r->seconds) +
        " s");
  };
  {
    Series hs{"spacing h (m = 3)", {}, {}, {}}, ms{"horizon factor m (h = 2 mm)", {}, {}, {}};
    for (double h : quick ? std::vector<double>{2, 1.6} : std::vector<double>{2, 1.6, 1, 0.8})
      crack(h, 3, hs, num(h) + " mm");
    for (double m : quick ? std::vector<double>{2, 4} : std::vector<double>{2, 4, 5}) crack(2, m, ms, "m " + num(m));
    pc.series.push_back(std::move(hs));
    pc.series.push_back(std::move(ms));
  }
  // Safety factor against energy drift.
  Table ts{"pd_safety", {"safety", "steps", "seconds", "energy_balance_error", "outcome"}, {}};
  Plot ps{"pd_safety", "PD: energy drift against seconds (labels: safety factor)",
          "seconds",   "energy balance error",
          true,        true,
          {}};
  {
    Series ser{"bar wave, h = 2 mm, m = 3", {}, {}, {}};
    for (double f : {0.1, 0.2, 0.4, 0.7, 1.0, 1.2}) {
      sim::BarWaveOptions o;
      o.spacing = 2e-3;
      o.length_cells = 120;
      o.cross_cells = 4;
      o.safety = f;
      auto r = sim::barWaveSpeed(o);
      if (!r) {
        ts.add({num(f), "", "", "", "refused: " + r.status().message()});
        continue;
      }
      const bool diverged = !std::isfinite(r->energy_error) || r->energy_error > 1;
      ts.add(
          {num(f), std::to_string(r->steps), num(r->seconds), num(r->energy_error), diverged ? "diverged" : "stable"});
      if (!diverged) ser.add(r->seconds, r->energy_error, num(f));
      say("pd safety " + num(f) + ": drift " + num(r->energy_error));
    }
    ps.series.push_back(std::move(ser));
  }
  // Per-fragment against volumetric.
  Table tm{"pd_modes",
           {"mode", "points", "bonds", "pieces", "pd_seconds", "seconds_per_frame", "piece_mass_ks_distance"},
           {}};
  Plot pm{"pd_modes",
          "PD modes: piece-size distribution error against seconds per frame",
          "seconds per frame",
          "KS distance of the piece-mass distribution",
          true,
          true,
          {}};
  std::string modes_reading;
  {
    auto scene = loadScene(scenes / "table3-bunny-drop-10m.json");
    if (scene) {
      struct Run {
        std::string label;
        std::size_t points, bonds, pieces;
        double pd_seconds, spf;
        std::vector<double> piece_mass; // sorted
      };
      auto runMode = [&](sim::PdMode mode, std::size_t points) -> std::optional<Run> {
        Scene sc = scene.value();
        sc.mode = mode;
        sc.points = points;
        sc.spacing = 0;
        sc.duration = 1.6; // the fall (1.43 s) and the PD phase: the pieces are decided at the switch
        sc.fragment_format.reset();
        sc.gltf = false;
        sc.frames = false;
        auto r = runScene(sc);
        if (!r) say("pd mode: " + r.status().message());
        if (!r || !r->event) return std::nullopt;
        std::map<std::uint32_t, double> mass;
        for (const SceneFragment& f : r->fragments) mass[f.piece] += f.mass;
        Run run{mode == sim::PdMode::PerFragment ? "per fragment" : "volumetric " + std::to_string(r->event->points),
                r->event->points,
                r->event->bonds,
                r->event->clusters,
                0,
                r->seconds_per_frame,
                {}};
        for (const StageRecord& st : r->stages)
          if (st.name == "peridynamics") run.pd_seconds = st.seconds;
        for (const auto& [k, v] : mass) run.piece_mass.push_back(v);
        std::sort(run.piece_mass.begin(), run.piece_mass.end());
        say("pd mode " + run.label + ": " + std::to_string(run.pieces) + " pieces, " + num(run.spf) + " s per frame");
        return run;
      };
      // Mass-weighted CDFs of piece mass: the largest gap between them.
      auto ks = [](const std::vector<double>& a, const std::vector<double>& b) {
        std::vector<double> grid(a);
        grid.insert(grid.end(), b.begin(), b.end());
        double ta = 0, tb = 0;
        for (double v : a) ta += v;
        for (double v : b) tb += v;
        double worst = 0;
        for (double g : grid) {
          double ca = 0, cb = 0;
          for (double v : a) ca += v <= g ? v : 0;
          for (double v : b) cb += v <= g ? v : 0;
          worst = std::max(worst, std::abs(ca / ta - cb / tb));
        }
        return worst;
      };
      const std::size_t reference_points = quick ? 12000 : 50000;
      auto ref = runMode(sim::PdMode::Volumetric, reference_points);
      std::vector<std::optional<Run>> runs;
      runs.push_back(runMode(sim::PdMode::PerFragment, 0));
      for (std::size_t n : quick ? std::vector<std::size_t>{2000, 5000} : std::vector<std::size_t>{2000, 5000, 20000})
        runs.push_back(runMode(sim::PdMode::Volumetric, n));
      Series ser{"against volumetric " + std::to_string(ref ? ref->points : 0) + " points", {}, {}, {}};
      for (const auto& r : runs) {
        if (!r || !ref) continue;
        const double d = ks(r->piece_mass, ref->piece_mass);
        tm.add({r->label, std::to_string(r->points), std::to_string(r->bonds), std::to_string(r->pieces),
                num(r->pd_seconds), num(r->spf), num(d)});
        ser.add(r->spf, d, r->label);
      }
      if (ref) {
        tm.add({ref->label + " (reference)", std::to_string(ref->points), std::to_string(ref->bonds),
                std::to_string(ref->pieces), num(ref->pd_seconds), num(ref->spf), "0"});
        modes_reading = " The reference (" + std::to_string(ref->points) + " points) ends in " +
                        std::to_string(ref->pieces) + " pieces; the per-fragment mode gets " +
                        (runs[0] ? std::to_string(runs[0]->pieces) : std::string("?")) + " at " +
                        (runs[0] ? num(runs[0]->spf, 3) : std::string("?")) + " s per frame against " +
                        num(ref->spf, 3) + ".";
      }
      pm.series.push_back(std::move(ser));
    }
  }
  std::ostringstream r;
  // Rows of a sweep table where column `key` equals `value`: (sweep value, error).
  auto pick = [](const Table& t, std::size_t key, const std::string& value, std::size_t sweep, std::size_t err) {
    std::vector<std::pair<double, double>> out;
    for (const auto& row : t.rows)
      if (row[key] == value) out.emplace_back(std::stod(row[sweep]), std::stod(row[err]));
    return out;
  };
  auto describe = [&](const char* what, const Table& t, std::size_t err) {
    const auto by_h = pick(t, 1, "3", 0, err), by_m = pick(t, 0, "2", 1, err);
    if (by_h.empty()) return;
    const auto finest = *std::min_element(by_h.begin(), by_h.end());
    const auto coarsest = *std::max_element(by_h.begin(), by_h.end());
    r << "The " << what << " error is " << num(100 * coarsest.second, 3) << "% at h = " << num(coarsest.first)
      << " mm and " << num(100 * finest.second, 3) << "% at h = " << num(finest.first) << " mm (m = 3)";
    if (!by_m.empty()) {
      const auto best =
          *std::min_element(by_m.begin(), by_m.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
      r << "; at h = 2 mm the best horizon factor is m = " << num(best.first) << " (" << num(100 * best.second, 3)
        << "%)";
    }
    r << ". ";
  };
  describe("wave-speed", tw, 7);
  describe("fracture-energy", tc, 6);
  {
    std::vector<double> f, drift;
    std::size_t refused = 0;
    for (const auto& row : ts.rows) {
      if (row[4] != "stable") {
        ++refused;
        continue;
      }
      f.push_back(std::stod(row[0])), drift.push_back(std::stod(row[3]));
    }
    if (!f.empty())
      r << "The energy drift over the run grows as safety^" << num(logSlope(f, drift), 3) << ", from "
        << num(drift.front(), 3) << " at " << num(f.front()) << " to " << num(drift.back(), 3) << " at "
        << num(f.back()) << " of the stable step" << (refused ? "; a factor above 1 is refused" : "") << ".";
  }
  r << modes_reading;
  s.reading = r.str();
  s.tables = {tw, tc, ts, tm};
  s.plots = {pw, pc, ps, pm};
  return s;
}

// The paper's seconds per frame (i7-6700), Tables 1, 3 and 4; the camel stands in for the horse.
const std::map<std::string, double>& paperSecondsPerFrame() {
  static const std::map<std::string, double> m = {{"table1-cube", 0.012},
                                                  {"table3-bunny-drop-10m", 0.010},
                                                  {"table3-camel-drop-10m", 0.016},
                                                  {"table3-duck-drop-10m", 0.011},
                                                  {"table3-cube-drop-10m", 0.006},
                                                  {"table3-bunny-drop-20m", 0.017},
                                                  {"table3-camel-drop-20m", 0.023},
                                                  {"table3-duck-drop-20m", 0.024},
                                                  {"table3-cube-drop-20m", 0.011},
                                                  {"table4-bunny-ball-10ms", 0.007},
                                                  {"table4-bunny-ball-15ms", 0.013},
                                                  {"table4-bunny-ball-20ms", 0.029},
                                                  {"table4-camel-ball-10ms", 0.011},
                                                  {"table4-camel-ball-15ms", 0.019},
                                                  {"table4-camel-ball-20ms", 0.032}};
  return m;
}

Section scenesSection(bool quick, const fs::path& scenes, const Say& say) {
  Section s;
  s.title = "Whole scenes: the paper's Tables 1, 3 and 4";
  s.intro = "Each scene from data/scenes, per-fragment mode. Seconds per frame: the simulation stages (flight, "
            "peridynamics, rigid) over the 60 fps frames, the median of the runs; 'all stages' adds the pre-fracture. "
            "The paper's figures were measured on an i7-6700.";
  Table t{"scenes",
          {"scene", "fragments", "pieces", "seconds_per_frame", "paper", "speed_up", "all_stages_per_frame",
           "switch_energy_error", "rigid_error"},
          {}};
  Plot p{"scenes", "Seconds per frame: cleave against the paper (log scale)", "", "seconds per frame", false, true, {}};
  p.bars = true;
  Series cs{"cleave (simulation)", {}, {}, {}}, ps{"paper (i7-6700)", {}, {}, {}};
  std::vector<std::string> names;
  if (quick) {
    names = {"table3-bunny-drop-10m", "table3-duck-drop-10m", "table4-bunny-ball-10ms", "table4-camel-ball-20ms"};
  } else {
    for (const auto& [k, v] : paperSecondsPerFrame()) names.push_back(k);
  }
  const int runs = quick ? 1 : 3;
  std::vector<double> ratios;
  for (const std::string& name : names) {
    auto scene = loadScene(scenes / (name + ".json"));
    if (!scene) continue;
    scene->fragment_format.reset();
    scene->gltf = false;
    scene->frames = false;
    std::vector<double> spf, all;
    std::optional<SceneResult> last;
    for (int k = 0; k < runs; ++k) {
      auto r = runScene(scene.value());
      if (!r) {
        say(name + ": " + r.status().message());
        break;
      }
      spf.push_back(r->seconds_per_frame);
      double total = 0;
      for (const StageRecord& st : r->stages) total += st.seconds;
      all.push_back(total / std::max(1.0, scene->duration * scene->frame_rate));
      last = std::move(r).value();
    }
    if (!last || !last->event) continue;
    const double paper = paperSecondsPerFrame().at(name), m = median(spf);
    double sw = 0, rigid = -1;
    for (const auto& x : last->event->switches) sw = std::max(sw, x.energy_error);
    for (const StageRecord& st : last->stages)
      if (st.name == "rigid") rigid = st.error;
    t.add({name, std::to_string(last->fragments.size()), std::to_string(last->event->clusters), num(m), num(paper),
           num(paper / m, 3) + "x", num(median(all)), num(sw), num(rigid)});
    cs.add(0, m, name);
    ps.add(0, paper, name);
    ratios.push_back(paper / m);
    say("scene " + name + ": " + num(m) + " s per frame (paper " + num(paper) + ")");
  }
  p.series = {cs, ps};
  std::ostringstream r;
  if (!ratios.empty())
    r << "Per frame, cleave's simulation is " << num(*std::min_element(ratios.begin(), ratios.end()), 3) << "x to "
      << num(*std::max_element(ratios.begin(), ratios.end()), 3) << "x faster than the paper (median "
      << num(median(ratios), 3) << "x) on " << ratios.size()
      << " scenes, with every phase switch conserving energy to the error shown.";
  s.reading = r.str();
  s.tables.push_back(std::move(t));
  s.plots.push_back(std::move(p));
  return s;
}

// ---- Peers ----
Section peersSection(bool quick, const fs::path& source, const fs::path& work, const Say& say,
                     std::vector<std::string>& warnings) {
  Section s;
  s.title = "Peers: LAMMPS (peri/pmb) and Blender's Cell Fracture";
  s.intro = "The same inputs through both programs on this machine, one thread / one rank. LAMMPS: its own "
            "examples/peri/in.peri.pmb against data/scenes/lammps-peri-pmb.json; the error column is the mean "
            "damage at step 1000 (LAMMPS is the reference). Blender: Cell Fracture on CGAL's bunny, 100 pieces "
            "(full report only); the error is the volume sum against the mesh's divergence volume.";
  Table t{"peers",
          {"peer", "case", "cleave_seconds", "peer_seconds", "peer_over_cleave", "cleave_value", "peer_value", "what"},
          {}};
  const fs::path example = "/usr/share/lammps/examples/peri/in.peri.pmb";
  if (haveProgram("lmp") && fs::exists(example)) {
    // The example with the mean damage printed every 100 steps.
    std::istringstream in(readText(example));
    std::ostringstream out;
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("run", 0) == 0) out << "compute 2 all reduce ave c_1\nthermo_style custom step c_2\nthermo 100\n";
      out << line << "\n";
    }
    const fs::path dir = work / "lammps";
    std::error_code ec;
    fs::create_directories(dir, ec);
    std::ofstream(dir / "in.peri") << out.str();
    const int rc =
        runLogged("cd " + shellQuote(dir.string()) + " && lmp -in in.peri -log none -echo none", dir / "lmp.txt");
    double lt = 0, ld = -1;
    std::istringstream log(readText(dir / "lmp.txt"));
    for (std::string line; std::getline(log, line);) {
      if (line.rfind("Loop time of ", 0) == 0) lt = std::atof(line.c_str() + 13);
      std::istringstream w(line);
      long step = 0;
      double d = 0;
      std::string rest;
      if ((w >> step >> d) && !(w >> rest) && step == 1000) ld = d;
    }
    auto c = runPdScene(source / "data/scenes/lammps-peri-pmb.json", 1);
    if (rc == 0 && lt > 0 && ld >= 0 && c) {
      const json j = json::parse(c->report_json);
      double cd = -1;
      for (const auto& e : j["mean_damage"])
        if (e[0].get<long>() == 1000) cd = e[1].get<double>();
      const double ct = j["wall_seconds"].get<double>();
      t.add({"LAMMPS " + std::string("peri/pmb"), "cylinder hit by an indenter, 1000 steps", num(ct), num(lt),
             num(lt / ct, 3) + "x", num(cd, 6), num(ld, 6), "mean damage at step 1000"});
      say("peers LAMMPS " + num(lt) + " s, cleave " + num(ct) + " s");
    } else {
      warnings.push_back("LAMMPS ran but its output could not be read (see " + (dir / "lmp.txt").string() + ")");
    }
  } else {
    warnings.push_back("LAMMPS is not installed (apt-get install lammps lammps-examples): no LAMMPS row");
  }
  if (!quick) {
    const fs::path script = source / "bench/blender_fracture.py";
    if (haveProgram("blender") && fs::exists(script)) {
      const fs::path mesh_path = corpusFile("bunny00.off"), out_json = work / "blender.json";
      const int rc = runLogged("blender -b --factory-startup --python " + shellQuote(script.string()) + " -- " +
                                   shellQuote(mesh_path.string()) + " 100 1 " + shellQuote(out_json.string()),
                               work / "blender.log");
      ShatterRequest rq;
      rq.mesh = mesh_path;
      rq.pieces = 100;
      rq.uniform = true;
      const auto t0 = Clock::now();
      auto r = runShatter(rq);
      const double ct = since(t0);
      if (rc == 0 && fs::exists(out_json) && r) {
        const json b = json::parse(readText(out_json));
        const double ref = mesh::signedVolume(r->object);
        const double cerr = std::abs(r->shatter.report.volume_sum - ref) / ref;
        t.add({"Blender Cell Fracture", "bunny00, 100 pieces", num(ct), num(b["seconds"].get<double>()),
               num(b["seconds"].get<double>() / ct, 3) + "x", num(cerr, 3),
               num(std::abs(b["relative_error"].get<double>()), 3), "volume error (cleave: whole command)"});
        say("peers Blender " + num(b["seconds"].get<double>()) + " s, cleave " + num(ct) + " s");
      } else {
        warnings.push_back("Blender's Cell Fracture did not run (see " + (work / "blender.log").string() + ")");
      }
    } else {
      warnings.push_back("Blender is not installed (apt-get install blender): no Cell Fracture row");
    }
  }
  std::ostringstream r;
  for (const auto& row : t.rows)
    r << row[0] << ": " << row[4] << " the time of cleave, " << row[7] << " " << row[5] << " (cleave) against "
      << row[6] << ". ";
  if (t.rows.empty()) r << "No peer is installed on this machine.";
  s.reading = r.str();
  s.tables.push_back(std::move(t));
  return s;
}

// ---- Numerical stability ----
Section stabilitySection(bool quick, const Say& say) {
  Section s;
  s.title = "Numerical stability: stiff and extreme cases";
  s.intro = "A 3 cm block of 6 × 6 × 6 points (h = 5 mm, δ = 3h, G = 10 J/m², ρ = 2500 kg/m³) touching an "
            "elastic ground is thrown at it at speed v and runs for five times the longer of a wave crossing and "
            "the time it takes to travel its own size, capped at 200,000 steps; the step is chosen automatically. Then "
            "the inputs that are refused, with their messages, "
            "and degenerate seeds through the shatter stage.";
  Table t{"stability",
          {"case", "bulk_modulus_Pa", "speed_m_s", "time_step_s", "steps", "seconds", "energy_balance_error",
           "broken_bonds", "outcome"},
          {}};
  const double h = 5e-3, rho = 2500, G = 10, size = 6 * h;
  auto block = [&](const std::string& name, double K, double v, double given_step) {
    std::vector<std::string> row{name, num(K), num(v)};
    auto refuse = [&](const Status& st) {
      row.insert(row.end(), {"", "", "", "", "", "refused: " + st.message()});
      t.add(row);
    };
    auto pts = sim::latticeInBox(sim::Vec3(0, 0, 0.5 * h), sim::Vec3(size - h, size - h, size - 0.5 * h), h);
    if (!pts) return refuse(pts.status());
    sim::BondOptions bo;
    bo.horizon = 3 * h;
    auto bonds = sim::buildBonds(pts.value(), bo);
    if (!bonds) return refuse(bonds.status());
    auto pmb = sim::pmbConstants(K, G, 3 * h);
    if (!pmb) return refuse(pmb.status());
    double lowest = HUGE_VAL;
    for (const sim::Vec3& x : pts->position) lowest = std::min(lowest, x.z());
    sim::SolverOptions so;
    so.ground = sim::Ground{sim::Vec3::UnitZ(), lowest, 0, 1}; // touching at t = 0
    so.time_step = given_step;
    auto made = sim::PdSolver::create(pts.value(), std::move(bonds).value(), pmb.value(), rho, so);
    if (!made) return refuse(made.status());
    sim::PdSolver solver = std::move(made).value();
    for (auto& vel : solver.velocities()) vel = sim::Vec3(0, 0, -v);
    const double c = std::sqrt(K / rho);
    const double span = 5 * std::max(size / c, std::isfinite(v) && v > 0 ? size / v : 0.0);
    const auto t0 = Clock::now();
    Status st;
    while (solver.time() < span && solver.steps() < 200000 && st) st = solver.step(64);
    const sim::EnergyAccount e = solver.energy();
    row.insert(row.end(), {num(solver.timeStep()), std::to_string(solver.steps()), num(since(t0)), num(e.balance_error),
                           std::to_string(solver.brokenBonds()),
                           !st                        ? (solver.steps() == 0 ? "refused: " : "stopped: ") + st.message()
                           : solver.steps() >= 200000 ? "ran (step cap)"
                                                      : "ran"});
    t.add(row);
    say("stability " + name + ": " + row.back());
  };
  const double glass = sim::materialPreset("glass").value().bulk_modulus;
  for (double K :
       quick ? std::vector<double>{1e6, 1e9, 1e12} : std::vector<double>{1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12})
    block("stiffness sweep", K, 10, 0);
  for (double v : quick ? std::vector<double>{1, 100, 2000} : std::vector<double>{0.1, 1, 10, 100, 500, 1000, 2000})
    block("impact speed sweep (glass)", glass, v, 0);
  block("a given step 10x the stable one", glass, 10, 1e-4);
  block("a non-finite bulk modulus", std::numeric_limits<double>::infinity(), 10, 0);
  block("a non-finite impact speed", glass, std::numeric_limits<double>::quiet_NaN(), 0);
  // A tiny fragment: one point of 0.1 mm³ bouncing (the per-fragment mode's smallest pieces).
  {
    auto pts = sim::pointsAtCentroids(std::vector<sim::Vec3>{sim::Vec3(0, 0, 1e-4)}, std::vector<double>{1e-12});
    std::vector<std::string> row{"a 1e-12 m3 fragment bouncing", num(glass), "10"};
    if (pts) {
      pts->contact_radius = {1e-4};
      sim::BondOptions bo;
      bo.horizon = 3 * pts->spacing;
      sim::SolverOptions so;
      so.ground = sim::Ground{sim::Vec3::UnitZ(), 0, 0, 1};
      auto made = sim::PdSolver::create(pts.value(), sim::buildBonds(pts.value(), bo).value(),
                                        sim::pmbConstants(glass, G, bo.horizon).value(), rho, so);
      if (made) {
        sim::PdSolver solver = std::move(made).value();
        solver.velocities()[0] = sim::Vec3(0, 0, -10);
        const auto t0 = Clock::now();
        Status st;
        while (st && !(solver.velocities()[0].z() > 0 && solver.positions()[0].z() > 1e-4) && solver.steps() < 200000)
          st = solver.step(16);
        row.insert(row.end(), {num(solver.timeStep()), std::to_string(solver.steps()), num(since(t0)),
                               num(solver.energy().balance_error), "0",
                               st ? "ran: rebound at " + num(solver.velocities()[0].z(), 4) + " m/s" : st.message()});
      } else {
        row.insert(row.end(), {"", "", "", "", "", "refused: " + made.status().message()});
      }
    }
    t.add(row);
  }
  // Degenerate seeds through the shatter stage: a 10 cm box.
  Table d{"stability_seeds", {"seeds", "count", "fragments", "duplicates_merged", "volume_error", "outcome"}, {}};
  {
    const mesh::TriangleMesh box = mesh::makeBox(mesh::Vec3(0.1, 0.1, 0.1));
    volume::LevelSetOptions lo;
    lo.resolution = 64;
    auto ls = volume::LevelSet::fromMesh(box, lo);
    const double ref = mesh::signedVolume(box);
    auto cut = [&](const std::string& name, const std::vector<mesh::Vec3>& seeds) {
      if (!ls) return;
      auto r = volume::shatter(box, ls.value(), seeds);
      if (!r) {
        d.add({name, std::to_string(seeds.size()), "", "", "", "refused: " + r.status().message()});
        return;
      }
      d.add({name, std::to_string(seeds.size()), std::to_string(r->fragments.size()),
             std::to_string(r->report.duplicate_seeds), num(std::abs(r->report.volume_sum - ref) / ref), "ran"});
    };
    const mesh::Vec3 c(0, 0, 0);
    cut("one seed", {c});
    cut("two seeds", {c - mesh::Vec3(0.01, 0, 0), c + mesh::Vec3(0.01, 0, 0)});
    cut("100 copies of one seed", std::vector<mesh::Vec3>(100, c + mesh::Vec3(0.003, -0.002, 0.001)));
    std::vector<mesh::Vec3> grid, plane;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) grid.push_back(mesh::Vec3(0.03 * (i - 1), 0.03 * (j - 1), 0.03 * (k - 1)));
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 5; ++j) plane.push_back(mesh::Vec3(0.02 * (i - 2), 0.02 * (j - 2), 0));
    cut("a regular 3x3x3 grid (cospherical)", grid);
    cut("25 coplanar seeds", plane);
    cut("a seed outside the object", {c, mesh::Vec3(1, 1, 1)});
    cut("a non-finite seed", {c, mesh::Vec3(std::nan(""), 0, 0)});
  }
  std::size_t ran = 0, refused = 0;
  double worst = 0;
  for (const auto& row : t.rows) {
    if (row.back().rfind("ran", 0) == 0) {
      ++ran;
      worst = std::max(worst, std::stod(row[6]));
    } else {
      ++refused;
    }
  }
  double seeds_worst = 0;
  std::size_t seeds_ran = 0;
  for (const auto& row : d.rows)
    if (row.back() == "ran") ++seeds_ran, seeds_worst = std::max(seeds_worst, std::stod(row[4]));
  s.reading = std::to_string(ran) + " cases ran, with a worst energy balance error of " + num(worst, 3) + "; " +
              std::to_string(refused) + " were refused up front with the reason shown. " + std::to_string(seeds_ran) +
              " of " + std::to_string(d.rows.size()) +
              " degenerate seed sets gave fragments whose volumes add up to the box's within " + num(seeds_worst, 3) +
              "; the rest were refused.";
  s.tables = {t, d};
  return s;
}

} // namespace

Result<ReportResult> runReport(const ReportOptions& options) {
  const auto t0 = Clock::now();
  ReportResult out;
  const fs::path source = options.source_dir.empty() ? fs::current_path() : options.source_dir;
  const fs::path scenes = source / "data/scenes";
  if (!fs::exists(scenes / "table3-bunny-drop-10m.json"))
    return {ErrorCode::NotFound, scenes.string() + ": the paper's scenes are not there (give --source)"};
  std::error_code ec;
  fs::create_directories(options.out_dir, ec);
  if (ec || !fs::is_directory(options.out_dir))
    return {ErrorCode::IoError, options.out_dir.string() + ": cannot make the folder: " + ec.message()};
  const fs::path work = options.out_dir / ".work";
  fs::create_directories(work, ec);
  Writer w(options.out_dir, out);
  const Say say = [&](const std::string& line) {
    if (options.progress) options.progress(line);
  };

  std::vector<Section> sections;
  sections.push_back(scenesSection(options.quick, scenes, say));
  sections.push_back(levelSetSection(options.quick, say));
  sections.push_back(clipSection(options.quick, say));
  sections.push_back(pdSection(options.quick, scenes, say));
  sections.push_back(peersSection(options.quick, source, work, say, out.warnings));
  sections.push_back(stabilitySection(options.quick, say));

  std::ostringstream md;
  const std::time_t now = std::time(nullptr);
  char date[32];
  std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  md << "# cleave: error against run time\n\n"
     << (options.quick ? "The quick report (`cleave report --quick`)" : "The full report (`cleave report`)")
     << ", made " << date << " on " << std::thread::hardware_concurrency()
     << " hardware threads. Each plot puts an error on one axis and seconds on the other, so that the settings "
        "worth using (the Pareto front: nothing both faster and more accurate) stand out. Every table is also a CSV "
        "file beside this page.\n\n";
  for (const Section& s : sections) {
    md << "## " << s.title << "\n\n" << s.intro << "\n\n";
    for (const Plot& p : s.plots) {
      bool floored = false;
      if (w.plot(p, floored))
        md << "![" << p.title << "](" << p.name << ".png)\n\n[SVG](" << p.name << ".svg)"
           << (floored ? " · values of 0 are drawn at 1e-17" : "") << "\n\n";
    }
    for (const Table& t : s.tables) {
      if (auto st = w.csv(t); !st) return st;
      md << "`" << t.name << ".csv`\n\n" << markdownTable(t) << "\n";
    }
    md << "**Reading.** " << s.reading << "\n\n";
  }
  if (!out.warnings.empty()) {
    md << "## Left out on this machine\n\n";
    for (const std::string& x : out.warnings) md << "- " << x << "\n";
    md << "\n";
  }
  out.seconds = since(t0);
  md << "Made in " << num(out.seconds, 3) << " s.\n";
  out.markdown = md.str();
  if (auto st = w.text("report.md", out.markdown); !st) return st;
  fs::remove_all(work, ec);
  return out;
}

} // namespace cleave

/// @file scene_common.hpp
/// @brief Internal to src/lib: what the PD scene and the event scene readers share: a JSON reader that
///        names the path of the first problem, corpus mesh paths, the point budget and the nearest-seed
///        owner of lattice points.
#pragma once

#include "data_paths.hpp"

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/text.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace cleave::scene_detail {

using nlohmann::json;

// Reads typed values out of a JSON object, collecting the first problem with its JSON path.
class Reader {
public:
  explicit Reader(std::string file) : file_(std::move(file)) {}
  bool failed() const { return !error_.empty(); }
  const std::string& error() const { return error_; }
  // Keys and values come from the document: a key with a newline in it must not break the line.
  void fail(const std::string& path, const std::string& what) {
    if (error_.empty())
      error_ = printableLine(file_ + ": " + (path.empty() ? std::string("the document") : path) + ": " + what);
  }
  void allow(const json& obj, const std::string& path, std::set<std::string> keys) {
    if (!obj.is_object()) return fail(path, "must be an object");
    for (const auto& [k, v] : obj.items())
      if (!keys.count(k)) fail(path + "/" + k, "unknown key");
  }
  double number(const json& obj, const std::string& path, const char* key, std::optional<double> fallback = {}) {
    if (!obj.contains(key)) {
      if (fallback) return *fallback;
      fail(path + "/" + key, "missing");
      return 0;
    }
    const json& v = obj[key];
    if (!v.is_number()) {
      fail(path + "/" + key, "must be a number");
      return 0;
    }
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(path + "/" + key, "must be finite");
    return x;
  }
  bool flag(const json& obj, const std::string& path, const char* key, bool fallback) {
    if (!obj.contains(key)) return fallback;
    if (!obj[key].is_boolean()) {
      fail(path + "/" + key, "must be true or false");
      return fallback;
    }
    return obj[key].get<bool>();
  }
  // A whole number from `lo` to `hi`, or `fallback` when absent. One that is not, fails with `what`
  // and reads as `lo`, so that the caller's cast to an integer type holding [lo, hi] is always
  // defined (bench/fuzz.sh: a count of -2 was cast to std::size_t after its failure was noted).
  double whole(const json& obj, const std::string& path, const char* key, double lo, double hi,
               std::optional<double> fallback, const std::string& what) {
    const double x = number(obj, path, key, fallback);
    if (failed()) return lo;
    if (!(x == std::floor(x) && x >= lo && x <= hi)) {
      fail(path + "/" + key, what);
      return lo;
    }
    return x;
  }
  double positive(const json& obj, const std::string& path, const char* key, std::optional<double> fallback = {}) {
    const double x = number(obj, path, key, fallback);
    if (!failed() && !(x > 0)) fail(path + "/" + key, "must be positive");
    return x;
  }
  mesh::Vec3 vec(const json& obj, const std::string& path, const char* key, std::optional<mesh::Vec3> fallback = {}) {
    if (!obj.contains(key)) {
      if (fallback) return *fallback;
      fail(path + "/" + key, "missing");
      return mesh::Vec3::Zero();
    }
    const json& v = obj[key];
    if (!v.is_array() || v.size() != 3) {
      fail(path + "/" + key, "must be [x, y, z]");
      return mesh::Vec3::Zero();
    }
    mesh::Vec3 out;
    for (int i = 0; i < 3; ++i) {
      if (!v[i].is_number() || !std::isfinite(v[i].get<double>())) {
        fail(path + "/" + key + "/" + std::to_string(i), "must be a finite number");
        return mesh::Vec3::Zero();
      }
      out[i] = v[i].get<double>();
    }
    return out;
  }
  std::string text(const json& obj, const std::string& path, const char* key, std::set<std::string> choices,
                   std::optional<std::string> fallback = {}) {
    if (!obj.contains(key)) {
      if (fallback) return *fallback;
      fail(path + "/" + key, "missing");
      return {};
    }
    if (!obj[key].is_string()) {
      fail(path + "/" + key, "must be a string");
      return {};
    }
    const std::string s = obj[key].get<std::string>();
    if (!choices.empty() && !choices.count(s)) fail(path + "/" + key, "unknown value '" + s + "'");
    return s;
  }

private:
  std::string file_, error_;
};

// Largest estimated memory of a scene's points and bonds (bytes).
constexpr double kPdMemoryBudget = 4.0 * (1ull << 30);
// Bytes per lattice point before any bond: the box lattice sampling walks (position, volume, owner:
// 36 B) and the solver's per-point state (positions, velocities, forces, masses, s0, ...: ~200 B).
constexpr double kBytesPerPointAlone = 240;

// A scene's text as JSON, or ParseError "FILE: not valid JSON: ...".
inline Result<nlohmann::json> parseJson(const std::string& text, const std::string& file) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    return {ErrorCode::ParseError, file + ": not valid JSON: " + e.what()};
  }
}

// "cgal:NAME" is NAME in CGAL's corpus, "assimp:PATH" is PATH in assimp's test models and
// "sweethome3d:ARCHIVE.sh3f/FOLDER/MODEL.obj" a model of sweethome3d-furniture, all found at run time
// (data_paths.hpp says where); any other spec is a path, relative to the scene's folder unless
// absolute. Fails as detail::cgalMesh and detail::sweetHome3dModel do for a name that cannot be had.
inline Result<std::filesystem::path> meshPath(const std::string& spec, const std::filesystem::path& scene) {
  if (spec.rfind("cgal:", 0) == 0) return detail::cgalMesh(spec.substr(5));
  if (spec.rfind("assimp:", 0) == 0) return detail::assimpModels() / spec.substr(7);
  if (spec.rfind("sweethome3d:", 0) == 0) return detail::sweetHome3dModel(spec.substr(12));
  const std::filesystem::path p(spec);
  return p.is_absolute() ? p : scene.parent_path() / p;
}

// How many points a lattice of spacing h can hold in a box of this extent (an upper bound).
inline double latticeBound(const mesh::Vec3& extent, double h) {
  double n = 1;
  for (int k = 0; k < 3; ++k) n *= std::floor(std::max(extent[k], 0.0) / h) + 1;
  return n;
}

// Points alone (their state and the box lattice that sampling walks) must fit the budget before a
// lattice is made, or nothing is allocated.
inline Status pointBudget(double bound) {
  if (bound * kBytesPerPointAlone <= kPdMemoryBudget) return Status::ok();
  char text[200];
  std::snprintf(text, sizeof text, "about %.3g points would need %.3g GiB before any bond, over the budget of %.3g GiB",
                bound, bound * kBytesPerPointAlone / (1ull << 30), kPdMemoryBudget / (1ull << 30));
  return {ErrorCode::InvalidArgument, text};
}

// The nearest seed to a point (the Voronoi cell that holds it), ties to the lower index as a linear
// scan would give: seeds bucketed on a grid of about one seed per cell, searched ring by ring until
// no unvisited cell can hold anything nearer.
class NearestSeed {
public:
  explicit NearestSeed(const std::vector<mesh::Vec3>& seeds) : seeds_(seeds) {
    for (const mesh::Vec3& p : seeds) box_.extend(p);
    const int per_axis = std::max(1, int(std::cbrt(double(seeds.size()))));
    cell_ = (box_.extent() / per_axis).cwiseMax(1e-12 * (box_.extent().norm() + 1));
    for (int k = 0; k < 3; ++k) dims_[k] = std::max(1, int(std::ceil(box_.extent()[k] / cell_[k])));
    cells_.resize(std::size_t(dims_[0]) * dims_[1] * dims_[2]);
    for (std::uint32_t i = 0; i < seeds.size(); ++i) cells_[index(cellOf(seeds[i]))].push_back(i);
  }
  std::uint32_t operator()(const mesh::Vec3& p) const {
    const std::array<int, 3> c = cellOf(p);
    std::uint32_t best = 0;
    double best_d2 = HUGE_VAL;
    const double step = cell_.minCoeff();
    for (int ring = 0;; ++ring) {
      for (int x = c[0] - ring; x <= c[0] + ring; ++x)
        for (int y = c[1] - ring; y <= c[1] + ring; ++y)
          for (int z = c[2] - ring; z <= c[2] + ring; ++z) {
            if (std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}) != ring) continue;
            if (x < 0 || y < 0 || z < 0 || x >= dims_[0] || y >= dims_[1] || z >= dims_[2]) continue;
            for (std::uint32_t i : cells_[index({x, y, z})]) {
              const double d2 = (seeds_[i] - p).squaredNorm();
              if (d2 < best_d2 || (d2 == best_d2 && i < best)) best = i, best_d2 = d2;
            }
          }
      // Cells of the next ring lie at least `ring` cells from p's own: nothing there is nearer.
      const bool past_grid = ring > dims_[0] && ring > dims_[1] && ring > dims_[2];
      if (past_grid || (best_d2 < HUGE_VAL && std::sqrt(best_d2) < double(ring) * step)) return best;
    }
  }

private:
  std::array<int, 3> cellOf(const mesh::Vec3& p) const {
    std::array<int, 3> c{};
    // Clamped as a double, then converted: a point far from the seeds' box (a box of zero size around
    // one seed has cells 1e-12 wide) is beyond what an int holds.
    for (int k = 0; k < 3; ++k)
      c[k] = int(std::clamp(std::floor((p[k] - box_.min[k]) / cell_[k]), 0.0, double(dims_[k] - 1)));
    return c;
  }
  std::size_t index(const std::array<int, 3>& c) const {
    return (std::size_t(c[0]) * dims_[1] + c[1]) * dims_[2] + c[2];
  }
  const std::vector<mesh::Vec3>& seeds_;
  mesh::Aabb box_;
  mesh::Vec3 cell_;
  std::array<int, 3> dims_{};
  std::vector<std::vector<std::uint32_t>> cells_;
};

} // namespace cleave::scene_detail

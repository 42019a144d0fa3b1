/// @file bonds.hpp
/// @brief Material points and the peridynamic bond network between them (bond-based PMB).
///
/// Points are stored as structure-of-arrays. Bonds are a compressed row list that holds each bond once:
/// row p holds p's neighbours q > p, so a bond's stretch is computed once and its force applied to both
/// ends (Newton's third law). A bond costs 16 bytes: a 32-bit neighbour index, its reference length as
/// a double, and two 16-bit codes: its strength (the N(1, spread) draw of its s0 scale, or broken, or
/// unbreakable) and its stiffness factor (the surface correction; 1 without it). A float length would
/// shift the stretch of a bond at rest by 1e-8, and a lattice's symmetric bonds would then break in a
/// different order; the partial-volume factor is recomputed from the length instead of being stored.
#pragma once

#include <cleave/mesh/result.hpp>
#include <cleave/mesh/triangle_mesh.hpp>

#include <cmath>
#include <cstdint>
#include <functional>
#include <span>
#include <vector>

namespace cleave::sim {

using mesh::Vec3;

/// Material points (SI units). All arrays have one entry per point.
struct MaterialPoints {
  std::vector<Vec3> position;          ///< reference positions, m
  std::vector<double> volume;          ///< m³
  std::vector<std::uint32_t> fragment; ///< owning fragment (0 when there is one body)
  double spacing = 0;                  ///< lattice spacing h, m
  /// Optional (empty: 0 for every point), m: each point touches the ground and the dynamic spheres as a
  /// ball of this radius. The paper's one-point-per-fragment mode gives each point its fragment's reach
  /// below its centroid, so that a fragment meets the ground with its surface, not its centre.
  std::vector<double> contact_radius;
  /// Optional (empty: the solver's one density for every point), kg/m³, each positive: several bodies
  /// of different materials in one solver (a world's PD phase).
  std::vector<double> density;
  /// Optional (empty: the PMB constants' s00 for every point): each point's critical stretch before
  /// strengthening, positive. A bond between two points breaks beyond its draw times the smaller of
  /// their two (as it does for the strengthened s0 of each).
  std::vector<double> critical_stretch;
  std::size_t size() const { return position.size(); }
};

/// A simple-cubic lattice of spacing h (m) filling the box [min, max], points at cell centres, each
/// with volume h³ (LAMMPS's `lattice sc` + `create_atoms` in a block).
/// @return InvalidArgument for h <= 0, an empty box or more than 2^31 points.
Result<MaterialPoints> latticeInBox(const Vec3& min, const Vec3& max, double h);

/// The lattice points of latticeInBox(center ± radius) inside a sphere.
Result<MaterialPoints> latticeInSphere(const Vec3& center, double radius, double h);

/// LAMMPS's `lattice sc h` + `region cylinder` + `create_atoms`: points at integer multiples of h
/// (the lattice is anchored at the origin) with |(p − centre) ⊥ axis| <= radius and lo <= p[axis] <= hi,
/// both inclusive (up to 1e-9 of h), each of volume h³. `axis` is 0, 1 or 2; `centre` gives the two
/// other coordinates in increasing axis order.
Result<MaterialPoints> latticeInCylinder(int axis, double centre_a, double centre_b, double radius, double lo,
                                         double hi, double h);

/// The paper's real-time mode: one point per fragment at its centroid (m) with its volume (m³).
/// `spacing` becomes the cube root of the mean volume. Fragment ids are the indices.
/// @return InvalidArgument for sizes that differ, a non-positive volume or a non-finite centroid.
Result<MaterialPoints> pointsAtCentroids(std::span<const Vec3> centroids, std::span<const double> volumes);

/// The volumetric mode: lattice points of spacing h (m) in `box` where `inside` says so, each owned
/// by `owner(p)` (the fragment whose cell holds it). Both callbacks are called once per lattice point.
Result<MaterialPoints> latticeWhere(const mesh::Aabb& box, double h, const std::function<bool(const Vec3&)>& inside,
                                    const std::function<std::uint32_t(const Vec3&)>& owner);

/// The bond network: each bond once, in the row of its lower-numbered end.
struct BondNetwork {
  /// Strength codes: s0 scale = code / 2^15 (0 < scale < 2, resolution 3e-5), or one of these.
  static constexpr std::uint16_t kBroken = 0, kUnbreakable = 0xFFFF;
  static constexpr double kStrengthUnit = 1.0 / 32768.0;
  /// Stiffness codes: factor = code / 2^13 (0 <= factor < 8, resolution 1.2e-4; 1 is exact).
  static constexpr double kStiffnessUnit = 1.0 / 8192.0;

  std::vector<std::uint32_t> offset;       ///< size points + 1: row p is [offset[p], offset[p+1])
  std::vector<std::uint32_t> neighbour;    ///< the other end q > p, increasing within a row
  std::vector<double> length;              ///< per bond: reference length |X_q − X_p|, m
  std::vector<std::uint16_t> strength;     ///< per bond: strength code
  std::vector<std::uint16_t> stiffness;    ///< per bond: stiffness code
  std::vector<double> initial_bond_volume; ///< per point: Σ V_j over all its bonds (m³), LAMMPS's vinter
  double horizon = 0;                      ///< δ, m
  double spacing = 0;                      ///< h, m
  /// Every pair of points whose reference distance is at most this (m) has a bond (intact or
  /// broken): buildBonds sets δ. 0 promises nothing. The solver needs no list of unbonded near pairs
  /// while the body has deformed too little for any pair farther apart than this to come within
  /// contact reach.
  double complete_within = 0;
  std::size_t bonds() const { return neighbour.size(); }
  bool intact(std::size_t e) const { return strength[e] != kBroken; }
  /// The bond's s0 scale: +inf when it cannot break, 0 once broken.
  double scale(std::size_t e) const {
    return strength[e] == kUnbreakable ? HUGE_VAL : double(strength[e]) * kStrengthUnit;
  }
  double stiffnessFactor(std::size_t e) const { return double(stiffness[e]) * kStiffnessUnit; }
  /// The largest q − p over all bonds (0 when there are none): how far in index a row reaches.
  std::uint32_t span() const;
  /// Bytes held per bond by the per-bond arrays (neighbour, length, strength, stiffness): 16.
  double bytesPerBond() const;
};

struct BondOptions {
  double horizon = 0;                       ///< δ, m (> 0): bonds join points closer than this
  double spread = 0.02;                     ///< relative standard deviation of each bond's s0 (paper: 2%)
  std::uint64_t seed = 1;                   ///< for the spread draws
  bool unbreakable_within_fragment = false; ///< bonds inside one fragment never break
  /// Scale bond stiffnesses so that every point's energy under a uniaxial strain along x, y and z is
  /// the continuum's (the energy method of Madenci & Oterkus): per point and axis k,
  /// g_k = (π δ⁴ / 5) / Σ_j λ_ij |ξ_ij| n_k⁴ V_j (n = ξ/|ξ|); a bond takes the mean of its ends' g and
  /// the ellipsoid through them along its direction, 1 / sqrt(Σ_k (n_k / g_k)²). This removes both
  /// the lattice's own deficit (13.5% at δ = 3h) and the softening near free surfaces. LAMMPS has no
  /// such correction: keep it off to compare with it.
  bool surface_correction = false;
};

/// Every pair of points within the horizon, found with a uniform cell grid of cell size δ.
/// Deterministic: rows are sorted by neighbour index; s0 draws depend only on the pair and the seed.
/// @return InvalidArgument for a non-positive horizon or more than 2^32 bonds.
Result<BondNetwork> buildBonds(const MaterialPoints& points, const BondOptions& options);

/// The partial-volume factor of a neighbour at reference distance r (m) for horizon δ and spacing h:
/// 1 within δ − h/2, falling linearly to 1/2 at δ (and 0 beyond).
inline double partialVolume(double r, double horizon, double spacing) {
  if (r > horizon) return 0;
  const double inner = horizon - 0.5 * spacing;
  if (r <= inner) return 1;
  return 1.0 - 0.5 * (r - inner) / (horizon - inner);
}

} // namespace cleave::sim

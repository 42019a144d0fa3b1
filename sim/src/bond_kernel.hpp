// The PMB bond loop over a range of rows: forces on both ends of every bond, stretches, breaking and
// the contact repulsion of bonded pairs. Internal to cleave::sim.
#pragma once

#include "pd_solver_impl.hpp"

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace cleave::sim::detail {

/// LAMMPS's contact law (pair peri/pmb): two points nearer than d = min(shrink · r0, reach) repel with
/// force kContactStiffness · c · V_i V_j (d − r) / δ (shrink and reach are SolverOptions').
constexpr double kContactStiffness = 15.0;

/// Everything the loop reads and writes, as plain pointers. Points are rows of 4 doubles, 32-byte
/// aligned, so one load fetches a neighbour and one read-modify-write updates it:
/// point[4i..4i+3] = (x, y, z in m, V in m³) and acc[4i..4i+3] = (fx, fy, fz in N, s_min).
struct BondKernel {
  const std::uint32_t* offset;
  const std::uint32_t* neighbour;
  std::uint16_t* strength;        ///< BondNetwork strength codes: set to kBroken where a bond breaks
  const std::uint16_t* stiffness; ///< BondNetwork stiffness codes
  const double* length;           ///< reference lengths, m
  const double* point;            ///< current position and volume per point
  const double* s0;               ///< per point critical stretch of the previous step
  double* acc;                    ///< force (accumulated into, both ends of each bond) and smallest
                                  ///< stretch of the intact bonds (min-accumulated into) per point
  double c;                       ///< micromodulus, N/m⁶
  double contact_k;               ///< 15 c / δ
  double reach;                   ///< contact distance cap (1.35 h in LAMMPS), m
  double shrink;                  ///< contact distance as a fraction of r0 (0.9 in LAMMPS)
  double inner, slope;            ///< partial volume λ = min(1, 1 − (r0 − inner) · slope)
  double s0_floor;                ///< the smallest s0 over all points (a bond under scale · that cannot break)
  bool break_bonds, contact, bonded_contact;
  /// Optional (null: none): groups of 8 rows that run as eight lanes (latticeGroups()), with the
  /// positions and volumes again as four arrays (x, y, z, V), each `stride` long, and four more
  /// (fx, fy, fz in N, s_min) that the groups accumulate into instead of acc (the caller adds them to
  /// acc's, and min-s the stretches, afterwards).
  LatticeGroups* groups = nullptr;
  const double* columns = nullptr;
  double* reactions = nullptr;
  std::size_t stride = 0;
  /// V (m³) when every point has exactly this volume (the groups then skip the volume column); 0
  /// otherwise.
  double uniform_volume = 0;
  /// Whether the groups prefetch the columns' lines ahead: where the band of columns a group reaches
  /// over is too wide to stay in the cache (a large body), not where it stays (prefetches then only
  /// cost instructions).
  bool prefetch = false;
};

/// Forms groups greedily, row by row: rows i0..i0+7 become a group when they lie in one segment
/// [segments[s], segments[s + 1]) (segments are the solver's units of parallel work, increasing from 0
/// to the row count) and their bonds fill at least kGroupFill of the group's entries' lanes. Entries
/// are ordered so that consecutive ones update disjoint stretches of the reaction arrays where they
/// can. c (N/m⁶), inner and slope, shrink and reach (m) as in BondKernel. Depends only on the network
/// and these arguments; empty when no group forms.
LatticeGroups latticeGroups(const BondNetwork& bonds, std::span<const std::size_t> segments, double c, double inner,
                            double slope, double shrink, double reach);
/// Rows [begin, end). Returns the energy released by the bonds that broke (J) and their number in
/// `broken`. Rows must not share a point with rows another thread runs at the same time.
/// `vector` picks the AVX-512 path when the CPU has it (the scalar one otherwise); the two agree to
/// rounding (the vector path takes 1/r and 1/r0 from Newton-refined reciprocal estimates, and sums in
/// another order), and each is deterministic.
double bondRows(const BondKernel& k, std::size_t begin, std::size_t end, std::size_t& broken, bool vector);

/// Whether bondRows(…, vector = true) runs the AVX-512 path on this CPU.
bool bondRowsVectorised();

} // namespace cleave::sim::detail

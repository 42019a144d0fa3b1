#include "bond_kernel.hpp"
#include "memory.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <utility>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define CLEAVE_HAVE_AVX512 1
#endif

namespace cleave::sim::detail {

namespace {

double scalarRows(const BondKernel& k, std::size_t begin, std::size_t end, std::size_t& broken) {
  const std::uint32_t* __restrict offset = k.offset;
  const std::uint32_t* __restrict neighbour = k.neighbour;
  std::uint16_t* __restrict strength = k.strength;
  const std::uint16_t* __restrict stiffness = k.stiffness;
  const double* __restrict length = k.length;
  const double* __restrict p = k.point;
  const double* __restrict s0 = k.s0;
  double* __restrict acc = k.acc;
  const double c = k.c, contact_k = k.contact_k, reach = k.reach, inner = k.inner, slope = k.slope;
  const bool break_bonds = k.break_bonds, contact = k.contact, bonded_contact = k.bonded_contact;
  double released = 0;
  std::size_t count = 0;
  for (std::size_t i = begin; i < end; ++i) {
    const double xi = p[4 * i], yi = p[4 * i + 1], zi = p[4 * i + 2], Vi = p[4 * i + 3];
    const double s0i = s0[i];
    double fx = 0, fy = 0, fz = 0, smin_i = acc[4 * i + 3];
    const std::uint32_t row_end = offset[i + 1];
    for (std::uint32_t e = offset[i]; e < row_end; ++e) {
      const std::uint32_t j = neighbour[e];
      const std::uint16_t code = strength[e];
      const double* pj = p + 4 * std::size_t(j);
      double* aj = acc + 4 * std::size_t(j);
      const double dx = pj[0] - xi, dy = pj[1] - yi, dz = pj[2] - zi;
      const double r2 = dx * dx + dy * dy + dz * dz;
      if (!(r2 > 0)) continue;
      const double r = std::sqrt(r2), r0 = length[e], pair = Vi * pj[3];
      const double lambda = std::min(1.0, 1.0 - (r0 - inner) * slope);
      if (code != BondNetwork::kBroken) {
        const double scale = code == BondNetwork::kUnbreakable ? HUGE_VAL : double(code) * BondNetwork::kStrengthUnit;
        const double kb = c * lambda * double(stiffness[e]) * BondNetwork::kStiffnessUnit;
        const double st = (r - r0) / r0;
        const double g = kb * pair * st / r;
        fx += g * dx, fy += g * dy, fz += g * dz;
        aj[0] -= g * dx, aj[1] -= g * dy, aj[2] -= g * dz;
        smin_i = std::min(smin_i, st);
        aj[3] = std::min(aj[3], st);
        // The same test from both ends (s, the draw and min(s0_i, s0_j) are symmetric).
        if (break_bonds && code != BondNetwork::kUnbreakable && st > scale * std::min(s0i, s0[j])) {
          strength[e] = BondNetwork::kBroken;
          released += 0.5 * kb * st * st * r0 * pair;
          ++count;
        } else if (!bonded_contact) {
          continue;
        }
      }
      if (contact) {
        const double dij = std::min(k.shrink * r0, reach);
        if (r < dij) {
          const double g = contact_k * pair * (dij - r) / r;
          fx -= g * dx, fy -= g * dy, fz -= g * dz;
          aj[0] += g * dx, aj[1] += g * dy, aj[2] += g * dz;
        }
      }
    }
    acc[4 * i] += fx, acc[4 * i + 1] += fy, acc[4 * i + 2] += fz;
    acc[4 * i + 3] = smin_i;
  }
  broken = count;
  return released;
}

#ifdef CLEAVE_HAVE_AVX512
#define CLEAVE_AVX512 __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw")))

// 1/√a and 1/a to full double precision from the 14-bit hardware estimates (1/√a refined by one series
// step, 1/a by two Newton steps: 14 → 28 → 56 bits), several times cheaper than a square root and a
// division.
// With e = 1 − a y0² (|e| < 2^-13 from the 14-bit estimate y0), 1/√a = y0 (1 − e)^(-1/2)
// = y0 (1 + e/2 + 3e²/8 + 5e³/16 + …): the terms kept leave 35e⁴/128 < 1e-16, below rounding.
CLEAVE_AVX512 inline __m512d sqrtError(__m512d a, __m512d y0) {
  return _mm512_fnmadd_pd(_mm512_mul_pd(a, y0), y0, _mm512_set1_pd(1.0));
}
CLEAVE_AVX512 inline __m512d refinedReciprocalSqrt(__m512d y0, __m512d e) {
  const __m512d p =
      _mm512_fmadd_pd(_mm512_fmadd_pd(e, _mm512_set1_pd(5.0 / 16), _mm512_set1_pd(3.0 / 8)), e, _mm512_set1_pd(0.5));
  return _mm512_fmadd_pd(_mm512_mul_pd(y0, e), p, y0);
}
CLEAVE_AVX512 inline __m512d reciprocalSqrt(__m512d a) {
  const __m512d y0 = _mm512_rsqrt14_pd(a);
  return refinedReciprocalSqrt(y0, sqrtError(a, y0));
}
CLEAVE_AVX512 inline __m512d reciprocal(__m512d a) {
  const __m512d two = _mm512_set1_pd(2.0);
  __m512d y = _mm512_rcp14_pd(a);
  y = _mm512_mul_pd(y, _mm512_fnmadd_pd(a, y, two));
  return _mm512_mul_pd(y, _mm512_fnmadd_pd(a, y, two));
}

// The lanes' s0 scales, code · kStrengthUnit as BondNetwork::scale gives them, infinite where
// `unbreakable`.
CLEAVE_AVX512 inline __m512d strengthScale(__m256i code, __mmask8 unbreakable) {
  return _mm512_mask_blend_pd(unbreakable,
                              _mm512_mul_pd(_mm512_cvtepi32_pd(code), _mm512_set1_pd(BondNetwork::kStrengthUnit)),
                              _mm512_set1_pd(HUGE_VAL));
}

CLEAVE_AVX512 inline __m256d loadRow(const char* base, std::uint64_t byte_offset) {
  return _mm256_load_pd(reinterpret_cast<const double*>(base + byte_offset));
}

// Two neighbours' rows (fx, fy, fz, s_min) at the byte offsets lo and hi take their reactions: the
// forces w[0..2] and w[4..6] are subtracted, the stretches w[3] and w[7] min-ed in.
CLEAVE_AVX512 inline void react(char* base, std::uint64_t lo, std::uint64_t hi, __m512d w) {
  constexpr __mmask8 kForce = 0x77, kStretch = 0x88;
  double* a = reinterpret_cast<double*>(base + lo);
  double* b = reinterpret_cast<double*>(base + hi);
  __m512d v = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_load_pd(a)), _mm256_load_pd(b), 1);
  v = _mm512_mask_sub_pd(v, kForce, v, w);
  v = _mm512_mask_min_pd(v, kStretch, v, w);
  _mm256_store_pd(a, _mm512_castpd512_pd256(v));
  _mm256_store_pd(b, _mm512_extractf64x4_pd(v, 1));
}

// Marks the network's bonds at[l] of the `broke` lanes broken and adds the energy they held,
// 0.5 kb s² r0 V_i V_j each, in lane order.
CLEAVE_AVX512 inline void breakLanes(const BondKernel& k, __mmask8 broke, const std::uint32_t* at, __m512d st,
                                     __m512d kb, __m512d r0, __m512d pair, double& released, std::size_t& count) {
  alignas(64) double st_l[8], kb_l[8], r0_l[8], pair_l[8];
  _mm512_store_pd(st_l, st), _mm512_store_pd(kb_l, kb), _mm512_store_pd(r0_l, r0), _mm512_store_pd(pair_l, pair);
  for (unsigned l = 0; l < 8; ++l)
    if (broke & (1u << l)) {
      k.strength[at[l]] = BondNetwork::kBroken;
      released += 0.5 * kb_l[l] * st_l[l] * st_l[l] * r0_l[l] * pair_l[l];
      ++count;
    }
}

// The contact repulsion of bonded pairs (LAMMPS's pair peri/pmb): lanes nearer than
// dij = min(shrink · r0, reach) are pushed apart, those of broken bonds always and those of intact ones
// when bonded_contact. Returns g (force over distance, N/m) with the push taken off.
CLEAVE_AVX512 inline __m512d withContact(bool contact, bool bonded_contact, double contact_k, __m512d g, __mmask8 valid,
                                         __mmask8 intact, __mmask8 broke, __m512d dij, __m512d r, __m512d inv_r,
                                         __m512d pair) {
  if (!contact) return g;
  const __mmask8 eligible = bonded_contact ? valid : __mmask8(valid & ~(intact & ~broke));
  const __mmask8 touching = _mm512_mask_cmp_pd_mask(eligible, r, dij, _CMP_LT_OQ);
  if (!touching) return g;
  const __m512d push =
      _mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(contact_k), pair), _mm512_mul_pd(_mm512_sub_pd(dij, r), inv_r));
  return _mm512_mask_sub_pd(g, touching, g, push);
}

// The first part of an entry's work in latticeGroup: the rows' offsets from their neighbours
// (x_i − x_j, so that the columns' loads fold into the subtractions), r² and the start of 1/r (the
// estimate y0 and its error e, see refinedReciprocalSqrt).
struct Ahead {
  __m512d dx, dy, dz, r2, y0, e;
};
[[gnu::always_inline]] CLEAVE_AVX512 inline Ahead ahead(const LatticeEntry* en, const double* cx, const double* cy,
                                                        const double* cz, __m512d xi, __m512d yi, __m512d zi) {
  const std::size_t j = en->target;
  Ahead a;
  a.dx = _mm512_sub_pd(xi, _mm512_loadu_pd(cx + j));
  a.dy = _mm512_sub_pd(yi, _mm512_loadu_pd(cy + j));
  a.dz = _mm512_sub_pd(zi, _mm512_loadu_pd(cz + j));
  a.r2 = _mm512_fmadd_pd(a.dz, a.dz, _mm512_fmadd_pd(a.dy, a.dy, _mm512_mul_pd(a.dx, a.dx)));
  a.y0 = _mm512_rsqrt14_pd(a.r2);
  a.e = sqrtError(a.r2, a.y0);
  return a;
}

// Group g of k.groups: lane l is row i0 + l, and an entry's bond goes to j0 + l, so each entry loads
// its eight neighbours' coordinates as whole vectors from the columns and adds their reactions into
// the reaction columns (fx, fy, fz, s_min), contiguous, with four read-modify-writes (masked to the
// lanes that hold the bond). The reference length and micromodulus are one value per entry, the
// strength codes one 16-byte load. The rows' own forces stay in registers until the group ends. The
// same forces as vectorRows up to rounding: 1/r0 is divided once, when the groups form, g is taken as
// kb V_i V_j (1/r0 − 1/r), and the sums run in another order.
// Uniform: every point has the volume k.uniform_volume (its column is not read). Break and Contact are
// k.break_bonds and k.contact, fixed at compile time so that the loop tests only what can happen (as
// run-time flags they cost the example about 7% on two threads). Prefetch: k.prefetch, each entry asks for the
// cache lines the same entry of the next group will use (the group 8 rows on reads and writes 8
// points on, one line further in each column). Not inlined into vectorRows, whose live values would
// crowd this loop's registers.
template <bool Uniform, bool Prefetch, bool Break, bool Contact>
CLEAVE_AVX512 __attribute__((noinline)) void latticeGroup(const BondKernel& k, std::size_t g, double& released,
                                                          std::size_t& count) {
  LatticeGroups& G = *k.groups;
  // The kernel's fields as locals: the stores into the reaction columns might alias k, and the
  // compiler would reload each field after every one.
  const std::size_t stride = k.stride;
  const double *cx = k.columns, *cy = cx + stride, *cz = cy + stride, *cv = cz + stride;
  double *rx = k.reactions, *ry = rx + stride, *rz = ry + stride, *rs = rz + stride;
  const double* __restrict s0 = k.s0;
  const bool bonded_contact = k.bonded_contact;
  const double contact_k = k.contact_k, shrink = k.shrink, reach = k.reach;
  const __m512d one = _mm512_set1_pd(1.0), zero = _mm512_setzero_pd(), huge = _mm512_set1_pd(HUGE_VAL);
  const __m256i kUnbreakable = _mm256_set1_epi32(BondNetwork::kUnbreakable);
  const std::size_t i0 = G.row[g];
  const __m512d xi = _mm512_loadu_pd(cx + i0), yi = _mm512_loadu_pd(cy + i0), zi = _mm512_loadu_pd(cz + i0);
  const __m512d Vi = Uniform ? _mm512_set1_pd(k.uniform_volume) : _mm512_loadu_pd(cv + i0);
  const __m512d s0i = _mm512_loadu_pd(s0 + i0);
  // (A full-mask maskz_min: GCC 12 warns, falsely, of an uninitialised value in _mm512_min_pd here.)
  const __m512d s0_floor = _mm512_maskz_min_pd(0xFF, s0i, _mm512_set1_pd(k.s0_floor));
  // A lane can break only over scale · s0_floor (see below), and every lane's scale lies in
  // [weakest, strongest]: no lane under this can break (s0 < 0 is possible with LAMMPS's rule).
  const __m512d first_test =
      _mm512_mul_pd(s0_floor, _mm512_mask_blend_pd(_mm512_cmp_pd_mask(s0_floor, zero, _CMP_LT_OQ),
                                                   _mm512_set1_pd(G.weakest), _mm512_set1_pd(G.strongest)));
  const __m512d uniform_pair = _mm512_set1_pd(k.uniform_volume * k.uniform_volume);
  __m512d fx = zero, fy = zero, fz = zero, smin_i = huge;
  // Software-pipelined: each pass loads the next entry's neighbours and starts its 1/r (`Ahead`) while
  // it finishes the current one, so that the long chain from the loads to the reaction stores is
  // spread over two passes. (Out of order, the processor would overlap entries itself, but its
  // scheduler fills with the waiting chain's operations after about three entries.) The last pass
  // starts its own entry again, harmlessly.
  LatticeEntry *en = G.entry.data() + G.first[g], *const last = G.entry.data() + G.first[g + 1];
  if (en == last) return; // (a group of rows without bonds)
  Ahead a = ahead(en, cx, cy, cz, xi, yi, zi);
  for (; en != last; ++en) {
    const Ahead next = ahead(en + 1 != last ? en + 1 : en, cx, cy, cz, xi, yi, zi);
    const std::size_t j = en->target;
    if constexpr (Prefetch) {
      auto ask = [](const double* line) { _mm_prefetch(reinterpret_cast<const char*>(line), _MM_HINT_T0); };
      ask(cx + j + 8), ask(cy + j + 8), ask(cz + j + 8), ask(rx + j + 8), ask(ry + j + 8), ask(rz + j + 8);
      ask(rs + j + 8);
      if constexpr (!Uniform) ask(cv + j + 8);
    }
    const __m512d dx = a.dx, dy = a.dy, dz = a.dz, r2 = a.r2;
    // Whole-vector loads and updates, lanes without the bond included: those lanes read finite values
    // (another point's, or the zeroed padding past the columns' ends), get exactly zero force, and
    // write back what they read. Their addresses lie between the group's rows and their reach, where no
    // other segment of the phase writes (create's layout), so the extra writes race with nothing.
    const __m512d pair = Uniform ? uniform_pair : _mm512_mul_pd(Vi, _mm512_loadu_pd(cv + j));
    const __mmask8 valid = _mm512_mask_cmp_pd_mask(en->lanes, r2, zero, _CMP_GT_OQ);
    const __m128i codes = _mm_loadu_si128(reinterpret_cast<const __m128i*>(en->strength));
    const __m512d inv_r0 = _mm512_set1_pd(en->inverse_length), kb = _mm512_set1_pd(en->modulus);
    // Lanes outside `valid` (r² = 0, or no bond) may give NaN here; every use below is masked to valid.
    const __m512d inv_r = refinedReciprocalSqrt(a.y0, a.e);
    const __m512d r = _mm512_mul_pd(r2, inv_r);
    const __mmask8 intact = _mm_mask_test_epi16_mask(valid, codes, codes); // (kBroken is 0)
    const __m512d st = _mm512_fmsub_pd(r, inv_r0, one);                    // (r − r0) / r0
    // g = kb V_i V_j s / r = kb V_i V_j (1/r0 − 1/r), which leaves r out of the forces' chain.
    __m512d gf = _mm512_maskz_mul_pd(intact, _mm512_mul_pd(kb, pair), _mm512_sub_pd(inv_r0, inv_r));
    smin_i = _mm512_mask_min_pd(smin_i, intact, smin_i, st);
    // Only lanes over scale · min(s0_i, the smallest s0 anywhere) can break, and only lanes nearer than
    // the entry's dij (tested first by r² against dij², rarely any lane) touch: one test for both.
    const __mmask8 may_break_any = Break ? _mm512_mask_cmp_pd_mask(intact, st, first_test, _CMP_GT_OQ) : __mmask8(0);
    const __mmask8 near =
        Contact ? _mm512_mask_cmp_pd_mask(valid, r2, _mm512_set1_pd(en->contact2), _CMP_LT_OQ) : __mmask8(0);
    if (!_kortestz_mask8_u8(may_break_any, near)) [[unlikely]] {
      __mmask8 broke = 0;
      const __m256i code = _mm256_cvtepu16_epi32(codes);
      const __mmask8 unbreakable = _mm256_cmpeq_epi32_mask(code, kUnbreakable);
      const __m512d scale = strengthScale(code, unbreakable);
      const __mmask8 may_break =
          _mm512_mask_cmp_pd_mask(may_break_any & ~unbreakable, st, _mm512_mul_pd(scale, s0_floor), _CMP_GT_OQ);
      if (may_break) {
        const __m512d r0 = _mm512_set1_pd(en->length);
        const __m512d s0j = _mm512_maskz_loadu_pd(may_break, s0 + j);
        broke = _mm512_mask_cmp_pd_mask(may_break, st, _mm512_mul_pd(scale, _mm512_min_pd(s0i, s0j)), _CMP_GT_OQ);
        if (broke) {
          // Each broken lane's bond in the network: row i0 + l's entry for j + l (rows are sorted).
          alignas(64) std::uint32_t at[8];
          for (unsigned l = 0; l < 8; ++l)
            if (broke & (1u << l)) {
              en->strength[l] = BondNetwork::kBroken;
              const std::uint32_t* row = k.neighbour + k.offset[i0 + l];
              const std::uint32_t* end = k.neighbour + k.offset[i0 + l + 1];
              at[l] = std::uint32_t(std::lower_bound(row, end, std::uint32_t(j + l)) - k.neighbour);
            }
          breakLanes(k, broke, at, st, kb, r0, pair, released, count);
        }
      }
      if (near)
        gf = withContact(true, bonded_contact, contact_k, gf, near, intact, broke,
                         _mm512_set1_pd(std::min(shrink * en->length, reach)), r, inv_r, pair);
    }
    // The rows get g (x_j − x_i), the neighbours the opposite.
    fx = _mm512_fnmadd_pd(gf, dx, fx), fy = _mm512_fnmadd_pd(gf, dy, fy), fz = _mm512_fnmadd_pd(gf, dz, fz);
    _mm512_storeu_pd(rx + j, _mm512_fmadd_pd(gf, dx, _mm512_loadu_pd(rx + j)));
    _mm512_storeu_pd(ry + j, _mm512_fmadd_pd(gf, dy, _mm512_loadu_pd(ry + j)));
    _mm512_storeu_pd(rz + j, _mm512_fmadd_pd(gf, dz, _mm512_loadu_pd(rz + j)));
    const __m512d sj = _mm512_loadu_pd(rs + j);
    _mm512_storeu_pd(rs + j, _mm512_mask_min_pd(sj, intact, sj, st));
    a = next;
  }
  _mm512_storeu_pd(rx + i0, _mm512_add_pd(_mm512_loadu_pd(rx + i0), fx));
  _mm512_storeu_pd(ry + i0, _mm512_add_pd(_mm512_loadu_pd(ry + i0), fy));
  _mm512_storeu_pd(rz + i0, _mm512_add_pd(_mm512_loadu_pd(rz + i0), fz));
  _mm512_storeu_pd(rs + i0, _mm512_min_pd(_mm512_loadu_pd(rs + i0), smin_i));
}

using GroupKernel = void (*)(const BondKernel&, std::size_t, double&, std::size_t&);

// latticeGroup for k's volumes, prefetching and flags.
template <bool Uniform, bool Prefetch> CLEAVE_AVX512 GroupKernel groupKernelFor(const BondKernel& k) {
  static constexpr GroupKernel kernels[4] = {
      latticeGroup<Uniform, Prefetch, false, false>, latticeGroup<Uniform, Prefetch, false, true>,
      latticeGroup<Uniform, Prefetch, true, false>, latticeGroup<Uniform, Prefetch, true, true>};
  return kernels[(k.break_bonds ? 2 : 0) + (k.contact ? 1 : 0)];
}
CLEAVE_AVX512 GroupKernel groupKernel(const BondKernel& k) {
  if (k.uniform_volume > 0) return k.prefetch ? groupKernelFor<true, true>(k) : groupKernelFor<true, false>(k);
  return k.prefetch ? groupKernelFor<false, true>(k) : groupKernelFor<false, false>(k);
}

// Eight bonds of a row at a time. Each neighbour's (x, y, z, V) is one 32-byte load, and the eight are
// transposed into coordinate vectors; the neighbours' reactions go back the same way, two rows of
// (fx, fy, fz, s_min) per read-modify-write. Within a row every neighbour differs, so the updates
// never collide; the lanes past the row's end point at i itself and carry exact zeros. The rare
// breaking lanes are finished in scalar code, in lane order.
CLEAVE_AVX512 double vectorRows(const BondKernel& k, std::size_t begin, std::size_t end, std::size_t& broken) {
  const double* p = k.point;
  double* acc = k.acc;
  // The kernel's fields as locals: the reaction stores might alias k, and the compiler would reload
  // each field after every one.
  const std::uint32_t* __restrict offset = k.offset;
  const std::uint32_t* __restrict neighbour = k.neighbour;
  const std::uint16_t* __restrict stiffness = k.stiffness;
  const double* __restrict length = k.length;
  const double* __restrict s0 = k.s0;
  const bool break_bonds = k.break_bonds, contact = k.contact, bonded_contact = k.bonded_contact;
  const double contact_k = k.contact_k;
  const __m512d one = _mm512_set1_pd(1.0), zero = _mm512_setzero_pd(), huge = _mm512_set1_pd(HUGE_VAL);
  const __m256i kUnbreakable = _mm256_set1_epi32(BondNetwork::kUnbreakable);
  const __m512d c_unit = _mm512_set1_pd(k.c * BondNetwork::kStiffnessUnit);
  const __m512d inner = _mm512_set1_pd(k.inner), slope = _mm512_set1_pd(k.slope);
  const __m512d s0_all = _mm512_set1_pd(k.s0_floor);
  const __m512d shrink = _mm512_set1_pd(k.shrink), reach = _mm512_set1_pd(k.reach);
  // Transposes: [p0|p4], [p1|p5], [p2|p6], [p3|p7] → x, y, z, V; and back.
  const __m512i pick_even = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i pick_odd = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  const __m512i rows_02 = _mm512_set_epi64(11, 10, 3, 2, 9, 8, 1, 0);
  const __m512i rows_46 = _mm512_set_epi64(15, 14, 7, 6, 13, 12, 5, 4);
  double released = 0;
  std::size_t count = 0;
  // The groups that start in [begin, end) (they never straddle a block).
  const std::size_t groups = k.groups ? k.groups->row.size() : 0;
  std::size_t g =
      k.groups
          ? std::size_t(std::lower_bound(k.groups->row.begin(), k.groups->row.end(), begin) - k.groups->row.begin())
          : 0;
  const GroupKernel group = groupKernel(k);
  for (std::size_t i = begin; i < end; ++i) {
    if (g < groups && k.groups->row[g] == i) {
      group(k, g++, released, count);
      i += 7;
      continue;
    }
    const double* pi = p + 4 * i;
    const __m512d xi = _mm512_set1_pd(pi[0]), yi = _mm512_set1_pd(pi[1]), zi = _mm512_set1_pd(pi[2]);
    const __m512d Vi = _mm512_set1_pd(pi[3]), s0i = _mm512_set1_pd(s0[i]);
    const __m512d s0_floor = _mm512_min_pd(s0i, s0_all);
    __m512d fx = zero, fy = zero, fz = zero, smin_i = huge;
    const std::uint32_t row_end = offset[i + 1];
    for (std::uint32_t e = offset[i]; e < row_end; e += 8) {
      const unsigned left = row_end - e;
      const __mmask8 lanes = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1);
      const __m256i j = _mm256_mask_loadu_epi32(_mm256_set1_epi32(int(i)), lanes, neighbour + e);
      // Byte offsets of the neighbours' rows (32 bytes each), computed once for loads and updates.
      alignas(64) std::uint64_t at[8];
      _mm512_store_si512(at, _mm512_slli_epi64(_mm512_cvtepu32_epi64(j), 5));
      const char* pb = reinterpret_cast<const char*>(p);
      char* ab = reinterpret_cast<char*>(acc);
      const __m512d q0 = _mm512_insertf64x4(_mm512_castpd256_pd512(loadRow(pb, at[0])), loadRow(pb, at[4]), 1);
      const __m512d q1 = _mm512_insertf64x4(_mm512_castpd256_pd512(loadRow(pb, at[1])), loadRow(pb, at[5]), 1);
      const __m512d q2 = _mm512_insertf64x4(_mm512_castpd256_pd512(loadRow(pb, at[2])), loadRow(pb, at[6]), 1);
      const __m512d q3 = _mm512_insertf64x4(_mm512_castpd256_pd512(loadRow(pb, at[3])), loadRow(pb, at[7]), 1);
      const __m512d t0 = _mm512_unpacklo_pd(q0, q1), t1 = _mm512_unpackhi_pd(q0, q1);
      const __m512d t2 = _mm512_unpacklo_pd(q2, q3), t3 = _mm512_unpackhi_pd(q2, q3);
      const __m512d dx = _mm512_sub_pd(_mm512_permutex2var_pd(t0, pick_even, t2), xi);
      const __m512d dy = _mm512_sub_pd(_mm512_permutex2var_pd(t1, pick_even, t3), yi);
      const __m512d dz = _mm512_sub_pd(_mm512_permutex2var_pd(t0, pick_odd, t2), zi);
      const __m512d pair = _mm512_mul_pd(Vi, _mm512_permutex2var_pd(t1, pick_odd, t3));
      const __m512d r2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
      const __mmask8 valid = _mm512_mask_cmp_pd_mask(lanes, r2, zero, _CMP_GT_OQ);
      if (!valid) continue;
      const __m256i code = _mm256_cvtepu16_epi32(_mm_maskz_loadu_epi16(lanes, k.strength + e));
      const __m256i stiff = _mm256_cvtepu16_epi32(_mm_maskz_loadu_epi16(lanes, stiffness + e));
      const __mmask8 unbreakable = _mm256_cmpeq_epi32_mask(code, kUnbreakable);
      const __m512d scale = strengthScale(code, unbreakable);
      const __m512d r0 = _mm512_mask_loadu_pd(one, lanes, length + e);
      const __m512d r2v = _mm512_mask_blend_pd(valid, one, r2);
      const __m512d inv_r = reciprocalSqrt(r2v);
      const __m512d r = _mm512_mul_pd(r2v, inv_r);
      const __m512d lambda = _mm512_min_pd(one, _mm512_fnmadd_pd(_mm512_sub_pd(r0, inner), slope, one));
      const __mmask8 intact = _mm256_mask_cmpneq_epi32_mask(valid, code, _mm256_setzero_si256());
      const __m512d kb = _mm512_mul_pd(_mm512_mul_pd(c_unit, lambda), _mm512_cvtepi32_pd(stiff));
      const __m512d st = _mm512_fmsub_pd(r, reciprocal(r0), one); // (r − r0) / r0
      __m512d g = _mm512_maskz_mul_pd(intact, _mm512_mul_pd(kb, pair), _mm512_mul_pd(st, inv_r));
      smin_i = _mm512_mask_min_pd(smin_i, intact, smin_i, st);
      __mmask8 broke = 0;
      // Only lanes over scale · min(s0_i, the smallest s0 anywhere) can break: gather s0_j for those.
      const __mmask8 may_break =
          break_bonds ? _mm512_mask_cmp_pd_mask(intact & ~unbreakable, st, _mm512_mul_pd(scale, s0_floor), _CMP_GT_OQ)
                      : 0;
      if (may_break) {
        const __m512d s0j = _mm512_mask_i32gather_pd(one, may_break, j, s0, 8);
        broke = _mm512_mask_cmp_pd_mask(may_break, st, _mm512_mul_pd(scale, _mm512_min_pd(s0i, s0j)), _CMP_GT_OQ);
        if (broke) {
          alignas(64) std::uint32_t at[8];
          for (unsigned l = 0; l < 8; ++l) at[l] = e + l;
          breakLanes(k, broke, at, st, kb, r0, pair, released, count);
        }
      }
      g = withContact(contact, bonded_contact, contact_k, g, valid, intact, broke,
                      _mm512_min_pd(_mm512_mul_pd(shrink, r0), reach), r, inv_r, pair);
      const __m512d gx = _mm512_mul_pd(g, dx), gy = _mm512_mul_pd(g, dy), gz = _mm512_mul_pd(g, dz);
      fx = _mm512_add_pd(fx, gx), fy = _mm512_add_pd(fy, gy), fz = _mm512_add_pd(fz, gz);
      // The reactions, as rows (gx, gy, gz, s) of lanes 0|2, 4|6, 1|3 and 5|7.
      const __m512d sj = _mm512_mask_blend_pd(intact, huge, st);
      const __m512d u0 = _mm512_unpacklo_pd(gx, gy), u1 = _mm512_unpackhi_pd(gx, gy);
      const __m512d u2 = _mm512_unpacklo_pd(gz, sj), u3 = _mm512_unpackhi_pd(gz, sj);
      react(ab, at[0], at[2], _mm512_permutex2var_pd(u0, rows_02, u2));
      react(ab, at[4], at[6], _mm512_permutex2var_pd(u0, rows_46, u2));
      react(ab, at[1], at[3], _mm512_permutex2var_pd(u1, rows_02, u3));
      react(ab, at[5], at[7], _mm512_permutex2var_pd(u1, rows_46, u3));
    }
    double* ai = acc + 4 * i;
    ai[0] += _mm512_reduce_add_pd(fx);
    ai[1] += _mm512_reduce_add_pd(fy);
    ai[2] += _mm512_reduce_add_pd(fz);
    ai[3] = std::min(ai[3], _mm512_reduce_min_pd(smin_i));
  }
  broken = count;
  return released;
}
#endif

} // namespace

// A group's entry runs all its lanes with one reference length: theirs must agree to this fraction
// (lattice coordinates i·h carry rounding of about 1e-16 of the object's size).
constexpr double kLatticeLength = 1e-14;
// An entry costs its eight lanes whether or not they hold a bond, about a third of what eight bonds
// cost in the vector rows: a group forms only where its bonds fill at least this fraction of its lanes.
constexpr double kGroupFill = 0.35;

// An entry's dij² is this much larger than the rounded square, so that the test r² < dij² lets through
// every pair that the exact test r < dij (withContact) may find touching.
constexpr double kContactMargin = 1 + 1e-12;

namespace {

struct GroupEntry {
  std::uint32_t d; // j0 − i0
  std::uint8_t lanes;
  std::uint16_t stiffness;
  double length;
  std::uint16_t strength[8];
};

// Rows i0..i0+7 as one group's entries, or false where they fill less than kGroupFill of them.
bool formGroup(const BondNetwork& b, std::size_t i0, std::vector<std::pair<std::uint64_t, std::uint32_t>>& uses,
               std::vector<std::pair<std::uint64_t, std::uint32_t>>& merged, std::vector<GroupEntry>& entries,
               std::size_t& held) {
  const std::uint32_t* nb = b.neighbour.data();
  // Cheap rejection first: the last lane must share at least kGroupFill of the first lane's shapes.
  {
    const std::uint32_t *p = nb + b.offset[i0], *pe = nb + b.offset[i0 + 1];
    const std::uint32_t *q = nb + b.offset[i0 + 7], *qe = nb + b.offset[i0 + 8];
    const std::size_t most = std::max(pe - p, qe - q);
    if (most == 0) return false;
    std::size_t common = 0;
    while (p != pe && q != qe)
      if (*p + 7 < *q)
        ++p;
      else if (*p + 7 > *q)
        ++q;
      else
        ++common, ++p, ++q;
    if (double(common) < kGroupFill * double(most)) return false;
  }
  // Every bond of the 8 rows as (d, lane) in the high and low bits, with its index, in increasing
  // order: each row is sorted by neighbour, so its keys are too, and the 8 rows are merged pairwise.
  uses.clear();
  std::size_t row_start[9];
  for (std::uint32_t l = 0; l < 8; ++l) {
    row_start[l] = uses.size();
    for (std::uint32_t e = b.offset[i0 + l]; e < b.offset[i0 + l + 1]; ++e)
      uses.push_back({std::uint64_t(nb[e] - std::uint32_t(i0) - l) * 8 + l, e});
  }
  row_start[8] = uses.size();
  merged.resize(uses.size());
  for (std::size_t width = 1; width < 8; width *= 2) {
    for (std::size_t l = 0; l < 8; l += 2 * width)
      std::merge(uses.begin() + std::ptrdiff_t(row_start[l]), uses.begin() + std::ptrdiff_t(row_start[l + width]),
                 uses.begin() + std::ptrdiff_t(row_start[l + width]),
                 uses.begin() + std::ptrdiff_t(row_start[l + 2 * width]),
                 merged.begin() + std::ptrdiff_t(row_start[l]));
    uses.swap(merged);
  }
  entries.clear();
  std::size_t d_first = 0; // the first entry of the current d
  for (std::size_t u = 0; u < uses.size(); ++u) {
    const auto d = std::uint32_t(uses[u].first / 8), l = std::uint32_t(uses[u].first % 8);
    const std::uint32_t e = uses[u].second;
    if (u == 0 || d != uses[u - 1].first / 8) d_first = entries.size();
    std::size_t x = d_first;
    while (x < entries.size() && !(entries[x].stiffness == b.stiffness[e] &&
                                   std::abs(entries[x].length - b.length[e]) <= kLatticeLength * entries[x].length))
      ++x;
    if (x == entries.size()) {
      GroupEntry fresh{d, 0, b.stiffness[e], b.length[e], {}};
      std::fill(std::begin(fresh.strength), std::end(fresh.strength), BondNetwork::kBroken);
      entries.push_back(fresh);
    }
    entries[x].lanes |= std::uint8_t(1u << l);
    entries[x].strength[l] = b.strength[e];
  }
  if (double(uses.size()) < kGroupFill * 8.0 * double(entries.size())) return false;
  held = uses.size();
  return true;
}

} // namespace

LatticeGroups latticeGroups(const BondNetwork& b, std::span<const std::size_t> segments, double c, double inner,
                            double slope, double shrink, double reach) {
  LatticeGroups out;
  out.first.push_back(0);
  const std::size_t n = b.offset.empty() ? 0 : b.offset.size() - 1;
  if (n < 8 || segments.size() < 2) return out;
  const std::size_t blocks = segments.size() - 1;
  std::vector<LatticeGroups> parts(blocks); // per segment, merged in segment order
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, 1), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<std::pair<std::uint64_t, std::uint32_t>> uses, merged;
    std::vector<GroupEntry> entries;
    std::vector<std::size_t> run_start;
    for (std::size_t blk = r.begin(); blk != r.end(); ++blk) {
      LatticeGroups& G = parts[blk];
      const std::size_t end = std::min(n, segments[blk + 1]);
      // Room for about one entry per 6 bonds (a full lattice fills 8 lanes, a surface fewer).
      const std::size_t guess = (b.offset[end] - b.offset[std::min(segments[blk], end)]) / 6 + 8;
      reservePopulated(G.entry, guess);
      for (std::size_t i0 = segments[blk]; i0 + 8 <= end;) {
        std::size_t held = 0;
        if (!formGroup(b, i0, uses, merged, entries, held)) {
          ++i0;
          continue;
        }
        // Entries come sorted by d. Runs of them whose 8-wide windows overlap are interleaved, so
        // that an entry's reaction update rarely reads what the previous one has just written.
        run_start.clear();
        for (std::size_t x = 0; x < entries.size(); ++x)
          if (x == 0 || entries[x].d >= entries[x - 1].d + 8) run_start.push_back(x);
        run_start.push_back(entries.size());
        G.row.push_back(std::uint32_t(i0));
        for (std::size_t depth = 0, emitted = 0; emitted < entries.size(); ++depth)
          for (std::size_t q = 0; q + 1 < run_start.size(); ++q) {
            if (run_start[q] + depth >= run_start[q + 1]) continue;
            const GroupEntry& en = entries[run_start[q] + depth];
            const double lambda = std::min(1.0, 1.0 - (en.length - inner) * slope);
            const double dij = std::min(shrink * en.length, reach);
            LatticeEntry out{en.length,
                             1.0 / en.length,
                             c * lambda * double(en.stiffness) * BondNetwork::kStiffnessUnit,
                             dij * dij * kContactMargin,
                             {},
                             std::uint32_t(i0) + en.d,
                             en.lanes};
            std::copy(std::begin(en.strength), std::end(en.strength), std::begin(out.strength));
            G.entry.push_back(out);
            ++emitted;
          }
        G.first.push_back(std::uint32_t(G.entry.size()));
        G.bonds += held;
        i0 += 8;
      }
    }
  });
  // One allocation per column (growing them part by part would fault in fresh pages at every step).
  std::size_t groups = 0, entries = 0;
  for (const LatticeGroups& G : parts) groups += G.row.size(), entries += G.entry.size();
  out.row.reserve(groups), out.first.reserve(groups + 1);
  reservePopulated(out.entry, entries);
  out.weakest = HUGE_VAL, out.strongest = 0;
  for (const LatticeGroups& G : parts) {
    for (const LatticeEntry& en : G.entry)
      for (std::uint16_t code : en.strength)
        if (code != BondNetwork::kBroken && code != BondNetwork::kUnbreakable) {
          out.weakest = std::min(out.weakest, double(code) * BondNetwork::kStrengthUnit);
          out.strongest = std::max(out.strongest, double(code) * BondNetwork::kStrengthUnit);
        }
    const auto base = std::uint32_t(out.entry.size());
    out.row.insert(out.row.end(), G.row.begin(), G.row.end());
    for (std::size_t g = 0; g < G.row.size(); ++g) out.first.push_back(base + G.first[g]);
    out.entry.insert(out.entry.end(), G.entry.begin(), G.entry.end());
    out.bonds += G.bonds;
  }
  if (out.weakest > out.strongest) out.weakest = out.strongest = 1; // no breakable lane
  return out;
}

bool bondRowsVectorised() {
#ifdef CLEAVE_HAVE_AVX512
  static const bool has =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  return has;
#else
  return false;
#endif
}

double bondRows(const BondKernel& k, std::size_t begin, std::size_t end, std::size_t& broken, bool vector) {
#ifdef CLEAVE_HAVE_AVX512
  if (vector && bondRowsVectorised()) return vectorRows(k, begin, end, broken);
#endif
  return scalarRows(k, begin, end, broken);
}

} // namespace cleave::sim::detail

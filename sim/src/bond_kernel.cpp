#include "bond_kernel.hpp"

#include <algorithm>
#include <cmath>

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
  const double* __restrict x = k.x;
  const double* __restrict V = k.V;
  const double* __restrict s0 = k.s0;
  double* __restrict f = k.f;
  double* __restrict s_min = k.s_min;
  const double c = k.c, contact_k = k.contact_k, reach = k.reach, inner = k.inner, slope = k.slope;
  const bool break_bonds = k.break_bonds, contact = k.contact, bonded_contact = k.bonded_contact;
  double released = 0;
  std::size_t count = 0;
  for (std::size_t i = begin; i < end; ++i) {
    const double xi = x[3 * i], yi = x[3 * i + 1], zi = x[3 * i + 2];
    const double Vi = V[i], s0i = s0[i];
    double fx = 0, fy = 0, fz = 0, smin_i = s_min[i];
    const std::uint32_t row_end = offset[i + 1];
    for (std::uint32_t e = offset[i]; e < row_end; ++e) {
      const std::uint32_t j = neighbour[e];
      const std::uint16_t code = strength[e];
      const double dx = x[3 * j] - xi, dy = x[3 * j + 1] - yi, dz = x[3 * j + 2] - zi;
      const double r2 = dx * dx + dy * dy + dz * dz;
      if (!(r2 > 0)) continue;
      const double r = std::sqrt(r2), r0 = length[e], pair = Vi * V[j];
      const double lambda = std::min(1.0, 1.0 - (r0 - inner) * slope);
      if (code != BondNetwork::kBroken) {
        const double scale = code == BondNetwork::kUnbreakable ? HUGE_VAL : double(code) * BondNetwork::kStrengthUnit;
        const double kb = c * lambda * double(stiffness[e]) * BondNetwork::kStiffnessUnit;
        // s = (r − r0) / r0, from r² − r0² (no cancellation at small stretches).
        const double q = 1.0 / ((r + r0) * r0 * r);
        const double num = r2 - r0 * r0, st = num * q * r;
        const double g = kb * pair * num * q;
        fx += g * dx, fy += g * dy, fz += g * dz;
        f[3 * j] -= g * dx, f[3 * j + 1] -= g * dy, f[3 * j + 2] -= g * dz;
        smin_i = std::min(smin_i, st);
        s_min[j] = std::min(s_min[j], st);
        // The same test from both ends (s, the draw and min(s0_i, s0_j) are symmetric).
        if (break_bonds && st > scale * std::min(s0i, s0[j])) {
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
          f[3 * j] += g * dx, f[3 * j + 1] += g * dy, f[3 * j + 2] += g * dz;
        }
      }
    }
    f[3 * i] += fx, f[3 * i + 1] += fy, f[3 * i + 2] += fz;
    s_min[i] = smin_i;
  }
  broken = count;
  return released;
}

#ifdef CLEAVE_HAVE_AVX512
// Eight bonds of a row at a time. Within a row every neighbour differs, so the gathers and scatters
// of the neighbours' forces and stretches never collide. The rare breaking lanes are finished in
// scalar code, in lane order.
__attribute__((target("avx512f,avx512dq,avx512vl,avx512bw"))) double vectorRows(const BondKernel& k, std::size_t begin,
                                                                                std::size_t end, std::size_t& broken) {
  const double* x = k.x;
  double* f = k.f;
  const __m512d one = _mm512_set1_pd(1.0), zero = _mm512_setzero_pd(), huge = _mm512_set1_pd(HUGE_VAL);
  const __m512d strength_unit = _mm512_set1_pd(BondNetwork::kStrengthUnit);
  const __m512d stiffness_unit = _mm512_set1_pd(BondNetwork::kStiffnessUnit);
  const __m256i kUnbreakable = _mm256_set1_epi32(BondNetwork::kUnbreakable);
  const __m512d c = _mm512_set1_pd(k.c), contact_k = _mm512_set1_pd(k.contact_k), reach = _mm512_set1_pd(k.reach);
  const __m512d inner = _mm512_set1_pd(k.inner), slope = _mm512_set1_pd(k.slope), shrink = _mm512_set1_pd(k.shrink);
  const __m256i three = _mm256_set1_epi32(3), one_i = _mm256_set1_epi32(1), two_i = _mm256_set1_epi32(2);
  double released = 0;
  std::size_t count = 0;
  for (std::size_t i = begin; i < end; ++i) {
    const __m512d xi = _mm512_set1_pd(x[3 * i]), yi = _mm512_set1_pd(x[3 * i + 1]), zi = _mm512_set1_pd(x[3 * i + 2]);
    const __m512d Vi = _mm512_set1_pd(k.V[i]), s0i = _mm512_set1_pd(k.s0[i]);
    const __m512d vv = _mm512_mul_pd(Vi, Vi), s0_floor = _mm512_min_pd(s0i, _mm512_set1_pd(k.s0_floor));
    __m512d fx = zero, fy = zero, fz = zero, smin_i = _mm512_set1_pd(k.s_min[i]);
    const std::uint32_t row_end = k.offset[i + 1];
    for (std::uint32_t e = k.offset[i]; e < row_end; e += 8) {
      const unsigned left = row_end - e;
      const __mmask8 lanes = left >= 8 ? __mmask8(0xFF) : __mmask8((1u << left) - 1);
      const __m256i j = _mm256_maskz_loadu_epi32(lanes, k.neighbour + e);
      const __m256i j3 = _mm256_mullo_epi32(j, three);
      const __m512d dx = _mm512_sub_pd(_mm512_mask_i32gather_pd(xi, lanes, j3, x, 8), xi);
      const __m512d dy = _mm512_sub_pd(_mm512_mask_i32gather_pd(yi, lanes, _mm256_add_epi32(j3, one_i), x, 8), yi);
      const __m512d dz = _mm512_sub_pd(_mm512_mask_i32gather_pd(zi, lanes, _mm256_add_epi32(j3, two_i), x, 8), zi);
      const __m512d r2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
      const __mmask8 valid = _mm512_mask_cmp_pd_mask(lanes, r2, zero, _CMP_GT_OQ);
      if (!valid) continue;
      const __m256i code = _mm256_cvtepu16_epi32(_mm_maskz_loadu_epi16(lanes, k.strength + e));
      const __m256i stiff = _mm256_cvtepu16_epi32(_mm_maskz_loadu_epi16(lanes, k.stiffness + e));
      const __mmask8 unbreakable = _mm256_cmpeq_epi32_mask(code, kUnbreakable);
      const __m512d scale =
          _mm512_mask_blend_pd(unbreakable, _mm512_mul_pd(_mm512_cvtepi32_pd(code), strength_unit), huge);
      const __m512d r0 = _mm512_mask_loadu_pd(one, lanes, k.length + e);
      const __m512d r = _mm512_sqrt_pd(_mm512_mask_blend_pd(valid, one, r2));
      const __m512d pair = k.uniform_volume ? vv : _mm512_mul_pd(Vi, _mm512_mask_i32gather_pd(zero, valid, j, k.V, 8));
      const __m512d lambda = _mm512_min_pd(one, _mm512_fnmadd_pd(_mm512_sub_pd(r0, inner), slope, one));
      const __mmask8 intact = _mm256_mask_cmpneq_epi32_mask(valid, code, _mm256_setzero_si256());
      const __m512d kb =
          _mm512_mul_pd(_mm512_mul_pd(c, lambda), _mm512_mul_pd(_mm512_cvtepi32_pd(stiff), stiffness_unit));
      // s = (r − r0) / r0 from r² − r0²; q = 1 / ((r + r0) r0 r).
      const __m512d q = _mm512_div_pd(one, _mm512_mul_pd(_mm512_mul_pd(_mm512_add_pd(r, r0), r0), r));
      const __m512d num = _mm512_fnmadd_pd(r0, r0, _mm512_mask_blend_pd(valid, one, r2));
      const __m512d st = _mm512_mul_pd(_mm512_mul_pd(num, q), r);
      __m512d g = _mm512_maskz_mul_pd(intact, _mm512_mul_pd(kb, pair), _mm512_mul_pd(num, q));
      smin_i = _mm512_mask_min_pd(smin_i, intact, smin_i, st);
      __mmask8 broke = 0;
      // Only lanes over scale · min(s0_i, the smallest s0 anywhere) can break: gather s0_j for those.
      const __mmask8 may_break =
          k.break_bonds ? _mm512_mask_cmp_pd_mask(intact, st, _mm512_mul_pd(scale, s0_floor), _CMP_GT_OQ) : 0;
      if (may_break) {
        const __m512d s0j = _mm512_mask_i32gather_pd(one, may_break, j, k.s0, 8);
        broke = _mm512_mask_cmp_pd_mask(may_break, st, _mm512_mul_pd(scale, _mm512_min_pd(s0i, s0j)), _CMP_GT_OQ);
        if (broke) {
          alignas(64) double st_l[8], kb_l[8], r0_l[8], pair_l[8];
          _mm512_store_pd(st_l, st), _mm512_store_pd(kb_l, kb), _mm512_store_pd(r0_l, r0);
          _mm512_store_pd(pair_l, pair);
          for (unsigned l = 0; l < 8; ++l)
            if (broke & (1u << l)) {
              k.strength[e + l] = BondNetwork::kBroken;
              released += 0.5 * kb_l[l] * st_l[l] * st_l[l] * r0_l[l] * pair_l[l];
              ++count;
            }
        }
      }
      if (k.contact) {
        const __mmask8 eligible = k.bonded_contact ? valid : __mmask8(valid & ~(intact & ~broke));
        const __m512d dij = _mm512_min_pd(_mm512_mul_pd(shrink, r0), reach);
        const __mmask8 touching = _mm512_mask_cmp_pd_mask(eligible, r, dij, _CMP_LT_OQ);
        if (touching) {
          const __m512d push = _mm512_div_pd(_mm512_mul_pd(_mm512_mul_pd(contact_k, pair), _mm512_sub_pd(dij, r)), r);
          g = _mm512_mask_sub_pd(g, touching, g, push);
        }
      }
      fx = _mm512_fmadd_pd(g, dx, fx), fy = _mm512_fmadd_pd(g, dy, fy), fz = _mm512_fmadd_pd(g, dz, fz);
      // The neighbours' reactions: scalar read-modify-writes beat scatters on current cores.
      alignas(64) double gx[8], gy[8], gz[8], sl[8];
      alignas(32) std::uint32_t jl[8];
      _mm512_store_pd(gx, _mm512_mul_pd(g, dx)), _mm512_store_pd(gy, _mm512_mul_pd(g, dy));
      _mm512_store_pd(gz, _mm512_mul_pd(g, dz)), _mm256_store_si256(reinterpret_cast<__m256i*>(jl), j);
      _mm512_store_pd(sl, _mm512_mask_blend_pd(intact, huge, st));
      // Lanes of the row with r = 0 carry g = 0: only the tail beyond the row is skipped.
      const unsigned used = left >= 8 ? 8 : left;
      for (unsigned l = 0; l < used; ++l) {
        double* fj = f + 3 * std::size_t(jl[l]);
        fj[0] -= gx[l], fj[1] -= gy[l], fj[2] -= gz[l];
        k.s_min[jl[l]] = std::min(k.s_min[jl[l]], sl[l]);
      }
    }
    f[3 * i] += _mm512_reduce_add_pd(fx);
    f[3 * i + 1] += _mm512_reduce_add_pd(fy);
    f[3 * i + 2] += _mm512_reduce_add_pd(fz);
    k.s_min[i] = std::min(k.s_min[i], _mm512_reduce_min_pd(smin_i));
  }
  broken = count;
  return released;
}
#endif

} // namespace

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

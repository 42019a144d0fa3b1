#include "point_grid.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define CLEAVE_HAVE_AVX512 1
#endif

namespace cleave::sim::detail {

namespace {

// The tests are unpredictable, so the hits are collected without branches.
std::uint32_t scalarSlots(const SlotScan& s, std::uint32_t begin, std::uint32_t end, const Vec3& p, double r2,
                          const Vec3& q, double far2, std::uint32_t lowest, std::uint32_t* out) {
  std::uint32_t m = 0;
  for (std::uint32_t k = begin; k < end; ++k) {
    const double dx = s.x[k] - p.x(), dy = s.y[k] - p.y(), dz = s.z[k] - p.z();
    bool ok = (dx * dx + dy * dy + dz * dz < r2) & (s.order[k] >= lowest);
    if (s.far) {
      const double ex = s.sx[k] - q.x(), ey = s.sy[k] - q.y(), ez = s.sz[k] - q.z();
      ok &= ex * ex + ey * ey + ez * ez > far2;
    }
    out[m] = s.order[k];
    m += ok ? 1u : 0u;
  }
  return m;
}

#ifdef CLEAVE_HAVE_AVX512
// Eight slots at a time; the hits are compressed in a register and stored whole (out has 8 spare).
__attribute__((target("avx512f,avx512vl"))) std::uint32_t vectorSlots(const SlotScan& s, std::uint32_t begin,
                                                                      std::uint32_t end, const Vec3& p, double r2,
                                                                      const Vec3& q, double far2, std::uint32_t lowest,
                                                                      std::uint32_t* out) {
  const __m512d px = _mm512_set1_pd(p.x()), py = _mm512_set1_pd(p.y()), pz = _mm512_set1_pd(p.z());
  const __m512d qx = _mm512_set1_pd(q.x()), qy = _mm512_set1_pd(q.y()), qz = _mm512_set1_pd(q.z());
  const __m512d near = _mm512_set1_pd(r2), far = _mm512_set1_pd(far2);
  const __m256i low = _mm256_set1_epi32(int(lowest));
  std::uint32_t m = 0;
  for (std::uint32_t k = begin; k < end; k += 8) {
    const __mmask8 lanes = end - k >= 8 ? __mmask8(0xFF) : __mmask8((1u << (end - k)) - 1);
    const __m512d dx = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.x + k), px);
    const __m512d dy = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.y + k), py);
    const __m512d dz = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.z + k), pz);
    const __m512d d2 = _mm512_fmadd_pd(dz, dz, _mm512_fmadd_pd(dy, dy, _mm512_mul_pd(dx, dx)));
    const __m256i index = _mm256_maskz_loadu_epi32(lanes, s.order + k);
    __mmask8 hit = _mm512_mask_cmp_pd_mask(lanes, d2, near, _CMP_LT_OQ);
    hit = _mm256_mask_cmpge_epu32_mask(hit, index, low);
    if (s.far && hit) {
      const __m512d ex = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.sx + k), qx);
      const __m512d ey = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.sy + k), qy);
      const __m512d ez = _mm512_sub_pd(_mm512_maskz_loadu_pd(lanes, s.sz + k), qz);
      const __m512d e2 = _mm512_fmadd_pd(ez, ez, _mm512_fmadd_pd(ey, ey, _mm512_mul_pd(ex, ex)));
      hit = _mm512_mask_cmp_pd_mask(hit, e2, far, _CMP_GT_OQ);
    }
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + m), _mm256_maskz_compress_epi32(hit, index));
    m += std::uint32_t(__builtin_popcount(hit));
  }
  return m;
}
#endif

} // namespace

std::uint32_t scanSlots(const SlotScan& s, std::uint32_t begin, std::uint32_t end, const Vec3& p, double r2,
                        const Vec3& q, double far2, std::uint32_t lowest, std::uint32_t* out) {
#ifdef CLEAVE_HAVE_AVX512
  static const bool vector = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl");
  if (vector) return vectorSlots(s, begin, end, p, r2, q, far2, lowest, out);
#endif
  return scalarSlots(s, begin, end, p, r2, q, far2, lowest, out);
}

} // namespace cleave::sim::detail

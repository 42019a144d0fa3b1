// Fresh memory in one request instead of a page fault per page. Internal to cleave::sim.
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace cleave::sim::detail {

/// Asks the kernel to fault in the pages of [p, p + bytes) in one call, before they are first
/// written: on a VM a page fault costs about 10 µs, and the one call about half as much per page.
/// Linux 5.14 and later; elsewhere, below 64 KiB, or where the kernel refuses, nothing happens and the
/// pages fault in on first touch as before. Never changes the memory's contents.
inline void populate(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
  if (p == nullptr || bytes < (std::size_t(1) << 16)) return;
  const std::uintptr_t page = 4096, lo = reinterpret_cast<std::uintptr_t>(p) & ~(page - 1);
  const std::uintptr_t hi = (reinterpret_cast<std::uintptr_t>(p) + bytes + page - 1) & ~(page - 1);
  madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_POPULATE_WRITE);
#else
  (void)p, (void)bytes;
#endif
}

/// v.reserve(count), with the new pages faulted in by populate.
template <class V> void reservePopulated(V& v, std::size_t count) {
  v.reserve(count);
  populate(v.data(), count * sizeof(typename V::value_type));
}

/// v.assign(count, value), its pages faulted in by populate before they are written.
template <class V> void assignPopulated(V& v, std::size_t count, const typename V::value_type& value) {
  reservePopulated(v, count);
  v.assign(count, value);
}

} // namespace cleave::sim::detail

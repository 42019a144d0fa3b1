#include <cleave/sim/fragmentation.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

namespace cleave::sim {

Result<FragmentEstimate> fragmentCount(const Material& material, double speed, double size, double volume,
                                       std::size_t max_count) {
  if (auto s = validate(material); !s) return s;
  if (!(speed >= 0) || !std::isfinite(speed)) return {ErrorCode::InvalidArgument, "impact speed must be >= 0"};
  if (!(size > 0) || !std::isfinite(size) || !(volume > 0) || !std::isfinite(volume))
    return {ErrorCode::InvalidArgument, "object size and volume must be positive"};
  if (max_count < 1) return {ErrorCode::InvalidArgument, "the largest piece count must be >= 1"};
  FragmentEstimate e;
  e.strain_rate = speed / size;
  const double young = 1.5 * material.bulk_modulus; // E = 3K(1 - 2ν) with ν = 1/4
  const double toughness = std::sqrt(material.fracture_energy * young);
  const double wave = std::sqrt(young / material.density);
  if (e.strain_rate <= 0) {
    e.fragment_size = std::numeric_limits<double>::infinity();
    e.raw_count = 0;
    e.count = 1;
    return e;
  }
  e.fragment_size = std::pow(std::sqrt(24.0) * toughness / (material.density * wave * e.strain_rate), 2.0 / 3.0);
  e.raw_count = volume / (e.fragment_size * e.fragment_size * e.fragment_size);
  const double rounded = std::round(e.raw_count);
  e.count = rounded < 2 ? 1 : std::size_t(std::min(rounded, double(max_count)));
  return e;
}

} // namespace cleave::sim

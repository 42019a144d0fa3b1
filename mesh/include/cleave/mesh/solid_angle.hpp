/// @file solid_angle.hpp
/// @brief Signed solid angle of a triangle, the kernel of every winding-number computation.
#pragma once

#include <cleave/mesh/triangle_mesh.hpp>

#include <array>
#include <cmath>

namespace cleave::mesh {

/// Signed solid angle (steradians, in (-2π, 2π)) of the triangle with corners a, b, c seen from the
/// origin (Van Oosterom & Strackee 1983): tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (b·c)|a| + (c·a)|b|).
/// Positive when the origin is behind the triangle's normal (b−a)×(c−a). Zero for a degenerate triangle.
inline double solidAngle(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = a.norm(), lb = b.norm(), lc = c.norm();
  const double num = a.dot(b.cross(c));
  const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
  return 2.0 * std::atan2(num, den);
}

/// The two terms of solidAngle's half angle, {den, num}: solidAngle(a, b, c) = 2 atan2(num, den). For
/// callers that sum many solid angles without an atan2 each (volume::WindingNumber).
inline std::array<double, 2> solidAngleTangent(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double la = a.norm(), lb = b.norm(), lc = c.norm();
  return {la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb, a.dot(b.cross(c))};
}

} // namespace cleave::mesh

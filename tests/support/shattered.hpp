// The shattered bunny that the rendering and export tests draw and write. Needs cleave::cleave.
#pragma once

#include <cleave/shatter_job.hpp>

#include <gtest/gtest.h>

#include <filesystem>

namespace cleave::test {

/// CGAL's bunny00 (y up) shattered into `pieces` uniform-seed fragments.
inline volume::ShatterResult shatterBunny(std::size_t pieces, std::uint64_t seed) {
  ShatterRequest rq;
  rq.mesh = std::filesystem::path(CLEAVE_CGAL_MESHES) / "bunny00.off";
  rq.pieces = pieces;
  rq.seed = seed;
  rq.up = mesh::Vec3::UnitY();
  auto r = runShatter(rq);
  EXPECT_TRUE(r.isOk()) << r.status().message();
  return r.isOk() ? r->shatter : volume::ShatterResult{};
}

} // namespace cleave::test

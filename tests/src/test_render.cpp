// Offscreen rendering (OSMesa): a shattered bunny drawn where the camera looks, the normal map acting
// on the fracture faces only, a golden image within a tolerance, PNG files read back, and the noise
// normal map's range and tiling.
#include <cleave/gltf.hpp>
#include <cleave/mesh/primitives.hpp>
#include <cleave/render.hpp>

#include "shattered.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>

using namespace cleave;

namespace {

const volume::ShatterResult& bunny20() {
  static const volume::ShatterResult result = test::shatterBunny(20, 4);
  return result;
}

RenderOptions small() {
  RenderOptions o;
  o.width = 320, o.height = 180, o.up = mesh::Vec3::UnitY();
  o.cache_dir = test::scratch("render_cache");
  return o;
}

const std::uint8_t* px(const Image& img, int x, int y) { return &img.rgb[(std::size_t(y) * img.width + x) * 3]; }

} // namespace

TEST(Render, TheObjectIsWhereTheCameraLooks) {
  RenderOptions o = small();
  o.ground = false;
  auto img = renderFragments(bunny20(), 0.2, o);
  ASSERT_TRUE(img.isOk()) << img.status().message();
  ASSERT_EQ(img->width, 320);
  ASSERT_EQ(img->height, 180);
  // Background is the clear colour; the object is everything else.
  const std::uint8_t* bg = px(*img, 0, 0);
  double cx = 0, cy = 0;
  std::size_t object = 0;
  for (int y = 0; y < img->height; ++y)
    for (int x = 0; x < img->width; ++x) {
      const std::uint8_t* p = px(*img, x, y);
      if (std::abs(p[0] - bg[0]) + std::abs(p[1] - bg[1]) + std::abs(p[2] - bg[2]) > 6) ++object, cx += x, cy += y;
    }
  const double share = double(object) / (320.0 * 180.0);
  std::cout << "object covers " << share * 100 << "% of the frame, centred at (" << cx / object << ", " << cy / object
            << ")\n";
  EXPECT_GT(share, 0.05); // not blank
  EXPECT_LT(share, 0.6);  // and framed, not filling the screen
  EXPECT_NEAR(cx / object, 160, 0.15 * 320);
  EXPECT_NEAR(cy / object, 90, 0.15 * 180);
}

TEST(Render, TheNormalMapActsOnTheFractureFacesOnly) {
  // Caps red, outer surface blue: the pixels the map changes must be the red ones.
  RenderOptions o = small();
  o.cap_colour = {0.9f, 0.15f, 0.1f};
  std::vector<RenderItem> items = fragmentItems(bunny20(), 0.3);
  for (RenderItem& item : items) item.colour = {0.1f, 0.2f, 0.9f};
  auto mapped = render(items, o);
  o.normal_map = false;
  auto flat = render(items, o);
  ASSERT_TRUE(mapped.isOk() && flat.isOk());
  std::size_t changed = 0, on_caps = 0, cap_pixels = 0;
  for (int y = 0; y < 180; ++y)
    for (int x = 0; x < 320; ++x) {
      const std::uint8_t *a = px(*mapped, x, y), *b = px(*flat, x, y);
      const bool cap = b[0] > b[2] + 30;
      cap_pixels += cap;
      if (std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2]) > 12) ++changed, on_caps += cap;
    }
  std::cout << changed << " pixels changed by the normal map, " << on_caps << " of them on the " << cap_pixels
            << " fracture-face pixels\n";
  EXPECT_GT(cap_pixels, 500u);
  // The map is visible: 117 of 1257 cap pixels change since one solid per fragment (issue 22) parted
  // the ear tips, which turned other caps to the camera (over a tenth before).
  EXPECT_GT(changed, cap_pixels / 12);
  EXPECT_GT(double(on_caps), 0.95 * double(changed));
}

TEST(Render, MatchesTheGoldenImage) {
  const std::filesystem::path golden = std::filesystem::path(CLEAVE_SOURCE_DIR) / "data/golden/bunny20.png";
  auto img = renderFragments(bunny20(), 0.25, small());
  ASSERT_TRUE(img.isOk()) << img.status().message();
  if (std::getenv("CLEAVE_WRITE_GOLDEN")) {
    ASSERT_TRUE(writePng(*img, golden).isOk());
  }
  auto want = readPng(golden);
  ASSERT_TRUE(want.isOk()) << want.status().message();
  ASSERT_EQ(want->width, img->width);
  ASSERT_EQ(want->height, img->height);
  double sum = 0;
  std::size_t far = 0;
  for (std::size_t k = 0; k < img->rgb.size(); ++k) {
    const int d = std::abs(int(img->rgb[k]) - int(want->rgb[k]));
    sum += d, far += d > 24;
  }
  const double mean = sum / double(img->rgb.size());
  std::cout << "against the golden image: mean difference " << mean << " levels, " << far << " channels over 24\n";
  EXPECT_LT(mean, 2.0);
  EXPECT_LT(double(far), 0.005 * double(img->rgb.size()));
}

TEST(Render, AStoredGlbRendersLikeTheFragmentsItHolds) {
  // cleave render: the .glb of the fragments drawn again matches drawing the fragments themselves.
  const auto dir = test::scratch("render_glb");
  ASSERT_TRUE(writeGlb(gltfFragments(bunny20()), {}, dir / "bunny.glb").isOk());
  auto again = renderFile(dir / "bunny.glb", 0, small());
  auto direct = renderFragments(bunny20(), 0, small());
  ASSERT_TRUE(again.isOk()) << again.status().message();
  ASSERT_TRUE(direct.isOk());
  double sum = 0;
  std::size_t far = 0;
  for (std::size_t k = 0; k < direct->rgb.size(); ++k) {
    const int d = std::abs(int(direct->rgb[k]) - int(again->rgb[k]));
    sum += d, far += d > 8;
  }
  const double mean = sum / double(direct->rgb.size());
  std::cout << "stored .glb against the fragments: mean difference " << mean << " levels, " << far
            << " channels over 8\n";
  // Tight enough that losing the caps' normal map (0.3% of the channels change) would fail.
  EXPECT_LT(mean, 0.02);
  EXPECT_LT(double(far), 0.001 * double(direct->rgb.size()));
  EXPECT_FALSE(renderFile(dir / "missing.glb", 0, small()).isOk());
}

TEST(Render, ARendererKeptBetweenFramesDrawsEachAsAFreshOne) {
  // Frame after frame from one context: the same items give the same image as a one-off render, and
  // moved items a different one.
  std::vector<RenderItem> items = fragmentItems(bunny20());
  auto renderer = Renderer::create(small());
  ASSERT_TRUE(renderer.isOk()) << renderer.status().message();
  auto first = renderer->frame(items);
  for (auto& item : items) item.offset = mesh::Vec3(0.3, 0, 0);
  auto moved = renderer->frame(items);
  for (auto& item : items) item.offset = mesh::Vec3::Zero();
  auto again = renderer->frame(items);
  auto once = render(items, small());
  ASSERT_TRUE(first.isOk() && moved.isOk() && again.isOk() && once.isOk());
  EXPECT_EQ(first->rgb, again->rgb);
  EXPECT_EQ(first->rgb, once->rgb);
  EXPECT_NE(first->rgb, moved->rgb);
  EXPECT_FALSE(renderer->frame({}).isOk());
}

TEST(Render, PngFilesReadBackAndBadPathsAreNamed) {
  Image img;
  img.width = 7, img.height = 3;
  for (int k = 0; k < 7 * 3 * 3; ++k) img.rgb.push_back(std::uint8_t(k * 11));
  const auto dir = test::scratch("render_png");
  ASSERT_TRUE(writePng(img, dir / "nested" / "a.png").isOk());
  auto back = readPng(dir / "nested" / "a.png");
  ASSERT_TRUE(back.isOk());
  EXPECT_EQ(back->rgb, img.rgb);
  test::writeText(dir / "file", "x");
  const Status bad = writePng(img, dir / "file" / "b.png");
  EXPECT_FALSE(bad.isOk());
  EXPECT_NE(bad.message().find("b.png"), std::string::npos) << bad.message();
  EXPECT_FALSE(readPng(dir / "missing.png").isOk());
  RenderOptions o = small();
  o.width = 0;
  EXPECT_FALSE(renderFragments(bunny20(), 0, o).isOk());
}

TEST(Render, NoiseNormalMapIsANormalMapThatTiles) {
  const Image map = noiseNormalMap(128);
  ASSERT_EQ(map.rgb.size(), 128u * 128u * 3u);
  double z = 0, seam = 0, inner = 0;
  for (int y = 0; y < 128; ++y) {
    for (int x = 0; x < 128; ++x) {
      const std::uint8_t* p = &map.rgb[(std::size_t(y) * 128 + x) * 3];
      const double nx = p[0] / 127.5 - 1, ny = p[1] / 127.5 - 1, nz = p[2] / 127.5 - 1;
      EXPECT_NEAR(nx * nx + ny * ny + nz * nz, 1.0, 0.03); // unit normals, to 8-bit rounding
      z += nz;
    }
    // Tiling: the step across the seam is like any step inside.
    seam += std::abs(int(map.rgb[(std::size_t(y) * 128 + 127) * 3]) - int(map.rgb[(std::size_t(y) * 128) * 3]));
    inner += std::abs(int(map.rgb[(std::size_t(y) * 128 + 64) * 3]) - int(map.rgb[(std::size_t(y) * 128 + 63) * 3]));
  }
  EXPECT_GT(z / (128 * 128), 0.8); // mostly facing out of the surface
  EXPECT_LT(seam, 2.5 * inner + 128);
}

// Shadows only take light away: with them on, a box held above the ground darkens a patch of the
// ground (and nothing gets brighter); the rest of the picture is unchanged.
TEST(Render, ShadowsDarkenTheGroundUnderAFloatingBoxAndNothingElse) {
  mesh::TriangleMesh box = mesh::makeBox(mesh::Vec3(0.2, 0.2, 0.2));
  for (mesh::Vec3& v : box.vertices) v.z() += 0.25; // 15 cm above the ground at z = 0
  RenderItem item{&box, {}, {}, mesh::Vec3::Zero()};
  RenderOptions o = small();
  o.up = mesh::Vec3::UnitZ();
  o.ground_level = 0.0;
  o.camera = Camera{mesh::Vec3(0.6, -0.8, 0.6), mesh::Vec3(0, 0, 0.1), 40};
  auto plain = render(std::span<const RenderItem>(&item, 1), o);
  o.shadows = true;
  auto shaded = render(std::span<const RenderItem>(&item, 1), o);
  ASSERT_TRUE(plain.isOk()) << plain.status().message();
  ASSERT_TRUE(shaded.isOk()) << shaded.status().message();
  ASSERT_EQ(plain->rgb.size(), shaded->rgb.size());
  std::size_t darker = 0, brighter = 0, pixels = plain->rgb.size() / 3;
  for (std::size_t i = 0; i < pixels; ++i) {
    int d = 0;
    for (int k = 0; k < 3; ++k) d += int(shaded->rgb[3 * i + k]) - int(plain->rgb[3 * i + k]);
    darker += d < -30;
    brighter += d > 6;
  }
  EXPECT_GT(darker, pixels / 200) << "the box casts a shadow";
  EXPECT_LT(darker, pixels / 3) << "only a patch is in shadow";
  EXPECT_EQ(brighter, 0u);
}

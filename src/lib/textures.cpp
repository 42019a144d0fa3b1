#include "textures.hpp"

#include <stb_image.h>
#include <stb_image_write.h>

#include <cstdio>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <fstream>
#include <memory>

namespace cleave::detail {

namespace {

Result<EncodedTexture> pngOf(const std::uint8_t* rgba, int w, int h, const std::string& name) {
  EncodedTexture out;
  out.mime = "image/png";
  const auto sink = [](void* context, void* data, int size) {
    auto* o = static_cast<std::vector<std::uint8_t>*>(context);
    o->insert(o->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + size);
  };
  if (!stbi_write_png_to_func(sink, &out.bytes, w, h, 4, rgba, w * 4) || out.bytes.empty())
    return {ErrorCode::IoError, name + ": the texture did not encode as PNG"};
  return out;
}

std::string nameOf(const mesh::TextureRef& t) { return t.file.empty() ? "embedded texture (" + t.hint + ")" : t.file; }

// A texture file's bytes (or the embedded ones), after the size limit.
Status readTexture(const mesh::TextureRef& t, std::vector<std::uint8_t>& bytes) {
  const std::string name = nameOf(t);
  if (!t.file.empty()) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(t.file, ec)) return {ErrorCode::NotFound, name + ": texture not found"};
    const std::uintmax_t size = std::filesystem::file_size(t.file, ec);
    if (ec || size == 0) return {ErrorCode::IoError, name + ": texture unreadable or empty"};
    if (size > kMaxTextureBytes) return {ErrorCode::InvalidArgument, name + ": texture over 256 MiB, not read"};
    std::ifstream in(t.file, std::ios::binary);
    bytes.resize(size);
    if (!in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size)))
      return {ErrorCode::IoError, name + ": texture unreadable"};
  } else {
    bytes = t.bytes;
  }
  return Status::ok();
}

// Embedded raw texels: their size from the hint "rgba8:WxH".
bool rawSize(const mesh::TextureRef& t, int& w, int& h) {
  return t.file.empty() && t.hint.rfind("rgba8:", 0) == 0 && std::sscanf(t.hint.c_str() + 6, "%dx%d", &w, &h) == 2 &&
         w > 0 && h > 0 && t.bytes.size() == std::size_t(w) * std::size_t(h) * 4;
}

} // namespace

Result<EncodedTexture> encodeTexture(const mesh::TextureRef& t) {
  const std::string name = nameOf(t);
  int w = 0, h = 0;
  if (rawSize(t, w, h)) return pngOf(t.bytes.data(), w, h, name);
  std::vector<std::uint8_t> bytes;
  if (Status st = readTexture(t, bytes); !st) return st;
  if (const char* mime = mesh::imageMime(bytes)) return EncodedTexture{std::move(bytes), mime};
  auto image = decodeTexture(t);
  if (!image) return image.status();
  return pngOf(image->rgba.data(), image->width, image->height, name);
}

Result<RgbaImage> decodeTexture(const mesh::TextureRef& t) {
  const std::string name = nameOf(t);
  RgbaImage out;
  if (rawSize(t, out.width, out.height)) {
    out.rgba = t.bytes;
    return out;
  }
  std::vector<std::uint8_t> bytes;
  if (Status st = readTexture(t, bytes); !st) return st;
  if (bytes.size() > std::size_t(std::numeric_limits<int>::max()))
    return {ErrorCode::InvalidArgument, name + ": texture too large"};
  int channels = 0;
  std::unique_ptr<stbi_uc, void (*)(void*)> pixels(
      stbi_load_from_memory(bytes.data(), int(bytes.size()), &out.width, &out.height, &channels, 4), stbi_image_free);
  if (!pixels || out.width <= 0 || out.height <= 0)
    return {ErrorCode::ParseError, name + ": not an image stb can read"};
  out.rgba.assign(pixels.get(), pixels.get() + std::size_t(out.width) * out.height * 4);
  return out;
}

std::vector<std::uint8_t> resampleSquare(const RgbaImage& image, int side) {
  std::vector<std::uint8_t> out(std::size_t(side) * side * 4);
  const int w = image.width, h = image.height;
  for (int y = 0; y < side; ++y)
    for (int x = 0; x < side; ++x) {
      // Pixel centres onto the source's, clamped at its edges.
      const double sx = std::clamp((x + 0.5) * w / side - 0.5, 0.0, double(w - 1));
      const double sy = std::clamp((y + 0.5) * h / side - 0.5, 0.0, double(h - 1));
      const int x0 = int(sx), y0 = int(sy), x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
      const double fx = sx - x0, fy = sy - y0;
      for (int c = 0; c < 4; ++c) {
        auto at = [&](int xx, int yy) { return double(image.rgba[(std::size_t(yy) * w + xx) * 4 + c]); };
        const double v =
            (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
        out[(std::size_t(y) * side + x) * 4 + c] = std::uint8_t(std::lround(std::clamp(v, 0.0, 255.0)));
      }
    }
  return out;
}

} // namespace cleave::detail

#include "textures.hpp"

#include <stb_image.h>
#include <stb_image_write.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>

namespace cleave::detail {

namespace {

bool isPng(const std::vector<std::uint8_t>& b) {
  static const std::uint8_t magic[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
  return b.size() >= 8 && std::memcmp(b.data(), magic, 8) == 0;
}
bool isJpeg(const std::vector<std::uint8_t>& b) {
  return b.size() >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff;
}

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

} // namespace

Result<EncodedTexture> encodeTexture(const mesh::TextureRef& t) {
  const std::string name = t.file.empty() ? "embedded texture (" + t.hint + ")" : t.file.string();
  std::vector<std::uint8_t> bytes;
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
  } else if (t.hint.rfind("rgba8:", 0) == 0) {
    int w = 0, h = 0;
    if (std::sscanf(t.hint.c_str() + 6, "%dx%d", &w, &h) != 2 || w <= 0 || h <= 0 ||
        t.bytes.size() != std::size_t(w) * std::size_t(h) * 4)
      return {ErrorCode::ParseError, name + ": raw texels of the wrong size"};
    return pngOf(t.bytes.data(), w, h, name);
  } else {
    bytes = t.bytes;
  }
  if (isPng(bytes)) return EncodedTexture{std::move(bytes), "image/png"};
  if (isJpeg(bytes)) return EncodedTexture{std::move(bytes), "image/jpeg"};
  if (bytes.size() > std::size_t(std::numeric_limits<int>::max()))
    return {ErrorCode::InvalidArgument, name + ": texture too large"};
  int w = 0, h = 0, channels = 0;
  std::unique_ptr<stbi_uc, void (*)(void*)> pixels(
      stbi_load_from_memory(bytes.data(), int(bytes.size()), &w, &h, &channels, 4), stbi_image_free);
  if (!pixels || w <= 0 || h <= 0) return {ErrorCode::ParseError, name + ": not an image stb can read"};
  return pngOf(pixels.get(), w, h, name);
}

} // namespace cleave::detail

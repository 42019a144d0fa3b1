// An asset's textures made ready for the writers. Internal to cleave::cleave.
#pragma once

#include <cleave/mesh/attributes.hpp>
#include <cleave/mesh/result.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace cleave::detail {

/// A texture as glTF 2.0 may embed it: PNG or JPEG bytes.
struct EncodedTexture {
  std::vector<std::uint8_t> bytes;
  std::string mime; ///< "image/png" or "image/jpeg"
};

/// The largest texture file read (bytes); a bigger one is refused, not read.
inline constexpr std::uintmax_t kMaxTextureBytes = std::uintmax_t(256) << 20;

/// The texture's image as PNG or JPEG: a PNG or JPEG file (or embedded image) is taken byte for byte;
/// any other format stb reads (TGA, BMP, PSD, GIF, HDR, PIC, PNM) and an embedded raw RGBA texture are
/// decoded and encoded as PNG, alpha kept. Failures (NotFound, ParseError, IoError) name the file.
Result<EncodedTexture> encodeTexture(const mesh::TextureRef& texture);

/// A decoded texture: RGBA, 8 bits a channel, rows top to bottom.
struct RgbaImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;
};

/// The texture's pixels (any format stb reads, or embedded raw texels). Failures as encodeTexture.
Result<RgbaImage> decodeTexture(const mesh::TextureRef& texture);

/// `image` resampled bilinearly to side × side (rows top to bottom), for a texture array's layer.
std::vector<std::uint8_t> resampleSquare(const RgbaImage& image, int side);

} // namespace cleave::detail

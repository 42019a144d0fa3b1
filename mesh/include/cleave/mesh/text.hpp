/// @file text.hpp
/// @brief Text from a file or a user, made fit for a one-line message.
#pragma once

#include <cstdio>
#include <string>
#include <string_view>

namespace cleave {

/// `text` with every control character written as an escape (`\n`, `\r`, `\t`, or `\xNN`), so that a
/// message quoting it (a JSON key, a value, a file name) stays on one line. Other bytes, UTF-8
/// included, are kept. Never fails.
inline std::string printableLine(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u != 0x7f) {
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", u);
      out += hex;
    }
  }
  return out;
}

} // namespace cleave

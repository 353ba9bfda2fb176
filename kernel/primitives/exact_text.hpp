// A double as the shortest text that reads back as the same double (std::to_chars), so that an
// error message shows the exact value a check refused (a rounded one can look inside the allowed
// range) and a written config reads 0.3 where 0.3 was given.
#pragma once

#include <charconv>
#include <string>

namespace dem {

inline std::string exact_text(double v) {
  char text[32];
  const auto [end, error] = std::to_chars(text, text + sizeof text, v, std::chars_format::general);
  return std::string(text, error == std::errc{} ? end : text);
}

}  // namespace dem

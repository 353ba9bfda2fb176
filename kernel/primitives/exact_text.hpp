// A double as text with all 17 significant digits, so that an error message shows the exact
// value a check refused (a rounded one can look inside the allowed range).
#pragma once

#include <sstream>
#include <string>

namespace dem {

inline std::string exact_text(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

}  // namespace dem

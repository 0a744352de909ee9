// Text helpers of every layer: tokens of a line (ascii PLY, OBJ, ascii STL), one number
// formatted printf-style, a 64-bit hash in hexadecimal.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

namespace dermis {

// The next run of non-blank characters (blanks: space, tab, CR) of `s`; `s` moves past it.
// Empty at the end of the line.
inline std::string_view next_token(std::string_view& s) {
  const auto blank = [](char c) { return c == ' ' || c == '\t' || c == '\r'; };
  std::size_t i = 0;
  while (i < s.size() && blank(s[i])) ++i;
  std::size_t j = i;
  while (j < s.size() && !blank(s[j])) ++j;
  const std::string_view t = s.substr(i, j - i);
  s = s.substr(j);
  return t;
}

// One number formatted with a printf format holding one double conversion ("%.3g").
inline std::string format_number(const char* printf_format, double v) {
  char b[64];
  std::snprintf(b, sizeof b, printf_format, v);
  return b;
}

// 16 lower-case hexadecimal digits.
inline std::string hex64(std::uint64_t v) {
  char b[24];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

}  // namespace dermis

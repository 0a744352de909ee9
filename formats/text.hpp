// Tokens of a line of text (ascii PLY, OBJ, ascii STL).
#pragma once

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

}  // namespace dermis

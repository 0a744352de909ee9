// The errors' messages.
#include "formats/error.hpp"

namespace dermis {

namespace {
std::string compose(const std::string& file, const std::string& where, const std::string& reason) {
  std::string s = file.empty() ? std::string("(an empty file name)") : file;
  if (!where.empty()) s += ": " + where;
  return s + ": " + reason;
}
}  // namespace

InputError::InputError(std::string file, std::string where, std::string reason)
    : std::runtime_error(compose(file, where, reason)),
      file_(std::move(file)),
      where_(std::move(where)),
      reason_(std::move(reason)) {}

std::string at_byte(std::uint64_t offset) { return "byte " + std::to_string(offset); }
std::string at_line(std::uint64_t line) { return "line " + std::to_string(line); }

}  // namespace dermis

// The errors of dermis, by type. Readers, writers and the library throw these; the program's
// main (the one edge) turns each type into its exit code: SettingsError -> 2, InputError -> 3,
// WriteError -> 4, Interrupted -> 130 (143 on SIGTERM). Nothing is classified by message text.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

namespace dermis {

// A file that cannot be read as what it claims to be. `where` is "byte N" or "line N" (or empty).
class InputError : public std::runtime_error {
 public:
  InputError(std::string file, std::string where, std::string reason);
  const std::string& file() const { return file_; }
  const std::string& where() const { return where_; }
  const std::string& reason() const { return reason_; }

 private:
  std::string file_, where_, reason_;
};

// An output that cannot be written (permissions, disk full, ...).
class WriteError : public std::runtime_error {
 public:
  explicit WriteError(const std::string& what) : std::runtime_error(what) {}
};

// A setting that cannot be used (an image size out of range, a camera inside the model, an
// unknown view), named by the option it came from.
class SettingsError : public std::runtime_error {
 public:
  SettingsError(std::string option, const std::string& reason)
      : std::runtime_error(option + ": " + reason), option_(std::move(option)) {}
  const std::string& option() const { return option_; }

 private:
  std::string option_;
};

// The run was interrupted (SIGINT / SIGTERM); outputs were not committed.
class Interrupted : public std::runtime_error {
 public:
  Interrupted() : std::runtime_error("interrupted") {}
};

std::string at_byte(std::uint64_t offset);
std::string at_line(std::uint64_t line);

}  // namespace dermis

// Errors raised by readers and writers. Formats throw these; the CLI's main (the one edge)
// turns them into exit codes: InputError -> 3, WriteError -> 4.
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

// The run was interrupted (SIGINT / SIGTERM); outputs were not committed.
class Interrupted : public std::runtime_error {
 public:
  Interrupted() : std::runtime_error("interrupted") {}
};

std::string at_byte(std::uint64_t offset);
std::string at_line(std::uint64_t line);

}  // namespace dermis

// Small shared helpers of the engine's reports: wall-clock seconds and hexadecimal hashes.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace dermis {

using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

inline std::string hex64(std::uint64_t v) {
  char b[24];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

}  // namespace dermis

// What every fuzz target shares: the bytes as a named ByteSource, and the one outcome allowed
// besides a result, the project's input error (formats/error.hpp). Anything else escapes the
// target and libFuzzer reports it: a crash, a sanitizer finding, another exception, an
// allocation past -malloc_limit_mb, a run past -timeout.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "formats/byte_source.hpp"
#include "formats/error.hpp"

namespace dermis::fuzz {

inline std::string_view view(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// Runs f(); an InputError is a good answer to bad bytes.
template <class F>
int refuse_or_read(F&& f) {
  try {
    f();
  } catch (const InputError&) {
  }
  return 0;
}

}  // namespace dermis::fuzz

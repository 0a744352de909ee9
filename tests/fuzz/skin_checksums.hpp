// Rewrites every checksum of a .skin's layout (formats/skin.hpp: the header's CRC, each chunk's
// payload and header CRCs) as far as the bytes go, so that mutated or crafted skins reach the
// checks behind the checksums. Used by fuzz_skin and by the crafted-file tests.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "formats/checksum.hpp"

namespace dermis::fuzz {

inline std::uint32_t get32(const std::uint8_t* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
inline void put32(std::uint8_t* p, std::uint32_t v) { std::memcpy(p, &v, 4); }

inline void fix_skin_checksums(std::uint8_t* d, std::size_t n) {
  if (n < 16) return;
  const std::size_t header = get32(d + 12);
  if (header < 20 || header > n) return;
  put32(d + header - 4, crc32(d, header - 4));
  constexpr std::size_t kChunk = 36;
  for (std::size_t at = header; at + kChunk <= n;) {
    // Chunk header: tag, encoding, first (u64), count, raw size, stored size, payload CRC, header CRC.
    const std::size_t stored = get32(d + at + 24);
    const std::size_t end = std::min(n, at + kChunk + stored);
    put32(d + at + 28, crc32(d + at + kChunk, end - (at + kChunk)));
    put32(d + at + 32, crc32(d + at, 32));
    if (stored > n - at - kChunk) break;
    at += kChunk + stored;
  }
}

}  // namespace dermis::fuzz

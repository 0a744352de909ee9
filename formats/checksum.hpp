// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320) and FNV-1a 64, byte-wise.
#pragma once

#include <cstddef>
#include <cstdint>

namespace dermis {

std::uint32_t crc32(const void* data, std::size_t n, std::uint32_t crc = 0);
std::uint64_t fnv1a64(const void* data, std::size_t n, std::uint64_t h = 0xcbf29ce484222325ull);

}  // namespace dermis

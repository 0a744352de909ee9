// A set of indices, one bit each, with the rank of each member (its index among the members,
// ascending): the compact numbering of a subset (kernels/sparse_subdivision, a sparse control).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace dermis {

// Bits set in x (the build targets plain x86-64, where __builtin_popcountll is a library call).
inline std::uint32_t popcount64(std::uint64_t x) {
  x = x - ((x >> 1) & 0x5555555555555555ull);
  x = (x & 0x3333333333333333ull) + ((x >> 2) & 0x3333333333333333ull);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0full;
  return static_cast<std::uint32_t>((x * 0x0101010101010101ull) >> 56);
}

struct RankedBits {
  std::vector<std::uint64_t> words;
  std::vector<std::uint32_t> before;  // members in the words before each (rank_all)
  RankedBits() = default;
  explicit RankedBits(std::size_t n) : words((n + 63) / 64, 0) {}
  std::size_t size_in_bits() const { return 64 * words.size(); }
  bool has(std::size_t i) const { return (i >> 6) < words.size() && ((words[i >> 6] >> (i & 63)) & 1); }
  void add(std::size_t i) { words[i >> 6] |= std::uint64_t(1) << (i & 63); }
  // Counts the members word by word; rank() needs it after the last add(). Returns the count.
  std::size_t rank_all() {
    before.resize(words.size() + 1);
    before[0] = 0;
    for (std::size_t w = 0; w < words.size(); ++w) before[w + 1] = before[w] + popcount64(words[w]);
    return before.back();
  }
  std::uint32_t rank(std::size_t i) const {
    return before[i >> 6] + popcount64(words[i >> 6] & ((std::uint64_t(1) << (i & 63)) - 1));
  }
  // f(i) for each member of words [w0, w1), ascending.
  template <class F>
  void for_each(std::size_t w0, std::size_t w1, F&& f) const {
    for (std::size_t w = w0; w < w1; ++w)
      for (std::uint64_t bits = words[w]; bits; bits &= bits - 1) f(64 * w + static_cast<std::size_t>(__builtin_ctzll(bits)));
  }
};

}  // namespace dermis

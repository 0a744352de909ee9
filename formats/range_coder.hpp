// An adaptive binary range coder (the LZMA scheme: 11-bit probabilities moved by a 32nd of the
// distance to 0 or 1 after each bit, a carry-propagating encoder, bytes out most significant
// first), with bit trees and Elias-gamma numbers on top. Used by the order-keeping triangle codec
// (formats/skin_connectivity.hpp).
//
// The decoder reads only the bytes it is given: past the end it reads zeros and says so
// (`overran`), which a valid stream never needs (the encoder's flush writes every byte the
// decoder's last renormalisation reads), so a caller refuses a stream that overran.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace dermis {

using Probability = std::uint16_t;
constexpr Probability kProbabilityHalf = 1024;  // of 2048

class RangeEncoder {
 public:
  void bit(Probability& p, int b) {
    const std::uint32_t bound = (range_ >> 11) * p;
    if (b == 0) {
      range_ = bound;
      p = static_cast<Probability>(p + ((2048 - p) >> 5));
    } else {
      low_ += bound;
      range_ -= bound;
      p = static_cast<Probability>(p - (p >> 5));
    }
    normalize();
  }
  // `n` bits of v (n <= 32), each with probability one half, at most 16 at a time (the range
  // divided by 2^k: range stays at least 2^8, so the code space lost is under 2^-8 of it).
  void direct(std::uint32_t v, int n) {
    while (n > 0) {
      const int k = n > 16 ? 16 : n;
      n -= k;
      range_ >>= k;
      low_ += std::uint64_t((v >> n) & ((1u << k) - 1)) * range_;
      normalize();
    }
  }
  std::vector<unsigned char> finish() {
    for (int i = 0; i < 5; ++i) shift_low();
    return std::move(out_);
  }

 private:
  void normalize() {
    while (range_ < (1u << 24)) {
      range_ <<= 8;
      shift_low();
    }
  }
  void shift_low() {
    if (static_cast<std::uint32_t>(low_) < 0xff000000u || (low_ >> 32) != 0) {
      const auto carry = static_cast<unsigned char>(low_ >> 32);
      unsigned char c = cache_;
      do {
        out_.push_back(static_cast<unsigned char>(c + carry));
        c = 0xff;
      } while (--pending_ != 0);
      cache_ = static_cast<unsigned char>(low_ >> 24);
    }
    ++pending_;
    low_ = (low_ & 0x00ffffffu) << 8;
  }
  std::uint64_t low_ = 0;
  std::uint32_t range_ = 0xffffffffu;
  unsigned char cache_ = 0;
  std::uint64_t pending_ = 1;
  std::vector<unsigned char> out_;
};

class RangeDecoder {
 public:
  RangeDecoder(const unsigned char* data, std::size_t size) : p_(data), end_(data + size) {
    for (int i = 0; i < 5; ++i) code_ = (code_ << 8) | next();
  }
  int bit(Probability& p) {
    const std::uint32_t bound = (range_ >> 11) * p;
    int b;
    if (code_ < bound) {
      range_ = bound;
      p = static_cast<Probability>(p + ((2048 - p) >> 5));
      b = 0;
    } else {
      code_ -= bound;
      range_ -= bound;
      p = static_cast<Probability>(p - (p >> 5));
      b = 1;
    }
    normalize();
    return b;
  }
  // (A corrupt stream may ask for a group past 2^k - 1: it gets 2^k - 1 and overran() says so.)
  std::uint32_t direct(int n) {
    std::uint32_t v = 0;
    while (n > 0) {
      const int k = n > 16 ? 16 : n;
      n -= k;
      range_ >>= k;
      std::uint32_t q = code_ / range_;
      if (q >> k) {
        q = (1u << k) - 1;
        overran_ = true;
      }
      code_ -= q * range_;
      v = (v << k) | q;
      normalize();
    }
    return v;
  }
  // Whether it read past its bytes (or decoded what no encoder writes): not a valid stream.
  bool overran() const { return overran_; }
  // Bytes read so far (for error offsets).
  std::size_t consumed(const unsigned char* begin) const { return static_cast<std::size_t>(p_ - begin); }

 private:
  unsigned char next() {
    if (p_ < end_) return *p_++;
    overran_ = true;
    return 0;
  }
  void normalize() {
    while (range_ < (1u << 24)) {
      range_ <<= 8;
      code_ = (code_ << 8) | next();
    }
  }
  const unsigned char* p_;
  const unsigned char* end_;
  std::uint32_t range_ = 0xffffffffu, code_ = 0;
  bool overran_ = false;
};

// A number x >= 0 (below 2^32) as Elias gamma of x + 1: its bit length below the leading one
// (0-32) through a 6-level bit tree, the bit under the leading one adaptive per length, the
// rest direct.
struct NumberModel {
  Probability length[64];
  Probability top[33];
  NumberModel() {
    for (Probability& p : length) p = kProbabilityHalf;
    for (Probability& p : top) p = kProbabilityHalf;
  }
  void encode(RangeEncoder& rc, std::uint32_t x) {
    const std::uint64_t y = std::uint64_t(x) + 1;
    int n = 0;
    while ((y >> (n + 1)) != 0) ++n;  // y has n bits below its leading one
    for (int i = 5, node = 1; i >= 0; --i) {
      const int b = (n >> i) & 1;
      rc.bit(length[node], b);
      node = 2 * node + b;
    }
    if (n == 0) return;
    rc.bit(top[n], int((y >> (n - 1)) & 1));
    if (n > 1) rc.direct(static_cast<std::uint32_t>(y & ((std::uint64_t(1) << (n - 1)) - 1)), n - 1);
  }
  // False when the length is over 32 bits (not a valid stream).
  bool decode(RangeDecoder& rc, std::uint32_t* x) {
    int node = 1;
    for (int i = 0; i < 6; ++i) node = 2 * node + rc.bit(length[node]);
    const int n = node - 64;
    if (n > 32) return false;
    std::uint64_t y = 1;
    if (n > 0) {
      y = (y << 1) | std::uint64_t(rc.bit(top[n]));
      if (n > 1) y = (y << (n - 1)) | rc.direct(n - 1);
    }
    if (y - 1 > 0xffffffffu) return false;
    *x = static_cast<std::uint32_t>(y - 1);
    return true;
  }
};

}  // namespace dermis

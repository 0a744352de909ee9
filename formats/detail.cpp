// The.detail file: reader and writer.
#include "formats/detail.hpp"

#include <zstd.h>

#include <cstring>

#include "formats/atomic_file.hpp"
#include "formats/byte_source.hpp"
#include "formats/checksum.hpp"
#include "formats/zstd_frame.hpp"
#include "formats/error.hpp"

namespace dermis {

namespace {
constexpr char kMagic[8] = {'D', 'R', 'M', 'D', 'E', 'T', 'L', '\x1a'};
constexpr std::size_t kHeader = 8 + 4 + 24 + 4;
}  // namespace

void write_detail(const std::string& path, const Detail& d) {
  std::string out(kMagic, 8);
  const auto put = [&](const void* p, std::size_t n) { out.append(static_cast<const char*>(p), n); };
  const std::uint16_t major = 1, minor = 0;
  put(&major, 2);
  put(&minor, 2);
  put(&d.structure.vertices, 8);
  put(&d.structure.triangles, 8);
  put(&d.structure.face_hash, 8);
  const std::uint32_t hcrc = crc32(out.data(), out.size());
  put(&hcrc, 4);
  const std::size_t raw = d.offsets.size() * 8;
  std::string frame(ZSTD_compressBound(raw), '\0');
  const std::size_t n = ZSTD_compress(frame.data(), frame.size(), d.offsets.data(), raw, 3);
  if (ZSTD_isError(n)) throw WriteError(std::string("zstd: ") + ZSTD_getErrorName(n));
  frame.resize(n);
  const std::uint32_t stored = static_cast<std::uint32_t>(n), fcrc = crc32(frame.data(), frame.size());
  put(&stored, 4);
  out += frame;
  put(&fcrc, 4);
  write_file_atomic(path, out);
}

Detail read_detail(const std::string& path) { return read_detail(ByteSource::open_file(path)); }

Detail read_detail(ByteSource src) {
  const std::string path = src.name();
  const std::uint64_t size = src.size();
  if (size == 0) throw InputError(path, at_byte(0), "empty file");
  if (size < kHeader + 8) throw InputError(path, at_byte(0), "too short for a dermis detail file");
  const unsigned char* p = src.need(kHeader + 4, "header");
  if (std::memcmp(p, kMagic, 8) != 0) throw InputError(path, at_byte(0), "wrong magic number: not a dermis .detail file");
  std::uint16_t major;
  std::memcpy(&major, p + 8, 2);
  if (major != 1) throw InputError(path, at_byte(8), "unknown major version " + std::to_string(major));
  std::uint32_t hcrc, stored;
  std::memcpy(&hcrc, p + 36, 4);
  if (crc32(p, 36) != hcrc) throw InputError(path, at_byte(0), "header checksum mismatch");
  Detail d;
  std::memcpy(&d.structure.vertices, p + 12, 8);
  std::memcpy(&d.structure.triangles, p + 20, 8);
  std::memcpy(&d.structure.face_hash, p + 28, 8);
  std::memcpy(&stored, p + kHeader, 4);
  src.consume(kHeader + 4);
  if (std::uint64_t(stored) + 4 != src.remaining())
    throw InputError(path, at_byte(kHeader), "frame size " + std::to_string(stored) + " disagrees with the file size (truncated?)");
  if (d.structure.vertices > (std::uint64_t(1) << 32)) throw InputError(path, at_byte(12), "vertex count out of range");
  const unsigned char* f = src.need(stored + 4, "offsets");
  std::uint32_t fcrc;
  std::memcpy(&fcrc, f + stored, 4);
  if (crc32(f, stored) != fcrc) throw InputError(path, at_byte(kHeader + 4), "offsets checksum mismatch (corrupted data)");
  // The vertex count is a claim: the offsets are decompressed as the frame produces them.
  std::vector<unsigned char> raw;
  const std::string why = zstd_decompress_exact(f, stored, static_cast<std::size_t>(d.structure.vertices * 24), &raw);
  if (!why.empty()) throw InputError(path, at_byte(kHeader + 4), "offsets frame does not hold 3 doubles per vertex: " + why);
  d.offsets.resize(3 * d.structure.vertices);
  std::memcpy(d.offsets.data(), raw.data(), raw.size());
  for (double v : d.offsets)
    if (!std::isfinite(v)) throw InputError(path, at_byte(kHeader + 4), "non-finite offset");
  return d;
}

}  // namespace dermis

// The.skin format: chunked, checksummed reader and writer.
#include "formats/skin.hpp"

#include <zstd.h>

#include <cstring>

#include "formats/atomic_file.hpp"
#include "formats/checksum.hpp"
#include "formats/zstd_frame.hpp"
#include "formats/error.hpp"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the .skin codec assumes a little-endian host"
#endif

namespace dermis {

namespace {

constexpr char kMagic[8] = {'D', 'R', 'M', 'S', 'K', 'I', 'N', '\x1a'};
constexpr std::uint32_t tag(const char (&s)[5]) {
  return std::uint32_t(std::uint8_t(s[0])) | std::uint32_t(std::uint8_t(s[1])) << 8 |
         std::uint32_t(std::uint8_t(s[2])) << 16 | std::uint32_t(std::uint8_t(s[3])) << 24;
}
constexpr std::uint32_t kTagVertices = tag("VREC");
constexpr std::uint32_t kTagTriangles = tag("TRIS");
constexpr std::uint32_t kTagEnd = tag("END!");
constexpr std::uint32_t kTagHoles = tag("HOLE");
constexpr std::size_t kChunkHeader = 36;
constexpr std::size_t kRecordBytes = 17;
constexpr std::uint64_t kMaxRawChunk = std::uint64_t(1) << 26;  // 64 MiB: bounds a decompression bomb

struct Out {
  std::vector<unsigned char> b;
  template <class T> void put(T v) {
    unsigned char x[sizeof(T)];
    std::memcpy(x, &v, sizeof(T));
    b.insert(b.end(), x, x + sizeof(T));
  }
};

struct In {
  const unsigned char* p;
  std::size_t n, at = 0;
  template <class T> T get() {
    T v;
    std::memcpy(&v, p + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
};

std::vector<unsigned char> encode_header(const SkinHeader& h) {
  Out o;
  o.b.insert(o.b.end(), kMagic, kMagic + 8);
  o.put<std::uint16_t>(h.major);
  o.put<std::uint16_t>(h.minor);
  o.put<std::uint32_t>(0);  // header size, patched below
  o.put<std::uint32_t>(h.record_encoding);
  o.put<std::uint32_t>(h.params.subdivide_levels);
  o.put<std::uint8_t>(static_cast<std::uint8_t>(h.params.normals));
  o.put<std::uint8_t>(static_cast<std::uint8_t>(h.params.direction));
  o.put<std::uint8_t>(static_cast<std::uint8_t>(h.params.unmapped));
  o.put<std::uint8_t>(h.params.fallback == FallbackPolicy::kUnrecorded
                          ? std::uint8_t(0)
                          : static_cast<std::uint8_t>(static_cast<unsigned>(h.params.fallback) | (unsigned(h.params.fallback_after & 15) << 4)));
  o.put<double>(h.params.expansion);
  o.put<std::uint32_t>(h.params.expansion_retries);
  o.put<double>(h.params.alpha);
  o.put<double>(h.params.beta);
  o.put<double>(h.params.max_abs_d);
  o.put<double>(h.params.max_error);
  o.put<double>(h.params.max_error_relative);
  o.put<std::uint64_t>(h.control.vertices);
  o.put<std::uint64_t>(h.control.triangles);
  o.put<std::uint64_t>(h.control.face_hash);
  o.put<double>(h.control_diagonal);
  o.put<double>(h.control_size);
  o.put<std::uint64_t>(h.scan_vertices);
  o.put<std::uint64_t>(h.scan_triangles);
  o.put<std::uint64_t>(h.mapped_vertices);
  o.put<std::uint64_t>(h.kept_triangles);
  o.put<double>(h.scan_diagonal);
  o.put<std::uint32_t>(h.chunk_vertices);
  const std::uint32_t size = static_cast<std::uint32_t>(o.b.size() + 4);
  std::memcpy(o.b.data() + 12, &size, 4);
  o.put<std::uint32_t>(crc32(o.b.data(), o.b.size()));
  return o.b;
}
const std::size_t kHeaderSize = encode_header(SkinHeader{}).size();

// Byte-plane transposition of n 4-byte values into out (4 planes of n bytes).
void to_planes(const unsigned char* in, std::size_t n, unsigned char* out) {
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t b = 0; b < 4; ++b) out[b * n + i] = in[4 * i + b];
}
void from_planes(const unsigned char* in, std::size_t n, unsigned char* out) {
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t b = 0; b < 4; ++b) out[4 * i + b] = in[b * n + i];
}

EncodedChunk finish_chunk(std::uint32_t chunk_tag, std::uint64_t first, std::uint32_t count,
                          const std::vector<unsigned char>& raw, int level) {
  EncodedChunk c;
  const std::size_t bound = ZSTD_compressBound(raw.size());
  c.bytes.resize(kChunkHeader + bound);
  const std::size_t stored = ZSTD_compress(c.bytes.data() + kChunkHeader, bound, raw.data(), raw.size(), level);
  if (ZSTD_isError(stored)) throw WriteError(std::string("zstd: ") + ZSTD_getErrorName(stored));
  c.bytes.resize(kChunkHeader + stored);
  Out h;
  h.put<std::uint32_t>(chunk_tag);
  h.put<std::uint32_t>(kSkinEncodingFloat32);
  h.put<std::uint64_t>(first);
  h.put<std::uint32_t>(count);
  h.put<std::uint32_t>(static_cast<std::uint32_t>(raw.size()));
  h.put<std::uint32_t>(static_cast<std::uint32_t>(stored));
  h.put<std::uint32_t>(crc32(c.bytes.data() + kChunkHeader, stored));
  h.put<std::uint32_t>(crc32(h.b.data(), h.b.size()));
  std::memcpy(c.bytes.data(), h.b.data(), kChunkHeader);
  return c;
}

}  // namespace

const char* to_string(UnmappedPolicy) { return "remove"; }
const char* to_string(FallbackPolicy p) {
  switch (p) {
    case FallbackPolicy::kNone: return "none";
    case FallbackPolicy::kNearest: return "nearest";
    default: return "not recorded";
  }
}

EncodedChunk encode_vertex_chunk(std::uint64_t first, Span<const MappingRecord> records, int level) {
  const std::size_t n = records.size();
  std::vector<unsigned char> raw(kRecordBytes * n);
  std::vector<unsigned char> tmp(4 * n);
  const auto plane = [&](int field, std::size_t offset) {
    for (std::size_t i = 0; i < n; ++i) {
      const MappingRecord& r = records[i];
      const bool mapped = r.triangle != kNoTriangle;
      std::uint32_t bits;
      switch (field) {
        case 0: bits = r.triangle; break;
        case 1: std::memcpy(&bits, &r.u, 4); break;
        case 2: std::memcpy(&bits, &r.v, 4); break;
        default: std::memcpy(&bits, &r.d, 4); break;
      }
      if (!mapped && field) bits = 0;
      std::memcpy(&tmp[4 * i], &bits, 4);
    }
    to_planes(tmp.data(), n, raw.data() + offset);
  };
  for (int f = 0; f < 4; ++f) plane(f, 4 * n * static_cast<std::size_t>(f));
  for (std::size_t i = 0; i < n; ++i) raw[16 * n + i] = records[i].triangle != kNoTriangle ? 1 : 0;
  return finish_chunk(kTagVertices, first, static_cast<std::uint32_t>(n), raw, level);
}

EncodedChunk encode_triangle_chunk(std::uint64_t first, Span<const VertexIndex> triangles, int level) {
  const std::size_t n = triangles.size();
  std::vector<unsigned char> raw(4 * n);
  to_planes(reinterpret_cast<const unsigned char*>(triangles.data()), n, raw.data());
  return finish_chunk(kTagTriangles, first, static_cast<std::uint32_t>(n / 3), raw, level);
}

std::uint64_t hole_chunk_raw_size(const HoleTable& t) {
  return 16 + 16 * std::uint64_t(t.support.size()) + 20 * std::uint64_t(t.holes.size()) + 4 * std::uint64_t(t.refs.size());
}

EncodedChunk encode_hole_chunk(const HoleTable& t, int level) {
  if (hole_chunk_raw_size(t) > kMaxRawChunk) throw WriteError("internal: a HOLE table of " + std::to_string(hole_chunk_raw_size(t)) + " bytes exceeds a chunk's 64 MiB");
  Out o;
  o.put<double>(t.radius);
  o.put<std::uint32_t>(static_cast<std::uint32_t>(t.support.size()));
  o.put<std::uint32_t>(static_cast<std::uint32_t>(t.holes.size()));
  for (std::size_t i = 0; i < t.support.size(); ++i) {
    o.put<std::uint32_t>(t.support[i]);
    for (int k = 0; k < 3; ++k) o.put<float>(t.support_xyz[3 * i + k]);
  }
  for (std::size_t i = 0; i < t.holes.size(); ++i) {
    o.put<std::uint32_t>(t.holes[i]);
    for (int k = 0; k < 3; ++k) o.put<float>(t.hole_xyz[3 * i + k]);
    o.put<std::uint32_t>(t.offsets[i + 1] - t.offsets[i]);
  }
  for (std::uint32_t r : t.refs) o.put<std::uint32_t>(r);
  return finish_chunk(kTagHoles, 0, static_cast<std::uint32_t>(t.holes.size()), o.b, level);
}

struct SkinWriter::Impl {
  AtomicFile file;
  explicit Impl(const std::string& p) : file(p) {}
};

SkinWriter::SkinWriter(const std::string& path, const SkinHeader& header) : impl_(new Impl(path)) {
  const auto h = encode_header(header);
  impl_->file.write(h.data(), h.size());
}
SkinWriter::~SkinWriter() = default;

void SkinWriter::write(const EncodedChunk& c) { impl_->file.write(c.bytes.data(), c.bytes.size()); }

std::uint64_t SkinWriter::bytes_written() const { return impl_->file.size(); }

void SkinWriter::finish(const SkinHeader& h) {
  Out payload;
  payload.put<std::uint64_t>(h.scan_vertices);
  payload.put<std::uint64_t>(h.scan_triangles);
  payload.put<std::uint64_t>(h.mapped_vertices);
  payload.put<std::uint64_t>(h.kept_triangles);
  Out c;
  c.put<std::uint32_t>(kTagEnd);
  c.put<std::uint32_t>(0);
  c.put<std::uint64_t>(0);
  c.put<std::uint32_t>(0);
  c.put<std::uint32_t>(static_cast<std::uint32_t>(payload.b.size()));
  c.put<std::uint32_t>(static_cast<std::uint32_t>(payload.b.size()));
  c.put<std::uint32_t>(crc32(payload.b.data(), payload.b.size()));
  c.put<std::uint32_t>(crc32(c.b.data(), c.b.size()));
  impl_->file.write(c.b.data(), c.b.size());
  impl_->file.write(payload.b.data(), payload.b.size());
  const auto header = encode_header(h);
  impl_->file.write_at(0, header.data(), header.size());
  impl_->file.commit();
}

struct SkinReader::Impl {
  ByteSource src;
  SkinHeader h;
  std::uint64_t next_vertex = 0, next_triangle = 0, mapped = 0, kept = 0;
  std::vector<char> vertex_mapped;  // mapped flag per scan vertex, for the kept-triangle count
  bool ended = false;
  std::uint64_t end_at = 0;
  std::unique_ptr<HoleTable> holes;
  std::uint64_t holes_at = 0;
  void read_holes(std::uint64_t at, std::uint64_t payload_at, const unsigned char* p, std::uint32_t stored,
                  std::uint32_t raw_size, std::uint32_t crc, std::uint32_t count, std::uint64_t first_);
  explicit Impl(ByteSource s) : src(std::move(s)) {}
  [[noreturn]] void fail(std::uint64_t at, const std::string& why) const { throw InputError(src.name(), at_byte(at), why); }
};

SkinReader::SkinReader(ByteSource source) : impl_(new Impl(std::move(source))) {
  Impl& m = *impl_;
  if (m.src.size() == 0) m.fail(0, "empty file, not a dermis skin (nothing was written to it)");
  if (m.src.size() < 16) m.fail(0, "too short for a dermis skin (" + std::to_string(m.src.size()) + " bytes)");
  const unsigned char* p = m.src.need(16, "skin header");
  if (std::memcmp(p, kMagic, 8) != 0) m.fail(0, "wrong magic number: not a dermis .skin file");
  In pre{p, 16, 8};
  const auto major = pre.get<std::uint16_t>();
  const auto minor = pre.get<std::uint16_t>();
  const auto size = pre.get<std::uint32_t>();
  if (major != kSkinMajor)
    m.fail(8, "unknown major version " + std::to_string(major) + "." + std::to_string(minor) + " (this build reads 1.x)");
  if (size != kHeaderSize) m.fail(12, "header size " + std::to_string(size) + " differs from version 1.0's " + std::to_string(kHeaderSize));
  p = m.src.need(kHeaderSize, "skin header");
  std::uint32_t crc;
  std::memcpy(&crc, p + kHeaderSize - 4, 4);
  if (crc32(p, kHeaderSize - 4) != crc) m.fail(0, "header checksum mismatch (corrupted header)");
  In in{p, kHeaderSize, 16};
  SkinHeader& h = m.h;
  h.major = major;
  h.minor = minor;
  h.record_encoding = in.get<std::uint32_t>();
  if (h.record_encoding != kSkinEncodingFloat32)
    m.fail(16, "unknown record encoding " + std::to_string(h.record_encoding) + " (this build reads 1 = float32 planes)");
  h.params.subdivide_levels = in.get<std::uint32_t>();
  const auto normals = in.get<std::uint8_t>(), direction = in.get<std::uint8_t>(), unmapped = in.get<std::uint8_t>();
  const auto fallback = in.get<std::uint8_t>();
  if (normals > 1 || direction > 1 || unmapped > 0) m.fail(24, "unknown normal weighting, direction or unmapped policy code");
  if (minor >= 2) {
    if ((fallback & 15) > 1 || (fallback >> 4) > 8) m.fail(27, "unknown fallback policy code " + std::to_string(fallback));
    h.params.fallback = static_cast<FallbackPolicy>(fallback & 15);
    h.params.fallback_after = static_cast<std::uint8_t>(fallback >> 4);
  } else {
    h.params.fallback = FallbackPolicy::kUnrecorded;  // 1.0 and 1.1 kept this byte 0 whatever the capture did
  }
  if (h.params.subdivide_levels > 8) m.fail(20, "subdivision level " + std::to_string(h.params.subdivide_levels) + " out of range (0..8)");
  h.params.normals = static_cast<NormalWeighting>(normals);
  h.params.direction = static_cast<Direction>(direction);
  h.params.unmapped = static_cast<UnmappedPolicy>(unmapped);
  h.params.expansion = in.get<double>();
  h.params.expansion_retries = in.get<std::uint32_t>();
  h.params.alpha = in.get<double>();
  h.params.beta = in.get<double>();
  h.params.max_abs_d = in.get<double>();
  h.params.max_error = in.get<double>();
  h.params.max_error_relative = in.get<double>();
  h.control.vertices = in.get<std::uint64_t>();
  h.control.triangles = in.get<std::uint64_t>();
  h.control.face_hash = in.get<std::uint64_t>();
  h.control_diagonal = in.get<double>();
  h.control_size = in.get<double>();
  h.scan_vertices = in.get<std::uint64_t>();
  h.scan_triangles = in.get<std::uint64_t>();
  h.mapped_vertices = in.get<std::uint64_t>();
  h.kept_triangles = in.get<std::uint64_t>();
  h.scan_diagonal = in.get<double>();
  h.chunk_vertices = in.get<std::uint32_t>();
  if (h.scan_vertices >= kNoTriangle || h.control.triangles >= kNoTriangle || h.mapped_vertices > h.scan_vertices ||
      h.kept_triangles > h.scan_triangles)
    m.fail(0, "inconsistent counts in the header");
  m.src.consume(kHeaderSize);
  // Nothing is sized from the header's counts: per-vertex state grows with the chunks actually read.
}

void SkinReader::Impl::read_holes(std::uint64_t at, std::uint64_t payload_at, const unsigned char* p, std::uint32_t stored,
                                  std::uint32_t raw_size, std::uint32_t crc, std::uint32_t count, std::uint64_t first_) {
  if (holes) fail(at, "a second HOLE chunk");
  if (next_vertex != h.scan_vertices) fail(at, "HOLE chunk before all vertex chunks");
  if (next_triangle != 0) fail(at, "HOLE chunk after a triangle chunk");
  if (crc32(p, stored) != crc) fail(payload_at, "chunk payload checksum mismatch (corrupted data)");
  std::vector<unsigned char> raw;
  const std::string why = zstd_decompress_exact(p, stored, raw_size, &raw);
  if (!why.empty()) fail(payload_at, "HOLE payload: " + why);
  auto t = std::make_unique<HoleTable>();
  In in{raw.data(), raw.size()};
  const auto need = [&](std::uint64_t bytes, const char* what) {
    if (bytes > in.n - in.at) fail(payload_at, std::string("HOLE payload ends inside ") + what + " (at byte " + std::to_string(in.at) + " of " + std::to_string(in.n) + ")");
  };
  need(16, "its counts");
  t->radius = in.get<double>();
  const auto ns = in.get<std::uint32_t>(), nh = in.get<std::uint32_t>();
  if (!(t->radius > 0) || !std::isfinite(t->radius)) fail(payload_at, "HOLE radius is not a positive finite number");
  if (nh != count || nh == 0) fail(at, "HOLE chunk count disagrees with its payload");
  if (first_ != 0) fail(at, "HOLE chunk with a first index of " + std::to_string(first_));
  if (nh > h.scan_vertices - h.mapped_vertices || ns > h.mapped_vertices)
    fail(payload_at, "HOLE chunk claims " + std::to_string(nh) + " unmapped vertices and " + std::to_string(ns) + " neighbours; the header has " +
                         std::to_string(h.scan_vertices - h.mapped_vertices) + " unmapped and " + std::to_string(h.mapped_vertices) + " mapped");
  need(std::uint64_t(ns) * 16 + std::uint64_t(nh) * 20, "its vertex lists");
  const auto vertex = [&](std::vector<std::uint32_t>& ids, std::vector<float>& xyz, const char* what) {
    const auto v = in.get<std::uint32_t>();
    if (v >= h.scan_vertices || (!ids.empty() && v <= ids.back()))
      fail(payload_at, std::string("HOLE ") + what + " vertex " + std::to_string(v) + " out of range or out of order");
    ids.push_back(v);
    for (int k = 0; k < 3; ++k) {
      const float x = in.get<float>();
      if (!std::isfinite(x)) fail(payload_at, std::string("HOLE ") + what + " vertex " + std::to_string(v) + " has a non-finite position");
      xyz.push_back(x);
    }
  };
  t->support.reserve(ns);
  for (std::uint32_t i = 0; i < ns; ++i) vertex(t->support, t->support_xyz, "neighbour");
  t->offsets.push_back(0);
  std::uint64_t total = 0;
  for (std::uint32_t i = 0; i < nh; ++i) {
    vertex(t->holes, t->hole_xyz, "unmapped");
    const auto k = in.get<std::uint32_t>();
    if (k > std::min<std::uint64_t>(ns, kMaxFillNeighbours))
      fail(payload_at, "HOLE unmapped vertex " + std::to_string(t->holes.back()) + " claims " + std::to_string(k) + " neighbours (at most " +
                           std::to_string(std::min<std::uint64_t>(ns, kMaxFillNeighbours)) + ")");
    total += k;
    t->offsets.push_back(static_cast<std::uint32_t>(total));
  }
  if (total * 4 != in.n - in.at) fail(payload_at, "HOLE payload size disagrees with its neighbour counts");
  t->refs.resize(static_cast<std::size_t>(total));
  for (auto& r : t->refs) {
    r = in.get<std::uint32_t>();
    if (r >= ns) fail(payload_at, "HOLE neighbour " + std::to_string(r) + " beyond the support list of " + std::to_string(ns));
  }
  holes = std::move(t);
  holes_at = at;
}

const HoleTable* SkinReader::holes() const { return impl_->holes.get(); }

SkinReader::SkinReader(SkinReader&&) noexcept = default;
SkinReader::~SkinReader() = default;
const SkinHeader& SkinReader::header() const { return impl_->h; }
std::uint64_t SkinReader::file_size() const { return impl_->src.size(); }

bool SkinReader::next_stored(StoredChunk* chunk) {
  Impl& m = *impl_;
  const SkinHeader& h = m.h;
  if (m.ended) return false;
  const std::uint64_t at = m.src.offset();
  if (m.src.remaining() == 0) m.fail(at, "file ends before the END! trailer (truncated)");
  const unsigned char* p = m.src.need(kChunkHeader, "chunk header");
  In in{p, kChunkHeader};
  const auto chunk_tag = in.get<std::uint32_t>();
  const auto encoding = in.get<std::uint32_t>();
  const auto first = in.get<std::uint64_t>();
  const auto count = in.get<std::uint32_t>();
  const auto raw_size = in.get<std::uint32_t>();
  const auto stored_size = in.get<std::uint32_t>();
  const auto payload_crc = in.get<std::uint32_t>();
  const auto header_crc = in.get<std::uint32_t>();
  if (crc32(p, kChunkHeader - 4) != header_crc) m.fail(at, "chunk header checksum mismatch (corrupted chunk header)");
  if (stored_size > m.src.remaining() - kChunkHeader)
    m.fail(at, "chunk payload of " + std::to_string(stored_size) + " bytes runs past the end of the file (truncated)");
  if (raw_size > kMaxRawChunk) m.fail(at, "chunk raw size " + std::to_string(raw_size) + " exceeds 64 MiB");
  m.src.consume(kChunkHeader);
  const std::uint64_t payload_at = m.src.offset();
  p = m.src.need(stored_size, "chunk payload");
  if (chunk_tag == kTagEnd) {
    if (crc32(p, stored_size) != payload_crc) m.fail(payload_at, "chunk payload checksum mismatch (corrupted data)");
    if (stored_size != 32) m.fail(at, "END! trailer has the wrong size");
    In t{p, 32};
    const auto v = t.get<std::uint64_t>(), tr = t.get<std::uint64_t>(), mp = t.get<std::uint64_t>(), kp = t.get<std::uint64_t>();
    m.src.consume(stored_size);
    if (v != h.scan_vertices || tr != h.scan_triangles || mp != h.mapped_vertices || kp != h.kept_triangles)
      m.fail(at, "END! trailer counts disagree with the header");
    if (m.next_vertex != h.scan_vertices || m.next_triangle != h.scan_triangles)
      m.fail(at, "END! after " + std::to_string(m.next_vertex) + " vertices and " + std::to_string(m.next_triangle) +
                     " triangles; the header declares " + std::to_string(h.scan_vertices) + " and " + std::to_string(h.scan_triangles));
    if (m.src.remaining() != 0) m.fail(m.src.offset(), std::to_string(m.src.remaining()) + " unexpected bytes after the END! trailer");
    m.ended = true;
    m.end_at = at;
    return false;
  }
  if (encoding != kSkinEncodingFloat32) m.fail(at, "unknown chunk encoding " + std::to_string(encoding));
  if (chunk_tag == kTagHoles) {
    if (h.minor < 3) m.fail(at, "HOLE chunk in a version 1." + std::to_string(h.minor) + " skin");
    m.read_holes(at, payload_at, p, stored_size, raw_size, payload_crc, count, first);
    m.src.consume(stored_size);
    return next_stored(chunk);
  }
  // Sizes and counts are checked before anything is allocated for the chunk.
  if (chunk_tag == kTagVertices) {
    if (first != m.next_vertex) m.fail(at, "vertex chunk starts at " + std::to_string(first) + ", expected " + std::to_string(m.next_vertex));
    if (count == 0 || std::uint64_t(count) > h.scan_vertices - first) m.fail(at, "vertex chunk count " + std::to_string(count) + " out of range");
    if (raw_size != std::uint64_t(count) * kRecordBytes) m.fail(at, "vertex chunk raw size disagrees with its count");
    m.next_vertex += count;
  } else if (chunk_tag == kTagTriangles) {
    if (m.next_vertex != h.scan_vertices) m.fail(at, "triangle chunk before all vertex chunks");
    if (first != m.next_triangle) m.fail(at, "triangle chunk starts at " + std::to_string(first) + ", expected " + std::to_string(m.next_triangle));
    if (count == 0 || std::uint64_t(count) > h.scan_triangles - first) m.fail(at, "triangle chunk count " + std::to_string(count) + " out of range");
    if (raw_size != std::uint64_t(count) * 12) m.fail(at, "triangle chunk raw size disagrees with its count");
    m.next_triangle += count;
  } else {
    m.fail(at, "unknown chunk tag");
  }
  chunk->vertices = chunk_tag == kTagVertices;
  chunk->tag = chunk_tag;
  chunk->first = first;
  chunk->count = count;
  chunk->raw_size = raw_size;
  chunk->payload_crc = payload_crc;
  chunk->at = at;
  chunk->payload_at = payload_at;
  chunk->payload.assign(p, p + stored_size);
  m.src.consume(stored_size);
  return true;
}

void SkinReader::decode(const StoredChunk& c, SkinChunk* chunk) const {
  const Impl& m = *impl_;
  const SkinHeader& h = m.h;
  const std::uint64_t payload_at = c.payload_at, first = c.first;
  if (crc32(c.payload.data(), c.payload.size()) != c.payload_crc)
    m.fail(payload_at, "chunk payload checksum mismatch (corrupted data)");
  // The chunk's raw size is a claim: the buffer grows only as the frame produces bytes.
  std::vector<unsigned char> raw;
  const std::string why = zstd_decompress_exact(c.payload.data(), c.payload.size(), c.raw_size, &raw);
  if (!why.empty()) m.fail(payload_at, "chunk payload: " + why + " (the chunk header says " + std::to_string(c.raw_size) + " bytes)");
  chunk->first = first;
  if (c.tag == kTagVertices) {
    const std::size_t n = c.count;
    chunk->type = SkinChunk::Type::kVertices;
    chunk->records.resize(n);
    std::vector<std::uint32_t> plane(n);
    for (int f = 0; f < 4; ++f) {
      from_planes(raw.data() + 4 * n * static_cast<std::size_t>(f), n, reinterpret_cast<unsigned char*>(plane.data()));
      for (std::size_t i = 0; i < n; ++i) {
        MappingRecord& r = chunk->records[i];
        switch (f) {
          case 0: r.triangle = plane[i]; break;
          case 1: std::memcpy(&r.u, &plane[i], 4); break;
          case 2: std::memcpy(&r.v, &plane[i], 4); break;
          default: std::memcpy(&r.d, &plane[i], 4); break;
        }
      }
    }
    for (std::size_t i = 0; i < n; ++i) {
      const MappingRecord& r = chunk->records[i];
      const unsigned char flags = raw[16 * n + i];
      const auto vid = [&] { return "vertex " + std::to_string(first + i); };
      if (flags > 1) m.fail(payload_at, vid() + " has unknown flags " + std::to_string(flags));
      if ((flags & 1) != (r.triangle != kNoTriangle)) m.fail(payload_at, vid() + ": mapped flag disagrees with its triangle id");
      if (flags & 1) {
        if (r.triangle >= h.control.triangles)
          m.fail(payload_at, vid() + " refers to triangle " + std::to_string(r.triangle) + " beyond the control's " +
                                 std::to_string(h.control.triangles));
        if (!std::isfinite(r.u) || !std::isfinite(r.v) || !std::isfinite(r.d)) m.fail(payload_at, vid() + " has non-finite parameters");
      }
    }
    return;
  }
  chunk->type = SkinChunk::Type::kTriangles;
  chunk->triangles.resize(3 * std::size_t(c.count));
  from_planes(raw.data(), 3 * std::size_t(c.count), reinterpret_cast<unsigned char*>(chunk->triangles.data()));
  for (std::size_t i = 0; i < chunk->triangles.size(); ++i) {
    const VertexIndex v = chunk->triangles[i];
    if (v >= h.scan_vertices)
      m.fail(payload_at, "triangle " + std::to_string(first + i / 3) + " refers to vertex " + std::to_string(v) + " of " +
                             std::to_string(h.scan_vertices));
  }
}

void SkinReader::account(const SkinChunk& chunk) {
  Impl& m = *impl_;
  if (chunk.type == SkinChunk::Type::kVertices) {
    m.vertex_mapped.resize(chunk.first + chunk.records.size(), 0);
    for (std::size_t i = 0; i < chunk.records.size(); ++i)
      if (chunk.records[i].triangle != kNoTriangle) {
        ++m.mapped;
        m.vertex_mapped[chunk.first + i] = 1;
      }
    return;
  }
  const std::vector<VertexIndex>& t = chunk.triangles;
  for (std::size_t i = 0; i + 2 < t.size(); i += 3) m.kept += m.vertex_mapped[t[i]] && m.vertex_mapped[t[i + 1]] && m.vertex_mapped[t[i + 2]];
}

void SkinReader::finish() {
  const Impl& m = *impl_;
  if (!m.ended) m.fail(m.src.offset(), "internal: finish() before the END! trailer");
  if (m.mapped != m.h.mapped_vertices || m.kept != m.h.kept_triangles)
    m.fail(m.end_at, "mapped-vertex or kept-triangle count disagrees with the header");
  if (m.holes) {
    for (std::uint32_t v : m.holes->holes)
      if (m.vertex_mapped[v]) m.fail(m.holes_at, "HOLE chunk lists vertex " + std::to_string(v) + " as unmapped; its record is mapped");
    for (std::uint32_t v : m.holes->support)
      if (!m.vertex_mapped[v]) m.fail(m.holes_at, "HOLE chunk lists vertex " + std::to_string(v) + " as a mapped neighbour; its record is unmapped");
  }
}

bool SkinReader::next(SkinChunk* chunk) {
  StoredChunk stored;
  if (!next_stored(&stored)) {
    finish();
    return false;
  }
  decode(stored, chunk);
  account(*chunk);
  return true;
}

}  // namespace dermis

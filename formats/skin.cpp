// The.skin format: chunked, checksummed reader and writer.
#include "formats/skin.hpp"
#include "formats/skin_connectivity.hpp"
#include "formats/skin_positions.hpp"

#include <meshoptimizer.h>
#include <zstd.h>

#include <algorithm>
#include <functional>
#include <memory>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include "formats/atomic_file.hpp"
#include "formats/drc.hpp"
#include "formats/skin_mesh.hpp"
#include "formats/checksum.hpp"
#include "formats/zstd_frame.hpp"
#include "formats/error.hpp"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the .skin codec assumes a little-endian host"
#endif

namespace dermis {

namespace {
// A double as %g prints it (std::to_string's %f shows -1e-9 as -0.000000).
std::string number(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", x);
  return b;
}

// A payload whose CRC-32 fails: named at its first byte, with the span the damage is in (a CRC
// says that some byte changed, not which).
std::string payload_crc_error(std::uint64_t payload_at, std::uint64_t size) {
  return "chunk payload checksum mismatch (corrupted data somewhere in its " + std::to_string(size) + " bytes, " +
         std::to_string(payload_at) + " to " + std::to_string(payload_at + size - (size > 0)) + ")";
}

constexpr char kMagic[8] = {'D', 'R', 'M', 'S', 'K', 'I', 'N', '\x1a'};
constexpr std::uint32_t tag(const char (&s)[5]) {
  return std::uint32_t(std::uint8_t(s[0])) | std::uint32_t(std::uint8_t(s[1])) << 8 |
         std::uint32_t(std::uint8_t(s[2])) << 16 | std::uint32_t(std::uint8_t(s[3])) << 24;
}
constexpr std::uint32_t kTagVertices = tag("VREC");
constexpr std::uint32_t kTagTriangles = tag("TRIS");
constexpr std::uint32_t kTagEnd = tag("END!");
constexpr std::uint32_t kTagHoles = tag("HOLE");
constexpr std::uint32_t kTagMesh = tag("MESH");
constexpr std::size_t kChunkHeader = 36;
constexpr std::size_t kRecordBytes = 17;
constexpr std::uint64_t kMaxRawChunk = std::uint64_t(1) << 26;  // 64 MiB: bounds a decompression bomb
constexpr std::uint32_t kMaxChunkCount = std::uint32_t(1) << 21;  // 2.0: records or triangles in a chunk (the writer's largest tile)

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
  if (h.major >= 2) {
    o.put<double>(h.tolerance_relative);
    o.put<double>(h.tolerance);
    o.put<std::uint32_t>(h.grid.uv_steps);
    o.put<double>(h.grid.d_step);
    o.put<std::uint8_t>(static_cast<std::uint8_t>(h.order));
    for (int i = 0; i < 3; ++i) o.put<std::uint8_t>(0);
  }
  const std::uint32_t size = static_cast<std::uint32_t>(o.b.size() + 4);
  std::memcpy(o.b.data() + 12, &size, 4);
  o.put<std::uint32_t>(crc32(o.b.data(), o.b.size()));
  return o.b;
}
SkinHeader v1_header() {
  SkinHeader h;
  h.major = 1;
  h.minor = 3;
  return h;
}
const std::size_t kHeaderSizeV1 = encode_header(v1_header()).size();
const std::size_t kHeaderSizeV2 = encode_header(SkinHeader{}).size();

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

const char* section_name(int section) {
  static const char* const names[kSectionCount] = {"triangle ids", "u", "v", "d", "escape list", "u on the grid", "v on the grid",
                                                   "d on the grid", "escaped records", "triangle indices", "triangle rotations",
                                                   "records (1.x)", "triangles (1.x)", "HOLE table", "capture control",
                                                   "mesh (Draco)", "mesh links", "mesh escapes", "position bit lengths",
                                                   "position bits", "headers and framing"};
  return section >= 0 && section < kSectionCount ? names[section] : "?";
}

bool snap_to_grid(const RecordGrid& g, const MappingRecord& r, MappingRecord* snapped) {
  const double qu = std::nearbyint(double(r.u) * g.uv_steps), qv = std::nearbyint(double(r.v) * g.uv_steps),
               qd = std::nearbyint(double(r.d) / g.d_step);
  const double lim = double(kMaxGridValue);
  if (!(std::fabs(qu) < lim && std::fabs(qv) < lim && std::fabs(qd) < lim)) return false;  // so a change of d fits 32 bits
  *snapped = {r.triangle, grid_uv(g, std::int64_t(qu)), grid_uv(g, std::int64_t(qv)), grid_d(g, std::int64_t(qd))};
  return true;
}

bool on_grid(const RecordGrid& g, const MappingRecord& r, std::int64_t q[3]) {
  MappingRecord s;
  if (g.uv_steps == 0 || !(g.d_step > 0) || !snap_to_grid(g, r, &s)) return false;
  if (std::memcmp(&s.u, &r.u, 4) != 0 || std::memcmp(&s.v, &r.v, 4) != 0 || std::memcmp(&s.d, &r.d, 4) != 0) return false;
  q[0] = std::int64_t(std::nearbyint(double(r.u) * g.uv_steps));
  q[1] = std::int64_t(std::nearbyint(double(r.v) * g.uv_steps));
  q[2] = std::int64_t(std::nearbyint(double(r.d) / g.d_step));
  return true;
}

namespace {

std::uint64_t zigzag(std::int64_t d) { return (std::uint64_t(d) << 1) ^ std::uint64_t(d >> 63); }
std::int64_t unzigzag(std::uint64_t z) { return std::int64_t(z >> 1) ^ -std::int64_t(z & 1); }
void put_varint(std::vector<unsigned char>& o, std::uint64_t x) {
  while (x >= 128) {
    o.push_back(static_cast<unsigned char>(x | 128));
    x >>= 7;
  }
  o.push_back(static_cast<unsigned char>(x));
}
// A varint of at most 5 bytes (35 bits); false when truncated or longer.
bool get_varint(const std::vector<unsigned char>& b, std::size_t* at, std::uint64_t* x) {
  std::uint64_t v = 0;
  for (int k = 0; k < 5; ++k) {
    if (*at >= b.size()) return false;
    const unsigned char c = b[(*at)++];
    v |= std::uint64_t(c & 127) << (7 * k);
    if (!(c & 128)) {
      *x = v;
      return true;
    }
  }
  return false;
}
std::vector<unsigned char> u32_planes(const std::vector<std::uint32_t>& v) {
  std::vector<unsigned char> o(4 * v.size());
  to_planes(reinterpret_cast<const unsigned char*>(v.data()), v.size(), o.data());
  return o;
}

// The triangle ids of a chunk's records. Mode 0: zigzag(id - previous mapped id) + 1. Mode 1
// (better where consecutive vertices come back to recent triangles, as in a vertex-cache
// order): a move-to-front list of the last kIdCache distinct ids; 1..kIdCache a hit at that
// position, else kIdCache + 1 + (zigzag(id - list[j]) * kIdCache + j), j the nearest entry.
// 0: unmapped, in both.
constexpr int kIdCache = 4;
struct IdCache {
  std::uint32_t id[kIdCache];
  int size = 0;
  void touch(int at, std::uint32_t v) {  // at: the hit's position, or size (a miss)
    const int last = at < size ? at : std::min(size, kIdCache - 1);
    for (int k = last; k > 0; --k) id[k] = id[k - 1];
    id[0] = v;
    if (at >= size && size < kIdCache) ++size;
  }
};
std::vector<unsigned char> encode_ids(Span<const MappingRecord> records, bool cached) {
  std::vector<unsigned char> o;
  o.reserve(records.size() + records.size() / 4 + 1);
  o.push_back(cached ? 1 : 0);
  std::uint64_t prev = 0;
  IdCache c;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const std::uint32_t t = records[i].triangle;
    if (t == kNoTriangle) {
      o.push_back(0);
      continue;
    }
    if (!cached) {
      put_varint(o, zigzag(std::int64_t(t) - std::int64_t(prev)) + 1);
      prev = t;
      continue;
    }
    int hit = 0;
    while (hit < c.size && c.id[hit] != t) ++hit;
    if (hit < c.size) {
      put_varint(o, std::uint64_t(hit) + 1);
    } else {
      int j = 0;
      std::int64_t best = std::int64_t(t);
      for (int k = 0; k < c.size; ++k) {
        const std::int64_t d = std::int64_t(t) - std::int64_t(c.id[k]);
        if (k == 0 || std::llabs(d) < std::llabs(best)) best = d, j = k;
      }
      put_varint(o, kIdCache + 1 + zigzag(best) * kIdCache + std::uint64_t(j));
    }
    c.touch(hit, t);
  }
  return o;
}

struct Section {
  int id;
  std::vector<unsigned char> raw;
};

// A 2.0 chunk: its sections, each u32 raw size, u32 stored size and a zstd frame (none when empty).
EncodedChunk finish_sections(std::uint32_t chunk_tag, std::uint32_t encoding, std::uint64_t first, std::uint32_t count,
                             const std::vector<Section>& sections, int level) {
  std::uint64_t raw_total = 0, bound = 0;
  for (const Section& x : sections) {
    raw_total += 8 + x.raw.size();
    bound += 8 + (x.raw.empty() ? 0 : ZSTD_compressBound(x.raw.size()));
  }
  if (raw_total > kMaxRawChunk) throw WriteError("internal: a chunk of " + std::to_string(raw_total) + " bytes exceeds 64 MiB");
  EncodedChunk c;
  c.bytes.resize(kChunkHeader + bound);
  std::size_t at = kChunkHeader;
  for (const Section& x : sections) {
    std::size_t stored = 0;
    if (!x.raw.empty()) {
      stored = ZSTD_compress(c.bytes.data() + at + 8, c.bytes.size() - at - 8, x.raw.data(), x.raw.size(), level);
      if (ZSTD_isError(stored)) throw WriteError(std::string("zstd: ") + ZSTD_getErrorName(stored));
    }
    const std::uint32_t sizes[2] = {static_cast<std::uint32_t>(x.raw.size()), static_cast<std::uint32_t>(stored)};
    std::memcpy(c.bytes.data() + at, sizes, 8);
    at += 8 + stored;
  }
  c.bytes.resize(at);
  Out h;
  h.put<std::uint32_t>(chunk_tag);
  h.put<std::uint32_t>(encoding);
  h.put<std::uint64_t>(first);
  h.put<std::uint32_t>(count);
  h.put<std::uint32_t>(static_cast<std::uint32_t>(raw_total));
  h.put<std::uint32_t>(static_cast<std::uint32_t>(at - kChunkHeader));
  h.put<std::uint32_t>(crc32(c.bytes.data() + kChunkHeader, at - kChunkHeader));
  h.put<std::uint32_t>(crc32(h.b.data(), h.b.size()));
  std::memcpy(c.bytes.data(), h.b.data(), kChunkHeader);
  return c;
}

}  // namespace

EncodedChunk encode_vertex_chunk(std::uint64_t first, Span<const MappingRecord> records, int level, const RecordGrid& grid,
                                 std::uint64_t* escapes_out) {
  const std::size_t n = records.size();
  const bool quantized = grid.uv_steps > 0;
  std::vector<std::uint32_t> f[3], q[3];
  std::vector<unsigned char> escapes;
  std::uint64_t mapped = 0, last_escape = 0, n_escapes = 0;
  std::int64_t prev_d = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const MappingRecord& r = records[i];
    if (r.triangle == kNoTriangle) continue;
    std::int64_t g[3];
    if (quantized && on_grid(grid, r, g)) {
      q[0].push_back(static_cast<std::uint32_t>(zigzag(g[0])));
      q[1].push_back(static_cast<std::uint32_t>(zigzag(g[1])));
      q[2].push_back(static_cast<std::uint32_t>(zigzag(g[2] - prev_d)));  // d varies slowly from vertex to vertex
      prev_d = g[2];
    } else {
      if (quantized) {
        put_varint(escapes, n_escapes ? mapped - last_escape - 1 : mapped);
        last_escape = mapped;
        ++n_escapes;
      }
      const float* x[3] = {&r.u, &r.v, &r.d};
      for (int k = 0; k < 3; ++k) {
        std::uint32_t bits;
        std::memcpy(&bits, x[k], 4);
        f[k].push_back(bits);
      }
    }
    ++mapped;
  }
  if (escapes_out) *escapes_out = n_escapes;
  std::vector<Section> sections;
  {
    std::vector<unsigned char> by_delta = encode_ids(records, false), by_cache = encode_ids(records, true);
    const std::size_t a = ZSTD_compressBound(by_delta.size()), b = ZSTD_compressBound(by_cache.size());
    std::vector<unsigned char> tmp(std::max(a, b));
    const std::size_t za = ZSTD_compress(tmp.data(), tmp.size(), by_delta.data(), by_delta.size(), level);
    const std::size_t zb = ZSTD_compress(tmp.data(), tmp.size(), by_cache.data(), by_cache.size(), level);
    sections.push_back({kSectionIds, !ZSTD_isError(zb) && !ZSTD_isError(za) && zb < za ? std::move(by_cache) : std::move(by_delta)});
  }
  if (!quantized) {
    for (int k = 0; k < 3; ++k) sections.push_back({kSectionU + k, u32_planes(f[k])});
    return finish_sections(kTagVertices, kSkinEncodingLossless, first, static_cast<std::uint32_t>(n), sections, level);
  }
  sections.push_back({kSectionEscapes, std::move(escapes)});
  for (int k = 0; k < 3; ++k) sections.push_back({kSectionQu + k, u32_planes(q[k])});
  std::vector<std::uint32_t> all;
  for (int k = 0; k < 3; ++k) all.insert(all.end(), f[k].begin(), f[k].end());
  sections.push_back({kSectionEscaped, u32_planes(all)});
  return finish_sections(kTagVertices, kSkinEncodingGrid, first, static_cast<std::uint32_t>(n), sections, level);
}

namespace {
// The chunk's vertices numbered by first use (local), and the scan vertex of each local number:
// a hash table (open addressing, grown at half load) behind a direct-mapped cache of recent
// vertices (a file's triangles mostly reuse the vertices of the last rows).
void renumber_by_first_use(Span<const VertexIndex> input, std::vector<VertexIndex>* local, std::vector<std::uint32_t>* table) {
  constexpr std::uint64_t kEmpty = ~std::uint64_t(0);  // no vertex is 2^32 - 1 (counts are below 2^32)
  constexpr unsigned kCacheBits = 14;
  // The thread's tables, kept from chunk to chunk: allocated afresh, each chunk's 4 MB came
  // zeroed from the kernel, 0.3 s of CPU over the shuffled 100M scan.
  static thread_local std::vector<std::uint64_t> cache, slots;
  cache.assign(std::size_t(1) << kCacheBits, kEmpty);
  // Sized for a closed mesh's vertices (about one per two triangles) at half load, so that it
  // seldom grows (each growth places every entry again at random: a shuffled file's chunk of
  // 2^20 triangles took 40 ns an index growing from 2^16 slots, 34 sized so).
  unsigned bits = 16;
  while ((std::size_t(1) << bits) < input.size() / 3 + 2048) ++bits;
  slots.assign(std::size_t(1) << bits, kEmpty);
  const auto slot_of = [&](std::uint32_t id) { return static_cast<std::size_t>((std::uint64_t(id) * 0x9E3779B97F4A7C15ull) >> (64 - bits)); };
  local->resize(input.size());
  table->clear();
  for (std::size_t i = 0; i < input.size(); ++i) {
    // The slot of the vertex 32 indices on, fetched ahead (a first use's slot is a miss).
    if (i + 32 < input.size()) __builtin_prefetch(&slots[slot_of(input[i + 32])], 1);
    const std::uint32_t id = input[i];
    std::uint64_t& c = cache[id & ((1u << kCacheBits) - 1)];
    if ((c >> 32) == id && c != kEmpty) {
      (*local)[i] = static_cast<VertexIndex>(c);
      continue;
    }
    const std::size_t mask = slots.size() - 1;
    std::size_t h = slot_of(id);
    while (slots[h] != kEmpty && (slots[h] >> 32) != id) h = (h + 1) & mask;
    std::uint32_t l;
    if (slots[h] == kEmpty) {
      l = static_cast<std::uint32_t>(table->size());
      table->push_back(id);
      slots[h] = (std::uint64_t(id) << 32) | l;
      if (2 * table->size() > slots.size()) {  // grow: every entry placed again
        std::vector<std::uint64_t> old(std::size_t(2) << bits, kEmpty);
        old.swap(slots);
        ++bits;
        for (std::uint64_t e : old) {
          if (e == kEmpty) continue;
          std::size_t k = slot_of(static_cast<std::uint32_t>(e >> 32));
          while (slots[k] != kEmpty) k = (k + 1) & (slots.size() - 1);
          slots[k] = e;
        }
      }
    } else {
      l = static_cast<std::uint32_t>(slots[h]);
    }
    c = (std::uint64_t(id) << 32) | l;
    (*local)[i] = l;
  }
}

// Mode 3's vertex table: zigzag(vertex - the previous one - 1) (the first: its vertex) in
// B bits each, least significant first; B (at most 34) is the widest.
// After a leading mode byte.
std::vector<unsigned char> vertex_table(const std::vector<std::uint32_t>& table, unsigned char mode) {
  static thread_local std::vector<std::uint64_t> z;
  z.resize(table.size());
  std::int64_t prev = -1;
  std::uint64_t any = 0;
  for (std::size_t k = 0; k < table.size(); ++k) {
    z[k] = zigzag(std::int64_t(table[k]) - prev - 1);
    prev = table[k];
    any |= z[k];
  }
  int bits = 0;
  while (bits < 64 && (any >> bits) != 0) ++bits;
  std::vector<unsigned char> out(6 + (table.size() * std::size_t(bits) + 7) / 8, 0);
  out[0] = mode;
  const auto count = static_cast<std::uint32_t>(table.size());
  std::memcpy(out.data() + 1, &count, 4);
  out[5] = static_cast<unsigned char>(bits);
  std::uint64_t acc = 0;  // bits not yet stored, the lowest first
  int have = 0;
  std::size_t at = 6;
  for (std::uint64_t v : z) {
    acc |= v << have;  // have < 8, bits <= 34: no bit lost
    have += bits;
    for (; have >= 8; have -= 8, acc >>= 8) out[at++] = static_cast<unsigned char>(acc);
  }
  if (have > 0) out[at] = static_cast<unsigned char>(acc);
  return out;
}

// Bytes zstd's fastest level takes for `n` bytes (what the triangle codec's choices compare).
// One context and output buffer per thread, kept between calls.
std::size_t compressed_size(const unsigned char* data, std::size_t n) {
  struct Scratch {
    ZSTD_CCtx* cctx = ZSTD_createCCtx();
    std::unique_ptr<unsigned char[]> out;
    std::size_t capacity = 0;
    ~Scratch() { ZSTD_freeCCtx(cctx); }
  };
  static thread_local Scratch t;
  const std::size_t bound = ZSTD_compressBound(n);
  if (t.capacity < bound) {
    t.out.reset(new unsigned char[bound]);
    t.capacity = bound;
  }
  const std::size_t z = t.cctx ? ZSTD_compressCCtx(t.cctx, t.out.get(), bound, data, n, 1) : ZSTD_compress(t.out.get(), bound, data, n, 1);
  return ZSTD_isError(z) ? n : z;
}

// The triangle codec's candidates for `input`: (indices, rotations) section pairs, the smaller
// to be kept. meshoptimizer's index-buffer codec (which may start a triangle at another corner:
// with `keep_corners`, the rotations that give the file's back) and its sequence codec, on the
// scan's vertex numbers (modes 0, 1) or the buffer codec on the chunk's vertices numbered by
// first use, with the table of their scan numbers (mode 3: a file whose vertex order is not its
// triangles').
using TriangleCandidate = std::pair<std::vector<unsigned char>, std::vector<unsigned char>>;
// Each candidate goes to `offer`, which keeps the smallest and returns true when it is small
// enough to stop (the sequence codec comes first).
void triangle_candidates(Span<const VertexIndex> input, bool keep_corners, const std::function<bool(TriangleCandidate)>& offer) {
  const std::size_t n = input.size(), nt = n / 3;
  if (n % 3) throw WriteError("internal: a triangle chunk of " + std::to_string(n) + " indices");
  // Indices relative to a base (wrapping): the lowest of the chunk's highest vertex numbers
  // whose first uses come in increasing order, where a vertex-fetch order puts the vertices it
  // uses first, so that meshoptimizer's codec (which numbers new vertices from 0 in each call)
  // finds them in order. Computed when the file's numbers are coded.
  std::uint32_t base = 0;
  std::vector<VertexIndex> triangles;
  const auto file_numbers = [&]() -> const std::vector<VertexIndex>& {
    if (triangles.size() == n) return triangles;
    if (n) {
      const VertexIndex top = *std::max_element(input.begin(), input.end());
      const VertexIndex low = top >= n ? static_cast<VertexIndex>(top - n) : 0;
      std::vector<std::uint32_t> first_use(std::size_t(top - low) + 1, ~0u);
      for (std::size_t i = 0; i < n; ++i)
        if (input[i] >= low && first_use[input[i] - low] == ~0u) first_use[input[i] - low] = static_cast<std::uint32_t>(i);
      base = top;
      while (base > low && first_use[base - 1 - low] < first_use[base - low]) --base;
    }
    triangles.assign(input.begin(), input.end());
    for (VertexIndex& v : triangles) v -= base;
    return triangles;
  };
  const std::size_t vertex_count = std::size_t(1) << 32;  // the bounds for any 32-bit index
  // meshoptimizer's codec over `tris` after a prefix (the mode byte and its fields).
  const auto with_mode = [&](const std::vector<VertexIndex>& tris, std::vector<unsigned char> prefix, bool buffer) {
    // Into the thread's scratch (the bound is several bytes an index, most never written),
    // then after the prefix.
    static thread_local std::unique_ptr<unsigned char[]> scratch;
    static thread_local std::size_t capacity = 0;
    const std::size_t bound = buffer ? meshopt_encodeIndexBufferBound(n, vertex_count) : meshopt_encodeIndexSequenceBound(n, vertex_count);
    if (capacity < bound) {
      scratch.reset(new unsigned char[bound]);
      capacity = bound;
    }
    const std::size_t k = buffer ? meshopt_encodeIndexBuffer(scratch.get(), bound, tris.data(), n)
                                 : meshopt_encodeIndexSequence(scratch.get(), bound, tris.data(), n);
    if (k == 0) throw WriteError("internal: meshoptimizer's index codec failed");
    prefix.insert(prefix.end(), scratch.get(), scratch.get() + k);
    return prefix;
  };
  // The sequence codec keeps an index's change only within [-2^30, 2^30) (its zigzag loses the
  // top bit): checked by decoding unless every index, as a signed 32-bit number, lies in
  // [-2^29, 2^29) (the base makes a chunk's indices small either side of 0).
  const auto sequence_ok = [&](const std::vector<VertexIndex>& tris, const std::vector<unsigned char>& code, std::size_t at) {
    if (std::all_of(tris.begin(), tris.end(), [](VertexIndex v) { return v + (VertexIndex(1) << 29) < (VertexIndex(1) << 30); })) return true;
    std::vector<VertexIndex> back(n);
    return meshopt_decodeIndexSequence(back.data(), n, 4, code.data() + at, code.size() - at) == 0 && back == tris;
  };
  // The buffer codec and the corner each triangle starts at, to give `tris` back (false: not).
  const auto buffer_rotations = [&](const std::vector<VertexIndex>& tris, const std::vector<unsigned char>& code, std::size_t at,
                                    std::vector<unsigned char>* rot) {
    std::vector<VertexIndex> back(n);
    rot->assign(nt, 0);
    bool ok = meshopt_decodeIndexBuffer(back.data(), n, 4, code.data() + at, code.size() - at) == 0;
    for (std::size_t t = 0; ok && t < nt; ++t) {
      const VertexIndex* o = tris.data() + 3 * t;
      const VertexIndex* b = back.data() + 3 * t;
      int r = 0;
      while (r < 3 && !(b[r] == o[0] && b[(r + 1) % 3] == o[1] && b[(r + 2) % 3] == o[2])) ++r;
      ok = r < 3;
      (*rot)[t] = static_cast<unsigned char>(r);
    }
    return ok;
  };
  std::vector<unsigned char> head(5);
  const auto file_head = [&](unsigned char mode) {
    file_numbers();
    head[0] = mode;
    std::memcpy(head.data() + 1, &base, 4);
    return head;
  };
  if (!keep_corners) {
    std::vector<unsigned char> buf = with_mode(file_numbers(), file_head(2), true);
    offer({std::move(buf), {}});
    return;
  }
  // Most indices far from the one before (a file whose vertices are shuffled or hashed; far: 16
  // times the square root of the numbers' range, a grid's rows being about its square root
  // long, and at least 1024): the chunk's vertices by first use with their table (mode 3), and
  // the file's numbers are not coded at all unless that fails.
  const VertexIndex top = n ? *std::max_element(input.begin(), input.end()) : 0;
  const auto reach = static_cast<VertexIndex>(std::max(1024.0, 16.0 * std::sqrt(double(top) + 1)));
  std::size_t far = 0;
  for (std::size_t i = 1; i < n; ++i) far += (input[i] > input[i - 1] ? input[i] - input[i - 1] : input[i - 1] - input[i]) > reach;
  const bool scattered = 2 * far > n;
  bool offered = false;
  if (scattered) {
    // The chunk's vertices by first use, with their table.
    static thread_local std::vector<VertexIndex> local;
    static thread_local std::vector<std::uint32_t> table;
    renumber_by_first_use(input, &local, &table);
    std::vector<unsigned char> local_head = vertex_table(table, 6);
    // First meshoptimizer's sequence codec over them (mode 6: the file's corners, no rotations
    // to find, and no decode; local numbers are below 2^29, which the sequence codec keeps).
    // A coherent order shuffled codes to almost nothing that way, as with the buffer codec: on
    // the generated 100M scan shuffled, the buffer codec's encode, decode and rotations took
    // 2.5 s of CPU in a 30 s capture for the same 0.000 bytes a triangle.
    std::vector<unsigned char> seq = with_mode(local, local_head, false);
    const bool fine = compressed_size(seq.data() + local_head.size(), seq.size() - local_head.size()) <= nt / 32;
    offer({std::move(seq), {}});
    if (fine) return;
    // Past a quarter bit a triangle: the buffer codec with its rotations (mode 3), and, past
    // 2 bits a triangle once compressed (a marching-cubes order, shuffled), the order-keeping
    // codec too (mode 5), the smallest kept. (Below that, mode 5, about 0.1 us a triangle, cannot
    // win: on the generated scan shuffled, meshoptimizer's 2 bytes a triangle compress to 0.001
    // with the rotations, mode 5 takes 0.165; the shuffled dragon's are 2.7 and 1.7, igea's 0.5
    // and 0.44.)
    local_head[0] = 3;
    std::vector<unsigned char> rot;
    std::vector<unsigned char> lbuf = with_mode(local, local_head, true);
    if (buffer_rotations(local, lbuf, local_head.size(), &rot)) {
      const bool poor = compressed_size(lbuf.data() + local_head.size(), lbuf.size() - local_head.size()) +
                            compressed_size(rot.data(), rot.size()) >
                        nt / 4;
      offer({std::move(lbuf), std::move(rot)});
      std::vector<unsigned char> ordered;
      if (poor && encode_ordered_triangles(local, &ordered) && ordered.size() >= nt / 16) {
        local_head[0] = 5;
        local_head.insert(local_head.end(), ordered.begin(), ordered.end());
        offer({std::move(local_head), {}});
      }
    }
    return;
  }
  // The file's numbers: the sequence codec, then, unless that is small enough once compressed
  // (at most a bit per triangle: a file in scan-line order; on the generated 100M scan the
  // buffer codec took 1.7 s of CPU in a 10.5 s capture, for 0.002 bytes per vertex either way),
  // the buffer codec with the rotations.
  std::vector<unsigned char> seq = with_mode(file_numbers(), file_head(0), false);
  std::size_t sequence_bytes = 0;
  if (sequence_ok(file_numbers(), seq, 5)) {
    offered = true;
    sequence_bytes = seq.size();
    if (offer({std::move(seq), {}})) return;
  }
  // The order-keeping codec (mode 4; formats/skin_connectivity.hpp), on the numbers above the
  // chunk's lowest (a marching-cubes file's triangle order, which the vertex-cache codecs pay 3
  // bytes a triangle for). When it codes the chunk in under three quarters of the sequence
  // codec's bytes (before compression) the buffer codec is not tried, as it costs an encode and
  // a decode: on every real scan in ../shared/data, in chunks of 2^18 triangles, that held in
  // every chunk, and the buffer codec with its rotations, compressed, was larger than mode 4 in
  // each (the ICT faces 4.75 against 3.44 bytes per vertex, the dragon 6.68 against 4.17).
  {
    const VertexIndex low = n ? *std::min_element(input.begin(), input.end()) : 0;
    std::vector<VertexIndex> rel(input.begin(), input.end());
    for (VertexIndex& v : rel) v -= low;
    std::vector<unsigned char> ordered;
    // (A chunk holds at least a byte per 16 triangles, as a reader checks before decoding.)
    if (encode_ordered_triangles(rel, &ordered) && ordered.size() >= nt / 16) {
      std::vector<unsigned char> code(5);
      code[0] = 4;
      std::memcpy(code.data() + 1, &low, 4);
      code.insert(code.end(), ordered.begin(), ordered.end());
      offered = true;
      const bool clearly = sequence_bytes > 0 && 4 * code.size() < 3 * sequence_bytes;
      if (offer({std::move(code), {}}) || clearly) return;
    }
  }
  // The buffer codec with the rotations.
  std::vector<unsigned char> rot1;
  std::vector<unsigned char> buf = with_mode(file_numbers(), file_head(1), true);
  if (buffer_rotations(file_numbers(), buf, 5, &rot1)) {
    offered = true;
    offer({std::move(buf), std::move(rot1)});
  }
  if (!offered) throw WriteError("internal: meshoptimizer's index codecs do not give this triangle chunk back");
}
}  // namespace

EncodedChunk encode_triangle_chunk(std::uint64_t first, Span<const VertexIndex> input, int level, bool keep_corners) {
  EncodedChunk best;
  const std::size_t nt = input.size() / 3, small = kChunkHeader + 32 + nt / 8;
  triangle_candidates(input, keep_corners, [&](TriangleCandidate c) {
    EncodedChunk e = finish_sections(kTagTriangles, kSkinEncodingMeshopt, first, static_cast<std::uint32_t>(nt),
                                     {{kSectionIndices, std::move(c.first)}, {kSectionRotations, std::move(c.second)}}, level);
    if (best.bytes.empty() || e.bytes.size() < best.bytes.size()) best = std::move(e);
    return best.bytes.size() <= small;
  });
  return best;
}

namespace {
// A MESH chunk's capture control: its count, then each coordinate's binary32 bits as the zigzag
// change from the previous vertex's (nearby in first-use order: the high bytes mostly 0), in
// byte planes.
// By reference (2.4): the count and capture_control_hash, 12 bytes.
std::vector<unsigned char> control_section(Span<const float> control_xyz, bool reference) {
  const auto nc = static_cast<std::uint32_t>(control_xyz.size() / 3);
  if (reference) {
    std::vector<unsigned char> r(12);
    const std::uint64_t hash = capture_control_hash(control_xyz);
    std::memcpy(r.data(), &nc, 4);
    std::memcpy(r.data() + 4, &hash, 8);
    return r;
  }
  std::vector<unsigned char> control(4 + 4 * control_xyz.size());
  std::memcpy(control.data(), &nc, 4);
  std::vector<std::uint32_t> z(control_xyz.size());
  std::uint32_t last[3] = {0, 0, 0};
  for (std::size_t i = 0; i < control_xyz.size(); ++i) {
    std::uint32_t b;
    std::memcpy(&b, &control_xyz[i], 4);
    z[i] = static_cast<std::uint32_t>(zigzag(std::int64_t(std::int32_t(b - last[i % 3]))));
    last[i % 3] = b;
  }
  to_planes(reinterpret_cast<const unsigned char*>(z.data()), z.size(), control.data() + 4);
  return control;
}

std::vector<unsigned char> links_section(const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links) {
  std::vector<unsigned char> l;
  put_varint(l, links.size());
  std::uint32_t prev = 0;
  for (std::size_t k = 0; k < links.size(); ++k) {
    put_varint(l, k ? links[k].first - prev - 1 : links[k].first);
    put_varint(l, links[k].first - links[k].second - 1);  // how far back its first point is
    prev = links[k].first;
  }
  return l;
}

std::vector<unsigned char> escapes_section(const std::vector<MeshEscape>& escapes) {
  std::vector<unsigned char> e;
  std::uint32_t prev = 0;
  TriangleIndex prev_t = 0;
  for (std::size_t k = 0; k < escapes.size(); ++k) {
    const MeshEscape& x = escapes[k];
    put_varint(e, (std::uint64_t(k ? x.vertex - prev - 1 : x.vertex) << 2) | x.kind);
    prev = x.vertex;
    if (x.kind == MeshEscape::kUnmapped) continue;
    put_varint(e, zigzag(std::int64_t(x.triangle) - std::int64_t(prev_t)));
    prev_t = x.triangle;
    if (x.kind == MeshEscape::kExact) {
      unsigned char b[12];
      std::memcpy(b, &x.u, 4);
      std::memcpy(b + 4, &x.v, 4);
      std::memcpy(b + 8, &x.d, 4);
      e.insert(e.end(), b, b + 12);
    }
  }
  return e;
}
}  // namespace

EncodedChunk encode_mesh_chunk(std::uint64_t vertices, Span<const float> control_xyz, const std::vector<unsigned char>& draco,
                               const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links,
                               const std::vector<MeshEscape>& escapes, int level, bool control_reference) {
  return finish_sections(kTagMesh, kSkinEncodingMesh, 0, static_cast<std::uint32_t>(vertices),
                         {{kSectionCaptureControl, control_section(control_xyz, control_reference)}, {kSectionDraco, draco}, {kSectionLinks, links_section(links)},
                          {kSectionMeshEscapes, escapes_section(escapes)}},
                         level);
}

EncodedChunk encode_positions_chunk(Span<const float> control_xyz, Span<const VertexIndex> triangles, const std::vector<unsigned char>* draco,
                                    const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links, Span<const std::int64_t> q,
                                    const float* grid_origin, const std::vector<MeshEscape>& escapes, int level, PositionCoding* coded,
                                    bool control_reference) {
  const std::uint64_t n = q.size() / 3;
  std::vector<Section> sections;
  sections.push_back({kSectionCaptureControl, control_section(control_xyz, control_reference)});
  if (draco) {
    sections.push_back({kSectionDraco, *draco});
    sections.push_back({kSectionRotations, {}});
  } else {
    // The smaller of the triangle codec's candidates, as a TRIS chunk keeps it.
    std::size_t best = ~std::size_t(0);
    const std::size_t small = 16 + triangles.size() / 24;
    triangle_candidates(triangles, true, [&](TriangleCandidate c) {
      std::vector<unsigned char> tmp(ZSTD_compressBound(c.first.size()) + ZSTD_compressBound(c.second.size()) + 16);
      std::size_t size = ZSTD_compress(tmp.data(), tmp.size(), c.first.data(), c.first.size(), level);
      if (!c.second.empty()) size += ZSTD_compress(tmp.data(), tmp.size(), c.second.data(), c.second.size(), level);
      if (size < best) {
        best = size;
        sections.resize(1);
        sections.push_back({kSectionIndices, std::move(c.first)});
        sections.push_back({kSectionRotations, std::move(c.second)});
      }
      return best <= small;
    });
  }
  sections.push_back({kSectionLinks, links_section(links)});
  // The lattice values (2.4) and the match classes pay off on lattice scans (marching cubes, a
  // height field on a grid); on others the few chance hits widen the classes' alphabet by more
  // than they save. Each is tried where it can hit, and the smallest coding kept.
  const LatticeTables found = lattice_tables(q), none;
  const auto table_bytes = [&](const LatticeTables& t) {
    std::vector<unsigned char> b;
    for (const std::vector<std::int64_t>& axis : t.axis) {
      put_varint(b, axis.size());
      for (std::size_t k = 0; k < axis.size(); ++k) put_varint(b, k ? std::uint64_t(axis[k] - axis[k - 1] - 1) : zigzag(axis[k]));
    }
    return b;
  };
  const auto cost = [&](const PositionStreams& s, const LatticeTables& t) {  // the two sections as finish_sections stores them
    std::size_t total = table_bytes(t).size();
    for (const std::vector<unsigned char>* v : {&s.classes, &s.bits}) {
      std::vector<unsigned char> tmp(ZSTD_compressBound(v->size()));
      const std::size_t z = ZSTD_compress(tmp.data(), tmp.size(), v->data(), v->size(), level);
      total += ZSTD_isError(z) ? v->size() : z;
    }
    return total;
  };
  // With a lattice (a table value for at least a quarter of the vertices) the near values add
  // little (measured: the dragon -0.5 % to +0.5 %, the shuffled generated scan -0.1 %) at twice
  // the time, so they are not tried; else the near values (where edges share coordinates) and
  // the plain coding (which beats a lattice of few hits by the table's bytes: the generated
  // height field's 16,700 values, 20 KB).
  const std::size_t n_vertices = q.size() / 3;
  PositionStreams p;
  std::size_t best = ~std::size_t(0);
  bool lattice = false;
  const auto consider = [&](PositionStreams s, bool with_lattice) {
    if (const std::size_t c = cost(s, with_lattice ? found : none); c < best) p = std::move(s), best = c, lattice = with_lattice;
  };
  bool done = false;
  if (!found.empty()) {
    PositionStreams a = encode_positions(q, triangles, false, &found);
    done = a.on_lattice >= n_vertices / 4;
    const bool hit = a.on_lattice > 0;
    consider(std::move(a), hit);
  }
  if (!done && shared_coordinate_share(q, triangles) >= kMatchEdgeShare) consider(encode_positions(q, triangles, true), false);
  if (!done) consider(encode_positions(q, triangles, false), false);
  coded->matched = p.matched;
  coded->on_lattice = lattice ? p.on_lattice : 0;
  coded->lattice_values = lattice ? found.axis[0].size() + found.axis[1].size() + found.axis[2].size() : 0;
  // The classes as planes (zstd finds a grid's repeats) or range-coded in their neighbours'
  // context (a lattice scan's), whichever is smaller; the mode in the section's last byte.
  std::vector<unsigned char> lengths;
  if (grid_origin) lengths.assign(reinterpret_cast<const unsigned char*>(grid_origin), reinterpret_cast<const unsigned char*>(grid_origin) + 12);
  const std::vector<unsigned char> tables = table_bytes(lattice ? found : none);
  const std::vector<unsigned char> ranged = range_code_classes(p.classes, triangles, static_cast<std::size_t>(n));
  std::vector<unsigned char> tmp(ZSTD_compressBound(p.classes.size()));
  const std::size_t planes = ZSTD_compress(tmp.data(), tmp.size(), p.classes.data(), p.classes.size(), level);
  const bool range_coded = !ZSTD_isError(planes) && ranged.size() + 4 < planes;
  if (range_coded) {
    const auto size = static_cast<std::uint32_t>(ranged.size());
    lengths.insert(lengths.end(), reinterpret_cast<const unsigned char*>(&size), reinterpret_cast<const unsigned char*>(&size) + 4);
    lengths.insert(lengths.end(), ranged.begin(), ranged.end());
  } else {
    lengths.insert(lengths.end(), p.classes.begin(), p.classes.end());  // (right after the origin, their planes where 2.3 has them)
  }
  lengths.insert(lengths.end(), tables.begin(), tables.end());
  lengths.push_back(range_coded ? 1 : 0);
  coded->range_coded_classes = range_coded;
  sections.push_back({kSectionPositionLengths, std::move(lengths)});
  sections.push_back({kSectionPositionBits, std::move(p.bits)});
  sections.push_back({kSectionMeshEscapes, escapes_section(escapes)});
  return finish_sections(kTagMesh, kSkinEncodingPositions, 0, static_cast<std::uint32_t>(n), sections, level);
}

std::uint64_t capture_control_hash(Span<const float> control_xyz) {
  return fnv1a64(control_xyz.data(), control_xyz.size() * sizeof(float));  // the bytes as stored: the format is little-endian, as the hosts it builds on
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
  if (header.major != kSkinMajor) throw WriteError("internal: this build writes skins of version " + std::to_string(kSkinMajor) + ".x only");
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
  std::uint64_t section[kSectionCount] = {};
  std::uint64_t escapes = 0;
  std::uint64_t triangle_modes[SkinReader::kTriangleModes] = {};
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
  if (major != 1 && major != 2)
    m.fail(8, "unknown major version " + std::to_string(major) + "." + std::to_string(minor) + " (this build reads 1.x and 2.x)");
  const std::size_t header_size = major == 1 ? kHeaderSizeV1 : kHeaderSizeV2;
  if (size != header_size)
    m.fail(12, "header size " + std::to_string(size) + " differs from version " + std::to_string(major) + "'s " + std::to_string(header_size));
  p = m.src.need(header_size, "skin header");
  std::uint32_t crc;
  std::memcpy(&crc, p + header_size - 4, 4);
  if (crc32(p, header_size - 4) != crc) m.fail(0, "header checksum mismatch (corrupted header)");
  In in{p, header_size, 16};
  SkinHeader& h = m.h;
  h.major = major;
  h.minor = minor;
  if (major == 2 && minor > 4) m.fail(8, "unknown minor version 2." + std::to_string(minor) + " (this build reads 1.x and 2.0-2.4)");
  h.record_encoding = in.get<std::uint32_t>();
  if (major == 1 && h.record_encoding != kSkinEncodingFloat32)
    m.fail(16, "unknown record encoding " + std::to_string(h.record_encoding) + " in a 1.x skin (1 = float32 planes)");
  if (major == 2 && h.record_encoding != kSkinEncodingLossless && h.record_encoding != kSkinEncodingGrid &&
      !(h.record_encoding == kSkinEncodingMesh && minor >= 1) && !(h.record_encoding == kSkinEncodingPositions && minor >= 2))
    m.fail(16, "unknown record encoding " + std::to_string(h.record_encoding) +
                   " (this build reads 2 = lossless, 3 = on a tolerance's grid, from 2.1 on 4 = the scan through Draco, from 2.2 on 5 = the scan's positions)");
  h.params.subdivide_levels = in.get<std::uint32_t>();
  const auto normals = in.get<std::uint8_t>(), direction = in.get<std::uint8_t>(), unmapped = in.get<std::uint8_t>();
  const auto fallback = in.get<std::uint8_t>();
  if (normals > 1 || direction > 1 || unmapped > 0) m.fail(24, "unknown normal weighting, direction or unmapped policy code");
  if (h.since(1, 2)) {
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
  // The capture's settings, as the writers produce them (a damaged header behind a forged
  // checksum would otherwise reach `info` and the rebuild as NaN or absurd values).
  const SkinParameters& q = h.params;
  const auto finite_at_least = [](double x, double lo) { return std::isfinite(x) && x >= lo; };
  if (!finite_at_least(q.expansion, 0)) m.fail(28, "expansion e " + number(q.expansion) + " is negative or not finite");
  if (q.expansion_retries > 30) m.fail(36, "expansion retries " + std::to_string(q.expansion_retries) + " out of range (0..30)");
  if (!std::isfinite(q.alpha) || !std::isfinite(q.beta) || !(q.alpha < q.beta))
    m.fail(std::isfinite(q.alpha) ? 48 : 40, "accepted barycentric range [" + number(q.alpha) + ", " + number(q.beta) + "] is not finite and increasing");
  if (!(q.max_abs_d >= 0)) m.fail(56, "|d| threshold " + number(q.max_abs_d) + " is negative or not a number");
  if (!(q.max_error >= 0)) m.fail(64, "reconstruction-error threshold " + number(q.max_error) + " is negative or not a number");
  if (!(q.max_error_relative >= 0))
    m.fail(72, "relative reconstruction-error threshold " + number(q.max_error_relative) + " is negative or not a number");
  if (!finite_at_least(h.control_diagonal, 0)) m.fail(104, "control diagonal " + number(h.control_diagonal) + " is negative or not finite");
  if (!finite_at_least(h.control_size, 0)) m.fail(112, "control size " + number(h.control_size) + " is negative or not finite");
  if (!finite_at_least(h.scan_diagonal, 0)) m.fail(152, "scan diagonal " + number(h.scan_diagonal) + " is negative or not finite");
  if (h.chunk_vertices > kMaxChunkCount)
    m.fail(160, "chunk vertices " + std::to_string(h.chunk_vertices) + " past the " + std::to_string(kMaxChunkCount) + " a chunk holds at most");
  if (major == 2) {
    const std::uint64_t at = in.at;
    h.tolerance_relative = in.get<double>();
    h.tolerance = in.get<double>();
    h.grid.uv_steps = in.get<std::uint32_t>();
    h.grid.d_step = in.get<double>();
    const auto order = in.get<std::uint8_t>();
    const auto r0 = in.get<std::uint8_t>(), r1 = in.get<std::uint8_t>(), r2 = in.get<std::uint8_t>();
    if (order > 1 || r0 || r1 || r2) m.fail(at + 28, "unknown vertex order code " + std::to_string(order) + " or reserved bytes not zero");
    h.order = static_cast<VertexOrder>(order);
    if (h.record_encoding == kSkinEncodingMesh && h.order != VertexOrder::kReordered) m.fail(at + 28, "a skin coded through Draco in the file's vertex order");
    if (h.record_encoding == kSkinEncodingPositions && h.tolerance != 0) {
      if (!(h.tolerance_relative > 0) || !std::isfinite(h.tolerance_relative) || !(h.tolerance > 0) || !std::isfinite(h.tolerance) ||
          h.grid.uv_steps != 0 || !(h.grid.d_step > 0) || !std::isfinite(h.grid.d_step))
        m.fail(at, "a skin of positions on a grid without a positive finite tolerance and step");
    } else if (h.record_encoding == kSkinEncodingLossless || h.record_encoding == kSkinEncodingPositions) {
      if (h.tolerance_relative != 0 || h.tolerance != 0 || h.grid.uv_steps != 0 || h.grid.d_step != 0)
        m.fail(at, "a lossless skin with a tolerance or a grid");
    } else if (!(h.tolerance_relative > 0) || !std::isfinite(h.tolerance_relative) || !(h.tolerance > 0) || !std::isfinite(h.tolerance) ||
               h.grid.uv_steps == 0 || !(h.grid.d_step > 0) || !std::isfinite(h.grid.d_step)) {
      m.fail(at, "a skin on a tolerance's grid without a positive finite tolerance, uv steps and d step");
    }
  }
  if (h.scan_vertices >= kNoTriangle) m.fail(120, "scan vertices " + std::to_string(h.scan_vertices) + " past the 2^32 - 1 a skin numbers");
  if (h.control.triangles >= kNoTriangle) m.fail(88, "control triangles " + std::to_string(h.control.triangles) + " past the 2^32 - 1 a skin numbers");
  if (h.mapped_vertices > h.scan_vertices)
    m.fail(136, "mapped vertices " + std::to_string(h.mapped_vertices) + " above the scan's " + std::to_string(h.scan_vertices));
  if (h.kept_triangles > h.scan_triangles)
    m.fail(144, "kept triangles " + std::to_string(h.kept_triangles) + " above the scan's " + std::to_string(h.scan_triangles));
  m.src.consume(header_size);
  m.section[kSectionFraming] += header_size;
  // Nothing is sized from the header's counts: per-vertex state grows with the chunks actually read.
}

void SkinReader::Impl::read_holes(std::uint64_t at, std::uint64_t payload_at, const unsigned char* p, std::uint32_t stored,
                                  std::uint32_t raw_size, std::uint32_t crc, std::uint32_t count, std::uint64_t first_) {
  if (holes) fail(at, "a second HOLE chunk");
  if (next_vertex != h.scan_vertices) fail(at, "HOLE chunk before all vertex chunks");
  if (next_triangle != 0) fail(at, "HOLE chunk after a triangle chunk");
  if (crc32(p, stored) != crc) fail(payload_at, payload_crc_error(payload_at, stored));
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
  if (nh != count || nh == 0)
    fail(at, "HOLE chunk count " + std::to_string(count) + " disagrees with its payload's " + std::to_string(nh) + " unmapped vertices" + (nh == 0 ? " (at least 1)" : ""));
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
const std::uint64_t* SkinReader::section_bytes() const { return impl_->section; }
std::uint64_t SkinReader::escapes() const { return impl_->escapes; }
const std::uint64_t* SkinReader::triangle_modes() const { return impl_->triangle_modes; }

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
    if (crc32(p, stored_size) != payload_crc) m.fail(payload_at, payload_crc_error(payload_at, stored_size));
    if (stored_size != 32) m.fail(at, "END! trailer has the wrong size");
    if (encoding != 0 || first != 0 || count != 0 || raw_size != 32)
      m.fail(at, "END! trailer's encoding, first, count and raw size are " + std::to_string(encoding) + ", " + std::to_string(first) + ", " +
                     std::to_string(count) + ", " + std::to_string(raw_size) + " (0, 0, 0, 32)");
    m.section[kSectionFraming] += kChunkHeader + 32;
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
  const bool v2 = h.major >= 2;
  const bool mesh_skin = v2 && mesh_encoding(h.record_encoding);
  if (mesh_skin != (chunk_tag == kTagMesh) && chunk_tag != kTagEnd)
    m.fail(at, mesh_skin ? "a chunk other than MESH in a skin of one MESH chunk" : "a MESH chunk in a skin of records");
  const std::uint32_t want = !v2 || chunk_tag == kTagHoles ? kSkinEncodingFloat32
                             : chunk_tag == kTagVertices || chunk_tag == kTagMesh ? h.record_encoding
                                                                                  : kSkinEncodingMeshopt;
  if (encoding != want) m.fail(at, "unknown chunk encoding " + std::to_string(encoding) + " (expected " + std::to_string(want) + ")");
  m.section[kSectionFraming] += kChunkHeader;
  if (chunk_tag == kTagHoles) {
    if (!h.since(1, 3)) m.fail(at, "HOLE chunk in a version 1." + std::to_string(h.minor) + " skin");
    m.section[kSectionHoles] += stored_size;
    m.read_holes(at, payload_at, p, stored_size, raw_size, payload_crc, count, first);
    m.src.consume(stored_size);
    return next_stored(chunk);
  }
  // Sizes and counts are checked before anything is allocated for the chunk.
  if (chunk_tag == kTagVertices) {
    if (first != m.next_vertex) m.fail(at, "vertex chunk starts at " + std::to_string(first) + ", expected " + std::to_string(m.next_vertex));
    if (first == h.scan_vertices) m.fail(at, "a vertex chunk after the header's " + std::to_string(h.scan_vertices) + " vertices");
    if (count == 0 || std::uint64_t(count) > h.scan_vertices - first)
      m.fail(at, "vertex chunk count " + std::to_string(count) + " out of range (1 to " + std::to_string(h.scan_vertices - first) +
                     ": the header's vertices from " + std::to_string(first) + ")");
    // 2.0: each record takes at least a byte of ids (so a count is never trusted past the bytes
    // claimed), and a chunk holds at most kMaxChunkCount of them.
    if (v2 && count > kMaxChunkCount)
      m.fail(at, "vertex chunk count " + std::to_string(count) + " past the " + std::to_string(kMaxChunkCount) + " records a 2.x chunk holds at most");
    if (v2 ? raw_size > std::uint64_t(count) * 40 + 64 || raw_size < 33 + std::uint64_t(count) : raw_size != std::uint64_t(count) * kRecordBytes)
      m.fail(at, "vertex chunk raw size " + std::to_string(raw_size) + " disagrees with its count " + std::to_string(count) +
                     (v2 ? " (" + std::to_string(33 + std::uint64_t(count)) + " to " + std::to_string(std::uint64_t(count) * 40 + 64) + " bytes)"
                         : " (" + std::to_string(std::uint64_t(count) * kRecordBytes) + " bytes)"));
    m.next_vertex += count;
  } else if (chunk_tag == kTagTriangles) {
    if (m.next_vertex != h.scan_vertices) m.fail(at, "triangle chunk before all vertex chunks");
    if (first != m.next_triangle) m.fail(at, "triangle chunk starts at " + std::to_string(first) + ", expected " + std::to_string(m.next_triangle));
    if (first == h.scan_triangles) m.fail(at, "a triangle chunk after the header's " + std::to_string(h.scan_triangles) + " triangles");
    if (count == 0 || std::uint64_t(count) > h.scan_triangles - first)
      m.fail(at, "triangle chunk count " + std::to_string(count) + " out of range (1 to " + std::to_string(h.scan_triangles - first) +
                     ": the header's triangles from " + std::to_string(first) + ")");
    if (v2 && count > kMaxChunkCount)
      m.fail(at, "triangle chunk count " + std::to_string(count) + " past the " + std::to_string(kMaxChunkCount) + " triangles a 2.x chunk holds at most");
    if (v2 ? raw_size > std::uint64_t(count) * 64 + 64 || raw_size < 21 + std::uint64_t(count) / 16 : raw_size != std::uint64_t(count) * 12)
      m.fail(at, "triangle chunk raw size " + std::to_string(raw_size) + " disagrees with its count " + std::to_string(count) +
                     (v2 ? " (" + std::to_string(21 + std::uint64_t(count) / 16) + " to " + std::to_string(std::uint64_t(count) * 64 + 64) + " bytes)"
                         : " (" + std::to_string(std::uint64_t(count) * 12) + " bytes)"));
    m.next_triangle += count;
  } else if (chunk_tag == kTagMesh) {
    // One chunk: every vertex and every triangle of the scan.
    if (first != 0 || m.next_vertex != 0) m.fail(at, "a second MESH chunk, or one that does not start at vertex 0");
    if (count == 0 || count != h.scan_vertices || count > kMaxChunkCount || h.scan_triangles > kMaxChunkCount)
      m.fail(at, "MESH chunk count " + std::to_string(count) + " (the header has " + std::to_string(h.scan_vertices) + " vertices, " +
                     std::to_string(h.scan_triangles) + " triangles; a MESH chunk holds at most 2^21 of each)");
    if (raw_size < 36 + std::uint64_t(count) / 32) m.fail(at, "MESH chunk raw size " + std::to_string(raw_size) + " too small for " + std::to_string(count) + " vertices");
    m.next_vertex = count;
    m.next_triangle = h.scan_triangles;
  } else {
    m.fail(at, "unknown chunk tag");
  }
  chunk->vertices = chunk_tag == kTagVertices || chunk_tag == kTagMesh;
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

int SkinReader::decode_triangle_sections(const std::vector<unsigned char>& x, const std::vector<unsigned char>& rot, std::size_t n,
                                          std::uint64_t first, std::uint64_t payload_at, std::vector<VertexIndex>* triangles) const {
  const Impl& m = *impl_;
  const SkinHeader& h = m.h;
  if (x.empty() || x[0] >= SkinReader::kTriangleModes) m.fail(payload_at, "triangle indices: unknown mode " + std::to_string(x.empty() ? -1 : int(x[0])));
  const int mode = x[0];
  const bool rotated = mode == 1 || mode == 3, sequence = mode == 0 || mode == 6;
  // Modes 4 and 5: the order-keeping codec, whose triangles keep the file's corners (no
  // rotations section), over the numbers above a base (4) or over a vertex table's entries (5).
  const bool ordered = mode == 4 || mode == 5;
  const auto decode_ordered = [&](std::size_t at) {
    std::string why;
    std::size_t where = 0;
    if (!decode_ordered_triangles(x.data() + at, x.size() - at, n, triangles, &why, &where))
      m.fail(payload_at, why + " (about byte " + std::to_string(at + where) + " of the indices section, decompressed)");
  };
  if (ordered) {
    if (h.order == VertexOrder::kReordered) m.fail(payload_at, "triangle indices in the file's order (mode " + std::to_string(mode) + ") in a reordered skin");
    if (!rot.empty())
      m.fail(payload_at, "triangle rotations: " + std::to_string(rot.size()) + " bytes beside triangles that keep their corners (mode " + std::to_string(mode) + ")");
  }
  if (mode == 4) {
    if (x.size() < 5) m.fail(payload_at, "triangle indices: mode 4's base cut short");
    std::uint32_t low = 0;
    std::memcpy(&low, x.data() + 1, 4);
    decode_ordered(5);
    for (std::size_t i = 0; i < triangles->size(); ++i) {
      const std::uint64_t v = std::uint64_t((*triangles)[i]) + low;
      if (v >= h.scan_vertices)
        m.fail(payload_at, "triangle " + std::to_string(first + i / 3) + " refers to vertex " + std::to_string(v) + " of " + std::to_string(h.scan_vertices));
      (*triangles)[i] = static_cast<VertexIndex>(v);
    }
    return mode;
  }
  if (mode == 2 && h.order != VertexOrder::kReordered) m.fail(payload_at, "triangle indices without their corners' order in a skin kept in the file's order");
  if (rot.size() != (rotated ? n : 0)) m.fail(payload_at, "triangle rotations: " + std::to_string(rot.size()) + " bytes for " + std::to_string(n) + " triangles in mode " + std::to_string(mode));
  // Modes 3, 5 and 6: the table of the scan vertices the chunk numbers by first use.
  const bool first_use = mode == 3 || mode == 5 || mode == 6;
  std::vector<std::uint32_t> table;
  std::size_t code_at = 5;
  if (first_use) {
    std::uint32_t count = 0;
    if (x.size() < 6) m.fail(payload_at, "triangle indices: a vertex table's header cut short");
    std::memcpy(&count, x.data() + 1, 4);
    const int bits = x[5];
    if (count > 3 * n || count > h.scan_vertices)
      m.fail(payload_at, "triangle indices: a vertex table of " + std::to_string(count) + " vertices for " + std::to_string(n) + " triangles of a scan of " + std::to_string(h.scan_vertices) + " vertices");
    if (bits > 34) m.fail(payload_at, "triangle indices: vertex table entries of " + std::to_string(bits) + " bits (at most 34)");
    const std::size_t bytes = (std::size_t(count) * std::size_t(bits) + 7) / 8;
    if (x.size() < 6 + bytes) m.fail(payload_at, "triangle indices: a vertex table of " + std::to_string(count) + " entries cut short");
    table.resize(count);
    std::vector<unsigned char> packed(x.begin() + 6, x.begin() + std::ptrdiff_t(6 + bytes));
    packed.resize(bytes + 8, 0);  // a word read at any entry stays inside
    const std::uint64_t field = bits == 0 ? 0 : (~std::uint64_t(0) >> (64 - bits));
    std::int64_t prev = -1;
    std::size_t bit = 0;
    for (std::uint32_t k = 0; k < count; ++k, bit += std::size_t(bits)) {
      std::uint64_t word;
      std::memcpy(&word, packed.data() + bit / 8, 8);
      const std::uint64_t z = (word >> (bit % 8)) & field;  // bit % 8 + bits <= 41
      const std::int64_t v = prev + 1 + unzigzag(z);
      if (v < 0 || std::uint64_t(v) >= h.scan_vertices)
        m.fail(payload_at, "triangle indices: vertex table entry " + std::to_string(k) + " is vertex " + std::to_string(v) + " of " + std::to_string(h.scan_vertices));
      table[k] = static_cast<std::uint32_t>(v);
      prev = v;
    }
    code_at = 6 + bytes;
  }
  if (mode == 5) {
    decode_ordered(code_at);
    for (std::size_t i = 0; i < triangles->size(); ++i) {
      const VertexIndex l = (*triangles)[i];
      if (l >= table.size())
        m.fail(payload_at, "triangle " + std::to_string(first + i / 3) + " refers to entry " + std::to_string(l) + " of a vertex table of " + std::to_string(table.size()));
      (*triangles)[i] = table[l];
    }
    return mode;
  }
  if (x.size() < code_at + (sequence ? 3 * n : n / 2)) m.fail(payload_at, "triangle indices: " + std::to_string(x.size()) + " bytes for " + std::to_string(n) + " triangles");
  std::uint32_t base = 0;
  if (!first_use) std::memcpy(&base, x.data() + 1, 4);
  triangles->resize(3 * n);
  const int e = sequence ? meshopt_decodeIndexSequence(triangles->data(), 3 * n, 4, x.data() + code_at, x.size() - code_at)
                         : meshopt_decodeIndexBuffer(triangles->data(), 3 * n, 4, x.data() + code_at, x.size() - code_at);
  if (e != 0) m.fail(payload_at, "triangle indices: meshoptimizer's decoder refused them (error " + std::to_string(e) + ")");
  if (first_use) {
    for (std::size_t i = 0; i < triangles->size(); ++i) {
      const VertexIndex l = (*triangles)[i];
      if (l >= table.size())
        m.fail(payload_at, "triangle " + std::to_string(first + i / 3) + " refers to entry " + std::to_string(l) + " of a vertex table of " + std::to_string(table.size()));
      (*triangles)[i] = table[l];
    }
  } else {
    for (VertexIndex& v : *triangles) v += base;
  }
  for (std::size_t t = 0; t < n && rotated; ++t) {
    if (rot[t] > 2) m.fail(payload_at, "triangle " + std::to_string(first + t) + ": rotation " + std::to_string(rot[t]));
    VertexIndex* tr = triangles->data() + 3 * t;
    const VertexIndex b[3] = {tr[0], tr[1], tr[2]};
    for (int j = 0; j < 3; ++j) tr[j] = b[(rot[t] + j) % 3];
  }
  for (std::size_t i = 0; i < triangles->size(); ++i)
    if ((*triangles)[i] >= h.scan_vertices)
      m.fail(payload_at, "triangle " + std::to_string(first + i / 3) + " refers to vertex " + std::to_string((*triangles)[i]) + " of " +
                             std::to_string(h.scan_vertices));
  return mode;
}

void SkinReader::decode_v2(const StoredChunk& c, SkinChunk* chunk) const {
  const Impl& m = *impl_;
  const SkinHeader& h = m.h;
  const std::uint64_t payload_at = c.payload_at, first = c.first;
  const bool vertices = c.tag == kTagVertices;
  const bool grid = vertices && h.record_encoding == kSkinEncodingGrid;
  static const int kVertexLossless[] = {kSectionIds, kSectionU, kSectionV, kSectionD};
  static const int kVertexGrid[] = {kSectionIds, kSectionEscapes, kSectionQu, kSectionQv, kSectionQd, kSectionEscaped};
  static const int kTriangles[] = {kSectionIndices, kSectionRotations};
  static const int kMesh[] = {kSectionCaptureControl, kSectionDraco, kSectionLinks, kSectionMeshEscapes};
  const bool mesh = c.tag == kTagMesh, positions = mesh && h.record_encoding == kSkinEncodingPositions;
  const int kPositions[] = {kSectionCaptureControl, h.order == VertexOrder::kReordered ? kSectionDraco : kSectionIndices, kSectionRotations,
                            kSectionLinks, kSectionPositionLengths, kSectionPositionBits, kSectionMeshEscapes};
  const int* ids = positions ? kPositions : mesh ? kMesh : !vertices ? kTriangles : grid ? kVertexGrid : kVertexLossless;
  const int k = positions ? 7 : mesh ? 4 : !vertices ? 2 : grid ? 6 : 4;
  std::fill(std::begin(chunk->section_bytes), std::end(chunk->section_bytes), 0);
  chunk->escapes = 0;
  // The sections: sizes checked against the chunk's before anything is decompressed.
  std::vector<unsigned char> raw[7];
  std::size_t at = 0;
  std::uint64_t raw_total = 0;
  for (int s = 0; s < k; ++s) {
    const std::uint64_t sat = payload_at + at;
    if (c.payload.size() - at < 8) m.fail(sat, std::string("chunk ends inside the header of its ") + section_name(ids[s]) + " section");
    std::uint32_t sizes[2];
    std::memcpy(sizes, c.payload.data() + at, 8);
    at += 8;
    raw_total += 8 + std::uint64_t(sizes[0]);
    if (raw_total > c.raw_size) m.fail(sat, std::string("the ") + section_name(ids[s]) + " section's raw size passes the chunk's " + std::to_string(c.raw_size));
    if (sizes[1] > c.payload.size() - at) m.fail(sat, std::string("the ") + section_name(ids[s]) + " section runs past its chunk");
    if ((sizes[0] == 0) != (sizes[1] == 0)) m.fail(sat, std::string("the ") + section_name(ids[s]) + " section: an empty frame or an empty section with a frame");
    if (sizes[0]) {
      const std::string why = zstd_decompress_exact(c.payload.data() + at, sizes[1], sizes[0], &raw[s]);
      if (!why.empty()) m.fail(sat, std::string("the ") + section_name(ids[s]) + " section: " + why);
    }
    chunk->section_bytes[ids[s]] = sizes[1];
    chunk->section_bytes[kSectionFraming] += 8;
    at += sizes[1];
  }
  if (at != c.payload.size()) m.fail(payload_at + at, std::to_string(c.payload.size() - at) + " bytes after the chunk's last section");
  if (raw_total != c.raw_size) m.fail(c.at, "chunk raw size " + std::to_string(c.raw_size) + " disagrees with its sections' " + std::to_string(raw_total));
  chunk->first = first;
  const std::size_t n = c.count;
  if (mesh) return decode_mesh(c, raw, chunk);
  if (!vertices) {
    chunk->type = SkinChunk::Type::kTriangles;
    chunk->triangle_mode = decode_triangle_sections(raw[0], raw[1], n, first, payload_at, &chunk->triangles);
    return;
  }
  chunk->type = SkinChunk::Type::kVertices;
  if (raw[0].size() < 1 + n) m.fail(payload_at, "triangle ids: " + std::to_string(raw[0].size()) + " bytes for " + std::to_string(n) + " records");
  chunk->records.assign(n, MappingRecord{kNoTriangle, 0, 0, 0});
  // Triangle ids.
  std::size_t p = 1, mapped = 0;
  std::uint64_t prev = 0;
  const auto vid = [&](std::size_t i) { return "vertex " + std::to_string(first + i); };
  if (raw[0].empty() || raw[0][0] > 1) m.fail(payload_at, "triangle ids: unknown mode " + std::to_string(raw[0].empty() ? -1 : int(raw[0][0])));
  const bool cached = raw[0][0] == 1;
  IdCache cache;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t z;
    if (!get_varint(raw[0], &p, &z)) m.fail(payload_at, vid(i) + ": its triangle id is truncated or longer than 5 bytes");
    if (z == 0) continue;
    std::int64_t t;
    int hit = cache.size;
    if (!cached) {
      t = std::int64_t(prev) + unzigzag(z - 1);
    } else if (z <= std::uint64_t(kIdCache)) {
      hit = int(z) - 1;
      if (hit >= cache.size) m.fail(payload_at, vid(i) + ": its triangle id refers to recent id " + std::to_string(hit) + " of " + std::to_string(cache.size));
      t = cache.id[hit];
    } else {
      const std::uint64_t x = z - kIdCache - 1;
      const int j = int(x % kIdCache);
      if (j >= std::max(cache.size, 1)) m.fail(payload_at, vid(i) + ": its triangle id is relative to recent id " + std::to_string(j) + " of " + std::to_string(cache.size));
      t = (cache.size ? std::int64_t(cache.id[j]) : 0) + unzigzag(x / kIdCache);
    }
    if (t < 0 || std::uint64_t(t) >= h.control.triangles)
      m.fail(payload_at, vid(i) + " refers to triangle " + std::to_string(t) + (t < 0 ? ", below 0 (the control has " : " beyond the control's ") +
                             std::to_string(h.control.triangles) + (t < 0 ? ")" : ""));
    chunk->records[i].triangle = static_cast<TriangleIndex>(t);
    prev = std::uint64_t(t);
    if (cached) cache.touch(hit, static_cast<std::uint32_t>(t));
    ++mapped;
  }
  if (p != raw[0].size()) m.fail(payload_at, std::to_string(raw[0].size() - p) + " bytes after the chunk's " + std::to_string(n) + " triangle ids");
  // Escapes (grid only): positions among the mapped records.
  std::vector<char> escaped(grid ? mapped : 0, 0);
  std::size_t n_esc = 0;
  if (grid) {
    std::size_t e = 0;
    std::uint64_t pos = 0;
    while (e < raw[1].size()) {
      std::uint64_t z;
      if (!get_varint(raw[1], &e, &z)) m.fail(payload_at, "escape list: a truncated or overlong entry");
      pos = n_esc ? pos + z + 1 : z;
      if (pos >= mapped) m.fail(payload_at, "escape list: position " + std::to_string(pos) + " among " + std::to_string(mapped) + " mapped records");
      escaped[pos] = 1;
      ++n_esc;
    }
  }
  const std::size_t n_grid = mapped - n_esc, n_float = grid ? n_esc : mapped;
  const auto plane_values = [&](const std::vector<unsigned char>& b, std::size_t count, const char* what) {
    if (b.size() != 4 * count)
      m.fail(payload_at, std::string(what) + ": " + std::to_string(b.size()) + " bytes for " + std::to_string(count) + " values");
    std::vector<std::uint32_t> v(count);
    from_planes(b.data(), count, reinterpret_cast<unsigned char*>(v.data()));
    return v;
  };
  std::vector<std::uint32_t> fl[3], q[3];
  if (grid) {
    for (int j = 0; j < 3; ++j) q[j] = plane_values(raw[2 + j], n_grid, section_name(kSectionQu + j));
    const std::vector<std::uint32_t> all = plane_values(raw[5], 3 * n_float, section_name(kSectionEscaped));
    for (int j = 0; j < 3; ++j) fl[j].assign(all.begin() + std::ptrdiff_t(j * n_float), all.begin() + std::ptrdiff_t((j + 1) * n_float));
  } else {
    for (int j = 0; j < 3; ++j) fl[j] = plane_values(raw[1 + j], n_float, section_name(kSectionU + j));
  }
  std::size_t ig = 0, ifl = 0, im = 0;
  std::int64_t prev_d = 0;
  for (std::size_t i = 0; i < n; ++i) {
    MappingRecord& r = chunk->records[i];
    if (r.triangle == kNoTriangle) continue;
    float* x[3] = {&r.u, &r.v, &r.d};
    if (grid && !escaped[im]) {
      for (int j = 0; j < 3; ++j) {
        const std::int64_t g = unzigzag(q[j][ig]) + (j == 2 ? prev_d : 0);
        if (g >= kMaxGridValue || g <= -kMaxGridValue) m.fail(payload_at, vid(i) + ": a grid value of 2^30 or more");
        *x[j] = j < 2 ? grid_uv(h.grid, g) : grid_d(h.grid, g);
        if (j == 2) prev_d = g;
      }
      ++ig;
    } else {
      for (int j = 0; j < 3; ++j) std::memcpy(x[j], &fl[j][ifl], 4);
      ++ifl;
    }
    ++im;
    if (!std::isfinite(r.u) || !std::isfinite(r.v) || !std::isfinite(r.d)) m.fail(payload_at, vid(i) + " has non-finite parameters");
  }
  chunk->escapes = n_esc;
}


void SkinReader::decode_mesh(const StoredChunk& c, const std::vector<unsigned char>* raw, SkinChunk* chunk) const {
  const Impl& m = *impl_;
  const SkinHeader& h = m.h;
  const std::uint64_t at = c.payload_at;
  const std::size_t n = c.count, nt = static_cast<std::size_t>(h.scan_triangles);
  const bool positions = h.record_encoding == kSkinEncodingPositions;
  // Sections: 2.1 {control, Draco, links, escapes}; 2.2 {control, Draco or indices, rotations,
  // links, position bit lengths, position bits, escapes}.
  const std::vector<unsigned char>& cc = raw[0];
  const std::vector<unsigned char>& lb = raw[positions ? 3 : 2];
  const std::vector<unsigned char>& eb = raw[positions ? 6 : 3];
  chunk->type = SkinChunk::Type::kMesh;
  chunk->records.clear();
  chunk->escapes = 0;
  // The capture control: its positions, or (2.4) a reference to them.
  std::uint32_t nc = 0;
  if (cc.size() >= 4) std::memcpy(&nc, cc.data(), 4);
  const bool referenced = h.since(2, 4) && cc.size() == 12;  // (a control carried takes 4 + 36 bytes at least)
  chunk->capture_control_referenced = referenced;
  chunk->capture_control_vertices = nc;
  if (referenced && nc < 3) m.fail(at, "capture control reference: " + std::to_string(nc) + " vertices");
  if (!referenced && (cc.size() < 4 || nc < 3 || cc.size() != 4 + 12 * std::uint64_t(nc)))
    m.fail(at, "capture control: " + std::to_string(cc.size()) + " bytes for " + std::to_string(nc) + " vertices");
  chunk->capture_control_xyz.resize(referenced ? 0 : 3 * std::size_t(nc));
  if (referenced) std::memcpy(&chunk->capture_control_hash, cc.data() + 4, 8);
  if (!referenced) {
    std::vector<std::uint32_t> z(3 * std::size_t(nc));
    from_planes(cc.data() + 4, z.size(), reinterpret_cast<unsigned char*>(z.data()));
    std::uint32_t last[3] = {0, 0, 0};
    for (std::size_t i = 0; i < z.size(); ++i) {
      last[i % 3] += static_cast<std::uint32_t>(unzigzag(z[i]));
      std::memcpy(&chunk->capture_control_xyz[i], &last[i % 3], 4);
    }
  }
  for (float x : chunk->capture_control_xyz)
    if (!std::isfinite(x)) m.fail(at, "capture control: a non-finite coordinate");
  // Links: decoded points that repeat an earlier point's vertex.
  std::size_t p = 0;
  std::uint64_t nl = 0;
  if (!get_varint(lb, &p, &nl) || nl > n) m.fail(at, "mesh links: a truncated count or more links than the chunk's " + std::to_string(n) + " vertices");
  if (nl && positions && h.order == VertexOrder::kFile) m.fail(at, "mesh links in a skin kept in the file's order");
  const std::uint64_t np = n + nl;
  std::vector<std::uint32_t> link_of(static_cast<std::size_t>(np), ~0u);  // decoded point -> its first point
  std::uint64_t prev = 0;
  for (std::uint64_t k = 0; k < nl; ++k) {
    std::uint64_t gap, back;
    if (!get_varint(lb, &p, &gap) || !get_varint(lb, &p, &back)) m.fail(at, "mesh links: entry " + std::to_string(k) + " truncated");
    const std::uint64_t point = k ? prev + gap + 1 : gap;
    if (point >= np || back + 1 > point) m.fail(at, "mesh links: entry " + std::to_string(k) + " out of range");
    prev = point;
    link_of[static_cast<std::size_t>(point)] = static_cast<std::uint32_t>(point - back - 1);
  }
  if (p != lb.size()) m.fail(at, "mesh links: " + std::to_string(lb.size() - p) + " bytes after the last entry");
  chunk->mesh_xyz.resize(3 * n);
  if (positions && h.order == VertexOrder::kFile) {
    chunk->triangle_mode = decode_triangle_sections(raw[1], raw[2], nt, 0, at, &chunk->triangles);
  } else {
    if (positions && !raw[2].empty()) m.fail(at, "triangle rotations in a skin whose triangles go through Draco");
    // The Draco mesh, its counts bounded before Draco allocates for them.
    const std::vector<unsigned char>& db = raw[1];
    const std::string_view bytes(reinterpret_cast<const char*>(db.data()), db.size());
    try {
      check_draco_counts(m.src.name(), bytes, std::max<std::uint64_t>(np, nt));
    } catch (const InputError& e) {
      m.fail(at, std::string("the chunk's Draco mesh: ") + e.what());
    }
    draco::DecoderBuffer buffer;
    buffer.Init(bytes.data(), bytes.size());
    draco::Decoder decoder;
    auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
    if (!decoded.ok()) m.fail(at, "the chunk's Draco mesh: " + decoded.status().error_msg_string());
    const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
    const draco::PointAttribute* pos = mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
    if (!pos || pos->num_components() != 3 || pos->data_type() != draco::DT_FLOAT32)
      m.fail(at, "the chunk's Draco mesh has no 3-component float POSITION attribute");
    if (mesh->num_points() != np || mesh->num_faces() != nt)
      m.fail(at, "the chunk's Draco mesh has " + std::to_string(mesh->num_points()) + " points and " + std::to_string(mesh->num_faces()) +
                     " faces; its links and the header make " + std::to_string(np) + " and " + std::to_string(nt));
    std::vector<std::uint32_t> vertex_of(static_cast<std::size_t>(np));
    std::uint32_t next = 0;
    for (std::uint32_t q = 0; q < np; ++q) {
      if (link_of[q] != ~0u) {
        vertex_of[q] = vertex_of[link_of[q]];
        continue;
      }
      if (next >= n) m.fail(at, "the chunk's Draco mesh has more unlinked points than its " + std::to_string(n) + " vertices");
      vertex_of[q] = next;
      float* x = chunk->mesh_xyz.data() + 3 * std::size_t(next);
      // 2.2: Draco holds only the connectivity (its positions are 0); the positions follow.
      if (!positions && (!pos->ConvertValue<float, 3>(pos->mapped_index(draco::PointIndex(q)), x) || !std::isfinite(x[0]) ||
                         !std::isfinite(x[1]) || !std::isfinite(x[2])))
        m.fail(at, "the chunk's Draco mesh: point " + std::to_string(q) + " has no finite position");
      ++next;
    }
    if (next != n) m.fail(at, "the chunk's Draco mesh has " + std::to_string(next) + " unlinked points for " + std::to_string(n) + " vertices");
    chunk->triangles.resize(3 * nt);
    for (std::uint32_t f = 0; f < nt; ++f) {
      const auto& face = mesh->face(draco::FaceIndex(f));
      for (int k = 0; k < 3; ++k) {
        if (face[k].value() >= np) m.fail(at, "the chunk's Draco mesh: face " + std::to_string(f) + " refers to point " + std::to_string(face[k].value()));
        chunk->triangles[3 * std::size_t(f) + k] = vertex_of[face[k].value()];
      }
    }
  }
  if (positions) {
    // The exact positions, predicted through the triangles just decoded.
    std::vector<std::int64_t> q;
    std::string why;
    const bool on_grid = h.tolerance > 0;
    float origin[3] = {0, 0, 0};
    const std::int64_t lo = on_grid ? 0 : -(std::int64_t(1) << 31), hi = on_grid ? kMaxPositionGrid : (std::int64_t(1) << 31) - 1;
    std::size_t skip = 0;  // the grid's origin, then (2.4) the lattice tables
    if (on_grid) {
      if (raw[4].size() < 12) m.fail(at, "position bit lengths: no grid origin");
      std::memcpy(origin, raw[4].data(), 12);
      if (!std::isfinite(origin[0]) || !std::isfinite(origin[1]) || !std::isfinite(origin[2])) m.fail(at, "positions: a non-finite grid origin");
      skip = 12;
    }
    LatticeTables lattice;
    std::size_t classes_end = raw[4].size();
    std::vector<unsigned char> lengths;
    if (h.since(2, 4)) {  // the classes (3 n bytes, or range-coded), the lattice tables, the mode
      const std::vector<unsigned char>& b = raw[4];
      if (b.size() < skip + 1 || b.back() > 1) m.fail(at, "position bit lengths: no class coding mode, or an unknown one");
      const bool range_coded = b.back() == 1;
      std::uint32_t ranged = 0;
      if (range_coded) {
        if (b.size() < skip + 5) m.fail(at, "position bit lengths: the range-coded classes' size is cut off");
        std::memcpy(&ranged, b.data() + skip, 4);
        if (ranged > b.size() - skip - 5) m.fail(at, "position bit lengths: " + std::to_string(ranged) + " bytes of range-coded classes in a section of " + std::to_string(b.size()));
        classes_end = skip + 4 + ranged;
        if (!range_decode_classes(b.data() + skip + 4, ranged, chunk->triangles, n, &lengths, &why)) m.fail(at, "positions: " + why);
      } else {
        if (b.size() < skip + 3 * std::size_t(n) + 1)
          m.fail(at, "position bit lengths: " + std::to_string(b.size() - skip) + " bytes for the " + std::to_string(3 * std::size_t(n)) +
                         " classes of " + std::to_string(n) + " vertices, the lattice tables and the mode");
        classes_end = skip + 3 * std::size_t(n);
        lengths.assign(b.begin() + std::ptrdiff_t(skip), b.begin() + std::ptrdiff_t(classes_end));
      }
      const std::vector<unsigned char> tb(b.begin() + std::ptrdiff_t(classes_end), b.end() - 1);  // the tables, before the mode
      std::size_t t = 0;
      for (int x = 0; x < 3; ++x) {
        std::uint64_t count = 0, z = 0;
        if (!get_varint(tb, &t, &count) || count > n)
          m.fail(at, "position bit lengths: axis " + std::to_string(x) + "'s lattice table is truncated or counts more values than the " + std::to_string(n) + " vertices");
        std::vector<std::int64_t>& axis = lattice.axis[x];
        axis.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(count, tb.size() - t)));  // (a value takes a byte at least)
        for (std::uint64_t k = 0; k < count; ++k) {
          if (!get_varint(tb, &t, &z)) m.fail(at, "position bit lengths: axis " + std::to_string(x) + "'s lattice table ends at value " + std::to_string(k) + " of " + std::to_string(count));
          const std::int64_t v = k ? axis.back() + std::int64_t(z) + 1 : unzigzag(z);
          if (v < lo || v > hi) m.fail(at, "position bit lengths: axis " + std::to_string(x) + "'s lattice value " + std::to_string(k) + " is out of range");
          axis.push_back(v);
        }
      }
      if (t != tb.size()) m.fail(at, "position bit lengths: " + std::to_string(tb.size() - t) + " bytes between the lattice tables and the mode");
    } else {
      lengths.assign(raw[4].begin() + std::ptrdiff_t(skip), raw[4].end());
    }
    if (!decode_positions(lengths, raw[5], chunk->triangles, n, lo, hi, &q, &why, h.since(2, 3), lattice.empty() ? nullptr : &lattice))
      m.fail(at, "positions: " + why);
    for (std::size_t i = 0; i < q.size(); ++i) {
      chunk->mesh_xyz[i] = on_grid ? grid_position(origin[i % 3], h.grid.d_step, q[i]) : from_ordered_bits(q[i]);
      if (!std::isfinite(chunk->mesh_xyz[i])) m.fail(at, "positions: vertex " + std::to_string(i / 3) + " has a non-finite coordinate");
    }
  }
  // Escapes.
  chunk->mesh_escapes.clear();
  p = 0;
  prev = 0;
  std::int64_t prev_t = 0;
  while (p < eb.size()) {
    std::uint64_t z;
    if (!get_varint(eb, &p, &z)) m.fail(at, "mesh escapes: entry " + std::to_string(chunk->mesh_escapes.size()) + " truncated");
    MeshEscape e;
    const std::uint64_t v = chunk->mesh_escapes.empty() ? (z >> 2) : prev + (z >> 2) + 1;
    if (v >= n || (z & 3) == 3) m.fail(at, "mesh escapes: entry " + std::to_string(chunk->mesh_escapes.size()) + " names vertex " + std::to_string(v) + " of " + std::to_string(n) + " or kind " + std::to_string(z & 3));
    e.vertex = static_cast<std::uint32_t>(v);
    e.kind = static_cast<MeshEscape::Kind>(z & 3);
    prev = v;
    if (e.kind != MeshEscape::kUnmapped) {
      std::uint64_t zt;
      if (!get_varint(eb, &p, &zt)) m.fail(at, "mesh escapes: vertex " + std::to_string(v) + "'s triangle truncated");
      const std::int64_t t = prev_t + unzigzag(zt);
      if (t < 0 || std::uint64_t(t) >= h.control.triangles)
        m.fail(at, "mesh escapes: vertex " + std::to_string(v) + " refers to triangle " + std::to_string(t) + " beyond the control's " + std::to_string(h.control.triangles));
      e.triangle = static_cast<TriangleIndex>(t);
      prev_t = t;
    }
    if (e.kind == MeshEscape::kExact) {
      if (eb.size() - p < 12) m.fail(at, "mesh escapes: vertex " + std::to_string(v) + "'s record truncated");
      std::memcpy(&e.u, eb.data() + p, 4);
      std::memcpy(&e.v, eb.data() + p + 4, 4);
      std::memcpy(&e.d, eb.data() + p + 8, 4);
      p += 12;
      if (!std::isfinite(e.u) || !std::isfinite(e.v) || !std::isfinite(e.d)) m.fail(at, "mesh escapes: vertex " + std::to_string(v) + " has non-finite parameters");
    }
    chunk->mesh_escapes.push_back(e);
    chunk->escapes += e.kind != MeshEscape::kUnmapped;
  }
}

void SkinReader::decode(const StoredChunk& c, SkinChunk* chunk) const {
  const Impl& m = *impl_;
  const SkinHeader& h = m.h;
  const std::uint64_t payload_at = c.payload_at, first = c.first;
  if (crc32(c.payload.data(), c.payload.size()) != c.payload_crc)
    m.fail(payload_at, payload_crc_error(payload_at, c.payload.size()));
  chunk->at = c.at;
  if (h.major >= 2) return decode_v2(c, chunk);
  // The chunk's raw size is a claim: the buffer grows only as the frame produces bytes.
  std::vector<unsigned char> raw;
  const std::string why = zstd_decompress_exact(c.payload.data(), c.payload.size(), c.raw_size, &raw);
  if (!why.empty()) m.fail(payload_at, "chunk payload: " + why + " (the chunk header says " + std::to_string(c.raw_size) + " bytes)");
  chunk->first = first;
  std::fill(std::begin(chunk->section_bytes), std::end(chunk->section_bytes), 0);
  chunk->section_bytes[c.tag == kTagVertices ? kSectionRecords1 : kSectionTriangles1] = c.payload.size();
  chunk->escapes = 0;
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
  for (int k = 0; k < kSectionCount; ++k) m.section[k] += chunk.section_bytes[k];
  m.escapes += chunk.escapes;
  if (chunk.triangle_mode >= 0 && chunk.triangle_mode < SkinReader::kTriangleModes) ++m.triangle_modes[chunk.triangle_mode];
  if (chunk.type == SkinChunk::Type::kMesh) {
    m.vertex_mapped.assign(chunk.mesh_xyz.size() / 3, 1);
    for (const MeshEscape& e : chunk.mesh_escapes)
      if (e.kind == MeshEscape::kUnmapped) m.vertex_mapped[e.vertex] = 0;
    for (char x : m.vertex_mapped) m.mapped += x;
  }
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
    m.fail(m.end_at, "the chunks hold " + std::to_string(m.mapped) + " mapped vertices and " + std::to_string(m.kept) + " kept triangles; the header says " +
                         std::to_string(m.h.mapped_vertices) + " and " + std::to_string(m.h.kept_triangles));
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

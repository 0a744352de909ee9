// The `.skin` file, version 1.1 (1.0 still read): a 3D skin (Soon 2006, section 4.3) as a stream of chunks.
//
// Layout (all integers and floats little-endian):
//   header   "DRMSKIN\x1a", u16 major = 1, u16 minor = 0, u32 header size, the fields of
//            SkinHeader in declaration order (see skin.cpp: encode_header), u32 CRC-32 of all
//            preceding header bytes.
//   chunks   each: u32 tag ("VREC" vertex records, "TRIS" scan triangles, "END!" trailer),
//            u32 encoding, u64 first index, u32 count, u32 raw size, u32 stored size,
//            u32 CRC-32 of the stored payload, u32 CRC-32 of the 32 bytes before it; then the
//            payload. VREC and TRIS payloads are zstd frames; END! is stored raw.
//   VREC     count records as byte planes: triangle id (u32, 0xffffffff = unmapped) as 4 planes,
//            u, v, d (IEEE-754 binary32, bit-exact) as 4 planes each, then one flags byte per
//            record (bit 0: mapped). Encoding 1 = these raw float planes; the quantized
//            encoding will take another number, which a v1 reader rejects by name.
//   TRIS     count scan triangles (3 u32 vertex indices) as 4 byte planes over 3*count values.
//   HOLE     (1.3, optional, at most one, after the last VREC and before the first TRIS) the
//            unmapped vertices' positions in the scan and, for each, its mapped neighbours within
//            a radius (their positions too): what thesis 4.4's second course (RBF fill) needs.
//            Payload: f64 radius, u32 support count S, u32 hole count H, S x (u32 vertex,
//            3 f32), H x (u32 vertex, 3 f32, u32 neighbour count), then the neighbours as u32
//            positions in the support list; vertices ascending. zstd frame.
//   END!     u64 scan vertices, scan triangles, mapped vertices, kept triangles (must match the
//            header; a file without it is truncated).
// All VREC chunks come first, in vertex order, then all TRIS chunks in triangle order.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "formats/byte_source.hpp"
#include "kernels/mapping.hpp"
#include "kernels/normals.hpp"

namespace dermis {

constexpr std::uint16_t kSkinMajor = 1;
// 1.1: the control's face hash is that of the control before subdivision, its face list
// renumbered by first use, followed by the level count (1.0: the subdivided face list as listed).
// 1.2: the byte after the unmapped policy (reserved, 0, before) records the fallback: low nibble
// the policy (0 none, 1 nearest), high nibble the retry it follows (fallback_after).
// 1.3: the optional HOLE chunk.
constexpr std::uint16_t kSkinMinor = 3;
constexpr std::uint32_t kSkinEncodingFloat32 = 1;

enum class UnmappedPolicy : std::uint8_t {
  kRemove = 0,  // thesis 4.4, first course: the vertex and its adjacent triangles are dropped
};
const char* to_string(UnmappedPolicy p);

// What the capture did with a vertex its retries left unmapped (engine/skin/mapping.hpp).
enum class FallbackPolicy : std::uint8_t {
  kNone = 0,     // nothing: the vertex stays unmapped (the thesis)
  kNearest = 1,  // the nearest control triangle's neighbourhood through the same heuristics
  kUnrecorded = 0xff,  // a skin older than 1.2
};
const char* to_string(FallbackPolicy p);

struct ControlFingerprint {
  std::uint64_t vertices = 0;
  std::uint64_t triangles = 0;
  std::uint64_t face_hash = 0;  // FNV-1a 64 over the little-endian u32 face list (1.1: renumbered by first use)
  bool operator==(const ControlFingerprint& o) const {
    return vertices == o.vertices && triangles == o.triangles && face_hash == o.face_hash;
  }
  bool operator!=(const ControlFingerprint& o) const { return !(*this == o); }
};

struct SkinParameters {
  std::uint32_t subdivide_levels = 0;  // Loop levels applied to the control before capture
  NormalWeighting normals = NormalWeighting::kEqual;
  Direction direction = Direction::kThesis;  // used for the error heuristic; reconstruct's default
  UnmappedPolicy unmapped = UnmappedPolicy::kRemove;
  FallbackPolicy fallback = FallbackPolicy::kNone;
  std::uint8_t fallback_after = 0;  // the fallback runs after the retry with 2^fallback_after e
  double expansion = 0;          // absolute bounding-box expansion e
  std::uint32_t expansion_retries = 0;  // searches with 2e, 4e, ... for vertices left unmapped
  double alpha = -0.1, beta = 1.1;
  double max_abs_d = 0;          // absolute |d| threshold (infinity: none)
  double max_error = 0;          // absolute reconstruction-error threshold
  double max_error_relative = 0; // the same, as given: relative to the control's bbox diagonal
};

struct SkinHeader {
  std::uint16_t major = kSkinMajor, minor = kSkinMinor;
  std::uint32_t record_encoding = kSkinEncodingFloat32;
  SkinParameters params;
  ControlFingerprint control;  // after subdivision
  double control_diagonal = 0;
  double control_size = 0;  // sqrt of the surface area: a rotation-invariant length of the control
  std::uint64_t scan_vertices = 0, scan_triangles = 0, mapped_vertices = 0, kept_triangles = 0;
  double scan_diagonal = 0;
  std::uint32_t chunk_vertices = 0;  // largest VREC chunk
};

// A chunk ready to be written: built (compressed) in parallel, written in order.
struct EncodedChunk {
  std::vector<unsigned char> bytes;
};
EncodedChunk encode_vertex_chunk(std::uint64_t first, Span<const MappingRecord> records, int zstd_level = 1);
EncodedChunk encode_triangle_chunk(std::uint64_t first, Span<const VertexIndex> triangles, int zstd_level = 1);

// What a rebuild needs to fill the vertices a capture left unmapped (thesis 4.4, second course):
// their positions in the scan and, per vertex, its mapped neighbours within `radius` there.
struct HoleTable {
  double radius = 0;                      // absolute, in the scan's units
  std::vector<std::uint32_t> support;     // mapped scan vertices, ascending
  std::vector<float> support_xyz;         // 3 per support vertex: its position in the scan
  std::vector<std::uint32_t> holes;       // unmapped scan vertices, ascending
  std::vector<float> hole_xyz;            // 3 per hole
  std::vector<std::uint32_t> offsets;     // holes.size() + 1: hole k's neighbours are refs[offsets[k], offsets[k+1])
  std::vector<std::uint32_t> refs;        // positions in `support`
  bool empty() const { return holes.empty(); }
};
constexpr std::uint32_t kMaxFillNeighbours = 256;  // per unmapped vertex, in a HOLE chunk
// The bytes a HOLE chunk's payload takes (a chunk holds at most 64 MiB raw: a larger table is
// not written).
std::uint64_t hole_chunk_raw_size(const HoleTable& holes);
constexpr std::uint64_t kMaxHoleChunkRaw = std::uint64_t(1) << 26;
EncodedChunk encode_hole_chunk(const HoleTable& holes, int zstd_level = 1);

// Streams a skin to an AtomicFile. The header is written first and rewritten by finish() with
// the final counts, then the file is committed.
class SkinWriter {
 public:
  SkinWriter(const std::string& path, const SkinHeader& header);
  ~SkinWriter();
  void write(const EncodedChunk& chunk);
  void finish(const SkinHeader& final_header);
  std::uint64_t bytes_written() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct SkinChunk {
  enum class Type { kVertices, kTriangles } type = Type::kVertices;
  std::uint64_t first = 0;
  std::vector<MappingRecord> records;   // kVertices
  std::vector<VertexIndex> triangles;   // kTriangles: 3 per triangle
};

// Reads and validates a skin: every chunk's checksums, sizes, order and values (triangle ids
// below the control's count, finite parameters, scan indices in range). Throws InputError.
// A chunk as stored: framed and in order, payload not yet checked or decoded.
struct StoredChunk {
  bool vertices = false;  // VREC (else TRIS)
  std::uint32_t tag = 0;
  std::uint64_t first = 0;
  std::uint32_t count = 0, raw_size = 0, payload_crc = 0;
  std::uint64_t at = 0, payload_at = 0;  // file offsets of the chunk and of its payload
  std::vector<unsigned char> payload;
};

class SkinReader {
 public:
  explicit SkinReader(ByteSource source);
  static SkinReader open(const std::string& path) { return SkinReader(ByteSource::open_file(path)); }
  SkinReader(SkinReader&&) noexcept;
  ~SkinReader();
  const SkinHeader& header() const;
  // Next chunk in file order; false after the END! trailer (which is verified).
  bool next(SkinChunk* chunk);
  std::uint64_t file_size() const;
  // The HOLE chunk, once the reader has passed it (before the first triangle chunk); null if the
  // skin has none (yet). Its vertices are checked against the records by finish().
  const HoleTable* holes() const;

  // The same in three steps, for decoding in parallel: next_stored() frames the next chunk in
  // file order (its header checksum, order, counts and sizes; false at END!, whose counts
  // finish() checks); decode() checks its payload checksum and values and decodes it (const:
  // any thread); account() takes the decoded chunks back in file order; finish() after the
  // last. next() is next_stored + decode + account (+ finish).
  bool next_stored(StoredChunk* chunk);
  void decode(const StoredChunk& stored, SkinChunk* chunk) const;
  void account(const SkinChunk& chunk);
  void finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dermis

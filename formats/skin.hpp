// The `.skin` file, version 2.0 (1.0-1.3 still read): a 3D skin (Soon 2006, section 4.3) as a
// stream of chunks.
//
// Layout (all integers and floats little-endian):
//   header   "DRMSKIN\x1a", u16 major = 2, u16 minor = 0, u32 header size, the fields of
//            SkinHeader in declaration order (see skin.cpp: encode_header; 2.0 adds the
//            tolerance, the record grid and the vertex order after chunk_vertices), u32 CRC-32 of
//            all preceding header bytes.
//   chunks   each: u32 tag ("VREC" vertex records, "TRIS" scan triangles, "HOLE", "END!"
//            trailer), u32 encoding, u64 first index, u32 count, u32 raw size, u32 stored size,
//            u32 CRC-32 of the stored payload, u32 CRC-32 of the 32 bytes before it; then the
//            payload.
//   2.0 payloads are sections, each u32 raw size, u32 stored size and a zstd frame (none when
//   both are 0: an empty section), so that `dermis info` can say what each costs; the chunk's
//   raw and stored sizes count the 8-byte section headers too. A 2.0 chunk holds at most 2^21
//   records or triangles.
//   VREC 2   (lossless) sections: ids, u, v, d. ids: u8 mode, then one LEB128 varint per
//            record, 0 for an unmapped vertex; mode 0: zigzag(triangle - previous mapped
//            triangle in the chunk) + 1 (the previous starts at 0); mode 1: a move-to-front list
//            of the last 4 distinct triangles, 1-4 the one at that position, else
//            5 + zigzag(triangle - list[j]) * 4 + j (j < the list's length; j = 0 and list[0] = 0
//            while it is empty). The encoder writes the smaller. u, v, d: the mapped records' IEEE-754 binary32 values,
//            bit-exact, as 4 byte planes each.
//   VREC 3   (`--tolerance`) sections: ids (as above), escapes, qu, qv, qd, floats. The mapped
//            records lie on the header's grid (u = q / uv_steps, d = q * d_step, as grid_uv and
//            grid_d compute them) except the escapes: varints, the first the escape's position
//            among the chunk's mapped records, each next the gap to the previous minus one.
//            qu, qv: zigzag(q) of the others as u32 byte planes, qd: zigzag(q - the previous
//            grid record's q, 0 for the first) as u32 byte planes; |q| < 2^30. floats: the
//            escapes' binary32 u values, then their v, then their d, as 4 byte planes over
//            those 3 x escapes values.
//   TRIS 2   sections: indices, rotations. indices: u8 mode, u32 base, then meshoptimizer's
//            index codec over the chunk's 3 x count scan vertex indices minus the base
//            (mod 2^32): mode 0 its sequence codec; mode 1 its triangle codec, which may start
//            a triangle at another corner, rotations then holding one byte per triangle (0-2),
//            the corner the file's triangle starts at; mode 2 the triangle codec without
//            rotations, only in a reordered skin; mode 3 (a file whose vertex numbers jump
//            about, e.g. shuffled), instead of the base: u32 count L, u8 bits B (at most 34),
//            the chunk's vertices in order of first use as L entries of B bits (least
//            significant first; each zigzag(vertex - the previous entry's vertex - 1), the
//            previous of the first -1), then the triangle codec over their positions in that
//            list, rotations as mode 1 (mode 3 came after 2.2 without a version of its own:
//            builds before it refuse such a chunk by its mode byte, naming the byte); mode 4
//            (the file's order only; likewise without a version of its own): the base, then
//            instead of meshoptimizer's code the order-keeping codec's stream over the indices
//            minus the base (formats/skin_connectivity.hpp: u32 range, range-coded bytes), the
//            rotations section empty (the corners come out in the file's order); mode 5 (the
//            same) mode 3's vertex table, then the order-keeping codec's stream over the
//            positions in it, the rotations section empty; mode 6 (likewise) mode 3's vertex
//            table, then meshoptimizer's sequence codec over the positions in it, the rotations
//            section empty.
//   1.x      VREC 1: count records as byte planes: triangle id (u32, 0xffffffff = unmapped) as 4
//            planes, u, v, d as 4 planes each, then one flags byte per record (bit 0: mapped);
//            TRIS 1: 3 u32 vertex indices per triangle as 4 byte planes; each one zstd frame.
//   HOLE     (1.3 and 2.0, optional, at most one, after the last VREC and before the first TRIS)
//            the unmapped vertices' positions in the scan and, for each, its mapped neighbours
//            within a radius (their positions too): what thesis 4.4's second course (RBF fill)
//            needs. Payload: f64 radius, u32 support count S, u32 hole count H, S x (u32 vertex,
//            3 f32), H x (u32 vertex, 3 f32, u32 neighbour count), then the neighbours as u32
//            positions in the support list; vertices ascending. One zstd frame, encoding 1.
//   MESH 4   (2.1, `--tolerance --reorder` along the exact direction; the skin's only chunk
//            before END!, first 0, count = the scan's vertices, at most 2^21, and as many
//            triangles at most) sections: capture control, Draco mesh, links, escapes.
//            capture control: u32 count C, then the control's 3 x C binary32 coordinates before
//            subdivision, its vertices in order of first use in its face list, each value's bits
//            as zigzag(bits - the previous vertex's same coordinate's bits) in 4 byte planes.
//            In a 2.4 skin it may instead be u32 count C, u64 capture_control_hash (by reference:
//            12 bytes, where a carried control takes at least 40).
//            Draco mesh: a Draco buffer (Edgebreaker) of the scan, its positions on a cube grid.
//            links: varint L, then L pairs (point, gap): the decoded point (its change from the
//            previous link's point minus one, after the first) and how far back (minus one) the
//            earlier point of the same vertex is; the other points are the skin's vertices in
//            order and the Draco faces its triangles. escapes: varints per entry, ascending
//            vertices: (vertex change minus one, or the vertex for the first) << 2 | kind (0
//            unmapped, 1 triangle, 2 exact), then for kinds 1 and 2 zigzag(triangle - the
//            previous entry's), then for kind 2 the record's binary32 u, v, d. The records of
//            the other vertices are not stored: each is the walk (kernels/mapping.hpp:
//            walk_to_point) on the capture control subdivided as the header says, from the
//            triangle of the vertex's latest mapped neighbour before it in the skin's
//            triangles (else the previous mapped vertex's); see engine/skin/mesh_records.hpp.
//   MESH 5   (2.2, `--codec positions`, and `--tolerance` in the file's order; exact direction;
//            the same place and counts as MESH 4) sections: capture control (as MESH 4),
//            connectivity, rotations, links, position bit lengths, position bits, escapes (as
//            MESH 4). connectivity: in the file's order a TRIS 2 indices section (rotations as
//            TRIS 2's, links empty); reordered, a Draco buffer of the triangles alone (every
//            position 0; links as MESH 4, rotations empty). position bit lengths: with a
//            tolerance first the grid's origin (3 binary32; its step is the header's d step),
//            then one byte per coordinate in 3 planes (x, y, z): the bit length of the residual's
//            zigzag; position bits: the bits below each residual's leading one, least significant
//            first, vertex by vertex (formats/skin_positions.hpp); in a 2.3 skin a bit length
//            may instead be a match class 64 + j (j < 16, no bits): the coordinate is the j-th
//            near value on that axis (a lattice scan's shared coordinates): first the distinct
//            values of the vertices before it in its triangles, then the other distinct values
//            of the vertices before it in theirs, each group ranked by distance to the
//            prediction, then by value (at most 64 near vertices, as met: the vertex's triangles
//            in triangle order, corners in order, then each first-ring vertex's likewise). In a
//            2.4 skin the bit lengths section ends with a mode byte: 0, the bytes per coordinate
//            as above; 1, instead of them u32 size S and S bytes of range_code_classes
//            (formats/skin_positions.hpp). Between them and the mode, the lattice
//            tables: for x, y, z a varint count L, then L
//            ascending values as varints, the first zigzag(value), each next its change from
//            the previous minus one; and a bit length may be a lattice class 96 + j (j < 8, no
//            bits): the coordinate is the j-th of its axis's table values by distance to the
//            prediction (then by value), tried before the near values. The values: each coordinate's
//            binary32 bits in the order of the values (lossless) or its grid step count (0 to
//            2^30). The records are resolved as engine/skin/mesh_records.hpp says: in blocks of
//            2^15 vertices, walks from a neighbour before the vertex in its block (else from the
//            seed grid), the sequential heuristics around the walk's triangle, lossless records
//            polished as the capture polished them.
//   END!     u64 scan vertices, scan triangles, mapped vertices, kept triangles (must match the
//            header; a file without it is truncated).
// All VREC chunks come first, in vertex order, then all TRIS chunks in triangle order (a 2.1 or
// 2.2 skin: its MESH chunk alone).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "formats/byte_source.hpp"
#include "kernels/mapping.hpp"
#include "kernels/normals.hpp"

namespace dermis {

constexpr std::uint16_t kSkinMajor = 2;
// 1.1: the control's face hash is that of the control before subdivision, its face list
// renumbered by first use, followed by the level count (1.0: the subdivided face list as listed).
// 1.2: the byte after the unmapped policy (reserved, 0, before) records the fallback: low nibble
// the policy (0 none, 1 nearest), high nibble the retry it follows (fallback_after).
// 1.3: the optional HOLE chunk.
// 2.0: sectioned chunks, VREC 2 (lossless) or 3 (on a grid), TRIS 2 (meshoptimizer), the
// tolerance, grid and vertex order in the header.
// 2.1: record encoding 4, the MESH chunk (formats/skin_mesh.hpp); 2.1 is written only for it.
// 2.2: record encoding 5, a MESH chunk of the scan's exact positions (formats/skin_positions.hpp);
// 2.2 is written only for it.
// 2.3: the same, its positions with match classes (written when they make the chunk smaller,
// else 2.2).
// 2.4: record encoding 5's positions with lattice tables (formats/skin_positions.hpp), match
// classes allowed as in 2.3; written for every skin of positions. A MESH chunk (encoding 4 or 5)
// of a 2.4 skin may hold its capture control by reference (`parameterize --capture-control
// reference`, a 12-byte section): the decoder takes the positions from the control it is given,
// or from `reconstruct --capture-control FILE`; encoding 4 is written as 2.4 only then, else 2.1.
constexpr std::uint16_t kSkinMinor = 0;
constexpr std::uint32_t kSkinEncodingFloat32 = 1;  // 1.x records and triangles; HOLE chunks
constexpr std::uint32_t kSkinEncodingLossless = 2;  // 2.0 records: delta ids, binary32 planes
constexpr std::uint32_t kSkinEncodingGrid = 3;      // 2.0 records: on the tolerance's grid
constexpr std::uint32_t kSkinEncodingMeshopt = 2;   // 2.0 triangles
constexpr std::uint32_t kSkinEncodingMesh = 4;      // 2.1 (`--tolerance --reorder`): one MESH chunk, the scan through Draco
constexpr std::uint32_t kSkinEncodingPositions = 5;  // 2.2 (`--codec positions`): one MESH chunk, the scan's exact positions
// Record encodings whose one MESH chunk holds the scan's positions, the records resolved on the capture control.
inline bool mesh_encoding(std::uint32_t e) { return e == kSkinEncodingMesh || e == kSkinEncodingPositions; }
// A capture control's identity in a 2.4 skin that stores it by reference: FNV-1a 64 over its
// positions before subdivision in order of first use (3 binary32 a vertex, little-endian).
std::uint64_t capture_control_hash(Span<const float> control_xyz);

// The grid a `--tolerance` skin's records lie on (uv_steps 0: none, lossless).
struct RecordGrid {
  std::uint32_t uv_steps = 0;  // u = q / uv_steps
  double d_step = 0;           // d = q * d_step
  bool operator==(const RecordGrid& o) const { return uv_steps == o.uv_steps && d_step == o.d_step; }
};
constexpr std::int64_t kMaxGridValue = std::int64_t(1) << 30;
// Skin 2.2 with a tolerance: a position on the cube grid of `step` from `origin`, q in [0, 2^30].
constexpr std::int64_t kMaxPositionGrid = std::int64_t(1) << 30;
inline float grid_position(float origin, double step, std::int64_t q) { return static_cast<float>(double(origin) + double(q) * step); }
// A grid value as every encoder and decoder computes it.
inline float grid_uv(const RecordGrid& g, std::int64_t q) { return static_cast<float>(double(q) / double(g.uv_steps)); }
inline float grid_d(const RecordGrid& g, std::int64_t q) { return static_cast<float>(double(q) * g.d_step); }
// The record snapped to the grid (nearest values); false when a value is out of the grid's range.
bool snap_to_grid(const RecordGrid& g, const MappingRecord& r, MappingRecord* snapped);
// Whether a mapped record's u, v and d are grid values (bit for bit), with their integers.
bool on_grid(const RecordGrid& g, const MappingRecord& r, std::int64_t q[3]);

// Whether the rebuild follows the scan file's vertex and triangle order or the codec's.
enum class VertexOrder : std::uint8_t { kFile = 0, kReordered = 1 };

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
  std::uint32_t record_encoding = kSkinEncodingLossless;
  SkinParameters params;
  ControlFingerprint control;  // after subdivision
  double control_diagonal = 0;
  double control_size = 0;  // sqrt of the surface area: a rotation-invariant length of the control
  std::uint64_t scan_vertices = 0, scan_triangles = 0, mapped_vertices = 0, kept_triangles = 0;
  double scan_diagonal = 0;
  std::uint32_t chunk_vertices = 0;  // largest VREC chunk
  // 2.0: 0 for a lossless skin, else the `--tolerance` (relative to scan_diagonal) every vertex
  // rebuilt on the unmodified control keeps to, and the grid it chose.
  double tolerance_relative = 0;
  double tolerance = 0;  // absolute: the guarantee, tolerance_relative * scan_diagonal
  RecordGrid grid;
  VertexOrder order = VertexOrder::kFile;
  bool since(std::uint16_t maj, std::uint16_t min) const { return major > maj || (major == maj && minor >= min); }
};

// A chunk ready to be written: built (compressed) in parallel, written in order.
struct EncodedChunk {
  std::vector<unsigned char> bytes;
};
// Records on `grid` (uv_steps > 0) are encoded as VREC 3, those off it as its escapes; without a
// grid, VREC 2. `escapes`, when given, receives how many mapped records were off the grid.
EncodedChunk encode_vertex_chunk(std::uint64_t first, Span<const MappingRecord> records, int zstd_level = 1,
                                 const RecordGrid& grid = RecordGrid{}, std::uint64_t* escapes = nullptr);
// `keep_corners` false (a reordered skin only) lets the codec start a triangle at another corner.
EncodedChunk encode_triangle_chunk(std::uint64_t first, Span<const VertexIndex> triangles, int zstd_level = 1,
                                   bool keep_corners = true);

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

// Stored bytes by section, summed over a skin's chunks (dermis info).
enum SkinSection : int {
  kSectionIds, kSectionU, kSectionV, kSectionD, kSectionEscapes, kSectionQu, kSectionQv, kSectionQd, kSectionEscaped,
  kSectionIndices, kSectionRotations, kSectionRecords1, kSectionTriangles1, kSectionHoles, kSectionCaptureControl, kSectionDraco,
  kSectionLinks, kSectionMeshEscapes, kSectionPositionLengths, kSectionPositionBits, kSectionFraming, kSectionCount
};
const char* section_name(int section);

// A vertex of a MESH chunk whose record the decoder's walk does not give (skin_mesh.hpp).
struct MeshEscape {
  enum Kind : std::uint8_t { kUnmapped = 0, kTriangle = 1, kExact = 2 };
  std::uint32_t vertex = 0;  // among the chunk's vertices, ascending
  Kind kind = kUnmapped;
  TriangleIndex triangle = kNoTriangle;  // kTriangle, kExact: the record's triangle
  float u = 0, v = 0, d = 0;             // kExact: the record, bit for bit
};

struct SkinChunk {
  // kMesh (2.1, 2.2): the scan's vertices (positions) and triangles together; its records are
  // resolved against the capture control (engine/skin/mesh_records.hpp), `records` is empty.
  enum class Type { kVertices, kTriangles, kMesh } type = Type::kVertices;
  std::uint64_t first = 0;
  std::uint64_t at = 0;  // the chunk's byte in the file (for errors found after decoding)
  std::uint64_t section_bytes[kSectionCount] = {};  // stored bytes of this chunk by section
  std::uint64_t escapes = 0;                         // VREC 3: mapped records off the grid
  int triangle_mode = -1;               // TRIS 2 and MESH 5 in the file's order: the indices' mode (0-3)
  std::vector<MappingRecord> records;   // kVertices
  std::vector<VertexIndex> triangles;   // kTriangles, kMesh: 3 per triangle
  std::vector<float> mesh_xyz;              // kMesh: each vertex's position on the tolerance's grid
  std::vector<MeshEscape> mesh_escapes;     // kMesh
  std::vector<float> capture_control_xyz;   // kMesh: the capture control before subdivision (empty when referenced)
  // kMesh in a 2.4 skin: the capture control by reference, its vertex count and
  // capture_control_hash; the positions come from the control the decoder is given.
  bool capture_control_referenced = false;
  std::uint32_t capture_control_vertices = 0;
  std::uint64_t capture_control_hash = 0;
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
  // Stored bytes by section (SkinSection) of the chunks accounted so far, framing included.
  const std::uint64_t* section_bytes() const;
  // Mapped records off the grid, in a VREC 3 skin, accounted so far.
  std::uint64_t escapes() const;
  // Triangle sections accounted so far by their indices' mode (kTriangleModes entries: 0
  // sequence codec, 1 triangle codec and rotations, 2 triangle codec reordered, 3 the chunk's
  // vertices by first use, 4 the order-keeping codec, 5 the order-keeping codec over the chunk's
  // vertices by first use, 6 the sequence codec over them).
  static constexpr int kTriangleModes = 7;
  const std::uint64_t* triangle_modes() const;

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
  void decode_v2(const StoredChunk& stored, SkinChunk* chunk) const;
  void decode_mesh(const StoredChunk& stored, const std::vector<unsigned char>* sections, SkinChunk* chunk) const;
  int decode_triangle_sections(const std::vector<unsigned char>& indices, const std::vector<unsigned char>& rotations, std::size_t n,
                                std::uint64_t first, std::uint64_t payload_at, std::vector<VertexIndex>* triangles) const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dermis

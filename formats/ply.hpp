// PLY (Turk 1994) reader and writer.
//
// Reader: ascii, binary_little_endian and binary_big_endian; any property order; every scalar
// type (char/int8 ... double/float64); float or double coordinates; uchar/char/ushort/short/
// uint/int list counts; extra properties and extra elements skipped; `face` lists (polygons
// fan-triangulated: (v0, vi, vi+1)) and `tristrips` (-1 restarts; strip triangles with a
// repeated index, the joins, are dropped). The body is read through a ByteSource window, in
// batches, so a scan need not fit in memory. Every inconsistency is an InputError naming the
// file, the byte offset (binary) or line (ascii), and the reason.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "formats/byte_source.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/types.hpp"

namespace dermis {

enum class PlyType : std::uint8_t { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };
enum class PlyFormat : std::uint8_t { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // value type (item type for lists)
  bool is_list = false;
  PlyType count_type = PlyType::kUInt8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kBinaryLittleEndian;
  std::vector<PlyElement> elements;
  std::uint64_t body_offset = 0;
  std::uint64_t header_lines = 0;
};

class PlyReader {
 public:
  // Parses the header; throws InputError.
  explicit PlyReader(ByteSource source);

  const PlyHeader& header() const { return header_; }
  std::uint64_t vertex_count() const { return vertex_count_; }
  // Triangle count when the faces are all declared triangles... unknown before reading polygons,
  // so this is the number of face/tristrip records (an upper bound is not implied).
  std::uint64_t face_records() const { return face_records_; }

  struct Sink {
    // Batches of packed xyz, in file order. `first` is the index of the batch's first vertex.
    std::function<void(const float* xyz, std::size_t count, std::uint64_t first)> vertices;
    // Batches of triangles (3 indices each), in file order, after triangulation.
    std::function<void(const VertexIndex* triangles, std::size_t count)> triangles;
  };
  // Reads the whole body once, in file order. Throws InputError.
  void read(const Sink& sink, std::size_t batch = 65536);

  // Pull interface: the next batch of at most `max_records` vertex or face records, in file
  // order (other elements are skipped). Returns false at the end of the body.
  struct Batch {
    enum class Kind { kVertices, kTriangles } kind = Kind::kVertices;
    std::uint64_t first = 0;               // index of the first record in its element
    std::vector<float> xyz;                // kVertices: packed positions
    std::vector<VertexIndex> triangles;    // kTriangles: 3 per triangle, after triangulation
  };
  bool next(Batch* batch, std::size_t max_records);
  // Which elements next() returns (the others are skipped): a PLY with its faces first streams
  // through two readers over the same file, one for the vertices and then one for the faces.
  void select(bool vertices, bool faces) {
    want_vertices_ = vertices;
    want_faces_ = faces;
  }
  // True unless a face element precedes the vertex element (then streaming needs buffering).
  bool vertices_before_faces() const;
  std::uint64_t bytes_read() const { return src_.offset(); }
  std::uint64_t file_size() const { return src_.size(); }
  const std::string& name() const { return src_.name(); }

 private:
  std::size_t read_vertex_element(const PlyElement& e, std::size_t max_records, std::vector<float>& out);
  std::size_t read_face_element(const PlyElement& e, bool strips, std::size_t max_records, std::vector<VertexIndex>& out);
  void skip_element(const PlyElement& e);
  // After the last element: what follows must be nothing (binary) or white space (ascii).
  void check_end();

  bool want_vertices_ = true, want_faces_ = true;
  std::size_t element_ = 0;    // cursor: current element
  std::uint64_t record_ = 0;   // cursor: records of it already read
  bool end_checked_ = false;
  std::vector<std::int64_t> poly_;

  ByteSource src_;
  PlyHeader header_;
  std::uint64_t vertex_count_ = 0;
  std::uint64_t face_records_ = 0;
  std::uint64_t line_ = 0;  // ascii: current line number (1-based after reading)
};

// Reads a whole PLY mesh (convenience over PlyReader).
TriangleMesh read_ply(ByteSource source);

// Streams a binary little-endian PLY (float x, y, z; uchar-int vertex_indices) to an AtomicFile.
class PlyWriter {
 public:
  PlyWriter(const std::string& path, std::uint64_t vertices, std::uint64_t triangles,
            const std::string& comment = "");
  ~PlyWriter();
  void write_vertices(const float* xyz, std::size_t count);
  void write_triangles(const VertexIndex* triangles, std::size_t count);
  // Faces already encoded by encode_ply_faces (so that encoding can run in parallel).
  void write_encoded_triangles(const std::vector<unsigned char>& bytes, std::size_t count);
  void commit();  // throws WriteError if the counts written differ from those declared

 private:
  struct Impl;
  Impl* impl_;
};

// The binary face records PlyWriter writes for `count` triangles (13 bytes each).
void encode_ply_faces(const VertexIndex* triangles, std::size_t count, std::vector<unsigned char>* out);

// Writes a whole mesh; `ascii` selects the ascii format (for interchange and tests).
void write_ply(const std::string& path, const TriangleMesh& mesh, bool ascii = false,
               const std::string& comment = "");

const char* to_string(PlyType t);

}  // namespace dermis

// Wavefront OBJ reader: `v x y z [w]` (w ignored), `vt`/`vn` ignored, faces `f` with v, v/vt,
// v//vn and v/vt/vn forms, negative (relative) indices, polygons fan-triangulated; other
// statements (o, g, s, usemtl, mtllib, l, p) are skipped. Errors name the line.
#pragma once

#include "formats/byte_source.hpp"
#include "formats/ply.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh read_obj(ByteSource source);

// The OBJ body in batches, in file order: runs of `v` statements as vertex batches and runs of
// `f` statements as triangle batches (faces refer to the vertices read before them).
class ObjReader {
 public:
  using Batch = PlyReader::Batch;
  // `vertices`: the file's vertex count when known (scan_obj_layout), so that a vertex after the
  // faces is an error (a stream cannot take it); 0: any order, as read_obj.
  explicit ObjReader(ByteSource source, std::uint64_t vertices = 0);
  // The next batch of at most max_records statements; false at the end (InputError when the
  // file has no vertex at all).
  bool next(Batch* batch, std::size_t max_records);
  std::uint64_t bytes_read() const { return src_.offset(); }
  std::uint64_t file_size() const { return src_.size(); }

 private:
  ByteSource src_;
  std::uint64_t vertices_ = 0, read_vertices_ = 0, read_faces_ = 0, line_ = 0;
  std::vector<std::int64_t> poly_;
  std::string held_line_;
  std::string_view held_;
  bool have_line_ = false;
};

// What a stream needs to know first: the vertex count, and whether every vertex comes before
// the first face (a quick pass over the lines' first characters).
struct ObjLayout {
  std::uint64_t vertices = 0;
  bool vertices_before_faces = true;
};
ObjLayout scan_obj_layout(ByteSource source);
void write_obj(const std::string& path, const TriangleMesh& mesh);

}  // namespace dermis

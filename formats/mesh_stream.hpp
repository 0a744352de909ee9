// A scan read in batches, all its vertices first and then its triangles, whatever its format:
// the form the capture consumes (engine/skin/parameterize.cpp).
//   PLY: streamed; with its faces before its vertices, through two readers over the file (the
//        vertices, then the faces), so nothing is buffered.
//   OBJ: streamed when every `v` comes before the first `f` (a quick first pass counts them);
//        otherwise loaded whole.
//   STL (welded: no vertex list to stream) and DRC: loaded whole, as read_valid_mesh.
// Every batch is validated as the file is (indices in range, finite coordinates).
#pragma once

#include <memory>
#include <string>

#include "formats/ply.hpp"

namespace dermis {

class MeshStream {
 public:
  using Batch = PlyReader::Batch;
  // Opens `path` (InputError on a bad file). `given`: the mesh already in memory (validated by
  // the caller, not copied; it must outlive the stream), cut into batches.
  static std::unique_ptr<MeshStream> open(const std::string& path, const TriangleMesh* given = nullptr);
  virtual ~MeshStream() = default;
  virtual std::uint64_t vertex_count() const = 0;
  // The next batch of at most max_records: every vertex batch, then every triangle batch.
  virtual bool next(Batch* batch, std::size_t max_records) = 0;
  virtual double fraction() const = 0;  // of the input consumed, for progress
  virtual bool streamed() const = 0;    // false: the mesh was loaded whole
};

}  // namespace dermis

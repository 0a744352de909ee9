// MeshStream: PLY (one or two readers), OBJ (after a counting pass), or a mesh in memory.
#include "formats/mesh_stream.hpp"

#include <algorithm>

#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/obj.hpp"

namespace dermis {

namespace {

class PlyStream final : public MeshStream {
 public:
  explicit PlyStream(const std::string& path) : path_(path), reader_(ByteSource::open_file(path)) {
    faces_first_ = !reader_.vertices_before_faces();
    if (faces_first_) reader_.select(true, false);
  }
  std::uint64_t vertex_count() const override { return reader_.vertex_count(); }
  bool next(Batch* b, std::size_t max) override {
    if (!faces_) {
      if (reader_.next(b, max)) return true;
      if (!faces_first_) return false;
      // The faces, from the start of the file again, the vertices skipped.
      faces_ = std::make_unique<PlyReader>(ByteSource::open_file(path_));
      faces_->select(false, true);
    }
    return faces_->next(b, max);
  }
  double fraction() const override {
    const double size = double(std::max<std::uint64_t>(1, reader_.file_size()));
    if (!faces_first_) return double(reader_.bytes_read()) / size;
    return 0.5 * (double(reader_.bytes_read()) + (faces_ ? double(faces_->bytes_read()) : 0.0)) / size;
  }
  bool streamed() const override { return true; }

 private:
  std::string path_;
  PlyReader reader_;
  std::unique_ptr<PlyReader> faces_;
  bool faces_first_ = false;
};

class ObjStream final : public MeshStream {
 public:
  ObjStream(const std::string& path, std::uint64_t vertices) : vertices_(vertices), reader_(ByteSource::open_file(path), vertices) {}
  std::uint64_t vertex_count() const override { return vertices_; }
  bool next(Batch* b, std::size_t max) override { return reader_.next(b, max); }
  double fraction() const override { return double(reader_.bytes_read()) / double(std::max<std::uint64_t>(1, reader_.file_size())); }
  bool streamed() const override { return true; }

 private:
  std::uint64_t vertices_;
  ObjReader reader_;
};

class MemoryStream final : public MeshStream {
 public:
  explicit MemoryStream(const TriangleMesh* m) : mem_(m) {}
  explicit MemoryStream(TriangleMesh owned) : owned_(std::move(owned)), mem_(&owned_) {}
  std::uint64_t vertex_count() const override { return mem_->vertex_count(); }
  bool next(Batch* b, std::size_t max) override {
    if (pos_v_ < mem_->vertex_count()) {
      const std::size_t n = std::min(max, mem_->vertex_count() - pos_v_);
      b->kind = Batch::Kind::kVertices;
      b->first = pos_v_;
      b->xyz.assign(mem_->xyz.begin() + 3 * pos_v_, mem_->xyz.begin() + 3 * (pos_v_ + n));
      pos_v_ += n;
      return true;
    }
    if (pos_t_ < mem_->triangle_count()) {
      const std::size_t n = std::min(max, mem_->triangle_count() - pos_t_);
      b->kind = Batch::Kind::kTriangles;
      b->first = pos_t_;
      b->triangles.assign(mem_->triangles.begin() + 3 * pos_t_, mem_->triangles.begin() + 3 * (pos_t_ + n));
      pos_t_ += n;
      return true;
    }
    return false;
  }
  double fraction() const override {
    return double(pos_v_ + pos_t_) / double(std::max<std::size_t>(1, mem_->vertex_count() + mem_->triangle_count()));
  }
  bool streamed() const override { return false; }

 private:
  TriangleMesh owned_;
  const TriangleMesh* mem_;
  std::size_t pos_v_ = 0, pos_t_ = 0;
};

}  // namespace

std::unique_ptr<MeshStream> MeshStream::open(const std::string& path, const TriangleMesh* given) {
  if (given) return std::make_unique<MemoryStream>(given);
  switch (detect_mesh_format(path)) {
    case MeshFormat::kPly:
      return std::make_unique<PlyStream>(path);
    case MeshFormat::kObj: {
      const ObjLayout l = scan_obj_layout(ByteSource::open_file(path));
      if (l.vertices_before_faces && l.vertices > 0) return std::make_unique<ObjStream>(path, l.vertices);
      break;
    }
    default:
      break;
  }
  return std::make_unique<MemoryStream>(read_valid_mesh(path));
}

}  // namespace dermis

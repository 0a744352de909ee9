// Wavefront OBJ reader and writer.
#include "formats/obj.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis {


ObjReader::ObjReader(ByteSource source, std::uint64_t vertices) : src_(std::move(source)), vertices_(vertices) {
  if (src_.size() == 0) throw InputError(src_.name(), at_byte(0), "empty file");
}

bool ObjReader::next(Batch* b, std::size_t max_records) {
  const std::string& file = src_.name();
  b->xyz.clear();
  b->triangles.clear();
  bool vertices = false, faces = false;
  std::size_t records = 0;
  std::string_view line;
  while (records < max_records) {
    // A statement of the other kind ends the batch; it is parsed first in the next one.
    if (!have_line_) {
      if (!src_.read_line(&line)) break;
      ++line_;
    } else {
      line = held_;
      have_line_ = false;
    }
    const std::size_t hash = line.find('#');
    if (hash != std::string_view::npos) line = line.substr(0, hash);
    std::string_view rest = line;
    const std::string_view kw = next_token(rest);
    if (kw.empty()) continue;
    if (kw == "v" || kw == "f") {
      const bool is_v = kw == "v";
      if ((is_v && faces) || (!is_v && vertices)) {
        held_line_.assign(line.data(), line.size());
        held_ = held_line_;
        have_line_ = true;  // (it keeps its line number: line_ is not advanced again for it)
        break;
      }
    }
    if (kw == "v") {
      double c[3];
      for (int k = 0; k < 3; ++k) {
        const std::string_view t = next_token(rest);
        if (t.empty()) throw InputError(file, at_line(line_), "vertex has fewer than 3 coordinates");
        const char* p = t.data() + (t[0] == '+' ? 1 : 0);
        const auto r = std::from_chars(p, t.data() + t.size(), c[k]);
        if (r.ec != std::errc() || r.ptr != t.data() + t.size())
          throw InputError(file, at_line(line_), "'" + std::string(t) + "' is not a number");
        if (!std::isfinite(static_cast<float>(c[k])))
          throw InputError(file, at_line(line_), "non-finite vertex coordinate '" + std::string(t) + "'");
      }
      // Anything after x y z (w, or the r g b of the vertex-colour extension) is ignored.
      if (!vertices) {
        b->kind = Batch::Kind::kVertices;
        b->first = read_vertices_;
        vertices = true;
      }
      for (int k = 0; k < 3; ++k) b->xyz.push_back(static_cast<float>(c[k]));
      ++read_vertices_;
      if (read_vertices_ >= kNoTriangle) throw InputError(file, at_line(line_), "more than 4294967294 vertices");
      if (vertices_ && read_vertices_ > vertices_) throw InputError(file, at_line(line_), "a vertex after the faces (the count read first was " + std::to_string(vertices_) + ")");
      ++records;
    } else if (kw == "f") {
      poly_.clear();
      // A face refers to the vertices read so far; when streaming, all of them come first.
      const std::int64_t nv = static_cast<std::int64_t>(read_vertices_);
      for (std::string_view t = next_token(rest); !t.empty(); t = next_token(rest)) {
        const std::string_view vi = t.substr(0, t.find('/'));
        std::int64_t x = 0;
        const auto r = std::from_chars(vi.data(), vi.data() + vi.size(), x);
        if (vi.empty() || r.ec != std::errc() || r.ptr != vi.data() + vi.size())
          throw InputError(file, at_line(line_), "bad face vertex '" + std::string(t) + "'");
        if (x == 0) throw InputError(file, at_line(line_), "face vertex index 0 (OBJ indices start at 1)");
        const std::int64_t idx = x > 0 ? x - 1 : nv + x;
        if (x < 0 && idx < 0)
          throw InputError(file, at_line(line_), "relative index " + std::to_string(x) + " points before the first vertex");
        if (x > 0 && idx >= nv)
          throw InputError(file, at_line(line_), "face vertex index " + std::to_string(x) + " refers to a vertex not yet defined (" +
                                                     std::to_string(nv) + " so far)");
        poly_.push_back(idx);
      }
      if (poly_.size() < 3)
        throw InputError(file, at_line(line_), "face has " + std::to_string(poly_.size()) + (poly_.size() == 1 ? " vertex" : " vertices") + " (at least 3 needed)");
      if (!faces) {
        b->kind = Batch::Kind::kTriangles;
        b->first = read_faces_;
        faces = true;
      }
      for (std::size_t k = 1; k + 1 < poly_.size(); ++k) {
        b->triangles.push_back(static_cast<VertexIndex>(poly_[0]));
        b->triangles.push_back(static_cast<VertexIndex>(poly_[k]));
        b->triangles.push_back(static_cast<VertexIndex>(poly_[k + 1]));
      }
      ++read_faces_;
      ++records;
    } else if (kw == "vt" || kw == "vn" || kw == "vp" || kw == "o" || kw == "g" || kw == "s" || kw == "usemtl" ||
               kw == "mtllib" || kw == "l" || kw == "p") {
      continue;
    } else {
      throw InputError(file, at_line(line_), "unknown OBJ statement '" + std::string(kw.substr(0, 40)) + "'");
    }
  }
  if (!vertices && !faces) {
    if (read_vertices_ == 0) throw InputError(file, at_line(line_), "no vertices");
    return false;
  }
  return true;
}

ObjLayout scan_obj_layout(ByteSource source) {
  ObjLayout l;
  std::string_view line;
  bool face_seen = false;
  while (source.read_line(&line)) {
    std::size_t i = 0;
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i + 1 >= line.size() || (line[i + 1] != ' ' && line[i + 1] != '\t')) continue;
    if (line[i] == 'v') {
      ++l.vertices;
      if (face_seen) l.vertices_before_faces = false;
    } else if (line[i] == 'f') {
      face_seen = true;
    }
  }
  return l;
}

TriangleMesh read_obj(ByteSource source) {
  ObjReader r(std::move(source));
  TriangleMesh m;
  ObjReader::Batch b;
  while (r.next(&b, std::size_t(1) << 16)) {
    m.xyz.insert(m.xyz.end(), b.xyz.begin(), b.xyz.end());
    m.triangles.insert(m.triangles.end(), b.triangles.begin(), b.triangles.end());
  }
  return m;
}

void write_obj(const std::string& path, const TriangleMesh& mesh) {
  std::string s;
  char line[128];
  for (std::size_t i = 0; i < mesh.vertex_count(); ++i) {
    std::snprintf(line, sizeof line, "v %.9g %.9g %.9g\n", mesh.xyz[3 * i], mesh.xyz[3 * i + 1], mesh.xyz[3 * i + 2]);
    s += line;
  }
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    std::snprintf(line, sizeof line, "f %u %u %u\n", mesh.triangles[3 * t] + 1, mesh.triangles[3 * t + 1] + 1,
                  mesh.triangles[3 * t + 2] + 1);
    s += line;
  }
  write_file_atomic(path, s);
}

}  // namespace dermis

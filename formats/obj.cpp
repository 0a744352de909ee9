// Wavefront OBJ reader and writer.
#include "formats/obj.hpp"

#include <charconv>
#include <cstdio>

#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis {


TriangleMesh read_obj(ByteSource source) {
  const std::string file = source.name();
  if (source.size() == 0) throw InputError(file, at_byte(0), "empty file");
  TriangleMesh m;
  std::string_view line;
  std::uint64_t ln = 0;
  std::vector<std::int64_t> poly;
  while (source.read_line(&line)) {
    ++ln;
    const std::size_t hash = line.find('#');
    if (hash != std::string_view::npos) line = line.substr(0, hash);
    std::string_view rest = line;
    const std::string_view kw = next_token(rest);
    if (kw.empty()) continue;
    if (kw == "v") {
      double c[3];
      for (int k = 0; k < 3; ++k) {
        const std::string_view t = next_token(rest);
        if (t.empty()) throw InputError(file, at_line(ln), "vertex has fewer than 3 coordinates");
        const char* b = t.data() + (t[0] == '+' ? 1 : 0);
        const auto r = std::from_chars(b, t.data() + t.size(), c[k]);
        if (r.ec != std::errc() || r.ptr != t.data() + t.size())
          throw InputError(file, at_line(ln), "'" + std::string(t) + "' is not a number");
        if (!std::isfinite(static_cast<float>(c[k])))
          throw InputError(file, at_line(ln), "non-finite vertex coordinate '" + std::string(t) + "'");
      }
      // Anything after x y z (w, or the r g b of the vertex-colour extension) is ignored.
      for (int k = 0; k < 3; ++k) m.xyz.push_back(static_cast<float>(c[k]));
      if (m.vertex_count() >= kNoTriangle) throw InputError(file, at_line(ln), "more than 4294967294 vertices");
    } else if (kw == "f") {
      poly.clear();
      const std::int64_t nv = static_cast<std::int64_t>(m.vertex_count());
      for (std::string_view t = next_token(rest); !t.empty(); t = next_token(rest)) {
        const std::string_view vi = t.substr(0, t.find('/'));
        std::int64_t x = 0;
        const auto r = std::from_chars(vi.data(), vi.data() + vi.size(), x);
        if (vi.empty() || r.ec != std::errc() || r.ptr != vi.data() + vi.size())
          throw InputError(file, at_line(ln), "bad face vertex '" + std::string(t) + "'");
        if (x == 0) throw InputError(file, at_line(ln), "face vertex index 0 (OBJ indices start at 1)");
        const std::int64_t idx = x > 0 ? x - 1 : nv + x;
        if (x < 0 && idx < 0)
          throw InputError(file, at_line(ln), "relative index " + std::to_string(x) + " points before the first vertex");
        if (x > 0 && idx >= nv)
          throw InputError(file, at_line(ln), "face vertex index " + std::to_string(x) + " refers to a vertex not yet defined (" +
                                                  std::to_string(nv) + " so far)");
        poly.push_back(idx);
      }
      if (poly.size() < 3)
        throw InputError(file, at_line(ln), "face has " + std::to_string(poly.size()) + " vertices (at least 3 needed)");
      for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
        m.triangles.push_back(static_cast<VertexIndex>(poly[0]));
        m.triangles.push_back(static_cast<VertexIndex>(poly[k]));
        m.triangles.push_back(static_cast<VertexIndex>(poly[k + 1]));
      }
    } else if (kw == "vt" || kw == "vn" || kw == "vp" || kw == "o" || kw == "g" || kw == "s" || kw == "usemtl" ||
               kw == "mtllib" || kw == "l" || kw == "p") {
      continue;
    } else {
      throw InputError(file, at_line(ln), "unknown OBJ statement '" + std::string(kw.substr(0, 40)) + "'");
    }
  }
  if (m.vertex_count() == 0) throw InputError(file, at_line(ln), "no vertices");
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

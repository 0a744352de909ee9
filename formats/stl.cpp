// STL reader (ascii and binary, welded).
#include "formats/stl.hpp"

#include <charconv>
#include <cstdio>
#include <cstring>
#include <vector>

#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis {

namespace {

// Welds corners with equal coordinates (-0 == +0) into one vertex, numbered by first use. The
// table is open addressing over the vertex indices themselves (the keys are read back from the
// vertex list): 4 bytes per slot, at most half full, so about 8 bytes per welded vertex, 4 per
// triangle, beyond the welded mesh itself.
struct Welder {
  TriangleMesh mesh;
  std::vector<std::uint32_t> slots = std::vector<std::uint32_t>(1024, 0);  // vertex index + 1; 0: empty
  static std::size_t hash(const float* k) {
    std::uint32_t b[3];
    std::memcpy(b, k, 12);
    std::uint64_t h = (std::uint64_t(b[0]) * 0x9E3779B97F4A7C15ull) ^ (std::uint64_t(b[1]) * 0xC2B2AE3D27D4EB4Full) ^
                      (std::uint64_t(b[2]) * 0x165667B19E3779F9ull);
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
  void grow() {
    std::vector<std::uint32_t> bigger(slots.size() * 2, 0);
    const std::size_t mask = bigger.size() - 1;
    for (std::uint32_t s : slots) {
      if (!s) continue;
      std::size_t i = hash(&mesh.xyz[3 * std::size_t(s - 1)]) & mask;
      while (bigger[i]) i = (i + 1) & mask;
      bigger[i] = s;
    }
    slots.swap(bigger);
  }
  void add(const float p[3]) {
    const float k[3] = {p[0] == 0 ? 0.0f : p[0], p[1] == 0 ? 0.0f : p[1], p[2] == 0 ? 0.0f : p[2]};  // -0 == +0
    const std::size_t mask = slots.size() - 1;
    std::size_t i = hash(k) & mask;
    for (; slots[i]; i = (i + 1) & mask) {
      const float* q = &mesh.xyz[3 * std::size_t(slots[i] - 1)];
      if (std::memcmp(q, k, 12) == 0) {
        mesh.triangles.push_back(slots[i] - 1);
        return;
      }
    }
    const VertexIndex v = static_cast<VertexIndex>(mesh.vertex_count());
    mesh.xyz.insert(mesh.xyz.end(), k, k + 3);
    slots[i] = v + 1;
    mesh.triangles.push_back(v);
    if (2 * std::size_t(v + 1) > slots.size()) grow();
  }
};
}  // namespace

TriangleMesh read_stl(ByteSource src) {
  const std::string file = src.name();
  const std::uint64_t size = src.size();
  if (size == 0) throw InputError(file, at_byte(0), "empty file");
  Welder w;
  if (size >= 84) {
    const unsigned char* h = src.need(84, "STL header");
    std::uint32_t n;
    std::memcpy(&n, h + 80, 4);
    const bool starts_solid = std::memcmp(h, "solid", 5) == 0;
    if (size == 84 + 50 * std::uint64_t(n)) {
      src.consume(84);
      w.mesh.xyz.reserve(3 * std::size_t(n) / 2);
      for (std::uint32_t t = 0; t < n; ++t) {
        const std::uint64_t at = src.offset();
        const unsigned char* p = src.need(50, "STL facet");
        for (int k = 0; k < 3; ++k) {
          float v[3];
          std::memcpy(v, p + 12 + 12 * k, 12);
          for (float c : v)
            if (!std::isfinite(c)) throw InputError(file, at_byte(at), "facet " + std::to_string(t) + " has a non-finite coordinate");
          w.add(v);
        }
        src.consume(50);
      }
      return std::move(w.mesh);
    }
    if (!starts_solid)
      throw InputError(file, at_byte(80),
                       "binary STL header declares " + std::to_string(n) + " triangles (" + std::to_string(84 + 50 * std::uint64_t(n)) +
                           " bytes) but the file has " + std::to_string(size) + " bytes");
  } else {
    const std::string_view head = src.peek(5);
    if (head != "solid") throw InputError(file, at_byte(0), "too short for a binary STL (" + std::to_string(size) + " bytes) and not an ascii STL");
  }
  std::string_view line;
  std::uint64_t ln = 0;
  int corner = 0;
  bool in_loop = false;
  while (src.read_line(&line)) {
    ++ln;
    std::string_view rest = line;
    const std::string_view kw = next_token(rest);
    if (kw.empty() || kw == "solid" || kw == "endsolid" || kw == "facet" || kw == "endfacet") continue;
    if (kw == "outer") { in_loop = true; corner = 0; continue; }
    if (kw == "endloop") {
      if (corner != 3) throw InputError(file, at_line(ln), "facet loop has " + std::to_string(corner) + " vertices (3 needed)");
      in_loop = false;
      continue;
    }
    if (kw == "vertex") {
      if (!in_loop || corner >= 3) throw InputError(file, at_line(ln), "vertex outside a 3-vertex facet loop");
      float v[3];
      for (int k = 0; k < 3; ++k) {
        const std::string_view t = next_token(rest);
        double d;
        const auto r = std::from_chars(t.data(), t.data() + t.size(), d);
        if (t.empty() || r.ec != std::errc() || r.ptr != t.data() + t.size())
          throw InputError(file, at_line(ln), "bad vertex coordinate '" + std::string(t) + "'");
        v[k] = static_cast<float>(d);
        if (!std::isfinite(v[k])) throw InputError(file, at_line(ln), "non-finite vertex coordinate");
      }
      if (!next_token(rest).empty()) throw InputError(file, at_line(ln), "too many values on a vertex line");
      w.add(v);
      ++corner;
      continue;
    }
    throw InputError(file, at_line(ln), "unexpected ascii STL line '" + std::string(line.substr(0, 60)) + "'");
  }
  if (in_loop) throw InputError(file, at_line(ln), "file ends inside a facet");
  if (w.mesh.triangles.empty()) throw InputError(file, at_line(ln), "no facets");
  return std::move(w.mesh);
}

void write_stl(const std::string& path, const TriangleMesh& mesh) {
  AtomicFile f(path);
  char header[80] = {};
  std::snprintf(header, sizeof header, "binary STL written by dermis");
  f.write(header, sizeof header);
  const std::uint32_t n = static_cast<std::uint32_t>(mesh.triangle_count());
  f.write(&n, 4);
  std::vector<char> buf;
  buf.reserve(50 * 4096);
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    const float* X = mesh.xyz.data();
    const VertexIndex* c = mesh.triangles.data() + 3 * t;
    const Vec3 a = load3(X, c[0]), b = load3(X, c[1]), d = load3(X, c[2]);
    const Vec3 nrm = normalized(cross(b - a, d - a));
    float rec[12] = {float(nrm.x), float(nrm.y), float(nrm.z)};
    for (int k = 0; k < 3; ++k) std::memcpy(rec + 3 + 3 * k, X + 3 * std::size_t(c[k]), 12);
    const std::uint16_t attr = 0;
    const char* r = reinterpret_cast<const char*>(rec);
    buf.insert(buf.end(), r, r + 48);
    buf.insert(buf.end(), reinterpret_cast<const char*>(&attr), reinterpret_cast<const char*>(&attr) + 2);
    if (buf.size() >= 50 * 4096) {
      f.write(buf.data(), buf.size());
      buf.clear();
    }
  }
  f.write(buf.data(), buf.size());
  f.commit();
}

}  // namespace dermis

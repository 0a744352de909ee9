// Skin 2.0 (issue 12): the lossless records re-encode to the same bytes, --tolerance keeps every
// vertex within T, --reorder keeps every vertex and triangle, and damaged v2 chunks are refused
// naming the byte.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <numeric>
#include <random>

#include <meshoptimizer.h>
#include <zstd.h>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/spatial/compare.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "formats/skin_mesh.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

struct Decoded {
  SkinHeader header;
  std::vector<std::uint64_t> firsts;  // of the vertex chunks
  std::vector<MappingRecord> records;
  std::vector<VertexIndex> triangles;
  std::vector<std::uint64_t> triangle_firsts;
  std::uint64_t sections[kSectionCount] = {};
  std::uint64_t mesh_vertices = 0;  // a 2.1 skin's MESH chunk
};

Decoded decode(const std::string& path) {
  Decoded d;
  SkinReader r = SkinReader::open(path);
  d.header = r.header();
  SkinChunk c;
  while (r.next(&c)) {
    if (c.type == SkinChunk::Type::kMesh) {
      d.mesh_vertices += c.mesh_xyz.size() / 3;
      d.triangles.insert(d.triangles.end(), c.triangles.begin(), c.triangles.end());
    } else if (c.type == SkinChunk::Type::kVertices) {
      d.firsts.push_back(c.first);
      d.records.insert(d.records.end(), c.records.begin(), c.records.end());
    } else {
      d.triangle_firsts.push_back(c.first);
      d.triangles.insert(d.triangles.end(), c.triangles.begin(), c.triangles.end());
    }
  }
  std::copy(r.section_bytes(), r.section_bytes() + kSectionCount, d.sections);
  return d;
}

bool same_triangles(const std::vector<VertexIndex>& a, const Buffer<VertexIndex>& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
}

// Offsets of the chunk headers of a skin (after its header).
std::vector<std::size_t> chunk_offsets(const std::string& bytes) {
  std::uint32_t at;
  std::memcpy(&at, bytes.data() + 12, 4);
  std::vector<std::size_t> out;
  while (at < bytes.size()) {
    out.push_back(at);
    std::uint32_t stored;
    std::memcpy(&stored, bytes.data() + at + 24, 4);
    at += 36 + stored;
  }
  return out;
}

// A chunk whose payload was changed, with both checksums made right again: only the decoder's
// own checks can refuse it.
std::string reseal(std::string bytes, std::size_t chunk) {
  std::uint32_t stored;
  std::memcpy(&stored, bytes.data() + chunk + 24, 4);
  const std::uint32_t pc = crc32(reinterpret_cast<const unsigned char*>(bytes.data()) + chunk + 36, stored);
  std::memcpy(&bytes[chunk + 28], &pc, 4);
  const std::uint32_t hc = crc32(reinterpret_cast<const unsigned char*>(bytes.data()) + chunk, 32);
  std::memcpy(&bytes[chunk + 32], &hc, 4);
  return bytes;
}

// The chunk at `chunk` with its count moved by `delta`, both checksums made right.
std::string with_count(const std::string& bytes, std::size_t chunk, std::int64_t delta) {
  std::string b = bytes;
  std::uint32_t count;
  std::memcpy(&count, b.data() + chunk + 16, 4);
  count = static_cast<std::uint32_t>(std::int64_t(count) + delta);
  std::memcpy(&b[chunk + 16], &count, 4);
  return reseal(b, chunk);
}

struct Capture {
  std::string name, scan_path, control_path;
  TriangleMesh scan;
  double diag = 0;
};

Capture capture_of(const std::string& name, const TempDir& t) {
  Capture c;
  c.name = name;
  c.scan_path = shared_scan(name);
  c.scan = read_mesh(c.scan_path);
  c.diag = bounding_box(c.scan.xyz).diagonal();
  SimplifySettings ss;
  ss.target_triangles = c.scan.triangle_count() / 50;
  c.control_path = t.path(name + "_control.ply");
  write_ply(c.control_path, simplify_mesh(c.scan, ss));
  return c;
}

ParameterizeReport capture(const Capture& c, const std::string& out, double tolerance, bool reorder) {
  ParameterizeSettings ps;
  ps.scan_path = c.scan_path;
  ps.control_path = c.control_path;
  ps.output_path = out;
  ps.subdivide_levels = 2;
  ps.tolerance = tolerance;
  ps.reorder = reorder;
  // The 2.0 records, or with --tolerance --reorder 2.1 (`--codec draco`; test_skin_positions.cpp
  // has 2.2 and 2.3, which --tolerance takes by default in either order).
  ps.codec = reorder && tolerance > 0 ? ParameterizeSettings::Codec::kDraco : ParameterizeSettings::Codec::kRecords;
  return parameterize(ps);
}

TriangleMesh rebuild(const Capture& c, const std::string& skin, const std::string& out) {
  ReconstructSettings rs;
  rs.skin_path = skin;
  rs.control_path = c.control_path;
  rs.output_path = out;
  reconstruct(rs);
  return read_mesh(out);
}


}  // namespace

TEST_CASE("v2: lossless skins re-encode to the same bytes; --tolerance keeps every vertex within T, triangles identical; --reorder keeps every vertex and triangle", "[skin][v2][slow]") {
  TempDir t;
  for (const char* name : {"igea", "stanford_dragon_vrip", "ict_face_identity000"}) {
    INFO(name);
    const Capture c = capture_of(name, t);
    const std::string lossless = t.path("lossless.skin"), grid = t.path("grid.skin"), reordered = t.path("reordered.skin");
    const ParameterizeReport pl = capture(c, lossless, 0, false);
    REQUIRE(pl.header.mapped_vertices == c.scan.vertex_count());
    const Decoded a = decode(lossless);
    CHECK(a.header.record_encoding == kSkinEncodingLossless);
    CHECK(same_triangles(a.triangles, c.scan.triangles));

    // Lossless: the decoded records encoded again give the file's chunks byte for byte (the
    // encoder is deterministic and the decoder loses no bit).
    {
      const std::string again = t.path("again.skin");
      {
        SkinWriter w(again, a.header);
        for (std::size_t k = 0; k < a.firsts.size(); ++k) {
          const std::uint64_t b = a.firsts[k], e = k + 1 < a.firsts.size() ? a.firsts[k + 1] : a.records.size();
          w.write(encode_vertex_chunk(b, Span<const MappingRecord>(a.records.data() + b, e - b)));
        }
        for (std::size_t k = 0; k < a.triangle_firsts.size(); ++k) {
          const std::uint64_t b = a.triangle_firsts[k], e = k + 1 < a.triangle_firsts.size() ? a.triangle_firsts[k + 1] : a.triangles.size() / 3;
          w.write(encode_triangle_chunk(b, Span<const VertexIndex>(a.triangles.data() + 3 * b, 3 * (e - b))));
        }
        w.finish(a.header);
      }
      CHECK(read_file(again) == read_file(lossless));
      const Decoded b = decode(again);
      REQUIRE(b.records.size() == a.records.size());
      std::size_t differ = 0;
      for (std::size_t i = 0; i < a.records.size(); ++i) differ += !same_bits(a.records[i], b.records[i]);
      CHECK(differ == 0);
    }

    // --tolerance 1e-5: every vertex rebuilt on the unmodified control within T of the scan's.
    const double tol = 1e-5;
    const ParameterizeReport pg = capture(c, grid, tol, false);
    const Decoded g = decode(grid);
    CHECK(g.header.record_encoding == kSkinEncodingGrid);
    CHECK(g.header.tolerance == Approx(tol * c.diag).epsilon(1e-9));
    CHECK(same_triangles(g.triangles, c.scan.triangles));
    CHECK(pg.grid_max_error <= g.header.tolerance);
    const TriangleMesh out = rebuild(c, grid, t.path("grid.ply"));
    REQUIRE(out.vertex_count() == c.scan.vertex_count());
    CHECK(out.triangles == c.scan.triangles);
    double worst = 0;
    for (std::size_t i = 0; i < c.scan.vertex_count(); ++i)
      worst = std::max(worst, norm(load3(out.xyz.data(), i) - load3(c.scan.xyz.data(), i)));
    INFO("worst vertex " << worst / c.diag << " of the diagonal; bound reported " << pg.grid_max_error / c.diag);
    CHECK(worst <= tol * c.diag);
    CHECK(worst <= pg.grid_max_error * (1 + 1e-6));
    CHECK(worst > 0.05 * tol * c.diag);  // the grid is not finer than it needs to be
    CHECK(double(pg.skin_bytes) < 0.75 * double(pl.skin_bytes));

    // --reorder (with the tolerance): the scan through Draco (2.1), every vertex and triangle
    // kept, every vertex within T of its scan vertex, the triangles the scan's, and smaller again.
    const ParameterizeReport pr = capture(c, reordered, tol, true);
    const Decoded r = decode(reordered);
    CHECK(r.header.order == VertexOrder::kReordered);
    CHECK(r.header.record_encoding == kSkinEncodingMesh);
    CHECK(pr.mesh_coded);
    CHECK(r.mesh_vertices == c.scan.vertex_count());
    CHECK(r.triangles.size() == c.scan.triangles.size());
    CHECK_FALSE(same_triangles(r.triangles, c.scan.triangles));
    CHECK(double(pr.skin_bytes) < 0.5 * double(pg.skin_bytes));
    CHECK(pr.grid_max_error <= tol * c.diag);
    // Fewer than a tenth of the vertices store their triangle or record (past that the grid's
    // chunks are written); on these scans at most 3 % except the small face, whose coarse control
    // (190 triangles before Loop) has more folds.
    INFO("escapes " << pr.mesh_escapes_triangle + pr.mesh_escapes_exact);
    CHECK(pr.mesh_escapes_triangle + pr.mesh_escapes_exact <= c.scan.vertex_count() / (c.name == "ict_face_identity000" ? 10 : 33));
    const TriangleMesh ro = rebuild(c, reordered, t.path("reordered.ply"));
    REQUIRE(ro.vertex_count() == c.scan.vertex_count());
    REQUIRE(ro.triangle_count() == c.scan.triangle_count());
    {
      // Vertex for vertex (the capture reports each scan vertex's number in the skin): within T;
      // the triangles, so renumbered, are the scan's with their corners in cyclic order.
      const std::vector<std::uint32_t>& at = pr.skin_vertex_of_scan;
      REQUIRE(at.size() == c.scan.vertex_count());
      double worst_vertex = 0;
      for (std::size_t i = 0; i < at.size(); ++i)
        worst_vertex = std::max(worst_vertex, norm(load3(ro.xyz.data(), at[i]) - load3(c.scan.xyz.data(), i)));
      INFO("worst vertex " << worst_vertex / c.diag << " of the diagonal");
      CHECK(worst_vertex <= tol * c.diag);
      CHECK(worst_vertex <= pr.grid_max_error * (1 + 1e-6));
      const auto canonical = [](VertexIndex x, VertexIndex y, VertexIndex z) {
        if (y < x && y <= z) return std::array<VertexIndex, 3>{y, z, x};
        if (z < x && z < y) return std::array<VertexIndex, 3>{z, x, y};
        return std::array<VertexIndex, 3>{x, y, z};
      };
      std::vector<std::array<VertexIndex, 3>> want, got;
      for (std::size_t f = 0; f < c.scan.triangle_count(); ++f)
        want.push_back(canonical(at[c.scan.triangles[3 * f]], at[c.scan.triangles[3 * f + 1]], at[c.scan.triangles[3 * f + 2]]));
      for (std::size_t f = 0; f < ro.triangle_count(); ++f)
        got.push_back(canonical(ro.triangles[3 * f], ro.triangles[3 * f + 1], ro.triangles[3 * f + 2]));
      std::sort(want.begin(), want.end());
      std::sort(got.begin(), got.end());
      const bool same = want == got;
      CHECK(same);
    }
    {
      // The same control with its vertices numbered backwards (the skin's fingerprint holds for
      // any numbering): the capture control the chunk carries is laid on its structure, so the
      // rebuild is the same.
      TriangleMesh ctl = read_mesh(c.control_path), back;
      const std::size_t n = ctl.vertex_count();
      back.xyz.resize(ctl.xyz.size());
      for (std::size_t i = 0; i < n; ++i) std::copy_n(&ctl.xyz[3 * i], 3, &back.xyz[3 * (n - 1 - i)]);
      back.triangles.resize(ctl.triangles.size());
      for (std::size_t i = 0; i < ctl.triangles.size(); ++i) back.triangles[i] = static_cast<VertexIndex>(n - 1 - ctl.triangles[i]);
      Capture other = c;
      other.control_path = t.path("control_backwards.ply");
      write_ply(other.control_path, back);
      const TriangleMesh rb = rebuild(other, reordered, t.path("reordered_backwards.ply"));
      REQUIRE(rb.vertex_count() == ro.vertex_count());
      CHECK(rb.triangles == ro.triangles);
      double most = 0;
      for (std::size_t i = 0; i < ro.vertex_count(); ++i) most = std::max(most, norm(load3(rb.xyz.data(), i) - load3(ro.xyz.data(), i)));
      CHECK(most <= 1e-9 * c.diag);
    }
    // The same surface: the total area within 5e-5 (vertices move by up to T), every vertex of each within T of
    // the other's surface.
    const auto area = [](const TriangleMesh& m) {
      double sum = 0;
      for (std::size_t f = 0; f < m.triangle_count(); ++f) {
        const Vec3 p = load3(m.xyz.data(), m.triangles[3 * f]), q = load3(m.xyz.data(), m.triangles[3 * f + 1]),
                   w = load3(m.xyz.data(), m.triangles[3 * f + 2]);
        sum += 0.5 * norm(cross(q - p, w - p));
      }
      return sum;
    };
    CHECK(area(ro) == Approx(area(c.scan)).epsilon(5e-5));
    const CompareReport md = compare_meshes(ro, c.scan);
    CHECK(md.a_to_b.max <= tol * c.diag);
    CHECK(md.b_to_a.max <= tol * c.diag);
  }
}

TEST_CASE("v2: damaged chunks inside valid checksums, reordered chunks and a chunk claiming vertices it lacks are refused naming the byte", "[skin][v2][bad]") {
  TempDir t;
  TriangleMesh s;
  const ParameterizeSettings base = small_case(t.dir(), 150, &s);
  for (double tol : {0.0, 1e-4}) {
    INFO("tolerance " << tol);
    ParameterizeSettings ps = base;
    ps.subdivide_levels = 1;
    ps.tile_vertices = 500;
    ps.tolerance = tol;
    ps.codec = ParameterizeSettings::Codec::kRecords;  // 2.0's chunks (2.2's MESH chunk: test_skin_positions.cpp)
    parameterize(ps);
    const std::string bytes = read_file(ps.output_path);
    REQUIRE(skin_error(bytes).empty());
    const auto chunks = chunk_offsets(bytes);
    REQUIRE(chunks.size() >= 4);
    const std::size_t v0 = chunks[0], v1 = chunks[1];
    REQUIRE(bytes.compare(v0, 4, "VREC") == 0);
    REQUIRE(bytes.compare(v1, 4, "VREC") == 0);

    // Two vertex chunks swapped.
    {
      std::string b = bytes.substr(0, v0) + bytes.substr(v1, chunks[2] - v1) + bytes.substr(v0, v1 - v0) + bytes.substr(chunks[2]);
      CHECK_THAT(skin_error(b), Catch::Contains("byte " + std::to_string(v0)) && Catch::Contains("vertex chunk starts at"));
    }
    // A chunk claiming more vertices than its ids hold (count + 1, checksums right).
    {
      const std::string e = skin_error(with_count(bytes, v0, +1));
      CHECK_THAT(e, Catch::Contains("byte"));
      CHECK_FALSE(e.empty());
    }
    // One vertex fewer than its ids hold: the chunk's own error, at its byte, and the next
    // chunk's header (which now starts a vertex early) not reported first by the rebuild, whose
    // framing runs ahead of its decoding.
    {
      const std::string b = with_count(bytes, v0, -1);
      const std::string e = skin_error(b);
      CHECK_THAT(e, Catch::Contains("byte " + std::to_string(v0 + 36)));  // its payload
      write_file(t.path("fewer.skin"), b);
      ReconstructSettings rs;
      rs.skin_path = t.path("fewer.skin");
      rs.control_path = t.path("control.ply");
      rs.output_path = t.path("fewer.ply");
      std::string rebuilt;
      try {
        reconstruct(rs);
      } catch (const InputError& x) {
        rebuilt = x.what();
      }
      CHECK(rebuilt.substr(rebuilt.find(": byte")) == e.substr(e.find(": byte")));
      CHECK_FALSE(std::filesystem::exists(t.path("fewer.ply")));
    }
    // A count past the header's vertices (checksums right): the range it must lie in is named.
    {
      CHECK_THAT(skin_error(with_count(bytes, v0, 1000000)),
                 Catch::Contains("byte " + std::to_string(v0)) && Catch::Contains("out of range (1 to " + std::to_string(s.vertex_count())));
    }
    // The last triangle chunk again (before the trailer), numbered after the header's triangles.
    {
      const std::size_t last = chunks[chunks.size() - 2], end = chunks.back();
      REQUIRE(bytes.compare(last, 4, "TRIS") == 0);
      std::string extra = bytes.substr(last, end - last);
      const std::uint64_t after = s.triangle_count();
      std::memcpy(&extra[8], &after, 8);
      std::string b = bytes.substr(0, end) + reseal(extra, 0) + bytes.substr(end);
      CHECK_THAT(skin_error(b), Catch::Contains("byte " + std::to_string(end)) &&
                                    Catch::Contains("a triangle chunk after the header's " + std::to_string(s.triangle_count()) + " triangles"));
    }
    // A count a million past the chunk's bytes (the header's counts raised to match, its
    // checksum made right): refused before anything is sized from it.
    for (std::size_t chunk : {v0, chunks[chunks.size() - 2]}) {
      std::string b = bytes;
      {
        const std::size_t at = chunk == v0 ? 120 : 128;  // the header's scan vertices, or scan triangles
        std::uint64_t x;
        std::memcpy(&x, b.data() + at, 8);
        x += 1000000;
        std::memcpy(&b[at], &x, 8);
      }
      std::uint32_t header_size;
      std::memcpy(&header_size, b.data() + 12, 4);
      const std::uint32_t hcrc = crc32(reinterpret_cast<const unsigned char*>(b.data()), header_size - 4);
      std::memcpy(&b[header_size - 4], &hcrc, 4);
      b = with_count(b, chunk, 1000000);
      CHECK_THAT(skin_error(b), Catch::Contains("byte " + std::to_string(chunk)) && Catch::Contains("disagrees with its count") &&
                                    Catch::Contains(" to "));  // the range of sizes that count allows
    }
    // A count past the 2^21 a 2.x chunk holds: the cap is named.
    for (std::size_t chunk : {v0, chunks[chunks.size() - 2]}) {
      std::string b = bytes;
      const std::uint32_t over = (1u << 21) + 1;
      {
        const std::size_t at = chunk == v0 ? 120 : 128;
        std::uint64_t x;
        std::memcpy(&x, b.data() + at, 8);
        x += over;
        std::memcpy(&b[at], &x, 8);
      }
      std::uint32_t header_size;
      std::memcpy(&header_size, b.data() + 12, 4);
      const std::uint32_t hcrc = crc32(reinterpret_cast<const unsigned char*>(b.data()), header_size - 4);
      std::memcpy(&b[header_size - 4], &hcrc, 4);
      b = with_count(b, chunk, over);
      CHECK_THAT(skin_error(b), Catch::Contains("byte " + std::to_string(chunk)) && Catch::Contains("past the 2097152"));
    }
    // Damage inside the payload with the checksums made right: a section size, the ids' frame.
    for (std::size_t at : {v0 + 36, v0 + 36 + 4, v0 + 36 + 12, v0 + 36 + 20}) {
      std::string b = bytes;
      b[at] = static_cast<char>(b[at] ^ 0x5a);
      b = reseal(b, v0);
      INFO("byte " << at);
      const std::string e = skin_error(b);
      CHECK_THAT(e, Catch::Contains("byte"));
    }
    // A triangle index out of range inside a valid checksum: a triangle chunk re-encoded with
    // one index past the scan's vertices.
    {
      std::size_t tris = 0;
      for (std::size_t k : chunks)
        if (bytes.compare(k, 4, "TRIS") == 0) {
          tris = k;
          break;
        }
      REQUIRE(tris);
      std::uint32_t count;
      std::memcpy(&count, bytes.data() + tris + 16, 4);
      std::uint64_t first;
      std::memcpy(&first, bytes.data() + tris + 8, 8);
      std::vector<VertexIndex> tri(s.triangles.begin() + std::ptrdiff_t(3 * first), s.triangles.begin() + std::ptrdiff_t(3 * (first + count)));
      tri[4] = static_cast<VertexIndex>(s.vertex_count());
      const EncodedChunk bad = encode_triangle_chunk(first, tri);
      const std::size_t end = tris + 36 + [&] { std::uint32_t x; std::memcpy(&x, bytes.data() + tris + 24, 4); return x; }();
      const std::string b = bytes.substr(0, tris) + std::string(bad.bytes.begin(), bad.bytes.end()) + bytes.substr(end);
      CHECK_THAT(skin_error(b), Catch::Contains("byte " + std::to_string(tris + 36)) && Catch::Contains("refers to vertex " + std::to_string(s.vertex_count())));
    }
    // A triangle id beyond the control inside a valid checksum.
    {
      SkinReader r(ByteSource::from_bytes("x.skin", bytes));
      StoredChunk st;
      REQUIRE(r.next_stored(&st));
      SkinChunk c;
      r.decode(st, &c);
      c.records[7].triangle = static_cast<TriangleIndex>(r.header().control.triangles);
      const EncodedChunk bad = encode_vertex_chunk(0, c.records, 1, r.header().grid);
      const std::string b = std::string(bad.bytes.begin(), bad.bytes.end());
      const std::string all = bytes.substr(0, v0) + b + bytes.substr(v1);
      CHECK_THAT(skin_error(all), Catch::Contains("byte " + std::to_string(v0 + 36)) && Catch::Contains("vertex 7 refers to triangle"));
    }
    // The CLI: exit 3 naming the byte.
    {
      std::string b = bytes;
      b[v0 + 40] = static_cast<char>(b[v0 + 40] ^ 1);
      b = reseal(b, v0);
      write_file(t.path("bad.skin"), b);
      const RunResult r = run_dermis({"info", t.path("bad.skin")});
      CHECK(r.exit_code == 3);
      CHECK_THAT(r.err, Catch::Contains("bad.skin") && Catch::Contains("byte"));
    }
  }
}

namespace {
// The four sections of a MESH chunk, decompressed.
std::vector<std::string> mesh_sections(const std::string& bytes, std::size_t chunk) {
  std::vector<std::string> out;
  std::size_t at = chunk + 36;
  for (int k = 0; k < 4; ++k) {
    std::uint32_t sizes[2];
    std::memcpy(sizes, bytes.data() + at, 8);
    std::string raw(sizes[0], '\0');
    if (sizes[0]) REQUIRE(ZSTD_decompress(&raw[0], raw.size(), bytes.data() + at + 8, sizes[1]) == sizes[0]);
    out.push_back(raw);
    at += 8 + sizes[1];
  }
  return out;
}
}  // namespace

TEST_CASE("v2: a header whose settings no capture writes (NaN, negative, infinite, past the chunk cap) and an END! trailer with stray fields are refused behind valid checksums, naming the byte", "[skin][v2][bad]") {
  TempDir t;
  const ParameterizeSettings ps = small_case(t.dir(), 150);
  parameterize(ps);
  const std::string bytes = read_file(ps.output_path);
  REQUIRE(skin_error(bytes).empty());
  std::uint32_t header_size;
  std::memcpy(&header_size, bytes.data() + 12, 4);
  // The header with one field replaced, its checksum made right.
  const auto with_field = [&](std::size_t at, const void* value, std::size_t n) {
    std::string b = bytes;
    std::memcpy(&b[at], value, n);
    const std::uint32_t crc = crc32(reinterpret_cast<const unsigned char*>(b.data()), header_size - 4);
    std::memcpy(&b[header_size - 4], &crc, 4);
    return b;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity(), negative = -1;
  const struct {
    std::size_t at;
    double value;
    const char* says;
  } doubles[] = {{28, nan, "expansion e"},    {28, inf, "expansion e"},         {40, nan, "barycentric range"}, {48, -5, "barycentric range"},
                 {56, nan, "|d| threshold"},  {64, negative, "error threshold"}, {72, nan, "error threshold"},   {104, inf, "control diagonal"},
                 {112, negative, "size"},     {152, nan, "scan diagonal"}};
  for (const auto& d : doubles) {
    INFO("byte " << d.at << " = " << d.value);
    CHECK_THAT(skin_error(with_field(d.at, &d.value, 8)), Catch::Contains("byte " + std::to_string(d.at)) && Catch::Contains(d.says));
  }
  {  // counts: more mapped vertices than the scan's, more kept triangles than its triangles
    std::uint64_t scan_vertices, scan_triangles;
    std::memcpy(&scan_vertices, bytes.data() + 120, 8);
    std::memcpy(&scan_triangles, bytes.data() + 128, 8);
    const std::uint64_t mapped = scan_vertices + 1, kept = scan_triangles + 1;
    CHECK_THAT(skin_error(with_field(136, &mapped, 8)), Catch::Contains("byte 136") && Catch::Contains("mapped vertices " + std::to_string(mapped)));
    CHECK_THAT(skin_error(with_field(144, &kept, 8)), Catch::Contains("byte 144") && Catch::Contains("kept triangles " + std::to_string(kept)));
  }
  {  // a tiny negative value is printed as such (std::to_string said -0.000000)
    const double tiny = -1e-9;
    CHECK_THAT(skin_error(with_field(28, &tiny, 8)), Catch::Contains("expansion e -1e-09"));
  }
  const std::uint32_t retries = 99, chunk = 1u << 30;
  CHECK_THAT(skin_error(with_field(36, &retries, 4)), Catch::Contains("byte 36") && Catch::Contains("retries 99"));
  CHECK_THAT(skin_error(with_field(160, &chunk, 4)), Catch::Contains("byte 160") && Catch::Contains("past the 2097152"));
  // The END! trailer: encoding, first and count must be 0 (its chunk header resealed).
  const std::size_t end = chunk_offsets(bytes).back();
  REQUIRE(bytes.compare(end, 4, "END!") == 0);
  for (std::size_t field : {std::size_t(4), std::size_t(8), std::size_t(16)}) {
    std::string b = bytes;
    b[end + field] = 1;
    INFO("END! field at +" << field);
    CHECK_THAT(skin_error(reseal(b, end)), Catch::Contains("byte " + std::to_string(end)) && Catch::Contains("END! trailer's encoding, first, count"));
  }
}

TEST_CASE("v2.1: a skin coded through Draco with damage inside valid checksums is refused naming the byte, never a crash", "[skin][v2][bad]") {
  TempDir t;
  TriangleMesh s;
  ParameterizeSettings ps = small_case(t.dir(), 600, &s);
  ps.subdivide_levels = 1;
  ps.tolerance = 1e-4;
  ps.reorder = true;
  ps.codec = ParameterizeSettings::Codec::kDraco;
  const ParameterizeReport pr = parameterize(ps);
  INFO("not through Draco: " << pr.mesh_fallback);
  REQUIRE(pr.mesh_coded);
  {
    // A scan with a vertex in no triangle cannot go through Draco (it keeps only the vertices
    // of faces): the skin falls back to the grid's chunks, in meshoptimizer's order or the
    // file's, whichever is smaller (here the generated grid's own).
    TriangleMesh lone = s;
    lone.xyz.insert(lone.xyz.end(), {lone.xyz[0], lone.xyz[1], lone.xyz[2] + 0.01f});
    write_ply(t.path("lone.ply"), lone);
    ParameterizeSettings pl = ps;
    pl.scan_path = t.path("lone.ply");
    pl.output_path = t.path("lone.skin");
    const ParameterizeReport p2 = parameterize(pl);
    CHECK_FALSE(p2.mesh_coded);
    CHECK(p2.header.record_encoding == kSkinEncodingGrid);
    {
      // The default codec tries the positions first, which a lone vertex rules out too: the
      // grid's chunks, both reasons given (the stranger's trial found this refused as a point set).
      ParameterizeSettings pa = pl;
      pa.codec = ParameterizeSettings::Codec::kAuto;
      pa.output_path = t.path("lone_auto.skin");
      const ParameterizeReport p3 = parameterize(pa);
      CHECK(p3.header.record_encoding == kSkinEncodingGrid);
      CHECK(p3.header.kept_triangles == s.triangle_count());
      CHECK_THAT(p3.positions_fallback, Catch::Contains("1 vertex in no triangle"));
      CHECK_THAT(p3.mesh_fallback, Catch::Contains("1 vertex in no triangle"));
    }
    ReconstructSettings rs;
    rs.skin_path = pl.output_path;
    rs.control_path = ps.control_path;
    rs.output_path = t.path("lone_back.ply");
    const ReconstructReport rr = reconstruct(rs);
    CHECK(rr.output_vertices == s.vertex_count());
    CHECK(rr.output_triangles == s.triangle_count());
    CHECK(compare_meshes(read_mesh(rs.output_path), s).hausdorff() <= 1e-4 * bounding_box(s.xyz).diagonal());
  }
  const std::string bytes = read_file(ps.output_path);
  REQUIRE(skin_error(bytes).empty());
  const auto chunks = chunk_offsets(bytes);
  REQUIRE(chunks.size() == 2);  // MESH, END!
  const std::size_t m = chunks[0];
  REQUIRE(bytes.compare(m, 4, "MESH") == 0);
  SkinReader r(ByteSource::from_bytes("x.skin", bytes));
  StoredChunk st;
  REQUIRE(r.next_stored(&st));
  SkinChunk c;
  r.decode(st, &c);
  REQUIRE(c.type == SkinChunk::Type::kMesh);
  REQUIRE(!c.mesh_escapes.empty());
  const std::vector<std::string> sec = mesh_sections(bytes, m);
  REQUIRE(sec[2] == std::string(1, '\0'));  // no links
  const std::vector<unsigned char> draco(sec[1].begin(), sec[1].end());
  const std::uint64_t n = c.mesh_xyz.size() / 3;
  const auto with = [&](const std::vector<unsigned char>& d, const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links,
                        const std::vector<MeshEscape>& escapes) {
    const EncodedChunk e = encode_mesh_chunk(n, c.capture_control_xyz, d, links, escapes, 1);
    return bytes.substr(0, m) + std::string(e.bytes.begin(), e.bytes.end()) + bytes.substr(chunks[1]);
  };
  const std::string at = "byte " + std::to_string(m + 36);
  // Re-encoded as it was: the same bytes.
  CHECK(with(draco, {}, c.mesh_escapes) == bytes);
  {  // an escape's triangle beyond the control
    auto e = c.mesh_escapes;
    e[0].kind = MeshEscape::kTriangle;
    e[0].triangle = static_cast<TriangleIndex>(r.header().control.triangles);
    CHECK_THAT(skin_error(with(draco, {}, e)), Catch::Contains(at) && Catch::Contains("beyond the control"));
  }
  {  // an escape past the last vertex
    auto e = c.mesh_escapes;
    e.push_back({static_cast<std::uint32_t>(n + 4), MeshEscape::kUnmapped});
    CHECK_THAT(skin_error(with(draco, {}, e)), Catch::Contains(at) && Catch::Contains("names vertex"));
  }
  {  // a link the Draco mesh has no point for
    CHECK_THAT(skin_error(with(draco, {{5, 2}}, c.mesh_escapes)), Catch::Contains(at) && Catch::Contains("points"));
  }
  {  // the Draco mesh cut short, or with a byte changed: refused, or (a position changed) read
    std::vector<unsigned char> cut(draco.begin(), draco.begin() + std::ptrdiff_t(draco.size() / 2));
    CHECK_THAT(skin_error(with(cut, {}, c.mesh_escapes)), Catch::Contains(at));
    for (std::size_t k : {std::size_t(6), std::size_t(12), std::size_t(20), draco.size() / 3, draco.size() / 2, draco.size() - 3}) {
      std::vector<unsigned char> d = draco;
      d[k] ^= 0x5a;
      INFO("Draco byte " << k);
      const std::string e = skin_error(with(d, {}, c.mesh_escapes));
      CHECK((e.empty() || e.find(at) != std::string::npos));
    }
  }
  {  // the MESH tag changed to VREC (checksums right)
    std::string b = bytes;
    b.replace(m, 4, "VREC");
    CHECK_THAT(skin_error(reseal(b, m)), Catch::Contains("byte " + std::to_string(m)) && Catch::Contains("other than MESH"));
  }
  // Truncated anywhere: refused.
  for (std::size_t len : {m + 10, m + 36 + 50, bytes.size() / 2, bytes.size() - 20}) {
    INFO("cut at " << len);
    CHECK_THAT(skin_error(bytes.substr(0, len)), Catch::Contains("byte"));
  }
  // The rebuild refuses a vertex whose record no walk gives: the first vertex's escape left out
  // (it has no previous vertex to walk from). Exit 3 from the CLI, no output.
  {
    REQUIRE(c.mesh_escapes[0].vertex == 0);
    auto e = c.mesh_escapes;
    e.erase(e.begin());
    write_file(t.path("bad.skin"), with(draco, {}, e));
    ReconstructSettings rs;
    rs.skin_path = t.path("bad.skin");
    rs.control_path = t.path("control.ply");
    rs.output_path = t.path("bad.ply");
    CHECK_THROWS_WITH(reconstruct(rs), Catch::Contains("bad.skin") && Catch::Contains("vertex 0 maps on no control triangle"));
    CHECK_FALSE(std::filesystem::exists(rs.output_path));
    const RunResult x = run_dermis({"reconstruct", t.path("bad.skin"), "--control", t.path("control.ply"), "-o", t.path("bad.ply")});
    CHECK(x.exit_code == 3);
    CHECK_FALSE(std::filesystem::exists(rs.output_path));
  }
}

namespace {
// The first section of the chunk at `chunk`, decompressed.
std::string first_section(const std::string& bytes, std::size_t chunk) {
  std::uint32_t sizes[2];
  std::memcpy(sizes, bytes.data() + chunk + 36, 8);
  std::string r(sizes[0], '\0');
  REQUIRE(ZSTD_decompress(&r[0], r.size(), bytes.data() + chunk + 44, sizes[1]) == sizes[0]);
  return r;
}

// The chunk at `chunk` with section k's decompressed bytes replaced (compressed again, the
// chunk's sizes and both checksums made right).
std::string with_section(const std::string& bytes, std::size_t chunk, int k, const std::string& raw) {
  std::uint32_t stored;
  std::memcpy(&stored, bytes.data() + chunk + 24, 4);
  std::string payload;
  std::size_t at = chunk + 36;
  for (int i = 0; at < chunk + 36 + stored; ++i) {
    std::uint32_t sizes[2];
    std::memcpy(sizes, bytes.data() + at, 8);
    std::string section = bytes.substr(at, 8 + sizes[1]);
    if (i == k) {
      std::string frame(ZSTD_compressBound(raw.size()), '\0');
      frame.resize(ZSTD_compress(&frame[0], frame.size(), raw.data(), raw.size(), 1));
      const std::uint32_t s2[2] = {static_cast<std::uint32_t>(raw.size()), static_cast<std::uint32_t>(frame.size())};
      section.assign(reinterpret_cast<const char*>(s2), 8);
      section += frame;
    }
    payload += section;
    at += 8 + sizes[1];
  }
  std::string b = bytes.substr(0, chunk + 36) + payload + bytes.substr(chunk + 36 + stored);
  std::uint32_t raw_total = 0;
  for (std::size_t p = chunk + 36; p < chunk + 36 + payload.size();) {
    std::uint32_t sizes[2];
    std::memcpy(sizes, b.data() + p, 8);
    raw_total += 8 + sizes[0];
    p += 8 + sizes[1];
  }
  const auto stored2 = static_cast<std::uint32_t>(payload.size());
  std::memcpy(&b[chunk + 20], &raw_total, 4);
  std::memcpy(&b[chunk + 24], &stored2, 4);
  return reseal(b, chunk);
}
}  // namespace

TEST_CASE("v2: a vertex-shuffled scan's triangle chunks carry their vertices' table (mode 6; mode 3 as earlier builds wrote it still decodes); a damaged table is refused naming the byte", "[skin][v2][bad]") {
  TempDir t;
  const TriangleMesh s = small_scan(20000);
  const std::size_t n = s.vertex_count();
  std::vector<VertexIndex> perm(n);
  std::iota(perm.begin(), perm.end(), VertexIndex(0));
  std::shuffle(perm.begin(), perm.end(), std::mt19937_64(5));
  TriangleMesh sh;
  sh.xyz.resize(s.xyz.size());
  sh.triangles.resize(s.triangles.size());
  for (std::size_t i = 0; i < n; ++i) std::copy_n(&s.xyz[3 * i], 3, &sh.xyz[3 * std::size_t(perm[i])]);
  for (std::size_t k = 0; k < s.triangles.size(); ++k) sh.triangles[k] = perm[s.triangles[k]];
  write_ply(t.path("scan.ply"), sh);
  SimplifySettings ss;
  ss.target_triangles = 400;
  write_ply(t.path("control.ply"), simplify_mesh(s, ss));
  ParameterizeSettings ps;
  ps.scan_path = t.path("scan.ply");
  ps.control_path = t.path("control.ply");
  ps.output_path = t.path("x.skin");
  ps.subdivide_levels = 1;
  ps.codec = ParameterizeSettings::Codec::kRecords;
  parameterize(ps);
  const std::string bytes = read_file(ps.output_path);
  REQUIRE(skin_error(bytes).empty());
  CHECK(same_triangles(decode(ps.output_path).triangles, sh.triangles));
  std::size_t tris = 0;
  for (std::size_t k : chunk_offsets(bytes))
    if (bytes.compare(k, 4, "TRIS") == 0) tris = k;
  REQUIRE(tris);
  // The indices section: mode 6, u32 table count, u8 bits, the table, meshoptimizer's sequence
  // code over the positions in the table (the file's corners: no rotations).
  const std::string raw = first_section(bytes, tris);
  REQUIRE(raw.size() > 6);
  CHECK(int(raw[0]) == 6);
  std::uint32_t count;
  std::memcpy(&count, raw.data() + 1, 4);
  CHECK(count == n);  // one chunk: every vertex once
  const int bits = static_cast<unsigned char>(raw[5]);
  CHECK(bits >= 15);  // shuffled: jumps across the whole numbering
  CHECK(same_triangles(decode(ps.output_path).triangles, sh.triangles));
  {  // dermis info says how the triangle sections are coded
    const RunResult r = run_dermis({"info", ps.output_path});
    CHECK(r.exit_code == 0);
    CHECK_THAT(r.out, Catch::Contains("triangle sections: 1 sequence codec by first use with a vertex table"));
    // The header as lines of settings, not a JSON block (which read as leftover debug output).
    CHECK_THAT(r.out, Catch::Contains("capture settings (the skin's header):\n  version: 2.0\n") && Catch::Contains("\n  tolerance: none\n") &&
                          Catch::Contains("\n  control.triangles: ") && !Catch::Contains("{"));
    CHECK(last_json(run_dermis({"info", ps.output_path, "--json"}))["triangle_modes"]["first_use_sequence"] == 1);
  }
  const std::string at = "byte " + std::to_string(tris + 36);
  const std::size_t table_end = 6 + (std::size_t(count) * std::size_t(bits) + 7) / 8;
  {  // mode 3, as builds before mode 6 wrote such a chunk: the same table, then meshoptimizer's
     // triangle code over the table's positions and the corner each triangle starts at
    std::vector<unsigned int> local(3 * std::size_t(sh.triangle_count()));
    REQUIRE(meshopt_decodeIndexSequence(local.data(), local.size(), 4, reinterpret_cast<const unsigned char*>(raw.data()) + table_end, raw.size() - table_end) == 0);
    std::vector<unsigned char> code(meshopt_encodeIndexBufferBound(local.size(), count));
    code.resize(meshopt_encodeIndexBuffer(code.data(), code.size(), local.data(), local.size()));
    std::vector<unsigned int> back(local.size());
    REQUIRE(meshopt_decodeIndexBuffer(back.data(), back.size(), 4, code.data(), code.size()) == 0);
    std::string rot(sh.triangle_count(), '\0');
    std::size_t turned = 0;
    for (std::size_t k = 0; k < rot.size(); ++k) {
      int r = 0;
      while (r < 3 && !(back[3 * k + std::size_t(r)] == local[3 * k] && back[3 * k + std::size_t(r + 1) % 3] == local[3 * k + 1])) ++r;
      REQUIRE(r < 3);
      rot[k] = static_cast<char>(r);
      turned += r != 0;
    }
    std::string b = raw.substr(0, table_end);
    b[0] = 3;
    b.append(code.begin(), code.end());
    const std::string old = with_section(with_section(bytes, tris, 0, b), tris, 1, rot);
    REQUIRE(skin_error(old).empty());
    const std::string p = t.path("mode3.skin");
    write_file(p, old);
    CHECK(same_triangles(decode(p).triangles, sh.triangles));
    CHECK(turned > 0);  // the rotations mattered
    CHECK_THAT(run_dermis({"info", p}).out, Catch::Contains("triangle sections: 1 by first use with a vertex table"));
    // and mode 6 beside a rotations section is refused
    CHECK_THAT(skin_error(with_section(bytes, tris, 1, rot)), Catch::Contains(at) && Catch::Contains("rotations"));
  }
  {  // the sequence code cut short
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, raw.substr(0, table_end + 10))), Catch::Contains(at));
  }
  {  // the first entry before vertex 0 (all its bits set: the zigzag of -2^(bits-1))
    std::string b = raw;
    for (int k = 0; k < (bits + 7) / 8; ++k) b[6 + std::size_t(k)] = static_cast<char>(0xff);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("vertex table entry 0"));
  }
  {  // entries past the scan's vertices (large positive changes)
    std::string b = raw;
    for (int k = 0; k < bits / 8; ++k) b[6 + std::size_t(k)] = static_cast<char>(0xfe);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("of " + std::to_string(n)) && Catch::Contains("vertex table entry"));
  }
  {  // more entries than three per triangle
    std::string b = raw;
    const std::uint32_t big = 3 * 20000 + 7;
    std::memcpy(&b[1], &big, 4);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("vertex table of"));
  }
  {  // entries wider than 34 bits
    std::string b = raw;
    b[5] = 40;
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("bits"));
  }
  {  // a table one entry short: the triangles refer past it, or the code after it is refused
    std::string b = raw;
    const std::uint32_t fewer = count - 1;
    std::memcpy(&b[1], &fewer, 4);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at));
  }
  {  // cut inside the table
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, raw.substr(0, 6 + std::size_t(count) * std::size_t(bits) / 16))), Catch::Contains(at) && Catch::Contains("cut short"));
  }
}

TEST_CASE("v2: a marching-cubes scan's triangles keep their order and corners through the order-keeping codec (mode 4); damaged mode-4 sections are refused naming the byte",
          "[skin][v2][bad][connectivity]") {
  TempDir t;
  const Capture c = capture_of("stanford_dragon_vrip", t);
  ParameterizeSettings ps;
  ps.scan_path = c.scan_path;
  ps.control_path = c.control_path;
  ps.output_path = t.path("x.skin");
  ps.subdivide_levels = 1;
  ps.codec = ParameterizeSettings::Codec::kRecords;
  parameterize(ps);
  const std::string bytes = read_file(ps.output_path);
  REQUIRE(skin_error(bytes).empty());
  const Decoded d = decode(ps.output_path);
  CHECK(same_triangles(d.triangles, c.scan.triangles));  // every triangle, its corners in the file's order
  // Against meshoptimizer's 6.18 bytes per vertex for the dragon's triangles (chunks of 65536).
  CHECK(double(d.sections[kSectionIndices]) / double(c.scan.vertex_count()) < 4.6);
  {
    const RunResult r = run_dermis({"info", ps.output_path, "--json"});
    CHECK(r.exit_code == 0);
    CHECK_THAT(r.out, Catch::Contains("order-keeping codec") && Catch::Contains("\"order_kept\""));
  }
  std::size_t tris = 0;
  for (std::size_t k : chunk_offsets(bytes))
    if (bytes.compare(k, 4, "TRIS") == 0) {
      tris = k;
      break;
    }
  REQUIRE(tris);
  const std::string raw = first_section(bytes, tris);
  REQUIRE(raw.size() > 20);
  REQUIRE(int(raw[0]) == 4);
  const std::string at = "byte " + std::to_string(tris + 36);
  {  // cut short
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, raw.substr(0, raw.size() / 2))), Catch::Contains(at) && Catch::Contains("order-kept triangles"));
    // (three bytes: the chunk is too small for its count before its sections are read)
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, raw.substr(0, 3))), Catch::Contains("byte " + std::to_string(tris)) && Catch::Contains("disagrees with its count"));
  }
  {  // a range past what the triangles allow
    std::string b = raw;
    const std::uint32_t big = 0xfffffff0u;
    std::memcpy(&b[5], &big, 4);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("a range of"));
  }
  {  // a base that puts the indices past the scan's vertices (an index out of range inside a valid checksum)
    std::string b = raw;
    const auto base = static_cast<std::uint32_t>(c.scan.vertex_count() - 10);
    std::memcpy(&b[1], &base, 4);
    CHECK_THAT(skin_error(with_section(bytes, tris, 0, b)), Catch::Contains(at) && Catch::Contains("refers to vertex"));
  }
  {  // a rotations section beside it
    CHECK_THAT(skin_error(with_section(bytes, tris, 1, std::string(5, '\0'))), Catch::Contains(at) && Catch::Contains("rotations"));
  }
  {  // flipped bits: refused naming the byte, or triangles inside the scan; never a crash
    int refused = 0;
    for (std::size_t k = 0; k < 40; ++k) {
      std::string b = raw;
      const std::size_t pos = 9 + (k * 7919) % (raw.size() - 9);
      b[pos] = static_cast<char>(b[pos] ^ (1 << (k % 8)));
      const std::string e = skin_error(with_section(bytes, tris, 0, b));
      if (!e.empty()) {
        ++refused;
        CHECK_THAT(e, Catch::Contains(at));
      }
    }
    CHECK(refused >= 30);
  }
}

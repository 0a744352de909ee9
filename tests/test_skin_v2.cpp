// Skin 2.0 (issue 12): the lossless records re-encode to the same bytes, --tolerance keeps every
// vertex within T, --reorder keeps every vertex and triangle, and damaged v2 chunks are refused
// naming the byte.
#include <catch2/catch.hpp>

#include <cstring>
#include <filesystem>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/spatial/compare.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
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
};

Decoded decode(const std::string& path) {
  Decoded d;
  SkinReader r = SkinReader::open(path);
  d.header = r.header();
  SkinChunk c;
  while (r.next(&c)) {
    if (c.type == SkinChunk::Type::kVertices) {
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

bool same_bits(const MappingRecord& a, const MappingRecord& b) {
  return a.triangle == b.triangle && std::memcmp(&a.u, &b.u, 4) == 0 && std::memcmp(&a.v, &b.v, 4) == 0 && std::memcmp(&a.d, &b.d, 4) == 0;
}

std::string error_of(const std::string& bytes) {
  try {
    SkinReader r(ByteSource::from_bytes("test.skin", bytes));
    SkinChunk c;
    while (r.next(&c)) {
    }
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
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

    // --reorder (with the tolerance): the codec's order, every vertex and triangle kept, the
    // surfaces within T of each other both ways, and smaller again.
    const ParameterizeReport pr = capture(c, reordered, tol, true);
    const Decoded r = decode(reordered);
    CHECK(r.header.order == VertexOrder::kReordered);  // on these scans the codec's order is the smaller
    CHECK(r.records.size() == c.scan.vertex_count());
    CHECK(r.triangles.size() == c.scan.triangles.size());
    CHECK_FALSE(same_triangles(r.triangles, c.scan.triangles));
    CHECK(pr.skin_bytes < pg.skin_bytes);
    CHECK(pr.reorder_codec_bytes < pr.reorder_file_bytes);
    CHECK(double(pr.reorder_file_bytes) == Approx(double(pg.skin_bytes)).epsilon(0.01));  // the trial in the file's order: what --tolerance alone writes
    const TriangleMesh ro = rebuild(c, reordered, t.path("reordered.ply"));
    REQUIRE(ro.vertex_count() == c.scan.vertex_count());
    REQUIRE(ro.triangle_count() == c.scan.triangle_count());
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
  const TriangleMesh s = small_scan(3000);
  write_ply(t.path("scan.ply"), s);
  SimplifySettings ss;
  ss.target_triangles = 150;
  write_ply(t.path("control.ply"), simplify_mesh(s, ss));
  for (double tol : {0.0, 1e-4}) {
    INFO("tolerance " << tol);
    ParameterizeSettings ps;
    ps.scan_path = t.path("scan.ply");
    ps.control_path = t.path("control.ply");
    ps.output_path = t.path("x.skin");
    ps.subdivide_levels = 1;
    ps.tile_vertices = 500;
    ps.tolerance = tol;
    parameterize(ps);
    const std::string bytes = read_file(ps.output_path);
    REQUIRE(error_of(bytes).empty());
    const auto chunks = chunk_offsets(bytes);
    REQUIRE(chunks.size() >= 4);
    const std::size_t v0 = chunks[0], v1 = chunks[1];
    REQUIRE(bytes.compare(v0, 4, "VREC") == 0);
    REQUIRE(bytes.compare(v1, 4, "VREC") == 0);

    // Two vertex chunks swapped.
    {
      std::string b = bytes.substr(0, v0) + bytes.substr(v1, chunks[2] - v1) + bytes.substr(v0, v1 - v0) + bytes.substr(chunks[2]);
      CHECK_THAT(error_of(b), Catch::Contains("byte " + std::to_string(v0)) && Catch::Contains("vertex chunk starts at"));
    }
    // A chunk claiming more vertices than its ids hold (count + 1, checksums right).
    {
      std::string b = bytes;
      std::uint32_t count;
      std::memcpy(&count, b.data() + v0 + 16, 4);
      ++count;
      std::memcpy(&b[v0 + 16], &count, 4);
      b = reseal(b, v0);
      const std::string e = error_of(b);
      CHECK_THAT(e, Catch::Contains("byte"));
      CHECK_FALSE(e.empty());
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
      std::uint32_t count;
      std::memcpy(&count, b.data() + chunk + 16, 4);
      count += 1000000;
      std::memcpy(&b[chunk + 16], &count, 4);
      b = reseal(b, chunk);
      CHECK_THAT(error_of(b), Catch::Contains("byte " + std::to_string(chunk)) && Catch::Contains("disagrees with its count"));
    }
    // Damage inside the payload with the checksums made right: a section size, the ids' frame.
    for (std::size_t at : {v0 + 36, v0 + 36 + 4, v0 + 36 + 12, v0 + 36 + 20}) {
      std::string b = bytes;
      b[at] = static_cast<char>(b[at] ^ 0x5a);
      b = reseal(b, v0);
      INFO("byte " << at);
      const std::string e = error_of(b);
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
      CHECK_THAT(error_of(b), Catch::Contains("byte " + std::to_string(tris + 36)) && Catch::Contains("refers to vertex " + std::to_string(s.vertex_count())));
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
      CHECK_THAT(error_of(all), Catch::Contains("byte " + std::to_string(v0 + 36)) && Catch::Contains("vertex 7 refers to triangle"));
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

// The .skin format: round trip, and rejection of every corruption the issue lists.
#include <catch2/catch.hpp>

#include <cstdio>

#include <cstring>
#include <filesystem>
#include <functional>

#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/mesh/simplify.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

struct SmallCase {
  TempDir dir;
  std::string scan, control, skin;
  ParameterizeSettings settings;
  ParameterizeReport report;
  // `tweak` changes the parameterize settings before the skin is written.
  explicit SmallCase(std::size_t triangles = 3000, std::size_t tile = 700,
                     const std::function<void(ParameterizeSettings&)>& tweak = nullptr) {
    scan = dir.path("scan.ply");
    control = dir.path("control.ply");
    skin = dir.path("scan.skin");
    const TriangleMesh s = small_scan(triangles);
    write_ply(scan, s);
    SimplifySettings ss;
    ss.target_triangles = triangles / 20;
    write_ply(control, simplify_mesh(s, ss));
    settings.scan_path = scan;
    settings.control_path = control;
    settings.output_path = skin;
    settings.subdivide_levels = 1;
    settings.tile_vertices = tile;  // several chunks
    if (tweak) tweak(settings);
    report = parameterize(settings);
  }
};

// Every field of two headers, one CHECK each (so a failure names the field).
void check_same_header(const SkinHeader& got, const SkinHeader& want) {
  CHECK(got.major == want.major);
  CHECK(got.minor == want.minor);
  CHECK(got.record_encoding == want.record_encoding);
  CHECK(got.tolerance_relative == want.tolerance_relative);
  CHECK(got.tolerance == want.tolerance);
  CHECK(got.grid == want.grid);
  CHECK(got.order == want.order);
  CHECK(got.params.subdivide_levels == want.params.subdivide_levels);
  CHECK(got.params.normals == want.params.normals);
  CHECK(got.params.direction == want.params.direction);
  CHECK(got.params.unmapped == want.params.unmapped);
  CHECK(got.params.expansion == want.params.expansion);
  CHECK(got.params.expansion_retries == want.params.expansion_retries);
  CHECK(got.params.alpha == want.params.alpha);
  CHECK(got.params.beta == want.params.beta);
  CHECK(got.params.max_abs_d == want.params.max_abs_d);
  CHECK(got.params.max_error == want.params.max_error);
  CHECK(got.params.max_error_relative == want.params.max_error_relative);
  CHECK(got.control.vertices == want.control.vertices);
  CHECK(got.control.triangles == want.control.triangles);
  CHECK(got.control.face_hash == want.control.face_hash);
  CHECK(got.control_diagonal == want.control_diagonal);
  CHECK(got.control_size == want.control_size);
  CHECK(got.scan_vertices == want.scan_vertices);
  CHECK(got.scan_triangles == want.scan_triangles);
  CHECK(got.mapped_vertices == want.mapped_vertices);
  CHECK(got.kept_triangles == want.kept_triangles);
  CHECK(got.scan_diagonal == want.scan_diagonal);
  CHECK(got.chunk_vertices == want.chunk_vertices);
}

void read_all(const std::string& bytes) {
  SkinReader r(ByteSource::from_bytes("test.skin", bytes));
  SkinChunk c;
  while (r.next(&c)) {
  }
}

std::string error_of(const std::string& bytes) {
  try {
    read_all(bytes);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// The size of a skin's header, found without trusting the header: the first chunk (a VREC,
// every skin of a scan with vertices has one) starts right after it. Checked against the size
// the header declares at byte 12.
std::size_t header_size_of(const std::string& bytes) {
  const std::size_t first_chunk = bytes.find("VREC", 16);
  REQUIRE(first_chunk != std::string::npos);
  std::uint32_t declared;
  std::memcpy(&declared, bytes.data() + 12, 4);
  REQUIRE(declared == first_chunk);
  return first_chunk;
}

// Offsets of the chunk headers of a skin (after the header).
std::vector<std::size_t> chunk_offsets(const std::string& bytes) {
  std::vector<std::size_t> out;
  for (std::size_t at = header_size_of(bytes); at < bytes.size();) {
    out.push_back(at);
    std::uint32_t stored;
    std::memcpy(&stored, bytes.data() + at + 24, 4);
    at += 36 + stored;
  }
  return out;
}

}  // namespace

TEST_CASE("a skin round-trips its header and records, chunk by chunk", "[skin]") {
  // Every parameter away from its default, so that a decoder that skipped a field (and left the
  // struct's default) would be caught.
  const ParameterizeSettings defaults;
  SmallCase c(3000, 700, [](ParameterizeSettings& ps) {
    ps.subdivide_levels = 2;
    ps.normals = NormalWeighting::kAngle;
    ps.direction = Direction::kExact;
    ps.expansion = 0.0625;
    ps.expansion_retries = 2;
    ps.alpha = -0.2;
    ps.beta = 1.25;
    ps.max_abs_d = 0.75;
    ps.max_error_relative = 0.02;
  });
  REQUIRE(c.settings.alpha != defaults.alpha);
  REQUIRE(c.settings.beta != defaults.beta);
  REQUIRE(c.settings.max_error_relative != defaults.max_error_relative);
  SkinReader r = SkinReader::open(c.skin);
  const SkinHeader& h = r.header();
  CHECK(h.major == kSkinMajor);
  CHECK(h.record_encoding == kSkinEncodingLossless);
  CHECK(h.scan_vertices == small_scan(3000).vertex_count());
  CHECK(h.scan_triangles == small_scan(3000).triangle_count());
  // As given to parameterize:
  CHECK(h.params.subdivide_levels == 2);
  CHECK(h.params.normals == NormalWeighting::kAngle);
  CHECK(h.params.direction == Direction::kExact);
  CHECK(h.params.expansion == 0.0625);
  CHECK(h.params.expansion_retries == 2);
  CHECK(h.params.alpha == -0.2);
  CHECK(h.params.beta == 1.25);
  CHECK(h.params.max_abs_d == 0.75);
  CHECK(h.params.max_error_relative == 0.02);
  CHECK(h.chunk_vertices == 700);
  // The derived fields: the threshold as an absolute length, the control after subdivision.
  CHECK(h.params.max_error == Approx(0.02 * h.control_diagonal).epsilon(1e-12));
  CHECK(h.control.triangles == 16 * read_mesh(c.control).triangle_count());
  // And the whole header as the writer had it in memory.
  check_same_header(h, c.report.header);
  std::uint64_t vertices = 0, triangles = 0, vchunks = 0;
  SkinChunk ch;
  while (r.next(&ch)) {
    if (ch.type == SkinChunk::Type::kVertices) {
      CHECK(ch.first == vertices);
      // One chunk per tile of 700 vertices, the last one the rest.
      if (ch.first + 700 < h.scan_vertices) CHECK(ch.records.size() == 700);
      vertices += ch.records.size();
      ++vchunks;
    } else {
      triangles += ch.triangles.size() / 3;
    }
  }
  CHECK(vertices == h.scan_vertices);
  CHECK(triangles == h.scan_triangles);
  REQUIRE(h.scan_vertices > 2 * 700);  // the case is meant to have several chunks
  CHECK(vchunks == (h.scan_vertices + 699) / 700);
  // Records survive encoding bit-exactly.
  std::vector<MappingRecord> recs = {{5, 0.25f, -0.0625f, 1e-7f}, {kNoTriangle, 0, 0, 0}, {0, 1.1f, -0.1f, -3.5f}};
  // A header with every field away from its default and from the others, written by hand: it
  // must come back field for field.
  SkinHeader hh;
  hh.params.subdivide_levels = 3;
  hh.params.normals = NormalWeighting::kAngle;
  hh.params.direction = Direction::kExact;
  hh.params.expansion = 0.125;
  hh.params.expansion_retries = 5;
  hh.params.alpha = -0.3;
  hh.params.beta = 1.3;
  hh.params.max_abs_d = 2.5;
  hh.params.max_error = 0.375;
  hh.params.max_error_relative = 0.0425;
  hh.control = {11, 6, 0x0123456789abcdefull};
  hh.control_diagonal = 8.5;
  hh.control_size = 4.25;
  hh.scan_vertices = 3;
  hh.scan_triangles = 1;
  hh.mapped_vertices = 2;
  hh.kept_triangles = 0;  // vertex 1 is unmapped
  hh.scan_diagonal = 9.75;
  hh.chunk_vertices = 3;
  const std::vector<VertexIndex> tris = {0, 1, 2};
  TempDir t;
  {
    SkinWriter w(t.path("x.skin"), hh);
    w.write(encode_vertex_chunk(0, recs));
    w.write(encode_triangle_chunk(0, tris));
    w.finish(hh);
  }
  SkinReader r2 = SkinReader::open(t.path("x.skin"));
  check_same_header(r2.header(), hh);
  REQUIRE(r2.next(&ch));
  REQUIRE(ch.records.size() == 3);
  for (int i = 0; i < 3; ++i) {
    CHECK(ch.records[i].triangle == recs[i].triangle);
    CHECK(std::memcmp(&ch.records[i].u, &recs[i].u, 4) == 0);
    CHECK(std::memcmp(&ch.records[i].v, &recs[i].v, 4) == 0);
    CHECK(std::memcmp(&ch.records[i].d, &recs[i].d, 4) == 0);
  }
  REQUIRE(r2.next(&ch));
  CHECK(ch.type == SkinChunk::Type::kTriangles);
  CHECK(ch.triangles == tris);
  CHECK_FALSE(r2.next(&ch));
}

TEST_CASE("a skin truncated anywhere is rejected", "[skin][bad]") {
  SmallCase c(1500, 300);
  const std::string bytes = read_file(c.skin);
  REQUIRE(error_of(bytes).empty());
  const std::size_t step = std::max<std::size_t>(1, bytes.size() / 2000);
  for (std::size_t n = 0; n < bytes.size(); n += step) {
    const std::string e = error_of(bytes.substr(0, n));
    INFO("truncated to " << n << " of " << bytes.size() << " bytes");
    CHECK_FALSE(e.empty());
  }
  for (std::size_t n = bytes.size() - 64; n < bytes.size(); ++n) CHECK_FALSE(error_of(bytes.substr(0, n)).empty());
}

TEST_CASE("a flipped bit in the header or in any chunk is detected", "[skin][bad]") {
  SmallCase c(1500, 300);
  const std::string bytes = read_file(c.skin);
  const auto chunks = chunk_offsets(bytes);
  REQUIRE(chunks.size() >= 4);
  // Every bit of every header byte (its size from where the first chunk starts).
  const std::size_t header_size = header_size_of(bytes);
  CHECK(header_size == chunks[0]);
  for (std::size_t p = 0; p < header_size; ++p)
    for (int bit = 0; bit < 8; ++bit) {
      std::string b = bytes;
      b[p] = static_cast<char>(b[p] ^ (1 << bit));
      INFO("bit " << bit << " of header byte " << p << " of " << header_size);
      CHECK_FALSE(error_of(b).empty());
    }
  // Chunks: about 100 bytes of each, and its last byte.
  std::vector<std::size_t> positions;
  for (std::size_t k = 0; k < chunks.size(); ++k) {
    const std::size_t end = k + 1 < chunks.size() ? chunks[k + 1] : bytes.size();
    for (std::size_t p = chunks[k]; p < end; p += std::max<std::size_t>(1, (end - chunks[k]) / 97)) positions.push_back(p);
    positions.push_back(end - 1);
  }
  std::size_t spans = 0;
  for (std::size_t p : positions) {
    if (p >= bytes.size()) continue;
    for (int bit : {0, 5}) {
      std::string b = bytes;
      b[p] = static_cast<char>(b[p] ^ (1 << bit));
      INFO("bit " << bit << " of byte " << p);
      const std::string e = error_of(b);
      CHECK_FALSE(e.empty());
      // A payload's failed checksum gives the span the flipped byte is in.
      const std::size_t at = e.find("somewhere in its ");
      if (at == std::string::npos) continue;
      unsigned long long n = 0, lo = 0, hi = 0;
      REQUIRE(std::sscanf(e.c_str() + at, "somewhere in its %llu bytes, %llu to %llu)", &n, &lo, &hi) == 3);
      INFO(e);
      CHECK(lo <= p);
      CHECK(p <= hi);
      CHECK(hi - lo + 1 == n);
      ++spans;
    }
  }
  CHECK(spans > 100);
}

TEST_CASE("wrong magic, unknown major version, unknown encoding, and a triangle id beyond the control", "[skin][bad]") {
  SmallCase c(1500, 300);
  const std::string bytes = read_file(c.skin);
  std::string b = bytes;
  b[0] = 'X';
  CHECK_THAT(error_of(b), Catch::Contains("wrong magic"));
  b = bytes;
  b[8] = 3;
  CHECK_THAT(error_of(b), Catch::Contains("unknown major version 3"));
  CHECK_THAT(error_of(""), Catch::Contains("empty"));
  CHECK_THAT(error_of("DRMSKIN"), Catch::Contains("too short"));

  SkinHeader h;
  h.scan_vertices = 2;
  h.control.triangles = 10;
  h.mapped_vertices = 2;
  TempDir t;
  {
    SkinWriter w(t.path("beyond.skin"), h);
    const std::vector<MappingRecord> recs = {{3, 0.2f, 0.2f, 0}, {10, 0.2f, 0.2f, 0}};  // 10 >= 10 triangles
    w.write(encode_vertex_chunk(0, recs));
    w.finish(h);
  }
  CHECK_THAT(error_of(read_file(t.path("beyond.skin"))), Catch::Contains("beyond the control"));
}

TEST_CASE("every .skin in tests/data/bad is rejected - the golden v1 skin still decodes and rebuilds", "[skin][bad][golden]") {
  std::size_t n = 0;
  for (const auto& e : std::filesystem::directory_iterator(test_data("bad"))) {
    if (e.path().extension() != ".skin") continue;
    ++n;
    INFO(e.path());
    CHECK_FALSE(error_of(read_file(e.path().string())).empty());
  }
  CHECK(n >= 5);
  // Golden: written by version 1.0 of the format; must keep decoding and rebuilding exactly.
  TempDir t;
  ReconstructSettings rs;
  rs.skin_path = test_data("golden/small_v1.skin");
  rs.control_path = test_data("golden/small_control.ply");
  rs.output_path = t.path("rebuilt.ply");
  rs.direction = Direction::kExact;
  const ReconstructReport r = reconstruct(rs);
  const TriangleMesh scan = read_mesh(test_data("golden/small_scan.ply"));
  const TriangleMesh out = read_mesh(rs.output_path);
  REQUIRE(r.header.mapped_vertices == r.header.scan_vertices);
  REQUIRE(out.vertex_count() == scan.vertex_count());
  CHECK(out.triangles == scan.triangles);
  const double diag = bounding_box(scan.xyz).diagonal();
  double worst = 0;
  for (std::size_t i = 0; i < scan.vertex_count(); ++i)
    worst = std::max(worst, norm(load3(out.xyz.data(), i) - load3(scan.xyz.data(), i)));
  CHECK(worst < 1e-5 * diag);
}

// Hidden: regenerates tests/data/bad/*.skin and tests/data/golden (run by hand, then commit).
TEST_CASE("generate the static bad skins and the golden skin", "[.generate-bad-skins]") {
  const std::string golden = test_data("golden");
  std::filesystem::create_directories(golden);
  const TriangleMesh s = small_scan(1200);
  write_ply(golden + "/small_scan.ply", s);
  SimplifySettings ss;
  ss.target_triangles = 80;
  write_ply(golden + "/small_control.ply", simplify_mesh(s, ss));
  ParameterizeSettings ps;
  ps.scan_path = golden + "/small_scan.ply";
  ps.control_path = golden + "/small_control.ply";
  ps.output_path = golden + "/small_v1.skin";
  ps.subdivide_levels = 1;
  ps.tile_vertices = 256;
  parameterize(ps);
  const std::string bytes = read_file(ps.output_path);
  const auto chunks = chunk_offsets(bytes);
  const std::string bad = test_data("bad");
  std::string b = bytes;
  b[0] = 'X';
  write_file(bad + "/skin_wrong_magic.skin", b);
  b = bytes;
  b[8] = 9;
  write_file(bad + "/skin_unknown_major.skin", b);
  write_file(bad + "/skin_truncated_in_chunk.skin", bytes.substr(0, chunks[1] + 50));
  write_file(bad + "/skin_truncated_before_end.skin", bytes.substr(0, chunks.back()));
  b = bytes;
  b[chunks[1] + 40] = static_cast<char>(b[chunks[1] + 40] ^ 4);
  write_file(bad + "/skin_flipped_bit.skin", b);
  SkinHeader h;
  h.scan_vertices = 1;
  h.control.triangles = 4;
  h.mapped_vertices = 1;
  {
    SkinWriter w(bad + "/skin_triangle_beyond_control.skin", h);
    const std::vector<MappingRecord> recs = {{4, 0.1f, 0.1f, 0}};
    w.write(encode_vertex_chunk(0, recs));
    w.finish(h);
  }
  write_file(bad + "/skin_empty.skin", "");
}

// Readers and writers: every variant the issue lists, on bytes made here, and the bad files.
#include <catch2/catch.hpp>

#include <cstring>
#include <filesystem>

#include "formats/drc.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/obj.hpp"
#include "formats/ply.hpp"
#include "formats/stl.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

// The reference mesh: a unit square of two triangles plus a triangle above it.
const Buffer<float> kXyz = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5f, 0.5f, 1};
const Buffer<VertexIndex> kTris = {0, 1, 2, 0, 2, 3, 0, 1, 4};

template <class T>
void put(std::string& s, T v, bool big = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

TriangleMesh parse(const std::string& bytes, const std::string& name = "mem.ply") {
  return read_ply(ByteSource::from_bytes(name, bytes));
}

void check_reference(const TriangleMesh& m) {
  REQUIRE(m.xyz == kXyz);
  REQUIRE(m.triangles == kTris);
}

std::string ascii_ply() {
  return "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
         "element face 3\nproperty list uchar int vertex_indices\nend_header\n"
         "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n3 0 1 2\n3 0 2 3\n3 0 1 4\n";
}

// Binary with doubles, a leading extra property, coordinates out of order, uint list counts.
std::string binary_ply(bool big) {
  std::string s = std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
                  " 1.0\nelement vertex 5\nproperty uchar flags\nproperty double z\nproperty double x\nproperty double y\n"
                  "property float confidence\nelement face 3\nproperty list uint int vertex_indices\nproperty uchar red\n"
                  "element camera 1\nproperty float fov\nend_header\n";
  for (int i = 0; i < 5; ++i) {
    put<std::uint8_t>(s, 7);
    put<double>(s, kXyz[3 * i + 2], big);
    put<double>(s, kXyz[3 * i], big);
    put<double>(s, kXyz[3 * i + 1], big);
    put<float>(s, 0.5f, big);
  }
  for (int t = 0; t < 3; ++t) {
    put<std::uint32_t>(s, 3, big);
    for (int k = 0; k < 3; ++k) put<std::int32_t>(s, static_cast<std::int32_t>(kTris[3 * t + k]), big);
    put<std::uint8_t>(s, 255);
  }
  put<float>(s, 60.0f, big);
  return s;
}

}  // namespace

TEST_CASE("PLY ascii, binary little and big endian, any property order, doubles, extra elements", "[formats][ply]") {
  check_reference(parse(ascii_ply()));
  check_reference(parse(binary_ply(false)));
  check_reference(parse(binary_ply(true)));
  // CRLF line ends in the ascii form.
  std::string crlf;
  for (char c : ascii_ply()) {
    if (c == '\n') crlf += '\r';
    crlf += c;
  }
  check_reference(parse(crlf));
}

TEST_CASE("PLY polygons are fan-triangulated - triangle strips restart at -1 and drop joins", "[formats][ply]") {
  const std::string quad =
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n4 0 1 2 3\n3 0 1 4\n";
  check_reference(parse(quad));
  std::string strip = "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                      "element tristrips 1\nproperty list int int vertex_indices\nend_header\n";
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) put<float>(strip, kXyz[3 * i + k]);
  // Strip 0 1 3 2 (two triangles), restart, strip 0 0 1 (a join only).
  const std::int32_t idx[] = {0, 1, 3, 2, -1, 0, 0, 1};
  put<std::int32_t>(strip, 8);
  for (std::int32_t x : idx) put<std::int32_t>(strip, x);
  const TriangleMesh m = parse(strip);
  REQUIRE(m.triangle_count() == 2);
  CHECK(std::vector<VertexIndex>(m.triangles.begin(), m.triangles.end()) == std::vector<VertexIndex>{0, 1, 3, 3, 1, 2});
}

TEST_CASE("binary PLY faces: triangles read in runs, a polygon among them fan-triangulated, a bad index named with its face and byte", "[formats][ply]") {
  // 5 vertices; faces: 3 triangles, a quad, 2 triangles (the runs break at the quad and resume).
  const auto file = [](std::int32_t bad_at, std::int32_t bad_value) {
    std::string b = "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 6\nproperty list uchar int vertex_indices\nend_header\n";
    for (float x : kXyz) put<float>(b, x);
    const std::vector<std::vector<std::int32_t>> faces = {{0, 1, 4}, {1, 2, 4}, {2, 3, 4}, {0, 1, 2, 3}, {3, 0, 4}, {0, 2, 4}};
    for (std::size_t f = 0; f < faces.size(); ++f) {
      put<std::uint8_t>(b, static_cast<std::uint8_t>(faces[f].size()));
      for (std::size_t k = 0; k < faces[f].size(); ++k) put<std::int32_t>(b, int(f) == bad_at && k == 1 ? bad_value : faces[f][k]);
    }
    return b;
  };
  const TriangleMesh m = parse(file(-1, 0));
  CHECK(std::vector<VertexIndex>(m.triangles.begin(), m.triangles.end()) ==
        std::vector<VertexIndex>{0, 1, 4, 1, 2, 4, 2, 3, 4, 0, 1, 2, 0, 2, 3, 3, 0, 4, 0, 2, 4});
  const auto error = [&](std::int32_t at, std::int32_t value) {
    try {
      parse(file(at, value));
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  // Face 1 starts after the header, 60 bytes of vertices and face 0's 13 bytes.
  const std::string header_end = "end_header\n";
  const std::size_t body = file(-1, 0).find(header_end) + header_end.size();
  CHECK_THAT(error(1, 7), Catch::Contains("face 1 has vertex index 7 (out of range: 5 vertices)") &&
                              Catch::Contains("byte " + std::to_string(body + 60 + 13)));
  CHECK_THAT(error(4, -2), Catch::Contains("face 4 has vertex index -2 (negative)"));
  CHECK_THAT(error(5, 5), Catch::Contains("face 5 has vertex index 5"));
  // Cut at a face's start: the face is named.
  const std::string whole = file(-1, 0);
  try {
    parse(whole.substr(0, body + 60 + 3 * 13));
    FAIL("a truncated file was read");
  } catch (const InputError& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains("face 3 of the 6 the header declares is missing") &&
                                          Catch::Contains("byte " + std::to_string(body + 60 + 3 * 13)));
  }
}

TEST_CASE("PLY data past the declared elements is refused (a wrong count), trailing white space in ascii is not", "[formats][ply][bad]") {
  const auto error = [](const std::string& bytes) {
    try {
      parse(bytes);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  // Binary: the header declares 2 of the 3 faces that follow (and the camera element is gone).
  std::string b = "ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
                  "element face 2\nproperty list uchar int vertex_indices\nend_header\n";
  const std::size_t body = b.size();
  for (float x : kXyz) put<float>(b, x);
  for (int t = 0; t < 3; ++t) {
    put<std::uint8_t>(b, 3);
    for (int k = 0; k < 3; ++k) put<std::int32_t>(b, static_cast<std::int32_t>(kTris[3 * t + k]));
  }
  CHECK_THAT(error(b), Catch::Contains("13 bytes follow the last element the header declares") &&
                           Catch::Contains("byte " + std::to_string(body + 60 + 2 * 13)));
  CHECK(error(b.substr(0, b.size() - 13)) == "no error");
  // A final newline or zero padding after the binary data is a writer's habit, not data.
  CHECK(error(b.substr(0, b.size() - 13) + "\n") == "no error");
  CHECK(error(b.substr(0, b.size() - 13) + std::string(8, '\0')) == "no error");
  // Ascii: a fourth face line past the three declared is refused; blank lines and spaces are not.
  // ascii_ply() has 10 header lines and 8 records: the extra face is line 19, after a blank one 20.
  CHECK_THAT(error(ascii_ply() + "3 1 2 4\n"), Catch::Contains("data follows the last element the header declares") && Catch::Contains("line 19"));
  CHECK_THAT(error(ascii_ply() + "\n  3 1 2 4\n"), Catch::Contains("line 20"));
  check_reference(parse(ascii_ply() + "\n\n  \t\n"));
  // The binary fixture's own trailing element is read, not mistaken for extra bytes.
  check_reference(parse(binary_ply(false)));
}

TEST_CASE("PLY is read in batches through a small window", "[formats][ply]") {
  const TriangleMesh big = small_scan(20000);
  TempDir tmp;
  write_ply(tmp.path("big.ply"), big);
  PlyReader r(ByteSource::open_file(tmp.path("big.ply"), 4096));  // a 4 KiB window over ~300 KB
  TriangleMesh m;
  PlyReader::Batch b;
  std::size_t batches = 0;
  while (r.next(&b, 1000)) {
    ++batches;
    if (b.kind == PlyReader::Batch::Kind::kVertices) m.xyz.insert(m.xyz.end(), b.xyz.begin(), b.xyz.end());
    else m.triangles.insert(m.triangles.end(), b.triangles.begin(), b.triangles.end());
  }
  CHECK(batches > 20);
  CHECK(m.xyz == big.xyz);
  CHECK(m.triangles == big.triangles);
  write_ply(tmp.path("big_ascii.ply"), big, true);
  const TriangleMesh a = read_mesh(tmp.path("big_ascii.ply"));
  CHECK(a.xyz == big.xyz);  // %.9g round-trips binary32 exactly
  CHECK(a.triangles == big.triangles);
}

TEST_CASE("OBJ: v/vt/vn forms, negative indices, polygons, comments", "[formats][obj]") {
  const std::string obj =
      "# a comment\nmtllib x.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nvn 0 0 1\n"
      "g group\ns off\nf 1/1/1 2/1/1 3//1 4\nv 0.5 0.5 1 0.2 0.3 0.4\nf -5 -4 -1\n";
  const TriangleMesh m = read_obj(ByteSource::from_bytes("mem.obj", obj));
  check_reference(m);
  TempDir tmp;
  write_obj(tmp.path("m.obj"), m);
  check_reference(read_mesh(tmp.path("m.obj")));
}

TEST_CASE("STL ascii and binary (detected by size), vertices welded", "[formats][stl]") {
  std::string bin(80, ' ');
  put<std::uint32_t>(bin, 3);
  for (int t = 0; t < 3; ++t) {
    for (int k = 0; k < 3; ++k) put<float>(bin, 0.0f);
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) put<float>(bin, kXyz[3 * kTris[3 * t + k] + c]);
    put<std::uint16_t>(bin, 0);
  }
  check_reference(read_stl(ByteSource::from_bytes("mem.stl", bin)));
  // A binary STL whose 80-byte header starts with "solid" is still binary when the size fits.
  std::string solid_bin = bin;
  std::memcpy(solid_bin.data(), "solid binary", 12);
  check_reference(read_stl(ByteSource::from_bytes("mem.stl", solid_bin)));
  std::string ascii = "solid x\n";
  for (int t = 0; t < 3; ++t) {
    ascii += " facet normal 0 0 1\n  outer loop\n";
    for (int k = 0; k < 3; ++k) {
      const float* p = &kXyz[3 * kTris[3 * t + k]];
      ascii += "   vertex " + std::to_string(p[0]) + " " + std::to_string(p[1]) + " " + std::to_string(p[2]) + "\n";
    }
    ascii += "  endloop\n endfacet\n";
  }
  ascii += "endsolid x\n";
  check_reference(read_stl(ByteSource::from_bytes("mem.stl", ascii)));
}

TEST_CASE("Draco meshes decode through the Draco library", "[formats][drc]") {
  const TriangleMesh m = small_scan(2000);
  TempDir tmp;
  write_drc(tmp.path("m.drc"), m);
  const TriangleMesh d = read_mesh(tmp.path("m.drc"));
  CHECK(d.triangle_count() == m.triangle_count());
  CHECK(d.vertex_count() == m.vertex_count());
  const double diag = bounding_box(m.xyz).diagonal();
  // Quantized to 14 bits: positions agree to 2^-14 of the extent. Draco reorders, so compare sets of
  // triangle centroids by their sum.
  Vec3 sm, sd;
  for (std::size_t t = 0; t < m.triangle_count(); ++t)
    for (int k = 0; k < 3; ++k) {
      sm += load3(m.xyz.data(), m.triangles[3 * t + k]);
      sd += load3(d.xyz.data(), d.triangles[3 * t + k]);
    }
  CHECK(norm(sm - sd) / (3.0 * double(m.triangle_count())) < diag * 1e-3);
}

TEST_CASE("every file in tests/data/bad is rejected with a clear error naming the file", "[formats][bad]") {
  std::size_t n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(test_data("bad"))) {
    const std::string path = entry.path().string();
    if (entry.path().extension() == ".skin" || entry.path().extension() == ".md") continue;  // skins: test_skin.cpp
    ++n;
    INFO(path);
    bool threw = false;
    try {
      read_mesh(path);
    } catch (const InputError& e) {
      threw = true;
      CHECK(std::string(e.what()).find(entry.path().filename().string()) != std::string::npos);
      CHECK(!e.reason().empty());
    }
    CHECK(threw);
  }
  CHECK(n >= 20);
}

TEST_CASE("bad-input errors name the offset or the line", "[formats][bad]") {
  const auto what = [](const std::string& rel) {
    try {
      read_mesh(test_data(rel));
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK_THAT(what("bad/ascii_too_few_values.ply"), Catch::Contains("line 11") && Catch::Contains("too few values"));
  CHECK_THAT(what("bad/ascii_too_many_values.ply"), Catch::Contains("line 12") && Catch::Contains("too many values"));
  CHECK_THAT(what("bad/truncated_body.ply"), Catch::Contains("byte") && Catch::Contains("truncated"));
  CHECK_THAT(what("bad/count_exceeds_bytes.ply"), Catch::Contains("declares 1000000 records"));
  CHECK_THAT(what("bad/count_overflow.ply"), Catch::Contains("overflows"));
  CHECK_THAT(what("bad/face_index_out_of_range.ply"), Catch::Contains("out of range"));
  CHECK_THAT(what("bad/face_index_negative.ply"), Catch::Contains("negative"));
  CHECK_THAT(what("bad/list_count_huge.ply"), Catch::Contains("more than the"));
  CHECK_THAT(what("bad/nan_coordinate.ply"), Catch::Contains("non-finite"));
  CHECK_THAT(what("bad/inf_coordinate_binary.ply"), Catch::Contains("non-finite"));
  CHECK_THAT(what("bad/unknown_property_type.ply"), Catch::Contains("unknown property type"));
  CHECK_THAT(what("bad/obj_index_zero.obj"), Catch::Contains("line 4") && Catch::Contains("index 0"));
  CHECK_THAT(what("bad/obj_relative_before_first.obj"), Catch::Contains("before the first vertex"));
  CHECK_THAT(what("bad/stl_size_mismatch.stl"), Catch::Contains("declares 5 triangles"));
  CHECK_THAT(what("bad/empty.ply"), Catch::Contains("empty file"));
}

TEST_CASE("degenerate triangles, duplicate vertices and non-manifold edges are valid input", "[formats][zoo]") {
  const TriangleMesh m = read_mesh(test_data("zoo/degenerate_duplicate_nonmanifold.ply"));
  CHECK(m.triangle_count() == 6);
  CHECK(m.vertex_count() == 7);
}

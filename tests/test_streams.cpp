// Readers that stream (issue 11): every format gives the capture the same mesh streamed as
// loaded whole, and the capture the same skin.
#include <catch2/catch.hpp>

#include <cstring>

#include "engine/mesh/generate.hpp"
#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/mesh_stream.hpp"
#include "formats/obj.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "formats/stl.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

// Everything a MeshStream gives, in order, checking it gives every vertex before any triangle.
TriangleMesh drain(MeshStream& s, std::size_t batch) {
  TriangleMesh m;
  MeshStream::Batch b;
  bool triangles_seen = false;
  while (s.next(&b, batch)) {
    if (b.kind == MeshStream::Batch::Kind::kVertices) {
      REQUIRE_FALSE(triangles_seen);
      REQUIRE(b.first == m.vertex_count());
      m.xyz.insert(m.xyz.end(), b.xyz.begin(), b.xyz.end());
    } else {
      triangles_seen = true;
      m.triangles.insert(m.triangles.end(), b.triangles.begin(), b.triangles.end());
    }
  }
  return m;
}

// A binary PLY with its face element before its vertex element.
void write_faces_first_ply(const std::string& path, const TriangleMesh& m) {
  std::string s = "ply\nformat binary_little_endian 1.0\nelement face " + std::to_string(m.triangle_count()) +
                  "\nproperty list uchar int vertex_indices\nelement vertex " + std::to_string(m.vertex_count()) +
                  "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (std::size_t t = 0; t < m.triangle_count(); ++t) {
    s.push_back(3);
    s.append(reinterpret_cast<const char*>(&m.triangles[3 * t]), 12);
  }
  s.append(reinterpret_cast<const char*>(m.xyz.data()), m.xyz.size() * 4);
  write_file(path, s);
}

std::string records_bytes(const std::string& skin) {
  std::string out;
  SkinReader r = SkinReader::open(skin);
  SkinChunk c;
  while (r.next(&c)) {
    if (c.type == SkinChunk::Type::kVertices)
      out.append(reinterpret_cast<const char*>(c.records.data()), c.records.size() * sizeof(MappingRecord));
    else
      out.append(reinterpret_cast<const char*>(c.triangles.data()), c.triangles.size() * sizeof(VertexIndex));
  }
  return out;
}

}  // namespace

TEST_CASE("readers that stream: OBJ, STL and PLY (both element orders) give the same mesh streamed as loaded whole, and the same skin", "[formats][stream]") {
  TempDir t;
  const TriangleMesh scan = read_mesh(shared_scan("igea"));
  write_obj(t.path("scan.obj"), scan);
  write_stl(t.path("scan.stl"), scan);
  write_ply(t.path("scan.ply"), scan);
  write_faces_first_ply(t.path("faces_first.ply"), scan);
  // An OBJ with a vertex after its faces cannot stream: loaded whole instead.
  write_file(t.path("late_vertex.obj"), read_file(t.path("scan.obj")) + "v 0 0 0\n");
  struct Case {
    const char* file;
    bool streams;
  };
  SimplifySettings ss;
  ss.target_triangles = scan.triangle_count() / 50;
  write_ply(t.path("control.ply"), simplify_mesh(scan, ss));
  std::string reference_skin;
  for (const Case& c : {Case{"scan.ply", true}, Case{"faces_first.ply", true}, Case{"scan.obj", true}, Case{"scan.stl", false},
                        Case{"late_vertex.obj", false}}) {
    INFO(c.file);
    const TriangleMesh whole = read_mesh(t.path(c.file));
    for (std::size_t batch : {std::size_t(1000), std::size_t(1) << 16}) {
      const std::unique_ptr<MeshStream> s = MeshStream::open(t.path(c.file));
      CHECK(s->streamed() == c.streams);
      CHECK(s->vertex_count() == whole.vertex_count());
      const TriangleMesh streamed = drain(*s, batch);
      CHECK((streamed.xyz == whole.xyz));
      CHECK((streamed.triangles == whole.triangles));
    }
    if (std::strcmp(c.file, "scan.stl") == 0 || std::strcmp(c.file, "late_vertex.obj") == 0) continue;  // welded / one more vertex
    CHECK((whole.xyz == scan.xyz));
    CHECK((whole.triangles == scan.triangles));
    // The capture of each: the same records and triangles as the PLY's.
    ParameterizeSettings ps;
    ps.scan_path = t.path(c.file);
    ps.control_path = t.path("control.ply");
    ps.output_path = t.path("scan.skin");
    ps.subdivide_levels = 1;
    const ParameterizeReport r = parameterize(ps);
    CHECK(r.streamed == c.streams);
    const std::string bytes = records_bytes(t.path("scan.skin"));
    if (reference_skin.empty()) reference_skin = bytes;
    CHECK(bytes == reference_skin);
  }
}

TEST_CASE("readers that stream: a faces-first PLY with a bad index and an OBJ cut short are refused naming the place", "[formats][stream][bad]") {
  TempDir t;
  TriangleMesh m;
  m.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  m.triangles = {0, 1, 7};
  write_faces_first_ply(t.path("bad.ply"), m);
  const std::unique_ptr<MeshStream> s = MeshStream::open(t.path("bad.ply"));
  MeshStream::Batch b;
  try {
    while (s->next(&b, 1 << 16)) {
    }
    FAIL("no error");
  } catch (const InputError& e) {
    CHECK(std::string(e.what()).find("bad.ply") != std::string::npos);
    CHECK(std::string(e.what()).find("7") != std::string::npos);
  }
  write_file(t.path("cut.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  const std::unique_ptr<MeshStream> o = MeshStream::open(t.path("cut.obj"));
  try {
    while (o->next(&b, 1 << 16)) {
    }
    FAIL("no error");
  } catch (const InputError& e) {
    CHECK(std::string(e.what()).find("cut.obj") != std::string::npos);
    CHECK(std::string(e.what()).find("line 4") != std::string::npos);
  }
}

TEST_CASE("dermis generate streams a PLY band by band: the same mesh as the one built whole", "[formats][stream][generate]") {
  TempDir t;
  const RunResult r = run_dermis({"generate", "--triangles", "300000", "--seed", "4", "-o", t.path("g.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("\"streamed\":true") != std::string::npos);
  const TriangleMesh streamed = read_mesh(t.path("g.ply"));
  const TriangleMesh whole = generate_scan_like(300000, 4);
  CHECK((streamed.xyz == whole.xyz));
  CHECK((streamed.triangles == whole.triangles));
  // Another format is written whole, the same mesh.
  REQUIRE(run_dermis({"generate", "--triangles", "300000", "--seed", "4", "-o", t.path("g.obj"), "-q"}).exit_code == 0);
  const TriangleMesh obj = read_mesh(t.path("g.obj"));
  CHECK((obj.triangles == whole.triangles));
  CHECK((obj.xyz == whole.xyz));
}

// Skin 2.2 (issue 12, `--codec positions`): a lossless skin of the scan's exact positions and the
// capture control, the records found again by the decoder bit for bit; the position coder; damaged
// 2.2 skins refused naming the byte. Skin 2.4: lattice values in the position coder, the capture
// control by reference.
#include <catch2/catch.hpp>

#include <algorithm>
#include <array>
#include <cstring>
#include <filesystem>
#include <random>

#include <nlohmann/json.hpp>
#include <zstd.h>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/control.hpp"
#include "engine/skin/mesh_records.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "formats/skin_positions.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

bool same_floats(const Buffer<float>& a, const Buffer<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// The control in the order of first use of its face list: what the capture maps on for 2.2,
// so that a records skin captured on it holds the records a 2.2 decoder must find.
TriangleMesh first_use(const TriangleMesh& m) {
  std::vector<VertexIndex> label(m.vertex_count(), kNoTriangle);
  TriangleMesh r;
  r.triangles.resize(m.triangles.size());
  for (std::size_t i = 0; i < m.triangles.size(); ++i) {
    VertexIndex& l = label[m.triangles[i]];
    if (l == kNoTriangle) {
      l = static_cast<VertexIndex>(r.xyz.size() / 3);
      r.xyz.insert(r.xyz.end(), &m.xyz[3 * std::size_t(m.triangles[i])], &m.xyz[3 * std::size_t(m.triangles[i])] + 3);
    }
    r.triangles[i] = l;
  }
  return r;
}

// The scan simplified to 2 % of its triangles, in first-use order, written to `path`.
TriangleMesh write_control(const TriangleMesh& scan, const std::string& path) {
  SimplifySettings ss;
  ss.target_triangles = scan.triangle_count() / 50;
  const TriangleMesh control = first_use(simplify_mesh(scan, ss));
  write_ply(path, control);
  return control;
}

// A control edited: sheared, y += 0.02 x.
TriangleMesh sheared(TriangleMesh m) {
  for (std::size_t i = 0; i < m.xyz.size(); i += 3) m.xyz[i + 1] += 0.02f * m.xyz[i];
  return m;
}

ParameterizeSettings settings(const std::string& scan, const std::string& control, const std::string& out, bool positions, bool reorder) {
  ParameterizeSettings ps;
  ps.scan_path = scan;
  ps.control_path = control;
  ps.output_path = out;
  ps.subdivide_levels = 2;
  ps.reorder = reorder;
  ps.codec = positions ? ParameterizeSettings::Codec::kPositions : ParameterizeSettings::Codec::kRecords;
  return ps;
}

TriangleMesh rebuild(const std::string& skin, const std::string& control, const std::string& out, ReconstructReport* rep = nullptr) {
  ReconstructSettings rs;
  rs.skin_path = skin;
  rs.control_path = control;
  rs.output_path = out;
  const ReconstructReport r = reconstruct(rs);
  if (rep) *rep = r;
  return read_mesh(out);
}

// The records a 2.2 skin's decoder finds, on the control it carries.
std::vector<MappingRecord> resolved(const std::string& skin, const TriangleMesh& control) {
  SkinReader r = SkinReader::open(skin);
  const SkinHeader& h = r.header();
  SkinChunk c;
  REQUIRE(r.next(&c));
  REQUIRE(c.type == SkinChunk::Type::kMesh);
  const Control cap = capture_control(c.capture_control_xyz, control, static_cast<int>(h.params.subdivide_levels), h.params.normals, skin);
  HeuristicSettings hs;
  hs.alpha = h.params.alpha;
  hs.beta = h.params.beta;
  hs.max_abs_d = h.params.max_abs_d;
  hs.max_error = h.params.max_error;
  return MeshRecordResolver(cap, hs.alpha, &hs, h.tolerance == 0).resolve(c, skin);
}

std::array<VertexIndex, 3> canonical(VertexIndex x, VertexIndex y, VertexIndex z) {
  if (y < x && y <= z) return {y, z, x};
  if (z < x && z < y) return {z, x, y};
  return {x, y, z};
}

}  // namespace

TEST_CASE("position coder: any vertex order round-trips bit for bit; damaged streams are refused", "[skin][v2][positions]") {
  const TriangleMesh scan = read_mesh(shared_scan("igea"));
  const std::size_t n = scan.vertex_count();
  // The file's order and a shuffled one (the triangles renumbered alike).
  std::vector<std::uint32_t> perm(n);
  for (std::size_t i = 0; i < n; ++i) perm[i] = static_cast<std::uint32_t>(i);
  std::mt19937 rng(7);
  std::shuffle(perm.begin(), perm.end(), rng);
  std::size_t file_bytes = 0;
  for (bool shuffled : {false, true}) {
    INFO("shuffled " << shuffled);
    std::vector<std::int64_t> q(3 * n);
    std::vector<VertexIndex> tris(scan.triangles.begin(), scan.triangles.end());
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) q[3 * (shuffled ? perm[i] : i) + k] = ordered_bits(scan.xyz[3 * i + k]);
    if (shuffled)
      for (VertexIndex& v : tris) v = perm[v];
    const PositionStreams s = encode_positions(q, tris);
    std::vector<std::int64_t> back;
    std::string why;
    REQUIRE(decode_positions(s.classes, s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why));
    CHECK(back == q);
    // Well under the 12 bytes of three binary32 (measured on igea: 6.4 in the file's order).
    const std::size_t bytes = s.classes.size() / 3 + s.bits.size();  // the lengths compress to under a third
    CHECK(bytes < 8 * n);
    if (!shuffled) file_bytes = s.bits.size();
    if (shuffled) CHECK(double(s.bits.size()) < 1.5 * double(file_bytes));  // a shuffled order still finds earlier neighbours
    // Damage: cut bits, a length past 62 bits, a stream too short, a decoded value out of range.
    std::vector<unsigned char> cut(s.bits.begin(), s.bits.begin() + std::ptrdiff_t(s.bits.size() / 2));
    CHECK_FALSE(decode_positions(s.classes, cut, tris, n, INT32_MIN, INT32_MAX, &back, &why));
    CHECK_THAT(why, Catch::Contains("truncated"));
    std::vector<unsigned char> lengths = s.classes;
    lengths[n / 2] = 63;
    CHECK_FALSE(decode_positions(lengths, s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why));
    CHECK_THAT(why, Catch::Contains("vertex"));
    CHECK_FALSE(decode_positions(std::vector<unsigned char>(s.classes.begin(), s.classes.end() - 1), s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why));
    CHECK_FALSE(decode_positions(s.classes, s.bits, tris, n, 0, 1000, &back, &why));
    CHECK_THAT(why, Catch::Contains("out of range"));
  }
  // The order of the bits: -0 below +0, and back exactly.
  for (float f : {0.0f, -0.0f, 1e-42f, -1e-42f, 1.5f, -1.5f, 3.4e38f, -3.4e38f}) {
    const float g = from_ordered_bits(ordered_bits(f));
    CHECK(std::memcmp(&f, &g, 4) == 0);
  }
  CHECK(ordered_bits(-0.0f) < ordered_bits(0.0f));
  CHECK(ordered_bits(-1.5f) < ordered_bits(-1e-42f));
  CHECK(ordered_bits(1e-42f) < ordered_bits(1.5f));
}

TEST_CASE("position coder, match classes (2.3): the first ring's values rank before the second ring's others, a rank past them is refused", "[skin][v2][positions]") {
  // Vertex 3 lies in triangle (2, 1, 3) only: its first ring is {1, 2}, its second ring adds 0
  // (in triangle (0, 1, 2)). Its x is predicted by the parallelogram across edge (2, 1), opposite
  // 0: x2 + x1 - x0. y and z are 0 everywhere (exact predictions).
  const std::vector<VertexIndex> tris = {0, 1, 2, 2, 1, 3};
  const auto coded = [&](std::int64_t x0, std::int64_t x3) {
    const std::vector<std::int64_t> q = {x0, 0, 0, 100, 0, 0, 0, 0, 0, x3, 0, 0};
    return std::make_pair(q, encode_positions(q, tris, true));
  };
  // Vertex 3's x codes as match class `want` and decodes exactly; class `past`, one rank beyond
  // the near values, is refused with `message`.
  const auto check = [&](const std::vector<std::int64_t>& q, const PositionStreams& s, unsigned want, unsigned past, const std::string& message) {
    std::vector<std::int64_t> back;
    std::string why;
    CHECK(s.classes[3] == kMatchClass + want);
    REQUIRE(decode_positions(s.classes, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, true));
    CHECK(back == q);
    std::vector<unsigned char> bad = s.classes;
    bad[3] = static_cast<unsigned char>(kMatchClass + past);
    CHECK_FALSE(decode_positions(bad, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, true));
    CHECK_THAT(why, Catch::Contains(message));
  };
  {
    // x3 = 0: predicted 100 - 0 = 100, residual -100; the first ring holds 100 (rank 0) and 0
    // (rank 1). Rank 2 is past the first ring's two values, and the second ring adds no other
    // (vertex 0's x is 0, a first-ring value).
    const auto [q, s] = coded(0, 0);
    check(q, s, 1, 2, "vertex 3: coordinate 0 takes near value 2 of 2");
  }
  {
    // x0 = 7, x3 = 7: predicted 93; the first ring holds 100 and 0, not 7: the second ring's
    // first other value, rank 2.
    const auto [q, s] = coded(7, 7);
    check(q, s, 2, 3, "vertex 3: coordinate 0 takes near value 3 of 3");
    // Without match classes the same value costs its residual's bits.
    CHECK(encode_positions(q, tris, false).classes[3] == 8);  // zigzag(7 - 93) = 171: 8 bits
  }
  {
    // A value no near vertex holds: a residual.
    const auto [q, s] = coded(7, 55);
    CHECK(s.classes[3] < kMatchClass);
    CHECK(s.matched == 0);
  }
}

TEST_CASE("position coder, lattice values (2.4): a coordinate its axis's lattice holds costs its rank by distance to the prediction, a rank past the table is refused", "[skin][v2][positions]") {
  // Vertex 3 as in the case above (x predicted 100 - x0); the x lattice holds 0, 60, 130, 300.
  const std::vector<VertexIndex> tris = {0, 1, 2, 2, 1, 3};
  LatticeTables lattice;
  lattice.axis[0] = {0, 60, 130, 300};
  const auto check = [&](std::int64_t x3, unsigned want) {
    INFO("x3 " << x3);
    const std::vector<std::int64_t> q = {0, 0, 0, 100, 0, 0, 0, 0, 0, x3, 0, 0};
    const PositionStreams s = encode_positions(q, tris, false, &lattice);
    CHECK(s.classes[3] == kLatticeClass + want);
    CHECK(s.on_lattice == 2);  // and vertex 2's x, 0, predicted 50 by its earlier neighbours: rank 1
    std::vector<std::int64_t> back;
    std::string why;
    REQUIRE(decode_positions(s.classes, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, false, &lattice));
    CHECK(back == q);
    // Without the table the class is refused, not misread.
    CHECK_FALSE(decode_positions(s.classes, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, false));
    // The last rank (3 of the 4 values) decodes; a table of 3 values has no rank 3.
    std::vector<unsigned char> far = s.classes;
    far[3] = static_cast<unsigned char>(kLatticeClass + 3);
    REQUIRE(decode_positions(far, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, false, &lattice));
    CHECK(back[9] == 300);  // the farthest from 100: 130 (30), 60 (40), 0 (100), 300 (200)
    LatticeTables short_table;
    short_table.axis[0] = {0, 60, 130};
    CHECK_FALSE(decode_positions(far, s.bits, tris, 4, INT32_MIN, INT32_MAX, &back, &why, false, &short_table));
    CHECK_THAT(why, Catch::Contains("vertex 3: coordinate 0 takes lattice value 3 of 3"));
  };
  check(130, 0);
  check(60, 1);
  check(0, 2);
  // Equal distances rank the lower value first: from 95, 60 and 130 are both 35 away.
  {
    const std::vector<std::int64_t> q = {5, 0, 0, 100, 0, 0, 0, 0, 0, 130, 0, 0};
    CHECK(encode_positions(q, tris, false, &lattice).classes[3] == kLatticeClass + 1);
  }
  // A value the table lacks: a residual.
  {
    const std::vector<std::int64_t> q = {0, 0, 0, 100, 0, 0, 0, 0, 0, 131, 0, 0};
    CHECK(encode_positions(q, tris, false, &lattice).classes[3] < kMatchClass);
  }
  // The tables: the values at least kLatticeMinCount vertices hold, on each axis.
  std::vector<std::int64_t> many;
  for (std::size_t i = 0; i < 3 * kLatticeMinCount; ++i) many.insert(many.end(), {std::int64_t(i % 3), std::int64_t(i), 7});
  const LatticeTables t = lattice_tables(many);
  CHECK(t.axis[0] == std::vector<std::int64_t>{0, 1, 2});
  CHECK(t.axis[1].empty());
  CHECK(t.axis[2] == std::vector<std::int64_t>{7});
}

TEST_CASE("position coder, match classes (2.3): a lattice scan's shared coordinates cost a rank, any order round-trips, damage is refused", "[skin][v2][positions]") {
  // stanford_dragon_vrip comes from VRIP's marching cubes: each vertex lies on an edge of the
  // voxel lattice, two of its coordinates lattice values its neighbours hold bit for bit.
  const TriangleMesh scan = read_mesh(shared_scan("stanford_dragon_vrip"));
  const std::size_t n = scan.vertex_count();
  std::vector<std::uint32_t> perm(n);
  for (std::size_t i = 0; i < n; ++i) perm[i] = static_cast<std::uint32_t>(i);
  std::mt19937 rng(11);
  std::shuffle(perm.begin(), perm.end(), rng);
  for (bool shuffled : {false, true}) {
    INFO("shuffled " << shuffled);
    std::vector<std::int64_t> q(3 * n);
    std::vector<VertexIndex> tris(scan.triangles.begin(), scan.triangles.end());
    for (std::size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) q[3 * (shuffled ? perm[i] : i) + k] = ordered_bits(scan.xyz[3 * i + k]);
    if (shuffled)
      for (VertexIndex& v : tris) v = perm[v];
    // Half the edges' ends agree on a coordinate (measured 0.50 in either order; a face scan
    // without a lattice, ict_face_identity000, 0.0002): the encoder tries match classes from 0.05.
    CHECK(shared_coordinate_share(q, tris) > 0.4);
    const PositionStreams plain = encode_positions(q, tris, false);
    const PositionStreams s = encode_positions(q, tris, true);
    CHECK(plain.matched == 0);
    // Measured: in the file's order 1.22 coordinates a vertex matched, the residual bits 5.29 ->
    // 2.92 bytes a vertex; shuffled (fewer earlier neighbours) 0.92, 5.89 -> 4.12.
    INFO("matched " << double(s.matched) / double(n) << " a vertex; bits " << double(plain.bits.size()) / double(n) << " -> "
                    << double(s.bits.size()) / double(n) << " bytes a vertex");
    CHECK(s.matched > (shuffled ? n / 2 : n));
    CHECK(double(s.bits.size()) < (shuffled ? 0.8 : 0.6) * double(plain.bits.size()));
    std::vector<std::int64_t> back;
    std::string why;
    REQUIRE(decode_positions(s.classes, s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why, true));
    CHECK(back == q);
    // Without the flag (a 2.2 skin) the match classes are refused, not misread.
    CHECK_FALSE(decode_positions(s.classes, s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why, false));
    CHECK_THAT(why, Catch::Contains("a residual of"));
    // A class no coder writes names the vertex.
    const auto first_match = static_cast<std::size_t>(
        std::find_if(s.classes.begin(), s.classes.end(), [](unsigned char c) { return c >= kMatchClass; }) - s.classes.begin());
    REQUIRE(first_match < s.classes.size());
    std::vector<unsigned char> bad = s.classes;
    bad[first_match] = static_cast<unsigned char>(kMatchClass + kMatchCandidates);
    CHECK_FALSE(decode_positions(bad, s.bits, tris, n, INT32_MIN, INT32_MAX, &back, &why, true));
    CHECK_THAT(why, Catch::Contains("unknown class"));
  }
}

TEST_CASE("v2.2: --codec positions gives every record back bit for bit and the scan exactly, in the file's order or Draco's, at about half the bytes", "[skin][v2][positions][slow]") {
  TempDir t;
  for (const char* name : {"igea", "stanford_dragon_vrip", "ict_face_identity000"}) {
    INFO(name);
    const std::string scan_path = shared_scan(name);
    const TriangleMesh scan = read_mesh(scan_path);
    const std::string ctl = t.path("control.ply");
    const TriangleMesh control = write_control(scan, ctl);

    const ParameterizeReport pl = parameterize(settings(scan_path, ctl, t.path("records.skin"), false, false));
    const ParameterizeReport pp = parameterize(settings(scan_path, ctl, t.path("positions.skin"), true, false));
    INFO("not positions: " << pp.positions_fallback);
    REQUIRE(pp.positions_coded);
    CHECK(pp.header.record_encoding == kSkinEncodingPositions);
    CHECK(pp.header.major == 2);
    // Skin 2.4. The dragon (marching cubes: two coordinates of each vertex on the voxel lattice)
    // codes with lattice values (which leave the match classes few coordinates: 5,103); a scan
    // without a lattice with neither.
    CHECK(pp.header.minor == 4);
    if (std::string(name) == "stanford_dragon_vrip") {
      CHECK(pp.position_coding.on_lattice > scan.vertex_count());  // measured 1.46 a vertex
      CHECK(pp.position_coding.lattice_values < 3000);  // its voxel planes: about 600 an axis
      CHECK(pp.position_coding.range_coded_classes);    // 0.82x of zstd's planes there
    }
    if (std::string(name) == "ict_face_identity000") {  // edges sharing a coordinate: 0.02 %
      CHECK(pp.position_coding.matched == 0);
      CHECK(pp.position_coding.lattice_values == 0);
    }
    CHECK(pp.header.order == VertexOrder::kFile);
    CHECK(pp.header.mapped_vertices == pl.header.mapped_vertices);
    CHECK(pp.header.kept_triangles == pl.header.kept_triangles);
    // Smaller than the records (measured: dragon 7.87 against 15.67 bytes a vertex, 8.69 before
    // the lattice values and the range-coded classes, 12.95 before the match classes; igea about half).
    INFO("bytes a vertex: records " << double(pl.skin_bytes) / double(scan.vertex_count()) << ", positions " << double(pp.skin_bytes) / double(scan.vertex_count()));
    CHECK(double(pp.skin_bytes) < 0.8 * double(pl.skin_bytes));
    if (std::string(name) == "stanford_dragon_vrip") CHECK(double(pp.skin_bytes) < 8.0 * double(scan.vertex_count()));
    // Few escapes: the decoder's walk and heuristics find the capture's triangle (measured: dragon
    // 0.7 %; the small face 7 %, its control of 190 triangles before Loop folding more).
    INFO("escapes " << pp.mesh_escapes_triangle + pp.mesh_escapes_exact);
    CHECK(pp.mesh_escapes_triangle + pp.mesh_escapes_exact <= scan.vertex_count() / (std::string(name) == "ict_face_identity000" ? 10 : 50));

    // The records the decoder finds are the capture's, bit for bit (the records skin was
    // captured on the same control, in the numbering 2.2 maps on).
    const std::vector<MappingRecord> want = skin_records(t.path("records.skin"));
    const std::vector<MappingRecord> got = resolved(t.path("positions.skin"), control);
    REQUIRE(got.size() == want.size());
    std::size_t differ = 0;
    for (std::size_t i = 0; i < want.size(); ++i) differ += !same_bits(want[i], got[i]);
    CHECK(differ == 0);

    // On the unmodified control: the scan itself, every position bit for bit, the file's triangles.
    ReconstructReport rr;
    const TriangleMesh back = rebuild(t.path("positions.skin"), ctl, t.path("back.ply"), &rr);
    CHECK(rr.positions_as_stored);
    CHECK(same_floats(back.xyz, scan.xyz));
    CHECK(back.triangles == scan.triangles);
    // On an edited control: the records rebuilt, as the records skin's are (to float precision).
    write_ply(t.path("edited.ply"), sheared(control));
    const TriangleMesh ep = rebuild(t.path("positions.skin"), t.path("edited.ply"), t.path("ep.ply"), &rr);
    CHECK_FALSE(rr.positions_as_stored);
    const TriangleMesh er = rebuild(t.path("records.skin"), t.path("edited.ply"), t.path("er.ply"));
    REQUIRE(ep.vertex_count() == er.vertex_count());
    CHECK(ep.triangles == er.triangles);
    CHECK(same_floats(ep.xyz, er.xyz));

    // --tolerance 1e-5 (in the file's order): the positions on a grid; every vertex rebuilt on
    // the unmodified control within T, as stored and through the records the decoder finds.
    {
      const double tol = 1e-5, diag = bounding_box(scan.xyz).diagonal();
      ParameterizeSettings pt = settings(scan_path, ctl, t.path("grid.skin"), false, false);
      pt.codec = ParameterizeSettings::Codec::kAuto;
      pt.tolerance = tol;
      const ParameterizeReport pg = parameterize(pt);
      INFO("not positions: " << pg.positions_fallback);
      REQUIRE(pg.positions_coded);
      CHECK(pg.header.record_encoding == kSkinEncodingPositions);
      CHECK(pg.header.tolerance == Approx(tol * diag).epsilon(1e-9));
      CHECK(pg.grid_max_error <= tol * diag);
      CHECK(double(pg.skin_bytes) < 0.85 * double(pp.skin_bytes));  // dragon 8.75 against 10.75 (its triangles 6.19 in both)
      const TriangleMesh gb = rebuild(t.path("grid.skin"), ctl, t.path("gb.ply"), &rr);
      CHECK(rr.positions_as_stored);
      CHECK(gb.triangles == scan.triangles);
      REQUIRE(gb.vertex_count() == scan.vertex_count());
      const std::vector<MappingRecord> recs = resolved(t.path("grid.skin"), control);
      const Control cap = prepare_control(control, 2, NormalWeighting::kEqual);
      std::vector<float> through(3 * recs.size());
      reconstruct_points(cap.mesh.xyz, cap.normals, cap.mesh.triangles, recs, Direction::kExact, through);
      double stored = 0, mapped = 0;
      for (std::size_t i = 0; i < scan.vertex_count(); ++i) {
        stored = std::max(stored, norm(load3(gb.xyz.data(), i) - load3(scan.xyz.data(), i)));
        mapped = std::max(mapped, norm(load3(through.data(), i) - load3(scan.xyz.data(), i)));
      }
      INFO("worst vertex as stored " << stored / diag << ", through the records " << mapped / diag << " of the diagonal");
      CHECK(stored <= tol * diag);
      CHECK(mapped <= tol * diag);
      CHECK(stored > 0.3 * tol * diag);  // the grid is not finer than it needs to be
      // On the edited control the records stay on the captured triangles: the rebuild within
      // the grid's error of the lossless skin's (2.1's looser binding strayed 1e-4 on the ICT face).
      const TriangleMesh ge = rebuild(t.path("grid.skin"), t.path("edited.ply"), t.path("ge.ply"));
      REQUIRE(ge.vertex_count() == er.vertex_count());
      double apart = 0;
      for (std::size_t i = 0; i < er.vertex_count(); ++i) apart = std::max(apart, norm(load3(ge.xyz.data(), i) - load3(er.xyz.data(), i)));
      INFO("edited control: " << apart / diag << " of the diagonal from the lossless rebuild");
      CHECK(apart <= 2 * tol * diag);
      // An explicit codec with --reorder: positions on the grid in Draco's order (2.2 or 2.3), or the
      // records (2.0); each vertex within T at the number the capture reports.
      pt.reorder = true;
      pt.codec = ParameterizeSettings::Codec::kPositions;
      pt.output_path = t.path("grid_reordered.skin");
      const ParameterizeReport pgr = parameterize(pt);
      CHECK(pgr.positions_coded);
      CHECK(pgr.header.record_encoding == kSkinEncodingPositions);
      CHECK(pgr.header.order == VertexOrder::kReordered);
      const TriangleMesh gr = rebuild(pt.output_path, ctl, t.path("gr.ply"));
      REQUIRE(pgr.skin_vertex_of_scan.size() == scan.vertex_count());
      double worst = 0;
      for (std::size_t i = 0; i < scan.vertex_count(); ++i)
        worst = std::max(worst, norm(load3(gr.xyz.data(), pgr.skin_vertex_of_scan[i]) - load3(scan.xyz.data(), i)));
      CHECK(worst <= tol * diag);
      // The default with --reorder tries the positions' coder and Draco (2.1) and keeps the
      // smaller (measured: the dragon 2.91 against 3.07 bytes a vertex through Draco, igea
      // 2.91 against 2.67).
      pt.codec = ParameterizeSettings::Codec::kDraco;
      pt.output_path = t.path("grid_draco.skin");
      const ParameterizeReport pd = parameterize(pt);
      CHECK(pd.mesh_coded);
      pt.codec = ParameterizeSettings::Codec::kAuto;
      pt.output_path = t.path("grid_auto.skin");
      const ParameterizeReport pa = parameterize(pt);
      INFO("positions " << pgr.skin_bytes << ", Draco " << pd.skin_bytes << ", auto " << pa.skin_bytes);
      CHECK(pa.positions_coded != pa.mesh_coded);
      CHECK(double(pa.skin_bytes) <= 1.005 * double(std::min(pgr.skin_bytes, pd.skin_bytes)));
      if (std::string(name) == "stanford_dragon_vrip") CHECK(pa.positions_coded);
      // The positions' skin written is the explicit one, byte for byte; a Draco one is 2.1.
      if (pa.positions_coded) CHECK(read_file(pt.output_path) == read_file(t.path("grid_reordered.skin")));
      else CHECK((pa.header.record_encoding == kSkinEncodingMesh && pa.header.minor == 1 && pa.header.order == VertexOrder::kReordered));
      CHECK(rebuild(pt.output_path, ctl, t.path("ga.ply")).triangle_count() == scan.triangle_count());
      pt.codec = ParameterizeSettings::Codec::kRecords;
      pt.output_path = t.path("grid_records.skin");
      CHECK(parameterize(pt).header.record_encoding == kSkinEncodingGrid);
    }

    // --reorder: Draco's order; each scan vertex comes back exactly at the number the capture
    // reports, the triangles the scan's with their corners in cyclic order.
    const ParameterizeReport pr = parameterize(settings(scan_path, ctl, t.path("reordered.skin"), true, true));
    INFO("not positions: " << pr.positions_fallback);
    REQUIRE(pr.positions_coded);
    CHECK(pr.header.order == VertexOrder::kReordered);
    CHECK(pr.skin_bytes < pp.skin_bytes);
    if (std::string(name) == "stanford_dragon_vrip") CHECK(double(pr.skin_bytes) / double(scan.vertex_count()) <= 8.0);  // issue 12's lossless target (measured 7.10)
    const TriangleMesh ro = rebuild(t.path("reordered.skin"), ctl, t.path("ro.ply"));
    const std::vector<std::uint32_t>& at = pr.skin_vertex_of_scan;
    REQUIRE(at.size() == scan.vertex_count());
    REQUIRE(ro.vertex_count() == scan.vertex_count());
    std::size_t moved = 0;
    for (std::size_t i = 0; i < at.size(); ++i) moved += std::memcmp(&ro.xyz[3 * std::size_t(at[i])], &scan.xyz[3 * i], 12) != 0;
    CHECK(moved == 0);
    std::vector<std::array<VertexIndex, 3>> a, b;
    for (std::size_t f = 0; f < scan.triangle_count(); ++f)
      a.push_back(canonical(at[scan.triangles[3 * f]], at[scan.triangles[3 * f + 1]], at[scan.triangles[3 * f + 2]]));
    for (std::size_t f = 0; f < ro.triangle_count(); ++f) b.push_back(canonical(ro.triangles[3 * f], ro.triangles[3 * f + 1], ro.triangles[3 * f + 2]));
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    CHECK(a == b);
  }
}

TEST_CASE("v2.2: a positions skin with damage inside valid checksums is refused naming the byte, never a crash", "[skin][v2][positions][bad]") {
  TempDir t;
  TriangleMesh s;
  small_case(t.dir(), 600, &s);
  ParameterizeSettings ps = settings(t.path("scan.ply"), t.path("control.ply"), t.path("x.skin"), true, false);
  ps.subdivide_levels = 1;
  const ParameterizeReport pr = parameterize(ps);
  INFO("not positions: " << pr.positions_fallback);
  REQUIRE(pr.positions_coded);
  const std::string bytes = read_file(ps.output_path);
  REQUIRE(skin_error(bytes).empty());
  std::uint32_t m;
  std::memcpy(&m, bytes.data() + 12, 4);
  REQUIRE(bytes.compare(m, 4, "MESH") == 0);
  std::uint32_t stored;
  std::memcpy(&stored, bytes.data() + m + 24, 4);
  const std::size_t end = m + 36 + stored;
  // The chunk's seven sections, raw.
  std::vector<std::string> sec;
  for (std::size_t at = m + 36; at < end;) {
    std::uint32_t sizes[2];
    std::memcpy(sizes, bytes.data() + at, 8);
    std::string raw(sizes[0], '\0');
    if (sizes[0]) REQUIRE(ZSTD_decompress(&raw[0], raw.size(), bytes.data() + at + 8, sizes[1]) == sizes[0]);
    sec.push_back(raw);
    at += 8 + sizes[1];
  }
  REQUIRE(sec.size() == 7);
  // The chunk again from (changed) sections, its checksums right: only the decoder's own checks can refuse it.
  const auto with = [&](const std::vector<std::string>& x) {
    std::string payload;
    std::uint32_t raw_total = 0;
    for (const std::string& r : x) {
      std::string z(ZSTD_compressBound(r.size()), '\0');
      const std::uint32_t sizes[2] = {static_cast<std::uint32_t>(r.size()),
                                      r.empty() ? 0u : static_cast<std::uint32_t>(ZSTD_compress(&z[0], z.size(), r.data(), r.size(), 1))};
      payload.append(reinterpret_cast<const char*>(sizes), 8);
      payload.append(z.data(), sizes[1]);
      raw_total += 8 + sizes[0];
    }
    std::string head = bytes.substr(m, 36);
    const std::uint32_t ps_ = static_cast<std::uint32_t>(payload.size());
    std::memcpy(&head[20], &raw_total, 4);
    std::memcpy(&head[24], &ps_, 4);
    const std::uint32_t pc = crc32(reinterpret_cast<const unsigned char*>(payload.data()), payload.size());
    std::memcpy(&head[28], &pc, 4);
    const std::uint32_t hc = crc32(reinterpret_cast<const unsigned char*>(head.data()), 32);
    std::memcpy(&head[32], &hc, 4);
    return bytes.substr(0, m) + head + payload + bytes.substr(end);
  };
  CHECK(skin_error(with(sec)).empty());
  const std::string at = "byte " + std::to_string(m + 36);
  {  // the position bits cut short
    auto x = sec;
    x[5].resize(x[5].size() / 2);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("positions") && Catch::Contains("truncated"));
  }
  {  // a bit length of 63
    auto x = sec;
    x[4][10] = char(63);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("positions"));
  }
  {  // the bit lengths of one vertex too few
    auto x = sec;
    x[4].resize(x[4].size() - 1);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("bit lengths"));
  }
  {  // triangle indices cut, or a mode byte unknown
    auto x = sec;
    x[1].resize(x[1].size() / 2);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("triangle"));
    x = sec;
    x[1][0] = char(7);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("unknown mode"));
  }
  {  // a link in a skin kept in the file's order
    auto x = sec;
    x[3] = std::string("\x01\x05\x02", 3);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("links"));
  }
  {  // an escape naming a vertex past the last, or a triangle beyond the control
    auto x = sec;
    const std::uint64_t v = s.vertex_count() + 3;
    std::string e;
    for (std::uint64_t z = v << 2; ; z >>= 7) {
      e.push_back(char((z & 127) | (z >= 128 ? 128 : 0)));
      if (z < 128) break;
    }
    x[6] = e;
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("names vertex"));
    x[6] = std::string("\x01\xff\xff\xff\x0f", 5);  // vertex 0, kind triangle, id 2^31 - 1 (zigzag)
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("beyond the control"));
  }
  {  // the capture control one vertex short
    auto x = sec;
    std::uint32_t nc;
    std::memcpy(&nc, x[0].data(), 4);
    --nc;
    std::memcpy(&x[0][0], &nc, 4);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("capture control"));
  }
  {  // 2.4's classes (this scan's as zstd's planes), lattice tables (none: three counts of 0) and mode byte
    const std::size_t tables = sec[4].size() - 4, n3 = 3 * s.vertex_count();
    REQUIRE(tables == n3);
    REQUIRE(sec[4].compare(tables, 4, std::string(4, '\0')) == 0);
    auto x = sec;
    x[4][tables] = char(5);  // five x values: the two zero bytes after read as two, then the end
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("axis 0's lattice table ends at value 2 of 5"));
    x = sec;
    x[4].replace(tables, 1, std::string("\xff\xff\xff\xff\x0f", 5));  // a count of 2^32 - 1 values
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("lattice table is truncated or counts more values"));
    x = sec;
    x[4].replace(tables, 1, std::string("\x01\xfe\xff\xff\xff\x1f", 6));  // one x value, zigzag 2^33 - 2: 2^32 - 1, out of range
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("lattice value 0 is out of range"));
    x = sec;
    x[4].insert(x[4].size() - 1, 1, '\0');  // a byte between them and the mode
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("1 bytes between the lattice tables and the mode"));
    x = sec;
    x[4].back() = char(2);  // a mode no writer gives
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("an unknown one"));
    x = sec;
    x[4].erase(0, 10);  // the classes short
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("classes of " + std::to_string(s.vertex_count()) + " vertices"));
    x = sec;
    x[4][10] = char(kLatticeClass);  // a lattice class with no table
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("unknown class"));
    // The same classes range-coded (mode 1: u32 size, the stream, the tables, the mode): they
    // decode to the same skin; a stream cut short or a size past the section is refused.
    const std::vector<unsigned char> classes(sec[4].begin(), sec[4].begin() + std::ptrdiff_t(n3));
    const std::vector<unsigned char> ranged = range_code_classes(classes, s.triangles, s.vertex_count());
    const auto range_section = [&](std::uint32_t size, std::size_t keep) {
      std::string r(reinterpret_cast<const char*>(&size), 4);
      r.append(reinterpret_cast<const char*>(ranged.data()), keep);
      return r + std::string(3, '\0') + std::string(1, '\x01');
    };
    x = sec;
    x[4] = range_section(static_cast<std::uint32_t>(ranged.size()), ranged.size());
    CHECK(skin_error(with(x)).empty());
    std::vector<unsigned char> back;
    std::string why;
    REQUIRE(range_decode_classes(ranged.data(), ranged.size(), s.triangles, s.vertex_count(), &back, &why));
    CHECK(back == classes);
    x[4] = range_section(static_cast<std::uint32_t>(ranged.size() / 3), ranged.size() / 3);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("range-coded classes end before vertex"));
    x[4] = range_section(static_cast<std::uint32_t>(ranged.size() + 100), ranged.size());
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("bytes of range-coded classes in a section of"));
  }
  {  // the capture control by reference: 12 bytes, a count under 3 refused
    auto x = sec;
    x[0] = std::string(12, '\0');
    x[0][0] = char(2);
    CHECK_THAT(skin_error(with(x)), Catch::Contains(at) && Catch::Contains("capture control reference: 2 vertices"));
    x[0][0] = char(200);  // a plausible one verifies (the hash is checked against a control at rebuild)
    CHECK(skin_error(with(x)).empty());
  }
  // Truncated anywhere, or a byte of the stored chunk flipped: refused, naming a byte.
  for (std::size_t len : {std::size_t(m) + 10, std::size_t(m) + 36 + 50, bytes.size() / 2, bytes.size() - 20}) {
    INFO("cut at " << len);
    CHECK_THAT(skin_error(bytes.substr(0, len)), Catch::Contains("byte"));
  }
  for (std::size_t k : {std::size_t(m) + 40, std::size_t(m) + 200, end - 10}) {
    std::string b = bytes;
    b[k] = char(b[k] ^ 0x21);
    CHECK_THAT(skin_error(b), Catch::Contains("byte"));
  }
  // The CLI names the file and the byte, exit 3, for the cut bits.
  {
    auto x = sec;
    x[5].resize(x[5].size() / 2);
    write_file(t.path("cut.skin"), with(x));
    const RunResult r = run_dermis({"reconstruct", t.path("cut.skin"), "--control", t.path("control.ply"), "-o", t.path("cut.ply")});
    CHECK(r.exit_code == 3);
    CHECK_THAT(r.err, Catch::Contains("cut.skin") && Catch::Contains(at));
    CHECK_FALSE(std::filesystem::exists(t.path("cut.ply")));
  }
}

TEST_CASE("v2.4: a skin that holds its capture control by reference rebuilds as the one that carries it, given that control, and names it when not", "[skin][v2][positions][cli]") {
  TempDir t;
  const std::string scan_path = shared_scan("ict_face_identity000");
  const TriangleMesh scan = read_mesh(scan_path);
  const std::string ctl = t.path("control.ply");
  const TriangleMesh control = write_control(scan, ctl);
  const std::string edit = t.path("edited.ply");
  write_ply(edit, sheared(control));
  // Lossless positions (MESH 5) and the scan through Draco (MESH 4, --tolerance --reorder).
  for (bool draco : {false, true}) {
    INFO("draco " << draco);
    ParameterizeSettings ps = settings(scan_path, ctl, t.path("carried.skin"), true, draco);
    if (draco) {
      ps.tolerance = 1e-5;
      ps.codec = ParameterizeSettings::Codec::kDraco;
    }
    const ParameterizeReport carried = parameterize(ps);
    ps.capture_control_reference = true;
    ps.output_path = t.path("referenced.skin");
    const ParameterizeReport referenced = parameterize(ps);
    REQUIRE(referenced.header.record_encoding == (draco ? kSkinEncodingMesh : kSkinEncodingPositions));
    CHECK(referenced.header.minor == 4);
    CHECK(carried.header.minor == (draco ? 1 : 4));
    // The control's positions (12 bytes a vertex before compression) leave the skin.
    INFO("carried " << carried.skin_bytes << ", referenced " << referenced.skin_bytes);
    CHECK(referenced.skin_bytes + 6 * control.vertex_count() < carried.skin_bytes);
    using nlohmann::json;
    const json info = last_json(run_dermis({"info", t.path("referenced.skin"), "--json"}).out);
    CHECK(info["capture_control"]["stored"] == "reference");
    CHECK(info["capture_control"]["vertices"] == control.vertex_count());
    CHECK(last_json(run_dermis({"info", t.path("carried.skin"), "--json"}).out)["capture_control"]["stored"] == "embedded");

    // On the capture control, and on an edit of it beside the capture control: the carried
    // skin's rebuild, byte for byte.
    rebuild(t.path("carried.skin"), ctl, t.path("c.ply"));
    rebuild(t.path("referenced.skin"), ctl, t.path("r.ply"));
    CHECK(read_file(t.path("c.ply")) == read_file(t.path("r.ply")));
    rebuild(t.path("carried.skin"), edit, t.path("ce.ply"));
    RunResult r = run_dermis({"reconstruct", t.path("referenced.skin"), "--control", edit, "--capture-control", ctl, "-o", t.path("re.ply")});
    REQUIRE(r.exit_code == 0);
    CHECK(read_file(t.path("ce.ply")) == read_file(t.path("re.ply")));
    // The edit alone: refused, naming the control, the skin and the option; no output.
    r = run_dermis({"reconstruct", t.path("referenced.skin"), "--control", edit, "-o", t.path("x.ply")});
    CHECK(r.exit_code == 3);
    CHECK_THAT(r.err, Catch::Contains("edited.ply") && Catch::Contains("referenced.skin") && Catch::Contains("--capture-control") &&
                          Catch::Contains("positions hash"));
    CHECK_FALSE(std::filesystem::exists(t.path("x.ply")));
    // A --capture-control that is not it (the edit), or has other triangles (the scan): refused.
    r = run_dermis({"reconstruct", t.path("referenced.skin"), "--control", ctl, "--capture-control", edit, "-o", t.path("x.ply")});
    CHECK(r.exit_code == 3);
    CHECK_THAT(r.err, Catch::Contains("edited.ply: is not the control"));
    r = run_dermis({"reconstruct", t.path("carried.skin"), "--control", ctl, "--capture-control", edit, "-o", t.path("x.ply")});
    CHECK(r.exit_code == 3);
    CHECK_THAT(r.err, Catch::Contains("edited.ply: is not the control"));
    r = run_dermis({"reconstruct", t.path("referenced.skin"), "--control", ctl, "--capture-control", scan_path, "-o", t.path("x.ply")});
    CHECK(r.exit_code == 3);
    CHECK_THAT(r.err, Catch::Contains("other triangles"));
    CHECK_FALSE(std::filesystem::exists(t.path("x.ply")));
  }
  // A skin of records has no capture control: the option is refused, not ignored; an empty name too.
  ParameterizeSettings pr = settings(scan_path, ctl, t.path("records.skin"), false, false);
  pr.capture_control_reference = true;
  CHECK(parameterize(pr).capture_control_unused);
  RunResult r = run_dermis({"reconstruct", t.path("records.skin"), "--control", ctl, "--capture-control", ctl, "-o", t.path("x.ply")});
  CHECK(r.exit_code == 2);
  CHECK_THAT(r.err, Catch::Contains("a skin of records"));
  r = run_dermis({"reconstruct", t.path("records.skin"), "--control", ctl, "--capture-control", "", "-o", t.path("x.ply")});
  CHECK(r.exit_code == 2);
  CHECK_FALSE(std::filesystem::exists(t.path("x.ply")));
}

// Thesis 4.4, second course: vertices a capture leaves unmapped, filled on rebuild by RBF
// networks over their mapped neighbours in the scan (engine/skin/hole_fill.hpp).
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <limits>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/error.hpp"
#include "formats/skin.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

double vertex_distance(const TriangleMesh& a, const TriangleMesh& b, std::size_t v) {
  double s = 0;
  for (int k = 0; k < 3; ++k) s += std::pow(double(a.xyz[3 * v + k]) - double(b.xyz[3 * v + k]), 2);
  return std::sqrt(s);
}


}  // namespace

TEST_CASE("RBF fill (4.4, second course): unmapped vertices come back where a full capture puts them, on the control and on an edited one", "[skin][holes]") {
  TempDir t;
  const std::string scan_path = shared_scan("igea");
  const TriangleMesh scan = read_mesh(scan_path);
  const double diag = bounding_box(scan.xyz).diagonal();
  SimplifySettings ss;
  ss.target_triangles = scan.triangle_count() / 50;
  const TriangleMesh control = simplify_mesh(scan, ss);
  write_ply(t.path("control.ply"), control);
  // An edited control: a smooth bend and a stretch, as an artist's edit would be.
  TriangleMesh edited = control;
  const Box3 box = bounding_box(control.xyz);
  for (std::size_t i = 0; i < edited.xyz.size(); i += 3) {
    const double y = (edited.xyz[i + 1] - box.lo[1]) / (box.hi[1] - box.lo[1]);
    edited.xyz[i] = static_cast<float>(edited.xyz[i] * (1 + 0.2 * y) + 0.05 * diag * std::sin(3 * y));
    edited.xyz[i + 2] = static_cast<float>(edited.xyz[i + 2] + 0.03 * diag * y * y);
  }
  write_ply(t.path("edited.ply"), edited);

  ParameterizeSettings ps;
  ps.scan_path = scan_path;
  ps.control_path = t.path("control.ply");
  ps.subdivide_levels = 2;
  ps.output_path = t.path("full.skin");
  REQUIRE(parameterize(ps).header.mapped_vertices == scan.vertex_count());  // the default: every vertex mapped
  ps.nearest_fallback = false;
  ps.max_abs_d = 0.0005;  // tight: a few dozen vertices stay unmapped (92 measured)
  ps.output_path = t.path("holes.skin");
  const ParameterizeReport pr = parameterize(ps);
  const std::uint64_t unmapped = scan.vertex_count() - pr.header.mapped_vertices;
  INFO(unmapped << " unmapped vertices");
  REQUIRE(unmapped > 20);
  REQUIRE(pr.hole_vertices == unmapped);
  CHECK(pr.holes_without_neighbours == 0);
  {
    SkinReader r = SkinReader::open(t.path("holes.skin"));
    SkinChunk c;
    while (r.next(&c)) {
    }
    REQUIRE(r.holes() != nullptr);
    CHECK(r.holes()->holes.size() == unmapped);
    for (std::size_t k = 0; k < r.holes()->holes.size(); ++k) {
      const std::uint32_t v = r.holes()->holes[k];
      for (int j = 0; j < 3; ++j) CHECK(r.holes()->hole_xyz[3 * k + j] == scan.xyz[3 * v + j]);  // the scan's own position
    }
  }

  for (const std::string control_name : {"control.ply", "edited.ply"}) {
    INFO("rebuilt on " << control_name);
    ReconstructSettings rs;
    rs.control_path = t.path(control_name);
    rs.skin_path = t.path("full.skin");
    rs.output_path = t.path("truth.ply");
    reconstruct(rs);
    rs.skin_path = t.path("holes.skin");
    rs.output_path = t.path("removed.ply");
    const ReconstructReport removed = reconstruct(rs);
    CHECK(removed.output_vertices < scan.vertex_count());  // the first course leaves holes
    rs.unmapped = ReconstructSettings::Unmapped::kRbf;
    rs.output_path = t.path("filled.ply");
    const ReconstructReport filled = reconstruct(rs);
    CHECK(filled.holes_recorded);
    CHECK(filled.holes_filled == unmapped);
    CHECK(filled.holes_unfilled == 0);
    const TriangleMesh truth = read_mesh(t.path("truth.ply")), got = read_mesh(t.path("filled.ply"));
    // No hole left: every vertex and every triangle of the scan, in its order.
    REQUIRE(got.vertex_count() == scan.vertex_count());
    CHECK(got.triangles == scan.triangles);
    double worst_filled = 0, worst_mapped = 0;
    std::vector<bool> is_hole(scan.vertex_count(), false);
    {
      SkinReader r = SkinReader::open(t.path("holes.skin"));
      SkinChunk c;
      while (r.next(&c)) {
      }
      for (std::uint32_t v : r.holes()->holes) is_hole[v] = true;
    }
    for (std::size_t v = 0; v < scan.vertex_count(); ++v)
      (is_hole[v] ? worst_filled : worst_mapped) = std::max(is_hole[v] ? worst_filled : worst_mapped, vertex_distance(got, truth, v));
    INFO("worst filled vertex " << worst_filled / diag << " of the diagonal, worst mapped " << worst_mapped / diag);
    if (control_name == "control.ply") {
      CHECK(worst_filled < 1e-6 * diag);  // the unmodified control: the vertex back where it was
      for (std::size_t v = 0; v < scan.vertex_count(); ++v)
        if (is_hole[v]) CHECK(vertex_distance(got, scan, v) < 1e-6 * diag);
    } else {
      // Measured: 9.9e-4 of the diagonal (the edit moves vertices by up to 8 % of it).
      CHECK(worst_filled < 3e-3 * diag);
    }
  }

  SECTION("a damaged HOLE chunk inside valid checksums is refused, naming the byte") {
    const std::string bytes = read_file(t.path("holes.skin"));
    const std::size_t at = bytes.find("HOLE");
    REQUIRE(at != std::string::npos);
    std::uint32_t stored = 0;
    std::memcpy(&stored, bytes.data() + at + 24, 4);
    SkinReader r = SkinReader::open(t.path("holes.skin"));
    SkinChunk c;
    while (r.next(&c)) {
    }
    const HoleTable good = *r.holes();
    const auto with = [&](const HoleTable& table) {
      const EncodedChunk e = encode_hole_chunk(table);
      return bytes.substr(0, at) + std::string(e.bytes.begin(), e.bytes.end()) + bytes.substr(at + 36 + stored);
    };
    const auto refused = [&](const std::string& skin, const std::string& why) {
      write_file(t.path("bad.skin"), skin);
      try {
        SkinReader b = SkinReader::open(t.path("bad.skin"));
        SkinChunk x;
        while (b.next(&x)) {
        }
      } catch (const InputError& e) {
        INFO(e.what());
        CHECK(std::string(e.what()).find(why) != std::string::npos);
        CHECK(std::string(e.what()).find("byte") != std::string::npos);
        return;
      }
      FAIL("accepted a skin whose HOLE chunk " << why);
    };
    HoleTable bad = good;
    bad.refs[0] = static_cast<std::uint32_t>(bad.support.size());
    refused(with(bad), "beyond the support list");
    bad = good;
    bad.holes[0] = bad.support[0] < bad.holes[1] ? bad.support[0] : bad.holes[0];  // a mapped vertex claimed unmapped
    if (bad.holes[0] != good.holes[0]) refused(with(bad), "its record is mapped");
    bad = good;  // one vertex claiming more neighbours than a HOLE chunk may give it
    bad.refs.assign(300, 0);
    bad.refs.insert(bad.refs.end(), good.refs.begin() + good.offsets[1], good.refs.end());
    for (std::size_t k = 1; k < bad.offsets.size(); ++k) bad.offsets[k] = good.offsets[k] - good.offsets[1] + 300;
    refused(with(bad), "neighbours (at most");
    bad = good;
    bad.hole_xyz[0] = std::numeric_limits<float>::quiet_NaN();
    refused(with(bad), "non-finite");
    refused(with(good) .substr(0, at) + with(good).substr(at, 36 + 10), "");  // truncated inside the chunk
  }

  SECTION("far too tight: the vertices with no neighbour in reach are counted and removed, the rest filled") {
    ps.max_abs_d = 0.0002;
    ps.output_path = t.path("many.skin");
    const ParameterizeReport many = parameterize(ps);
    REQUIRE(many.holes_without_neighbours > 0);
    ReconstructSettings rs;
    rs.skin_path = t.path("many.skin");
    rs.control_path = t.path("control.ply");
    rs.output_path = t.path("many.ply");
    rs.unmapped = ReconstructSettings::Unmapped::kRbf;
    const ReconstructReport r = reconstruct(rs);
    CHECK(r.holes_unfilled == many.holes_without_neighbours);
    CHECK(r.holes_filled + r.holes_unfilled == scan.vertex_count() - many.header.mapped_vertices);
    CHECK(r.output_vertices == many.header.mapped_vertices + r.holes_filled);
    // Through the program: the figures in the JSON, the fill on the remove course's output.
    const RunResult cli = run_dermis({"reconstruct", t.path("many.skin"), "--control", t.path("control.ply"), "--unmapped", "rbf",
                                      "-o", t.path("many_cli.ply"), "--json", "--min-coverage", "0"});
    REQUIRE(cli.exit_code == 0);
    const auto j = last_json(cli.out);
    CHECK(j["unmapped"]["filled"] == r.holes_filled);
    CHECK(j["unmapped"]["not_filled_no_neighbour"] == r.holes_unfilled);
    CHECK(read_file(t.path("many_cli.ply")) == read_file(t.path("many.ply")));
  }
}

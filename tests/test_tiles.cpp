// Spatial tiles (issue 11): the capture's result independent of the file's vertex order and of
// its memory limit, and nothing left beside the output.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <random>

#include "engine/mesh/simplify.hpp"
#include "engine/skin/parameterize.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

bool nothing_spilled_beside(const std::string& dir) {
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.find(".spill-") != std::string::npos || n.find(".part-") != std::string::npos) return false;
  }
  return true;
}

std::string control_of(const TriangleMesh& scan, double fraction, const TempDir& t, const std::string& name) {
  SimplifySettings ss;
  ss.target_triangles = static_cast<std::size_t>(fraction * double(scan.triangle_count()));
  write_ply(t.path(name), simplify_mesh(scan, ss));
  return t.path(name);
}

ParameterizeReport capture(const std::string& scan, const std::string& control, const std::string& out, std::uint64_t limit = 0) {
  ParameterizeSettings ps;
  ps.scan_path = scan;
  ps.control_path = control;
  ps.output_path = out;
  ps.subdivide_levels = 2;
  ps.memory_limit = limit;
  return parameterize(ps);
}

}  // namespace

TEST_CASE("spatial tiles: shuffled and coherent copies of igea and the dragon map every vertex identically", "[tiles]") {
  for (const char* name : {"igea", "stanford_dragon_vrip"}) {
    INFO(name);
    TempDir t;
    const TriangleMesh scan = read_mesh(shared_scan(name));
    const std::size_t n = scan.vertex_count();
    // new index of vertex i: perm[i]; faces renumbered.
    std::vector<VertexIndex> perm(n);
    std::iota(perm.begin(), perm.end(), VertexIndex(0));
    std::shuffle(perm.begin(), perm.end(), std::mt19937_64(11));
    TriangleMesh shuffled;
    shuffled.xyz.resize(scan.xyz.size());
    shuffled.triangles.resize(scan.triangles.size());
    for (std::size_t i = 0; i < n; ++i) std::copy_n(&scan.xyz[3 * i], 3, &shuffled.xyz[3 * std::size_t(perm[i])]);
    for (std::size_t k = 0; k < scan.triangles.size(); ++k) shuffled.triangles[k] = perm[scan.triangles[k]];
    write_ply(t.path("shuffled.ply"), shuffled);
    const std::string control = control_of(scan, 0.02, t, "control.ply");
    const ParameterizeReport a = capture(shared_scan(name), control, t.path("coherent.skin"));
    const ParameterizeReport b = capture(t.path("shuffled.ply"), control, t.path("shuffled.skin"));
    CHECK(a.header.mapped_vertices == n);
    CHECK(b.header.mapped_vertices == n);
    CHECK(a.header.kept_triangles == b.header.kept_triangles);
    const std::vector<MappingRecord> ra = skin_records(t.path("coherent.skin")), rb = skin_records(t.path("shuffled.skin"));
    REQUIRE(ra.size() == n);
    REQUIRE(rb.size() == n);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < n; ++i) differ += !same_bits(ra[i], rb[perm[i]]);
    CHECK(differ == 0);
    // The triangles come back as each file has them; keeping the shuffled order costs the
    // shuffled file's triangle chunks the table of their vertices (TRIS mode 3), not the file's
    // scattered numbers through meshoptimizer's codec: measured 4.1 (igea) and 3.8 (dragon)
    // bytes per vertex more than the file in order, against 5.4 and 4.7 without the table.
    // Since the file in order codes its triangles through the order-keeping codec (mode 4:
    // igea 1.72 -> 1.15, the dragon 6.18 -> 4.16 bytes per vertex), and the shuffled copy
    // through it over the table's first uses where that is smaller (mode 5): 4.15 and 3.23.
    const auto same_triangles = [](const std::vector<VertexIndex>& got, const Buffer<VertexIndex>& want) {
      return got.size() == want.size() && std::equal(got.begin(), got.end(), want.begin());
    };
    CHECK(same_triangles(skin_triangles(t.path("coherent.skin")), scan.triangles));
    CHECK(same_triangles(skin_triangles(t.path("shuffled.skin")), shuffled.triangles));
    const double extra = (double(read_file(t.path("shuffled.skin")).size()) - double(read_file(t.path("coherent.skin")).size())) / double(n);
    INFO("the shuffled copy's skin: " << extra << " bytes per vertex more");
    CHECK(extra < 4.5);
    CHECK(a.tiles >= 2);  // more than one tile, so the tiles' composition differed
    CHECK(nothing_spilled_beside(t.dir()));
  }
}

TEST_CASE("spatial tiles: a memory limit that forces spilling gives the same skin byte for byte, and no spill folder remains", "[tiles][spill]") {
  TempDir t;
  const TriangleMesh scan = read_mesh(shared_scan("igea"));
  const std::string control = control_of(scan, 0.02, t, "control.ply");
  const ParameterizeReport whole = capture(shared_scan("igea"), control, t.path("whole.skin"));
  CHECK(whole.spill_bytes == 0);
  CHECK(whole.tiles_flushed_early == 0);
  // 1 MB: the 134,345 records (2.1 MB) spill, and tiles go on before they fill.
  const ParameterizeReport tight = capture(shared_scan("igea"), control, t.path("tight.skin"), 1 << 20);
  CHECK(tight.spill_bytes == scan.vertex_count() * (sizeof(std::uint32_t) + sizeof(MappingRecord)));  // (index, record) entries
  CHECK(tight.tiles_flushed_early > 0);
  CHECK(read_file(t.path("whole.skin")) == read_file(t.path("tight.skin")));
  CHECK(nothing_spilled_beside(t.dir()));

  // Bad input after the spill folder was made: a scan cut in its vertex list.
  const std::string bytes = read_file(shared_scan("igea"));
  write_file(t.path("cut.ply"), bytes.substr(0, bytes.size() / 3));
  CHECK_THROWS_AS(capture(t.path("cut.ply"), control, t.path("cut.skin"), 1 << 20), InputError);
  CHECK_FALSE(exists(t.path("cut.skin")));
  CHECK(nothing_spilled_beside(t.dir()));
}

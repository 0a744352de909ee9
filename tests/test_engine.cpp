// The engine on real scans: exact candidate search, coverage, round trips, following the control.
#include <catch2/catch.hpp>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <tuple>
#include <nlohmann/json.hpp>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/process/heap_warmer.hpp"
#include "engine/process/huge_pages.hpp"
#include "engine/parallel.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/grid_search.hpp"
#include "engine/skin/sweep.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/mesh/simplify.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "kernels/metrics.hpp"
#include "kernels/normals.hpp"
#include "kernels/sparse_subdivision.hpp"
#include "support.hpp"

extern char** environ;

using namespace dermis;
using namespace dermis::test;

namespace {

TriangleMesh control_for(const TriangleMesh& scan, double fraction) {
  SimplifySettings s;
  s.target_triangles = static_cast<std::size_t>(fraction * double(scan.triangle_count()));
  return simplify_mesh(scan, s);
}

MappingSettings default_settings(const Control& c) {
  ParameterizeSettings p;  // the CLI's defaults
  return mapping_settings(p, c);
}

void check_same_records(const std::vector<MappingRecord>& a, const std::vector<MappingRecord>& b) {
  REQUIRE(a.size() == b.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].triangle != b[i].triangle || std::memcmp(&a[i].u, &b[i].u, 4) || std::memcmp(&a[i].v, &b[i].v, 4) ||
        std::memcmp(&a[i].d, &b[i].d, 4))
      ++differ;
  CHECK(differ == 0);
}

}  // namespace

TEST_CASE("the grid search and the sweep choose exactly the mappings of the literal expanded-box bins", "[engine][search]") {
  struct Case { const char* scan; double fraction; int levels; std::size_t stride; };
  for (const Case& k : {Case{"rvcg_humface", 0.05, 2, 1}, Case{"igea", 0.01, 2, 9}, Case{"facefuns_hires_avg_m36", 0.02, 1, 4},
                        Case{"ict_face_identity003", 0.05, 2, 1}}) {
    INFO(k.scan);
    const TriangleMesh scan = read_mesh(shared_scan(k.scan));
    const Control control = prepare_control(control_for(scan, k.fraction), k.levels, NormalWeighting::kEqual);
    std::vector<float> sample;
    for (std::size_t i = 0; i < scan.vertex_count(); i += k.stride) sample.insert(sample.end(), &scan.xyz[3 * i], &scan.xyz[3 * i] + 3);
    const std::size_t n = sample.size() / 3;
    for (Direction dir : {Direction::kThesis, Direction::kExact}) {
      MappingSettings ms = default_settings(control);
      ms.direction = dir;
      const Mapper mapper(control, ms);
      std::vector<MappingRecord> fast(n), slow(n);
      MappingStats st;
      mapper.map(sample.data(), n, fast.data(), &st);
      Mapper::map_brute_force(control, ms, sample.data(), n, slow.data());
      check_same_records(fast, slow);
      CHECK(st.mapped > n * 99 / 100);
      // The sweep (engine/skin/sweep.hpp), with the default retries and, on the ICT face (deep
      // nostrils), with eight, and with eight and the nearest fallback (grid too).
      for (int variant = 0; variant < 4; ++variant) {
        if (variant > 0 && std::string(k.scan) != "ict_face_identity003") continue;
        INFO("sweep, variant " << variant);
        MappingSettings mr = ms;
        if (variant > 0) {
          mr.expansion_retries = 8;
          mr.expansion *= 0.02;  // so that some vertices need more than 16e: the deep retries and the fallback run
        }
        mr.nearest_fallback = variant == 0 ? ms.nearest_fallback : variant >= 2;
        if (variant == 3) mr.fallback_after = 0;
        if (variant > 0) Mapper::map_brute_force(control, mr, sample.data(), n, slow.data());
        std::vector<MappingRecord> swept(n);
        MappingStats ss;
        SweepMapper(control, mr).map(sample.data(), n, swept.data(), &ss);
        check_same_records(swept, slow);
        if (variant == 0) CHECK(ss.retried == st.retried);
        if (variant >= 2) {
          std::vector<MappingRecord> gridded(n);
          MappingStats gs;
          Mapper(control, mr).map(sample.data(), n, gridded.data(), &gs);
          check_same_records(gridded, slow);
          CHECK(gs.by_fallback == ss.by_fallback);
          CHECK(ss.by_fallback > 0);  // the case exercises it
        }
      }
    }
  }
}

TEST_CASE("Loop subdivision: the edge table derived from the coarse one is the sorted table", "[engine][loop]") {
  // subdivided_edge_table must equal build_edge_table on the subdivided triangles, field by field,
  // on an open and a closed real scan and on a level already subdivided; serial and parallel.
  const auto same = [](const EdgeTable& a, const EdgeTable& b) {
    CHECK(a.keys == b.keys);
    CHECK(a.faces == b.faces);
    CHECK(a.of_corner == b.of_corner);
    CHECK(a.corners == b.corners);
  };
  for (const char* name : {"ict_face_identity003", "igea"}) {
    INFO(name);
    TriangleMesh m = read_mesh(shared_scan(name));
    for (int level = 0; level < 2; ++level) {
      INFO("level " << level);
      const EdgeTable coarse = build_edge_table(m.triangles);
      const TriangleMesh fine = loop_subdivide(m, coarse);
      EdgeTable derived, derived_parallel;
      REQUIRE(subdivided_edge_table(m, coarse, &derived));
      REQUIRE(subdivided_edge_table(m, coarse, &derived_parallel, tbb_for));
      const EdgeTable sorted = build_edge_table(fine.triangles);
      REQUIRE(sorted.keys.size() > 2 * coarse.keys.size());
      same(derived, sorted);
      same(derived_parallel, sorted);
      m = fine;
    }
  }
  // Meshes it must refuse (the caller then sorts): a repeated vertex, an edge of three faces, and
  // two faces on the same three vertices, as rvcg_humface has (three such edges). Two levels of
  // loop_subdivide agree with level by level.
  {
    const TriangleMesh scan = read_mesh(shared_scan("rvcg_humface"));
    EdgeTable derived;
    CHECK_FALSE(subdivided_edge_table(scan, build_edge_table(scan.triangles), &derived));
    const TriangleMesh once = loop_subdivide(scan);
    CHECK(loop_subdivide(scan, 2).xyz == loop_subdivide(once).xyz);
  }
  TriangleMesh base;
  base.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1};
  const std::vector<Buffer<VertexIndex>> unclean = {
      {0, 1, 2, 1, 3, 2, 2, 2, 4}, {0, 1, 2, 1, 0, 3, 0, 1, 4}, {0, 1, 2, 0, 2, 1, 1, 3, 2}};
  for (const auto& faces : unclean) {
    base.triangles = faces;
    const EdgeTable coarse = build_edge_table(base.triangles);
    EdgeTable derived;
    CHECK_FALSE(subdivided_edge_table(base, coarse, &derived));
    CHECK(derived.keys.empty());
    const TriangleMesh once = loop_subdivide(base);
    const TriangleMesh twice = loop_subdivide(base, 2);
    const TriangleMesh stepwise = loop_subdivide(once);
    CHECK(twice.triangles == stepwise.triangles);
    CHECK(twice.xyz == stepwise.xyz);
  }
}

TEST_CASE("Loop subdivision and vertex normals give the serial bits when run in parallel", "[engine][parallel]") {
  // rvcg_humface is open (boundary and corner rules); igea closed. Chunks of the parallel loops
  // must neither race nor reorder a sum: the result must be the serial one, bit for bit.
  for (const char* name : {"rvcg_humface", "igea"}) {
    INFO(name);
    const TriangleMesh scan = read_mesh(shared_scan(name));
    const TriangleMesh serial = loop_subdivide(scan, 2);
    const TriangleMesh parallel = loop_subdivide(scan, 2, tbb_for);
    REQUIRE(parallel.triangles == serial.triangles);
    REQUIRE(parallel.xyz.size() == serial.xyz.size());
    CHECK(std::memcmp(parallel.xyz.data(), serial.xyz.data(), serial.xyz.size() * sizeof(float)) == 0);
    for (NormalWeighting w : {NormalWeighting::kEqual, NormalWeighting::kAngle}) {
      std::vector<float> a(serial.xyz.size()), b(serial.xyz.size());
      vertex_normals(serial.xyz, serial.triangles, w, a);
      vertex_normals(serial.xyz, serial.triangles, w, b, tbb_for);
      CHECK(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
      std::size_t unit = 0;  // unit normals, not an all-zero agreement
      for (std::size_t i = 0; i < a.size(); i += 3)
        unit += std::fabs(std::sqrt(a[i] * a[i] + a[i + 1] * a[i + 1] + a[i + 2] * a[i + 2]) - 1.0) < 1e-5;
      CHECK(unit >= a.size() / 3 * 99 / 100);
    }
  }
}

TEST_CASE("a sparse last level: the asked triangles' corners have the whole subdivision's positions and normals, bit for bit", "[engine][loop][sparse]") {
  // An open face (boundary and corner rules), a closed bunny, one with holes and unreferenced
  // vertices, and rvcg_humface (two faces on the same three vertices; refused at its second level);
  // one and two levels; both weightings; serial and parallel. About 3 % of the fine
  // triangles are asked, and every one with a corner on an original vertex of the first 200.
  for (const char* name : {"ict_face_identity003", "npm_bunny", "stanford_bunny_common3d", "rvcg_humface"}) {
    INFO(name);
    const TriangleMesh scan = read_mesh(shared_scan(name));
    for (int levels : {1, 2}) {
      INFO("levels " << levels);
      const TriangleMesh whole = loop_subdivide(scan, levels, tbb_for);
      TriangleMesh coarse;
      EdgeTable edges;
      subdivide_keeping_edges(scan, levels, &coarse, &edges, tbb_for);
      REQUIRE(coarse.xyz == loop_subdivide(scan, levels - 1).xyz);
      std::mt19937 rng(7);
      std::vector<std::uint32_t> wanted;
      for (std::uint32_t f = 0; f < whole.triangle_count(); ++f) {
        const VertexIndex* c = &whole.triangles[3 * std::size_t(f)];
        if (rng() % 32 == 0 || c[0] < 200 || c[1] < 200 || c[2] < 200) wanted.push_back(f);
      }
      REQUIRE(wanted.size() > whole.triangle_count() / 40);
      for (NormalWeighting w : {NormalWeighting::kEqual, NormalWeighting::kAngle}) {
        std::vector<float> normals(whole.xyz.size());
        vertex_normals(whole.xyz, whole.triangles, w, normals, tbb_for);
        for (bool parallel : {false, true}) {
          SparseLevel sparse;
          if (std::string(name) == "rvcg_humface" && levels == 2) {
            // Its fins' first level shares inner edges among four faces: refused, subdivided whole.
            CHECK_FALSE(subdivide_sparse(coarse, edges, wanted, w, &sparse));
            continue;
          }
          REQUIRE(subdivide_sparse(coarse, edges, wanted, w, &sparse, parallel ? tbb_for : serial_for));
          REQUIRE(sparse.triangles.size() == 3 * wanted.size());
          REQUIRE(sparse.xyz.size() < whole.xyz.size() / 2);
          std::size_t position_differ = 0, normal_differ = 0, unit = 0;
          for (std::size_t j = 0; j < wanted.size(); ++j)
            for (int k = 0; k < 3; ++k) {
              const std::size_t a = sparse.triangles[3 * j + k], b = whole.triangles[3 * std::size_t(wanted[j]) + k];
              position_differ += std::memcmp(&sparse.xyz[3 * a], &whole.xyz[3 * b], 12) != 0;
              normal_differ += std::memcmp(&sparse.normals[3 * a], &normals[3 * b], 12) != 0;
              const float* n = &sparse.normals[3 * a];
              unit += std::fabs(std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) - 1.0) < 1e-5;
            }
          CHECK(position_differ == 0);
          CHECK(normal_differ == 0);
          CHECK(unit > 3 * wanted.size() * 99 / 100);
        }
      }
    }
  }
  // An edge of three faces, a triangle repeating a vertex: no sparse level; prepare_control then
  // subdivides the whole mesh.
  TriangleMesh base;
  base.xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1};
  for (const Buffer<VertexIndex>& faces : {Buffer<VertexIndex>{0, 1, 2, 1, 0, 3, 0, 1, 4}, Buffer<VertexIndex>{0, 1, 2, 1, 3, 2, 2, 2, 4}}) {
    base.triangles = faces;
    TriangleMesh coarse;
    EdgeTable edges;
    subdivide_keeping_edges(base, 1, &coarse, &edges);
    SparseLevel sparse;
    const std::vector<std::uint32_t> some = {0, 5, 7};
    CHECK_FALSE(subdivide_sparse(coarse, edges, some, NormalWeighting::kEqual, &sparse));
    const Control whole = prepare_control(base, 1, NormalWeighting::kEqual, false, some);
    CHECK_FALSE(whole.sparse());
    CHECK(whole.mesh.triangle_count() == 12);
  }
}

TEST_CASE("a rebuild on a control far denser than its scan evaluates only the triangles its records name, with the same bits", "[engine][sparse]") {
  // ict_face_identity003 captured on itself subdivided twice: 295K control triangles, 31 per
  // scan vertex. The rebuild on a displaced copy of that control (the same structure) must give
  // the whole control's rebuild bit for bit, from a sparse control.
  TempDir tmp;
  const std::string scan_path = shared_scan("ict_face_identity003");
  const TriangleMesh scan = read_mesh(scan_path);
  ParameterizeSettings ps;
  ps.scan_path = scan_path;
  ps.control_path = scan_path;
  ps.output_path = tmp.path("s.skin");
  ps.subdivide_levels = 2;
  parameterize(ps);
  TriangleMesh moved = scan;
  for (std::size_t i = 0; i < moved.vertex_count(); ++i) {
    const float x = moved.xyz[3 * i], y = moved.xyz[3 * i + 1];
    moved.xyz[3 * i + 2] += 0.4f * std::sin(0.3f * x) * std::cos(0.2f * y);
  }
  write_ply(tmp.path("moved.ply"), moved);
  ReconstructSettings rs;
  rs.skin_path = ps.output_path;
  rs.control_path = tmp.path("moved.ply");
  rs.output_path = tmp.path("r.ply");
  const ReconstructReport rep = reconstruct(rs);
  CHECK(rep.control_triangles == 16 * scan.triangle_count());
  CHECK(rep.control_triangles_evaluated > 0);
  CHECK(rep.control_triangles_evaluated <= scan.vertex_count());
  const std::vector<MappingRecord> records = skin_records(ps.output_path);
  REQUIRE(rep.output_vertices == records.size());  // every vertex mapped
  const Control dense = prepare_control(moved, 2, NormalWeighting::kEqual, false);
  REQUIRE_FALSE(dense.sparse());
  std::vector<float> expect(3 * records.size());
  reconstruct_all(dense, records, rep.direction, expect);
  const TriangleMesh out = read_mesh(rs.output_path);
  REQUIRE(out.xyz.size() == expect.size());
  CHECK(std::memcmp(out.xyz.data(), expect.data(), expect.size() * sizeof(float)) == 0);
  CHECK(out.triangles == scan.triangles);
  // A record naming a triangle the sparse control lacks is refused, not read out of bounds.
  std::vector<std::uint32_t> named = {records[0].triangle};
  const Control sparse = prepare_control(moved, 2, NormalWeighting::kEqual, false, named);
  REQUIRE(sparse.sparse());
  std::vector<float> one(3);
  CHECK_NOTHROW(reconstruct_records(sparse, Span<const MappingRecord>(&records[0], 1), rep.direction, one, 1.0, "s.skin"));
  CHECK(std::memcmp(one.data(), expect.data(), 12) == 0);
  MappingRecord other = records[0];
  other.triangle = records[0].triangle + 1;
  CHECK_THROWS_WITH(reconstruct_records(sparse, Span<const MappingRecord>(&other, 1), rep.direction, one, 1.0, "s.skin"),
                    Catch::Contains("names triangle"));
}

TEST_CASE("round trips on real scans: every vertex mapped and rebuilt within 1e-9 of the diagonal by default, the thesis's procedure within its bound", "[engine][roundtrip][slow]") {
  // Every scan in ../shared/data/scans.
  std::vector<std::string> scans;
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(shared_scan("igea")).parent_path()))
    if (e.path().extension() == ".ply") scans.push_back(e.path().stem().string());
  std::sort(scans.begin(), scans.end());
  REQUIRE(scans.size() >= 30);
  TempDir tmp;
  std::size_t total_beyond = 0, total_vertices = 0;
  for (const std::string& name : scans) {
    const TriangleMesh scan = read_mesh(shared_scan(name));
    const double diag = bounding_box(scan.xyz).diagonal();
    // The defaults (exact direction, the nearest fallback) on a 1 % control; the thesis's
    // procedure (eq. 4.5, no fallback) on a 5 % one.
    for (double fraction : {0.01, 0.05}) {
      const bool defaults = fraction == 0.01;
      INFO(name << " with a control of " << fraction * 100 << " % of its triangles, subdivided twice, "
                << (defaults ? "default settings" : "--direction thesis --fallback none"));
      write_ply(tmp.path("control.ply"), control_for(scan, fraction));
      ParameterizeSettings ps;
      ps.scan_path = shared_scan(name);
      ps.control_path = tmp.path("control.ply");
      ps.output_path = tmp.path("scan.skin");
      ps.subdivide_levels = 2;
      if (!defaults) {
        ps.direction = Direction::kThesis;
        ps.nearest_fallback = false;
      }
      const ParameterizeReport pr = parameterize(ps);
      const SkinHeader& h = pr.header;
      REQUIRE(h.scan_vertices == scan.vertex_count());
      REQUIRE(h.scan_triangles == scan.triangle_count());
      const double coverage = double(h.mapped_vertices) / double(h.scan_vertices);
      if (defaults) {
        CHECK(h.mapped_vertices == h.scan_vertices);
        CHECK(h.params.direction == Direction::kExact);
        CHECK(h.params.fallback == FallbackPolicy::kNearest);
      } else {
        CHECK(coverage >= 0.999);
        CHECK(h.params.fallback == FallbackPolicy::kNone);
      }
      // Which vertices a rebuild keeps, from the skin itself and the scan's own triangles: the
      // mapped ones in at least one triangle whose three corners are mapped.
      std::vector<char> mapped;
      std::vector<float> offset;  // |d| of each vertex
      {
        SkinReader r = SkinReader::open(ps.output_path);
        SkinChunk c;
        while (r.next(&c))
          if (c.type == SkinChunk::Type::kVertices)
            for (const MappingRecord& m : c.records) {
              mapped.push_back(m.triangle != kNoTriangle);
              offset.push_back(std::fabs(m.d));
            }
      }
      std::vector<char> kept(mapped.size(), 0);
      for (std::size_t t = 0; t < scan.triangle_count(); ++t) {
        const VertexIndex* f = &scan.triangles[3 * t];
        if (mapped[f[0]] && mapped[f[1]] && mapped[f[2]]) kept[f[0]] = kept[f[1]] = kept[f[2]] = 1;
      }
      const std::size_t kept_count = static_cast<std::size_t>(std::count(kept.begin(), kept.end(), 1));
      double worst[2] = {0, 0};
      // Default rebuilds past 1e-9 of the diagonal, and whether each is within the float spacing
      // of its coordinates or of its offset d (float32 u, v, d address no finer point).
      std::size_t beyond = 0, beyond_float = 0;
      for (Direction dir : {Direction::kExact, Direction::kThesis}) {
        ReconstructSettings rs;
        rs.skin_path = ps.output_path;
        rs.control_path = ps.control_path;
        rs.output_path = tmp.path("rebuilt.ply");
        rs.direction = dir;
        const ReconstructReport rr = reconstruct(rs);
        const TriangleMesh out = read_mesh(rs.output_path);
        // No vertex in no triangle (issue 16): the mapped vertices less those whose triangles all went.
        REQUIRE(out.vertex_count() == kept_count);
        CHECK(rr.unreferenced_vertices == h.mapped_vertices - kept_count);
        REQUIRE(out.triangle_count() == h.kept_triangles);
        CHECK(rr.output_triangles == h.kept_triangles);
        // Scan order kept: output vertex k is the k-th kept scan vertex.
        std::vector<VertexIndex> remap(scan.vertex_count(), kNoTriangle);
        VertexIndex k = 0;
        for (std::size_t i = 0; i < scan.vertex_count(); ++i) {
          if (!kept[i]) continue;
          remap[i] = k;
          const double e = norm(load3(out.xyz.data(), k) - load3(scan.xyz.data(), i));
          worst[int(dir)] = std::max(worst[int(dir)], e);
          if (defaults && dir == Direction::kExact && e > 1e-9 * diag) {
            ++beyond;
            for (int c = 0; c < 3; ++c) {
              const float x = std::max(std::fabs(scan.xyz[3 * i + c]), offset[i]);
              const double spacing = double(std::nextafter(x, std::numeric_limits<float>::infinity())) - x;
              beyond_float += std::fabs(double(out.xyz[3 * k + c]) - scan.xyz[3 * i + c]) > spacing;
            }
          }
          ++k;
        }
        // Connectivity: the scan's triangles with all corners mapped, renumbered, in order.
        std::size_t t_out = 0;
        bool same = true;
        for (std::size_t t = 0; t < scan.triangle_count(); ++t) {
          const VertexIndex* f = &scan.triangles[3 * t];
          if (remap[f[0]] == kNoTriangle || remap[f[1]] == kNoTriangle || remap[f[2]] == kNoTriangle) continue;
          for (int c = 0; c < 3; ++c) same = same && out.triangles[3 * t_out + c] == remap[f[c]];
          ++t_out;
        }
        CHECK(same);
      }
      if (defaults) {
        // Within 1e-9 of the diagonal but for a few vertices whose float32 (u, v, d) address no
        // point that fine (far from the control, or on a coordinate whose float spacing is finer
        // than u's and v's steps across the triangle): at most 1 % of a scan, 1 in 1,000 of all
        // vertices (checked below), none beyond 5e-8.
        INFO(beyond << " vertices beyond 1e-9 of the diagonal (" << beyond_float << " coordinates beyond a float spacing), worst "
                    << worst[int(Direction::kExact)] / diag);
        CHECK(beyond * 100 <= scan.vertex_count());
        CHECK(worst[int(Direction::kExact)] <= 5e-8 * diag);
        total_beyond += beyond;
        total_vertices += scan.vertex_count();
      } else {
        CHECK(worst[int(Direction::kExact)] <= 1e-5 * diag);
        // Eq. 4.5: bounded by the reconstruction-error heuristic (plus float storage of u, v, d).
        CHECK(worst[int(Direction::kThesis)] <= h.params.max_error * 1.001 + 1e-5 * diag);
      }
      std::cout << "roundtrip " << name << " control " << h.control.triangles << " tris: coverage "
                << 100 * coverage << " %, unmapped " << h.scan_vertices - h.mapped_vertices << ", max error exact "
                << worst[int(Direction::kExact)] / diag << ", thesis " << worst[int(Direction::kThesis)] / diag
                << " of the diagonal" << (defaults ? ", beyond 1e-9: " + std::to_string(beyond) : std::string()) << "\n";
    }
  }
  std::cout << "default rebuilds beyond 1e-9 of the diagonal: " << total_beyond << " of " << total_vertices << " vertices\n";
  CHECK(total_beyond * 1000 <= total_vertices);
}

namespace {
struct Motion {
  double R[3][3];
  Vec3 t;
  double s;
  Vec3 apply(const Vec3& p) const {
    return Vec3{R[0][0] * p.x + R[0][1] * p.y + R[0][2] * p.z, R[1][0] * p.x + R[1][1] * p.y + R[1][2] * p.z,
                R[2][0] * p.x + R[2][1] * p.y + R[2][2] * p.z} * s + t;
  }
};
Motion rotation(double ax, double ay, double az, Vec3 t, double s) {
  const double cx = std::cos(ax), sx = std::sin(ax), cy = std::cos(ay), sy = std::sin(ay), cz = std::cos(az), sz = std::sin(az);
  Motion m{{{cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx},
            {sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx},
            {-sy, cy * sx, cy * cx}},
           t, s};
  return m;
}
TriangleMesh moved(const TriangleMesh& m, const Motion& x) {
  TriangleMesh r = m;
  for (std::size_t i = 0; i < m.vertex_count(); ++i) store3(r.xyz.data() + 3 * i, x.apply(load3(m.xyz.data(), i)));
  return r;
}
}  // namespace

TEST_CASE("the reconstruction follows rigid motions and uniform scaling of the control", "[engine][follow]") {
  TempDir tmp;
  for (const char* name : {"igea", "facefuns_hires_avg_f36", "rvcg_humface"}) {
    INFO(name);
    const TriangleMesh scan = read_mesh(shared_scan(name));
    const double diag = bounding_box(scan.xyz).diagonal();
    const TriangleMesh control = control_for(scan, 0.02);
    write_ply(tmp.path("c.ply"), control);
    ParameterizeSettings ps;
    ps.scan_path = shared_scan(name);
    ps.control_path = tmp.path("c.ply");
    ps.output_path = tmp.path("s.skin");
    ps.subdivide_levels = 2;
    parameterize(ps);
    // d of every record the rebuild keeps (mapped, in a triangle of mapped corners), for the
    // scaling bound.
    std::vector<float> d;
    {
      std::vector<MappingRecord> records;
      SkinReader r = SkinReader::open(ps.output_path);
      SkinChunk c;
      while (r.next(&c))
        if (c.type == SkinChunk::Type::kVertices) records.insert(records.end(), c.records.begin(), c.records.end());
      std::vector<char> kept(records.size(), 0);
      const auto mapped = [&](VertexIndex v) { return records[v].triangle != kNoTriangle; };
      for (std::size_t t = 0; t < scan.triangle_count(); ++t) {
        const VertexIndex* f = &scan.triangles[3 * t];
        if (mapped(f[0]) && mapped(f[1]) && mapped(f[2])) kept[f[0]] = kept[f[1]] = kept[f[2]] = 1;
      }
      for (std::size_t i = 0; i < records.size(); ++i)
        if (kept[i]) d.push_back(records[i].d);
    }
    for (Direction dir : {Direction::kThesis, Direction::kExact}) {
      ReconstructSettings rs;
      rs.skin_path = ps.output_path;
      rs.control_path = tmp.path("c.ply");
      rs.output_path = tmp.path("base.ply");
      rs.direction = dir;
      reconstruct(rs);
      const TriangleMesh base = read_mesh(rs.output_path);
      const Vec3 shift{0.3 * diag, -0.2 * diag, 0.1 * diag};
      for (const Motion& m : {rotation(0, 0, 0, shift, 1.0), rotation(0.3, -1.1, 2.0, shift, 1.0),
                              rotation(0.7, 0.2, -0.4, Vec3{}, 1.01), rotation(0, 0, 0, Vec3{}, 2.0)}) {
        write_ply(tmp.path("moved.ply"), moved(control, m));
        rs.control_path = tmp.path("moved.ply");
        rs.output_path = tmp.path("moved_rebuilt.ply");
        reconstruct(rs);
        const TriangleMesh out = read_mesh(rs.output_path);
        REQUIRE(out.vertex_count() == base.vertex_count());
        double worst = 0, worst_scale_law = 0;
        for (std::size_t i = 0; i < out.vertex_count(); ++i) {
          const double e = norm(load3(out.xyz.data(), i) - m.apply(load3(base.xyz.data(), i)));
          worst = std::max(worst, e);
          // d is a length (eq. 4.2): scaling the control by s moves P by s but keeps d, so each vertex
          // lands (s - 1) |d| from s V, along the offset direction.
          worst_scale_law = std::max(worst_scale_law, std::fabs(e - std::fabs(m.s - 1) * std::fabs(d[i])));
        }
        INFO("scale " << m.s << ", direction " << to_string(dir) << ": worst " << worst / diag << " of the diagonal");
        if (m.s == 1.0) CHECK(worst <= 1e-4 * diag);
        CHECK(worst_scale_law <= 1e-5 * diag * m.s);
        // With offsets scaled by the control's size, the whole reconstruction follows the scaling.
        rs.offset_scale = ReconstructSettings::OffsetScale::kControlSize;
        rs.output_path = tmp.path("scaled_offsets.ply");
        const ReconstructReport rr = reconstruct(rs);
        CHECK(rr.offset_factor == Approx(m.s).epsilon(1e-5));
        const TriangleMesh out2 = read_mesh(rs.output_path);
        double worst2 = 0;
        for (std::size_t i = 0; i < out2.vertex_count(); ++i)
          worst2 = std::max(worst2, norm(load3(out2.xyz.data(), i) - m.apply(load3(base.xyz.data(), i))));
        CHECK(worst2 <= 1e-4 * diag * m.s);
        rs.offset_scale = ReconstructSettings::OffsetScale::kNone;
      }
    }
  }
}

TEST_CASE("reconstruct refuses a control of another structure", "[engine][fingerprint]") {
  TempDir tmp;
  const TriangleMesh scan = small_scan(4000);
  write_ply(tmp.path("scan.ply"), scan);
  write_ply(tmp.path("c.ply"), control_for(scan, 0.05));
  write_ply(tmp.path("other.ply"), control_for(scan, 0.04));
  ParameterizeSettings ps;
  ps.scan_path = tmp.path("scan.ply");
  ps.control_path = tmp.path("c.ply");
  ps.output_path = tmp.path("s.skin");
  ps.subdivide_levels = 1;
  parameterize(ps);
  ReconstructSettings rs;
  rs.skin_path = ps.output_path;
  rs.control_path = tmp.path("other.ply");
  rs.output_path = tmp.path("r.ply");
  CHECK_THROWS_WITH(reconstruct(rs), Catch::Contains("control does not match the skin"));
  CHECK_FALSE(exists(rs.output_path));
  rs.control_path = tmp.path("c.ply");
  rs.subdivide_levels = 2;  // the same control, subdivided differently
  CHECK_THROWS_WITH(reconstruct(rs), Catch::Contains("does not match"));
  rs.subdivide_levels.reset();
  CHECK_NOTHROW(reconstruct(rs));
}

TEST_CASE("nearest triangles: the lowest index among equally near ones, in any order and from any bound", "[engine][compare]") {
  // Points above the scan's vertices have several equally near triangles (the vertex's fan):
  // the answer must be the lowest-indexed of them, one by one or many at once.
  const TriangleMesh scan = read_mesh(shared_scan("rvcg_humface"));
  std::vector<float> normals(scan.xyz.size());
  vertex_normals(scan.xyz, scan.triangles, NormalWeighting::kEqual, normals);
  std::vector<std::uint32_t> lowest(scan.vertex_count(), kNoTriangle);  // per vertex, its lowest triangle
  for (std::size_t t = scan.triangle_count(); t-- > 0;)
    for (int k = 0; k < 3; ++k) lowest[scan.triangles[3 * t + k]] = static_cast<std::uint32_t>(t);
  const SurfaceQuery q(scan);
  std::vector<float> pts;
  std::vector<std::uint32_t> expect, ids;
  for (std::size_t v = 0; v < scan.vertex_count(); v += 11) {
    if (lowest[v] == kNoTriangle) continue;
    const Vec3 p = load3(scan.xyz.data(), v);
    pts.insert(pts.end(), {float(p.x), float(p.y), float(p.z)});  // on the vertex: its whole fan is at 0
    expect.push_back(lowest[v]);
    ids.push_back(static_cast<std::uint32_t>(ids.size()));
  }
  std::vector<TriangleIndex> many(ids.size());
  q.nearest_triangles(pts.data(), ids, many.data());
  std::size_t agree_one = 0, agree_many = 0;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    TriangleIndex one = kNoTriangle;
    CHECK(q.distance(load3(pts.data(), k), &one) == 0);
    agree_one += one == expect[k];
    agree_many += many[k] == expect[k];
  }
  CHECK(ids.size() > 500);
  CHECK(agree_one == ids.size());
  CHECK(agree_many == ids.size());
}

TEST_CASE("compare: brute force on a real scan and a perturbed holed copy and the offset of a shifted plane", "[engine][compare]") {
  // A: a real scan (closed, 1,839 vertices). B: a copy made independently of the code under
  // test, every vertex moved along its normal by a random amount up to 1 % of the diagonal,
  // the whole shifted, and every 7th triangle dropped (so the two directions differ).
  const TriangleMesh a = read_mesh(shared_scan("npm_bunny"));
  const double diag = bounding_box(a.xyz).diagonal();
  TriangleMesh b = a;
  {
    std::vector<float> n(a.xyz.size());
    vertex_normals(a.xyz, a.triangles, NormalWeighting::kEqual, n);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> U(-0.01, 0.01);
    for (std::size_t i = 0; i < b.vertex_count(); ++i)
      store3(b.xyz.data() + 3 * i, load3(a.xyz.data(), i) + load3(n.data(), i) * (U(rng) * diag) + Vec3{0.002 * diag, -0.001 * diag, 0});
    b.triangles.clear();
    for (std::size_t t = 0; t < a.triangle_count(); ++t)
      if (t % 7 != 3) b.triangles.insert(b.triangles.end(), a.triangles.begin() + 3 * t, a.triangles.begin() + 3 * t + 3);
  }
  // The oracle: every vertex against every triangle, kernels/metrics.hpp's point-to-triangle
  // distance, no acceleration structure and no search order.
  const auto brute_force = [](const TriangleMesh& from, const TriangleMesh& to) {
    DistanceStats st;
    std::vector<char> on_surface(from.vertex_count(), 0);  // a vertex in no triangle is not measured
    for (VertexIndex v : from.triangles) on_surface[v] = 1;
    for (std::size_t i = 0; i < from.vertex_count(); ++i) {
      if (!on_surface[i]) continue;
      const Vec3 p = load3(from.xyz.data(), i);
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t t = 0; t < to.triangle_count(); ++t) {
        const VertexIndex* v = &to.triangles[3 * t];
        best = std::min(best, norm(closest_point_on_triangle(p, load3(to.xyz.data(), v[0]), load3(to.xyz.data(), v[1]), load3(to.xyz.data(), v[2])) - p));
      }
      st.add(best);
    }
    return st;
  };
  const DistanceStats want_ab = brute_force(a, b), want_ba = brute_force(b, a);
  const CompareReport got = compare_meshes(a, b);
  // The case is not trivial: both ways are far from zero and from each other.
  REQUIRE(want_ab.max > 0.005 * diag);
  REQUIRE(want_ba.max > 0.005 * diag);
  REQUIRE(std::abs(want_ab.sum - want_ba.sum) > 1e-3 * want_ab.sum);
  for (const auto& [name, g, w] : {std::tuple<const char*, DistanceStats, DistanceStats>{"a_to_b", got.a_to_b, want_ab}, {"b_to_a", got.b_to_a, want_ba}}) {
    INFO(name);
    CHECK(g.count == w.count);
    CHECK(g.min == Approx(w.min).epsilon(1e-9).margin(1e-12 * diag));
    CHECK(g.max == Approx(w.max).epsilon(1e-9));
    CHECK(g.sum == Approx(w.sum).epsilon(1e-9));
    CHECK(g.sum_sq == Approx(w.sum_sq).epsilon(1e-9));
  }
  CHECK(got.a_vertices == a.vertex_count());
  CHECK(got.b_triangles == b.triangle_count());
  CHECK(got.diagonal == Approx(bounding_box(b.xyz).diagonal()));
  CHECK(got.hausdorff() == Approx(std::max(want_ab.max, want_ba.max)).epsilon(1e-9));
  // A plane and a parallel plane 0.25 above it.
  TriangleMesh p, q;
  p.xyz = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  p.triangles = {0, 1, 2, 0, 2, 3};
  q = p;
  for (std::size_t i = 2; i < q.xyz.size(); i += 3) q.xyz[i] = 0.25f;
  const CompareReport r = compare_meshes(p, q);
  CHECK(r.a_to_b.min == Approx(0.25));
  CHECK(r.a_to_b.max == Approx(0.25));
  CHECK(r.b_to_a.rms() == Approx(0.25));
  CHECK(r.hausdorff() == Approx(0.25));
  // Two different surfaces, compared again and again: the same sums to the bit (they are
  // added in vertex order, not in whatever order the threads finish).
  const TriangleMesh s = read_mesh(shared_scan("ict_face_identity003"));
  const TriangleMesh t = read_mesh(shared_scan("ict_face_identity007"));
  const CompareReport first = compare_meshes(s, t);
  REQUIRE(first.a_to_b.sum > 0);
  for (int k = 0; k < 4; ++k) {
    const CompareReport again = compare_meshes(s, t);
    CHECK(again.a_to_b.sum == first.a_to_b.sum);
    CHECK(again.a_to_b.sum_sq == first.a_to_b.sum_sq);
    CHECK(again.b_to_a.sum == first.b_to_a.sum);
    CHECK(again.b_to_a.sum_sq == first.b_to_a.sum_sq);
  }
}

namespace {

std::size_t resident_bytes() {  // /proc/self/statm: size, resident (pages)
  std::ifstream f("/proc/self/statm");
  std::size_t size = 0, resident = 0;
  f >> size >> resident;
  return resident * static_cast<std::size_t>(::sysconf(_SC_PAGESIZE));
}

constexpr std::size_t kWarmBytes = std::size_t(256) << 20;

// Runs this test binary's hidden heap-warmer child in a fresh process (without the malloc
// tunables: it acquires them by re-executing itself the way dermis's main does), with `extra`
// added to the environment; returns the child's report.
nlohmann::json run_warmer_child(const std::vector<std::string>& extra) {
  TempDir t;
  const std::string report = t.path("report.json");
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) {
    const std::string v = *e;
    if (v.rfind("GLIBC_TUNABLES=", 0) == 0 || v.rfind("DERMIS_NO_REEXEC=", 0) == 0 || v.rfind("DERMIS_NO_WARM=", 0) == 0) continue;
    env.push_back(v);
  }
  env.push_back("DERMIS_TEST_WARMER_REPORT=" + report);
  env.insert(env.end(), extra.begin(), extra.end());
  const std::string self = std::filesystem::canonical("/proc/self/exe").string();
  std::vector<std::string> args = {self, "[.heap-warmer-child]"};
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
  pid_t pid;
  REQUIRE(posix_spawn(&pid, self.c_str(), &fa, nullptr, argv.data(), envp.data()) == 0);
  posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  std::ifstream in(report);
  REQUIRE(in.good());
  return nlohmann::json::parse(in);
}

}  // namespace

// The child of the next test (hidden: run only by it). It measures and reports; the parent judges.
TEST_CASE("heap-warmer child process: warm a block, then allocate and write an array of the same size", "[.heap-warmer-child]") {
  const char* report = std::getenv("DERMIS_TEST_WARMER_REPORT");
  if (!report) return;  // run by hand: nothing to report to
  // What dermis's main does first (engine/cli/main.cpp): re-execute with the malloc tunables.
  std::vector<std::string> args;
  {
    std::ifstream f("/proc/self/cmdline", std::ios::binary);
    for (std::string a; std::getline(f, a, '\0');) args.push_back(a);
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  reexec_with_huge_pages(argv.data());  // returns only in the re-executed process (or on failure)
  nlohmann::json j;
  const char* tunables = std::getenv("GLIBC_TUNABLES");
  j["tunables"] = tunables ? tunables : "";
  j["keeps_freed_pages"] = heap_keeps_freed_pages();
  char* const brk0 = static_cast<char*>(::sbrk(0));
  const std::size_t rss0 = resident_bytes();
  {
    HeapWarmer w(kWarmBytes);
    j["started"] = w.started();
    w.join();
    j["started_after_join"] = w.started();
  }
  char* const brk1 = static_cast<char*>(::sbrk(0));
  const std::size_t rss1 = resident_bytes();
  // The step that needs the memory: one array of the warmed size, every page written.
  char* p = static_cast<char*>(std::malloc(kWarmBytes));
  REQUIRE(p);
  char* const brk2 = static_cast<char*>(::sbrk(0));
  for (std::size_t i = 0; i < kWarmBytes; i += 4096) reinterpret_cast<volatile char*>(p)[i] = 1;
  const std::size_t rss2 = resident_bytes();
  // In the brk heap ([heap] of /proc/self/maps), not a mapping of its own.
  std::uintptr_t heap_start = 0;
  {
    std::ifstream maps("/proc/self/maps");
    for (std::string line; std::getline(maps, line);)
      if (line.find("[heap]") != std::string::npos) heap_start = std::stoull(line.substr(0, line.find('-')), nullptr, 16);
  }
  j["array_in_heap"] = heap_start != 0 && reinterpret_cast<std::uintptr_t>(p) >= heap_start && p + kWarmBytes <= brk2;
  std::free(p);
  j["heap_growth_by_warmer"] = static_cast<double>(brk1 - brk0);
  j["heap_growth_by_array"] = static_cast<double>(brk2 - brk1);
  j["rss_growth_by_warmer"] = double(rss1) - double(rss0);
  j["rss_growth_by_array"] = double(rss2) - double(rss1);
  std::ofstream(report) << j.dump() << "\n";
}

TEST_CASE("heap warmer: with dermis's malloc settings it faults the block in, and the next array reuses its pages",
          "[engine][memory]") {
#if defined(__SANITIZE_ADDRESS__)
  // AddressSanitizer's allocator replaces glibc's: no tunables, the warmer is inert (next test).
  REQUIRE_FALSE(heap_keeps_freed_pages());
  return;
#endif
  const double bytes = double(kWarmBytes);
  const nlohmann::json warm = run_warmer_child({});
  INFO(warm.dump());
  REQUIRE(warm["keeps_freed_pages"] == true);  // the re-exec gave the child the tunables
  CHECK(warm["tunables"].get<std::string>().find("glibc.malloc.mmap_max=0") != std::string::npos);
  CHECK(warm["started"] == true);
  CHECK(warm["started_after_join"] == true);
  // Every page of the block was written (resident), and stayed in the process after the free:
  // the heap grew by the block (a brk heap, not a mapping) and was not trimmed.
  CHECK(warm["rss_growth_by_warmer"].get<double>() >= 0.95 * bytes);
  CHECK(warm["heap_growth_by_warmer"].get<double>() >= 0.95 * bytes);
  // The later array is carved from those pages: the heap need not grow, and it faults in next
  // to nothing new.
  CHECK(warm["array_in_heap"] == true);
  CHECK(warm["heap_growth_by_array"].get<double>() <= 0.05 * bytes);
  CHECK(warm["rss_growth_by_array"].get<double>() <= 0.05 * bytes);

  // The same child with the warmer switched off (DERMIS_NO_WARM): nothing before, the array pays.
  const nlohmann::json cold = run_warmer_child({"DERMIS_NO_WARM=1"});
  INFO(cold.dump());
  REQUIRE(cold["keeps_freed_pages"] == true);
  CHECK(cold["started"] == false);
  CHECK(cold["rss_growth_by_warmer"].get<double>() <= 0.05 * bytes);
  CHECK(cold["heap_growth_by_warmer"].get<double>() <= 0.05 * bytes);
  CHECK(cold["array_in_heap"] == true);
  CHECK(cold["heap_growth_by_array"].get<double>() >= 0.95 * bytes);
  CHECK(cold["rss_growth_by_array"].get<double>() >= 0.95 * bytes);
}

TEST_CASE("heap warmer: inert where the warmed pages would be lost", "[engine][memory]") {
  // The tests run without dermis's malloc settings (no re-exec): freed blocks go back to the
  // system, so warming would only cost; and below 64 MB it never starts.
  REQUIRE_FALSE(heap_keeps_freed_pages());
  HeapWarmer big(std::size_t(1) << 30);
  CHECK_FALSE(big.started());
  HeapWarmer small(std::size_t(1) << 20);
  CHECK_FALSE(small.started());
  big.join();  // harmless when not started
}

// Chapter 5 on real faces: 3D skin transfer, the center face, shape and detail exaggeration.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

#include "engine/face/applications.hpp"
#include "engine/face/detail.hpp"
#include "engine/face/hierarchy.hpp"
#include "engine/spatial/compare.hpp"
#include "formats/mesh_io.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;
namespace fs = std::filesystem;

namespace {

double mean_distance(const TriangleMesh& a, const TriangleMesh& b) { return compare_meshes(a, b).a_to_b.mean(); }


}  // namespace

TEST_CASE("applications on hierarchy with 3D skins: transfer between ICT identities, center face, shape and detail exaggeration", "[applications][skins]") {
  TempDir t;
  const std::string a = t.path("A"), b = t.path("B");
  build_hierarchy(face_hierarchy(shared_scan("ict_face_identity000"), shared_landmarks("ict_face_identity000"), a));
  build_hierarchy(face_hierarchy(shared_scan("ict_face_identity001"), shared_landmarks("ict_face_identity001"), b));
  const TriangleMesh scan_a = read_mesh(shared_scan("ict_face_identity000"));
  const TriangleMesh high_a = read_mesh(a + "/high.ply"), high_b = read_mesh(b + "/high.ply");

  SECTION("transfer (5.1): A's skin on B's shape has A's triangles and lies on B, far from A; onto A itself it gives A's scan back") {
    TransferSettings ts;
    ts.skin_path = a + "/D_O-H.skin";
    ts.onto_dir = b;
    ts.output_path = t.path("AB.ply");
    const TransferReport r = transfer_skin(ts);
    CHECK(r.level == "high");
    const TriangleMesh ab = read_mesh(t.path("AB.ply"));
    CHECK(ab.triangle_count() == scan_a.triangle_count());
    CHECK(ab.triangles == scan_a.triangles);  // the donor's connectivity, every triangle
    const double to_b = mean_distance(ab, high_b), to_a = mean_distance(ab, high_a);
    INFO("mean distance to B's high level " << to_b << ", to A's " << to_a);
    CHECK(to_b * 3 < to_a);  // measured: 4.2x (mean 0.13 % against 0.59 % of the diagonal)
    ts.onto_dir = a;
    ts.output_path = t.path("AA.ply");
    transfer_skin(ts);
    const TriangleMesh aa = read_mesh(t.path("AA.ply"));
    REQUIRE(aa.xyz.size() == scan_a.xyz.size());
    double worst = 0;
    for (std::size_t i = 0; i < aa.xyz.size(); ++i) worst = std::max(worst, double(std::fabs(aa.xyz[i] - scan_a.xyz[i])));
    CHECK(worst < 1e-6 * compare_meshes(aa, scan_a).diagonal);
    // Through the program: the same bytes.
    const RunResult cli = run_dermis({"transfer", "--skin", a + "/D_O-H.skin", "--onto", b, "-o", t.path("AB2.ply"), "-q"});
    CHECK(cli.exit_code == 0);
    CHECK(read_file(t.path("AB2.ply")) == read_file(t.path("AB.ply")));
  }

  SECTION("center face (5.2.1) is the plain mean; exaggeration by 0 is the identity, by ef follows eq. 5.5; detail exaggeration by 0 recomposes the high model exactly") {
    const CenterReport c = center_faces({a, b}, t.path("C"));
    CHECK(c.faces == 2);
    CHECK(c.levels.size() == 4);
    CHECK(c.details.size() == 3);
    for (const char* level : kLevels) {
      INFO(level);
      const TriangleMesh ma = read_level(a, level), mb = read_level(b, level), mc = read_level(t.path("C"), level);
      REQUIRE(mc.xyz.size() == ma.xyz.size());
      bool mean = true;
      for (std::size_t i = 0; i < mc.xyz.size(); ++i) mean = mean && mc.xyz[i] == static_cast<float>((double(ma.xyz[i]) + double(mb.xyz[i])) / 2);
      CHECK(mean);
      CHECK(mc.triangles == ma.triangles);
    }
    {  // center detail: the mean magnitude (eq. 5.12)
      const Detail da = read_detail(a + "/D_H-L.detail"), db = read_detail(b + "/D_H-L.detail"), dc = read_detail(t.path("C/center_D_H-L.detail"));
      const auto len = [](const Detail& d, std::size_t i) { return std::sqrt(d.offsets[3 * i] * d.offsets[3 * i] + d.offsets[3 * i + 1] * d.offsets[3 * i + 1] + d.offsets[3 * i + 2] * d.offsets[3 * i + 2]); };
      double worst = 0;
      for (std::size_t i = 0; i < dc.offsets.size() / 3; ++i) worst = std::max(worst, std::fabs(dc.offsets[3 * i] - (len(da, i) + len(db, i)) / 2));
      CHECK(worst < 1e-12);
    }
    ExaggerateSettings es;
    es.person_dir = a;
    es.center_dir = t.path("C");
    es.level = "low";
    es.factor = 0;
    es.out_dir = t.path("X0");
    const ExaggerateReport r0 = exaggerate_and_rebuild(es);
    CHECK(r0.rebuilt);
    CHECK(read_mesh(t.path("X0/low_exaggerated.ply")).xyz == read_level(a, "low").xyz);
    {  // factor 0: the scan rebuilt on A's own low level
      TransferSettings ts;
      ts.skin_path = a + "/D_O-L.skin";
      ts.onto_dir = a;
      ts.output_path = t.path("A_low.ply");
      transfer_skin(ts);
      CHECK(read_file(t.path("X0/scan_exaggerated.ply")) == read_file(t.path("A_low.ply")));
    }
    es.factor = 0.6;
    es.out_dir = t.path("X6");
    const ExaggerateReport r6 = exaggerate_and_rebuild(es);
    CHECK(r6.max_move > 0);
    const TriangleMesh ex = read_mesh(t.path("X6/low_exaggerated.ply")), la = read_level(a, "low"), lc = read_level(t.path("C"), "low");
    double worst = 0;
    for (std::size_t i = 0; i < ex.xyz.size(); ++i)
      worst = std::max(worst, std::fabs(double(ex.xyz[i]) - (double(lc.xyz[i]) + 1.6 * (double(la.xyz[i]) - double(lc.xyz[i])))));
    CHECK(worst < 1e-5);
    const TriangleMesh scan_ex = read_mesh(t.path("X6/scan_exaggerated.ply"));
    CHECK(scan_ex.triangle_count() == scan_a.triangle_count());
    // The exaggerated scan moved away from the center by about what its level moved.
    CHECK(mean_distance(scan_ex, lc) > mean_distance(scan_a, lc));

    DetailExaggerateSettings ds;
    ds.person_dir = a;
    ds.center_dir = t.path("C");
    ds.detail = "H-L";
    ds.factor = 0;
    ds.out_dir = t.path("D0");
    exaggerate_detail_and_recompose(ds);
    CHECK(read_mesh(t.path("D0/high_exaggerated.ply")).xyz == high_a.xyz);
    ds.factor = 0.9;
    ds.out_dir = t.path("D9");
    exaggerate_detail_and_recompose(ds);
    const TriangleMesh dex = read_mesh(t.path("D9/high_exaggerated.ply"));
    const TriangleMesh pre = loop_subdivide(read_level(a, "low"), 4);
    const Detail da = read_detail(a + "/D_H-L.detail"), dc = read_detail(t.path("C/center_D_H-L.detail"));
    double worst_d = 0;
    for (std::size_t v = 0; v < dex.vertex_count(); ++v) {
      const double* d = &da.offsets[3 * v];
      const double l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (int k = 0; k < 3; ++k) {
        const double want = double(pre.xyz[3 * v + std::size_t(k)]) + (l > 0 ? d[k] + 0.9 * (l - dc.offsets[3 * v]) * d[k] / l : 0.0);
        worst_d = std::max(worst_d, std::fabs(double(dex.xyz[3 * v + std::size_t(k)]) - want));
      }
    }
    CHECK(worst_d < 1e-4);

    // `dermis report` shows each output folder: before | after | the change, from its manifest.
    const struct {
      const char* folder;
      const char* kind;
      int images;
    } pages[] = {{"X6", "exaggerate", 2}, {"D9", "exaggerate-detail", 1}, {"C", "center", 3}};
    for (const auto& pg : pages) {
      INFO(pg.folder);
      const RunResult rr = run_dermis({"report", t.path(pg.folder), "-o", t.path(std::string(pg.folder) + ".html"), "--json"});
      REQUIRE(rr.exit_code == 0);
      const nlohmann::json rj = last_json(rr);
      CHECK(rj["kind"] == pg.kind);
      CHECK(rj["images"] == pg.images);  // X6: the level and the rebuilt scan; C: its levels and each of the two members
      const std::string html = read_file(t.path(std::string(pg.folder) + ".html"));
      CHECK(html.find("data:image/png;base64,") != std::string::npos);
      // The page's own figures: the change under each picture's caption, the members' table.
      CHECK(html.find(pg.kind == std::string("center") ? "apart from the center" : "and the move of each vertex") != std::string::npos);
    }
  }

  SECTION("bad input: another structure names both fingerprints; a missing level; a factor that is not a finite number") {
    HierarchySettings hs = face_hierarchy(shared_scan("ict_face_identity002"), shared_landmarks("ict_face_identity002"), t.path("R2"));
    hs.border_rings = 2;
    hs.skins = false;
    build_hierarchy(hs);
    const RunResult mixed = run_dermis({"average", a, t.path("R2"), "-o", t.path("bad")});
    CHECK(mixed.exit_code == 3);
    CHECK_THAT(mixed.err, Catch::Contains("face hash") && Catch::Contains("against"));
    CHECK_FALSE(exists(t.path("bad")));
    const RunResult tr = run_dermis({"transfer", "--skin", a + "/D_O-L.skin", "--onto", t.path("R2"), "-o", t.path("bad.ply")});
    CHECK(tr.exit_code == 3);
    CHECK_THAT(tr.err, Catch::Contains("face hash"));
    fs::create_directories(t.path("half"));
    fs::copy_file(a + "/low.ply", t.path("half/low.ply"));
    const RunResult missing = run_dermis({"average", a, t.path("half"), "-o", t.path("bad")});
    CHECK(missing.exit_code == 3);
    CHECK_THAT(missing.err, Catch::Contains("feature_based"));
    CHECK(run_dermis({"exaggerate", a, "--center", b, "--factor", "abc", "-o", t.path("bad")}).exit_code == 2);
    CHECK(run_dermis({"exaggerate", a, "--center", b, "--factor", "nan", "-o", t.path("bad")}).exit_code == 2);
    CHECK(run_dermis({"exaggerate", a, "--center", b, "--factor", "0.5", "--level", "top", "-o", t.path("bad")}).exit_code == 2);
    CHECK(run_dermis({"exaggerate-detail", a, "--center", b, "--factor", "inf", "-o", t.path("bad")}).exit_code == 2);
    CHECK(run_dermis({"average", "-o", t.path("bad")}).exit_code == 2);
    // A center of one face, or of a face twice, is refused.
    CHECK(run_dermis({"average", a, "-o", t.path("bad")}).exit_code == 2);
    const RunResult twice = run_dermis({"average", a, a + "/", b, "-o", t.path("bad")});
    CHECK(twice.exit_code == 2);
    CHECK_THAT(twice.err, Catch::Contains("given twice"));
    // Transfer's mismatch names the levels' face hashes, as the manifests list them.
    const nlohmann::json ma = nlohmann::json::parse(read_file(a + "/manifest.json")), mr = nlohmann::json::parse(read_file(t.path("R2/manifest.json")));
    CHECK_THAT(tr.err, Catch::Contains(ma["levels"]["low"]["face_hash"].get<std::string>()) &&
                           Catch::Contains(mr["levels"]["low"]["face_hash"].get<std::string>()));
    // No output is written over an input: a level model of either hierarchy, or a folder that is or holds one.
    const std::string low_before = read_file(b + "/low.ply"), high_before = read_file(a + "/high.ply");
    for (const std::string& level : {b + "/low.ply", a + "/high.ply"}) {
      const RunResult over_level = run_dermis({"transfer", "--skin", a + "/D_O-L.skin", "--onto", b, "-o", level});
      CHECK(over_level.exit_code == 4);
      CHECK_THAT(over_level.err, Catch::Contains("refusing to overwrite the input " + level));
    }
    CHECK(read_file(b + "/low.ply") == low_before);
    CHECK(read_file(a + "/high.ply") == high_before);
    const RunResult over = run_dermis({"average", a, b, "-o", a});
    CHECK(over.exit_code == 4);
    CHECK_THAT(over.err, Catch::Contains("refusing to replace the folder"));
    const RunResult over_center = run_dermis({"exaggerate", a, "--center", b, "--factor", "0.5", "-o", b + "/"});
    CHECK(over_center.exit_code == 4);
    CHECK_THAT(over_center.err, Catch::Contains("it is the input " + b));
    const RunResult over_both = run_dermis({"exaggerate-detail", a, "--center", b, "--factor", "0.5", "-o", t.dir()});
    CHECK(over_both.exit_code == 4);
    CHECK_THAT(over_both.err, Catch::Contains("it holds the input " + a));
    CHECK(read_file(a + "/high.ply") == high_before);
    CHECK(exists(a + "/D_O-H.skin"));
    CHECK(exists(b + "/manifest.json"));
    // A folder output in a folder that does not exist: exit 4, as for a file.
    const RunResult nowhere = run_dermis({"average", a, b, "-o", t.path("no/such/C")});
    CHECK(nowhere.exit_code == 4);
    CHECK_THAT(nowhere.err, Catch::Contains("does not exist"));
    CHECK_FALSE(exists(t.path("no")));
  }
}

TEST_CASE("applications on hierarchy with 3D skins: aging and rejuvenation on the facefuns composites, the center of six composites and of ten ICT identities", "[applications][skins][aging]") {
  TempDir t;
  const char* ages[] = {"f18", "f36", "f56", "m18", "m36", "m56"};
  std::vector<std::string> composites;
  for (const char* age : ages) {
    const std::string dir = t.path(age);
    HierarchySettings hs = face_hierarchy(shared_scan(std::string("facefuns_hires_avg_") + age), "", dir);  // feature points derived
    hs.skins = std::string(age) == "f18" || std::string(age) == "f56";
    build_hierarchy(hs);
    composites.push_back(dir);
  }
  const std::string young = t.path("f18"), old = t.path("f56");
  const TriangleMesh scan_old = read_mesh(shared_scan("facefuns_hires_avg_f56")), scan_young = read_mesh(shared_scan("facefuns_hires_avg_f18"));
  const TriangleMesh high_young = read_mesh(young + "/high.ply"), high_old = read_mesh(old + "/high.ply");

  {  // aging (5.1.1): the older composite's skin on the younger's shape, and the reverse
    for (const bool aging : {true, false}) {
      INFO((aging ? "f56 skin on f18 shape (aging)" : "f18 skin on f56 shape (rejuvenation)"));
      TransferSettings ts;
      ts.skin_path = (aging ? old : young) + "/D_O-H.skin";
      ts.onto_dir = aging ? young : old;
      ts.output_path = t.path(aging ? "aged.ply" : "rejuvenated.ply");
      transfer_skin(ts);
      const TriangleMesh out = read_mesh(ts.output_path);
      const TriangleMesh& donor_scan = aging ? scan_old : scan_young;
      CHECK(out.triangles == donor_scan.triangles);  // the donor's connectivity, every triangle
      const double to_recipient = mean_distance(out, aging ? high_young : high_old), to_donor = mean_distance(out, aging ? high_old : high_young);
      INFO("mean distance to the recipient's high level " << to_recipient << ", to the donor's " << to_donor);
      CHECK(to_recipient * 1.5 < to_donor);  // measured: 2.36x aging, 1.76x rejuvenation (composites are averages, alike)
    }
  }

  {  // center faces (5.2.1): six composites and ten ICT identities, the plain mean vertex by vertex
    std::vector<std::string> ict;
    for (int i = 0; i < 10; ++i) {
      const std::string id = "ict_face_identity00" + std::to_string(i);
      HierarchySettings hs = face_hierarchy(shared_scan(id), shared_landmarks(id), t.path("ict" + std::to_string(i)));
      hs.skins = false;
      build_hierarchy(hs);
      ict.push_back(hs.out_dir);
    }
    for (const auto* group : {&composites, &ict}) {
      const std::string out = t.path(group == &ict ? "C_ict" : "C_facefuns");
      const CenterReport c = center_faces(*group, out);
      CHECK(c.faces == group->size());
      for (const char* level : {"low", "medium", "high"}) {
        INFO(out << " " << level);
        std::vector<TriangleMesh> m;
        for (const std::string& d : *group) m.push_back(read_level(d, level));
        const TriangleMesh mc = read_level(out, level);
        REQUIRE(mc.xyz.size() == m[0].xyz.size());
        double worst = 0;
        for (std::size_t i = 0; i < mc.xyz.size(); ++i) {
          double sum = 0;
          for (const TriangleMesh& x : m) sum += x.xyz[i];
          worst = std::max(worst, std::fabs(double(mc.xyz[i]) - sum / double(m.size())));
        }
        CHECK(worst < 1e-6 * bounding_box(mc.xyz).diagonal());  // float rounding of the mean
        CHECK(mc.triangles == m[0].triangles);
      }
    }
  }
}

// The multi-resolution hierarchy (thesis chapter 3): structure, refinement, details.
#include <catch2/catch.hpp>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "engine/face/landmarks.hpp"
#include "engine/face/hierarchy.hpp"
#include "engine/skin/control.hpp"
#include "engine/skin/reconstruct.hpp"
#include "formats/detail.hpp"
#include "formats/mesh_io.hpp"
#include "formats/skin.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {
// The hierarchy of one shared scan with its shared landmarks and the generic face, without the
// three 3D skins (a 14.7M-triangle control for D_O-H; the bench times them); returns its manifest.
nlohmann::json run_hierarchy(const std::string& scan, const std::string& out_dir, int border_rings = 0,
                             double max_displacement = 0.05) {
  HierarchySettings s = face_hierarchy(shared_scan(scan), shared_landmarks(scan), out_dir);
  s.skins = false;
  s.border_rings = border_rings;
  s.max_displacement = max_displacement;
  std::ifstream in(build_hierarchy(s).manifest_path);
  return nlohmann::json::parse(in);
}

// The whole hierarchy with its default settings, 3D skins included.
nlohmann::json run_full_hierarchy(const std::string& scan_path, const std::string& landmarks_path, const std::string& out_dir) {
  std::ifstream in(build_hierarchy(face_hierarchy(scan_path, landmarks_path, out_dir)).manifest_path);
  return nlohmann::json::parse(in);
}

// The level models with the default border rings (laid on the scan) and refinement: every level
// within `rms` (RMS) and `max` of the scan, no more than `extra_folds` folds past the generic
// model's carried through as many subdivisions (6 at low, none at medium and high), and the scan
// within `scan_rms` of the high level.
void check_level_quality(const nlohmann::json& m, double rms, double max, std::size_t extra_folds, double scan_rms) {
  for (const char* lv : {"low", "medium", "high"}) {
    INFO(lv << ": " << m["distances"][lv].dump());
    const nlohmann::json& d = m["distances"][lv];
    CHECK(d["level_to_scan_rms_rel"].get<double>() < rms);
    CHECK(d["level_to_scan_max_rel"].get<double>() < max);
    CHECK(d["folds"].get<std::size_t>() <= d["generic_folds_subdivided"].get<std::size_t>() + extra_folds);
  }
  CHECK(m["distances"]["high"]["scan_to_level_rms_rel"].get<double>() < scan_rms);
}

// Each 3D skin of a hierarchy folder, rebuilt (exact inverse) on its unmodified level: covers
// >= 99.5 % of the scan's vertices and puts every mapped one back within 1e-5 of the diagonal.
void check_skins_rebuild_scan(const nlohmann::json& m, const std::string& scan_path, const std::string& out_dir) {
  const TriangleMesh scan = read_mesh(scan_path);
  const double diag = bounding_box(scan.xyz).diagonal();
  for (const char* name : {"D_O-L", "D_O-M", "D_O-H"}) {
    INFO(name);
    const nlohmann::json& k = m["skins"][name];
    const double coverage = k["coverage"];
    CHECK(coverage >= 0.995);
    ReconstructSettings r;
    r.skin_path = out_dir + "/" + name + ".skin";
    r.control_path = out_dir + "/" + k["control"].get<std::string>();
    r.output_path = out_dir + "/" + name + "_rebuilt.ply";
    r.direction = Direction::kExact;
    const ReconstructReport rr = reconstruct(r);
    CHECK(rr.output_vertices == k["mapped_vertices"].get<std::uint64_t>());
    // The rebuilt vertices are the mapped ones in scan order: walk both.
    SkinReader reader(ByteSource::open_file(r.skin_path));
    std::vector<char> mapped(scan.vertex_count(), 0);
    SkinChunk c;
    while (reader.next(&c))
      if (c.type == SkinChunk::Type::kVertices)
        for (std::size_t i = 0; i < c.records.size(); ++i) mapped[c.first + i] = c.records[i].triangle != kNoTriangle;
    const TriangleMesh rebuilt = read_mesh(r.output_path);
    REQUIRE(rebuilt.vertex_count() == rr.output_vertices);
    double worst = 0;
    for (std::size_t i = 0, j = 0; i < scan.vertex_count(); ++i) {
      if (!mapped[i]) continue;
      worst = std::max(worst, norm(load3(rebuilt.xyz.data(), j) - load3(scan.xyz.data(), i)));
      ++j;
    }
    CHECK(worst <= 1e-5 * diag);
    std::remove(r.output_path.c_str());
  }
}

// The manifest's recomposition_exact, checked without it: each .detail read back, added to its
// preliminary model here (float(double(p) + D), eq. 3.12), must give the refined level's file
// bit for bit; the detail records the preliminary's structure (its counts, and its fingerprint)
// and is not empty (the refinement moved the vertices).
void check_details_recompose(const nlohmann::json& m, const std::string& out_dir) {
  REQUIRE(m["settings"]["high_from"] == "medium x2");
  const TriangleMesh low = read_mesh(out_dir + "/low.ply");
  const TriangleMesh medium = read_mesh(out_dir + "/medium.ply"), high = read_mesh(out_dir + "/high.ply");
  const TriangleMesh pre_medium = read_mesh(out_dir + "/preliminary_medium.ply"), pre_high = read_mesh(out_dir + "/preliminary_high.ply");
  const TriangleMesh low_x4 = loop_subdivide(low, 4);  // D_H-L's preliminary: not written as a file
  const struct { const char* name; const TriangleMesh* refined; const TriangleMesh* pre; } kDetails[] = {
      {"D_M-L", &medium, &pre_medium}, {"D_H-M", &high, &pre_high}, {"D_H-L", &high, &low_x4}};
  for (const auto& k : kDetails) {
    INFO(k.name);
    REQUIRE(m["files"][k.name]["file"] == std::string(k.name) + ".detail");
    const Detail d = read_detail(out_dir + "/" + k.name + ".detail");
    REQUIRE(k.pre->triangles == k.refined->triangles);
    CHECK(d.structure.vertices == k.pre->vertex_count());
    CHECK(d.structure.triangles == k.pre->triangle_count());
    CHECK(d.structure.face_hash == fingerprint_of(*k.pre).face_hash);
    REQUIRE(d.offsets.size() == k.refined->xyz.size());
    std::vector<float> again(k.pre->xyz.size());
    std::size_t moved = 0;
    for (std::size_t i = 0; i < again.size(); ++i) {
      again[i] = static_cast<float>(double(k.pre->xyz[i]) + d.offsets[i]);
      moved += d.offsets[i] != 0;
    }
    CHECK(std::memcmp(again.data(), k.refined->xyz.data(), again.size() * sizeof(float)) == 0);
    CHECK(moved > again.size() / 2);
  }
}
}  // namespace

TEST_CASE("hierarchy: two people's levels share their structure - levels approach the scan - details recompose exactly",
          "[hierarchy]") {
  TempDir t;
  nlohmann::json m[2];
  const char* people[2] = {"ict_face_identity000", "ict_face_identity005"};
  for (int k = 0; k < 2; ++k) {
    const std::string out_dir = t.path(people[k]);
    m[k] = run_hierarchy(people[k], out_dir);
    INFO(people[k]);
    // Table 3.1 counts from the 898-triangle generic model: x4, x16, x16.
    CHECK(m[k]["levels"]["low"]["triangles"] == 898 * 4);
    CHECK(m[k]["levels"]["medium"]["triangles"] == 898 * 64);
    CHECK(m[k]["levels"]["high"]["triangles"] == 898 * 1024);
    CHECK(m[k]["recomposition_exact"] == true);
    check_details_recompose(m[k], out_dir);
    const double low = m[k]["distances"]["low"]["level_to_scan_rms_rel"], medium = m[k]["distances"]["medium"]["level_to_scan_rms_rel"],
                 high = m[k]["distances"]["high"]["level_to_scan_rms_rel"];
    CHECK(medium < low);
    CHECK(high < medium);
    CHECK(m[k]["files"]["feature_points"]["given"].size() == 68);
    for (const char* f : {"feature_based.ply", "low.ply", "medium.ply", "high.ply", "preliminary_medium.ply", "D_M-L.detail",
                          "D_H-M.detail", "D_H-L.detail", "manifest.json"})
      CHECK(exists(out_dir + "/" + f));
  }
  for (const char* lv : {"feature_based", "low", "medium", "high"}) CHECK(m[0]["levels"][lv] == m[1]["levels"][lv]);
}

TEST_CASE("hierarchy: border rings on the feature-based model reach further over the scan, one structure for all",
          "[hierarchy]") {
  TempDir t;
  nlohmann::json m[2];
  const char* people[2] = {"ict_face_identity000", "ict_face_identity005"};
  for (int k = 0; k < 2; ++k) {
    m[k] = run_hierarchy(people[k], t.path(people[k]), 2, 0.2);
    CHECK(m[k]["levels"]["feature_based"]["triangles"].get<int>() > 898);
    // Without rings the scan lies 6 % of its diagonal (RMS) from the levels; the rings roughly halve it.
    CHECK(m[k]["distances"]["low"]["scan_to_level_rms_rel"].get<double>() < 0.04);
    CHECK(m[k]["recomposition_exact"] == true);
  }
  for (const char* lv : {"feature_based", "low", "medium", "high"}) CHECK(m[0]["levels"][lv] == m[1]["levels"][lv]);
}

TEST_CASE("hierarchy: a real scan with 7 landmarks gets every level, the nose axis from the fitted model", "[hierarchy]") {
  TempDir t;
  const nlohmann::json m = run_hierarchy("rvcg_humface", t.path("rvcg"));
  CHECK(m["files"]["feature_points"]["given"].size() == 7);
  CHECK(m["files"]["feature_points"]["placed"].size() == 44);
  CHECK(m["recomposition_exact"] == true);
  check_details_recompose(m, t.path("rvcg"));
  for (const char* lv : {"low", "medium", "high"}) {
    INFO(lv);
    CHECK(m["refine"][lv]["nose_region"].get<int>() > 0);
    // Put on the scan by their rays and kept there (94.8 % at low; the corners of triangles the
    // rays turned over follow their neighbours instead and count as turned).
    CHECK(m["refine"][lv]["moved"].get<double>() > 0.93 * m["levels"][lv]["vertices"].get<double>());
    CHECK(m["distances"][lv]["level_to_scan_max_rel"].get<double>() < 0.05);
  }
}

TEST_CASE("hierarchy with 3D skins on ICT faces: every skin covers 99.5 % and rebuilds the scan - one structure for two people",
          "[hierarchy][skins]") {
  TempDir t;
  nlohmann::json m[2];
  // 004: the face whose high level kept 12 folds under the chin until the smoothing reached
  // past 8 rings; 007: the largest level-to-scan distance of the ten (5.05 %, low).
  const char* people[2] = {"ict_face_identity004", "ict_face_identity007"};
  for (int k = 0; k < 2; ++k) {
    INFO(people[k]);
    const std::string out_dir = t.path(people[k]);
    m[k] = run_full_hierarchy(shared_scan(people[k]), shared_landmarks(people[k]), out_dir);
    CHECK(m[k]["recomposition_exact"] == true);
    check_skins_rebuild_scan(m[k], shared_scan(people[k]), out_dir);
    // Measured on these two: level to scan at most 0.40 % RMS and 4.78 % max (the web under the
    // chin at low; 4.0-4.7 % at medium and high), no fold at any level, the scan 0.553 / 0.583 %
    // from the high level (0.641 / 0.655 % while grazing rays in the nose region took the closest
    // point, out of the nostrils, and 30 rounds of release flattened nostrils and ears; 0.584 /
    // 0.627 % with the flat rings, whose levels lay 3.1 % / 29 % from the scan with 900 folds at high).
    check_level_quality(m[k], 0.005, 0.05, 0, 0.0060);
    // Scan to level: each level lies closer to the scan than the one below it.
    CHECK(m[k]["distances"]["medium"]["scan_to_level_rms_rel"].get<double>() < m[k]["distances"]["low"]["scan_to_level_rms_rel"].get<double>());
    CHECK(m[k]["distances"]["high"]["scan_to_level_rms_rel"].get<double>() < m[k]["distances"]["medium"]["scan_to_level_rms_rel"].get<double>());
  }
  for (const char* lv : {"feature_based", "low", "medium", "high"}) CHECK(m[0]["levels"][lv] == m[1]["levels"][lv]);
}

TEST_CASE("hierarchy with 3D skins on rvcg_humface (7 landmarks, the rest placed)", "[hierarchy][skins]") {
  TempDir t;
  const nlohmann::json m = run_full_hierarchy(shared_scan("rvcg_humface"), shared_landmarks("rvcg_humface"), t.path("rvcg"));
  CHECK(m["files"]["feature_points"]["placed"].size() == 44);
  CHECK(m["recomposition_exact"] == true);
  check_skins_rebuild_scan(m, shared_scan("rvcg_humface"), t.path("rvcg"));
}

TEST_CASE("hierarchy with 3D skins on facefuns composites, landmarks derived by `dermis landmarks` (tests/data/landmarks)",
          "[hierarchy][skins]") {
  TempDir t;
  nlohmann::json m[2];
  const char* people[2] = {"facefuns_hires_avg_m36", "facefuns_hires_avg_f36"};
  for (int k = 0; k < 2; ++k) {
    INFO(people[k]);
    const std::string lm = test_data(std::string("landmarks/") + people[k] + ".csv");
    // The stored landmarks are what the derivation gives today (to 1e-4 of the diagonal).
    AlignSettings a;
    a.scan_path = shared_scan(people[k]);
    a.generic_path = generic_mesh();
    a.features_path = generic_features();
    const AlignReport ar = derive_landmarks(a);
    const std::vector<Landmark> stored = read_landmarks(lm);
    REQUIRE(stored.size() == ar.points.size());
    const double diag = bounding_box(read_mesh(a.scan_path).xyz).diagonal();
    for (std::size_t i = 0; i < stored.size(); ++i) {
      CHECK(stored[i].name == ar.points[i].name);
      CHECK(norm(stored[i].position - ar.points[i].position) < 1e-4 * diag);
    }
    CHECK(ar.rms < 0.01);
    const std::string out_dir = t.path(people[k]);
    m[k] = run_full_hierarchy(shared_scan(people[k]), lm, out_dir);
    CHECK(m[k]["recomposition_exact"] == true);
    CHECK(m[k]["files"]["feature_points"]["given"].size() == 68);
    check_skins_rebuild_scan(m[k], shared_scan(people[k]), out_dir);
    // Measured on these two: level to scan 0.17-0.22 % RMS and 3.7-4.0 % max (at low), no fold,
    // the scan 0.09-0.13 % from the high level (0.37-0.51 % with the flat rings).
    check_level_quality(m[k], 0.003, 0.042, 0, 0.002);
  }
  for (const char* lv : {"feature_based", "low", "medium", "high"}) CHECK(m[0]["levels"][lv] == m[1]["levels"][lv]);
}

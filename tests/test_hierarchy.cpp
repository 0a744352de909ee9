// The multi-resolution hierarchy (thesis chapter 3): structure, refinement, details.
#include <catch2/catch.hpp>

#include <fstream>
#include <nlohmann/json.hpp>

#include "engine/hierarchy.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {
// The hierarchy of one shared scan with its shared landmarks and the generic face, without the
// three 3D skins (a 14.7M-triangle control for D_O-H; the bench times them); returns its manifest.
nlohmann::json run_hierarchy(const std::string& scan, const std::string& out_dir, int border_rings = 0,
                             double max_displacement = 0.05) {
  HierarchySettings s;
  s.scan_path = shared_scan(scan);
  s.landmarks_path = shared_landmarks(scan);
  s.generic_path = generic_mesh();
  s.features_path = generic_features();
  s.out_dir = out_dir;
  s.skins = false;
  s.border_rings = border_rings;
  s.max_displacement = max_displacement;
  std::ifstream in(build_hierarchy(s).manifest_path);
  return nlohmann::json::parse(in);
}
}  // namespace

TEST_CASE("hierarchy: two people's levels share their structure; levels approach the scan; details recompose exactly",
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
  for (const char* lv : {"low", "medium", "high"}) {
    INFO(lv);
    CHECK(m["refine"][lv]["nose_region"].get<int>() > 0);
    CHECK(m["refine"][lv]["moved"].get<double>() > 0.95 * m["levels"][lv]["vertices"].get<double>());
    CHECK(m["distances"][lv]["level_to_scan_max_rel"].get<double>() < 0.05);
  }
}

// RBF networks (eq. 3.1-3.5), feature-point files and the feature-based model.
#include <catch2/catch.hpp>

#include <filesystem>
#include <random>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/face/fit.hpp"
#include "formats/error.hpp"
#include "formats/landmarks.hpp"
#include "formats/mesh_io.hpp"
#include "kernels/rbf.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {
Vec3 smooth(const Vec3& p) {  // a smooth, non-affine deformation
  return Vec3{1.1 * p.x + 0.2 * p.y, 0.9 * p.y + 0.1 * std::sin(p.x), p.z + 0.15 * p.x * p.y} + Vec3{0.3, -0.2, 0.1};
}
}  // namespace

TEST_CASE("RBF: stiffness is the distance to the nearest other center - exact at the centers", "[rbf]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<Vec3> c, t;
  for (int i = 0; i < 120; ++i) c.push_back({U(rng), U(rng), U(rng)});
  for (const Vec3& p : c) t.push_back(Vec3{U(rng), U(rng), U(rng)} * 0.2 + p);
  for (RbfMode mode : {RbfMode::kPositions, RbfMode::kDisplacements}) {
    RbfNetwork net;
    REQUIRE(net.train(c, mode));
    for (std::size_t i = 0; i < c.size(); ++i) {
      double best = 1e9;
      for (std::size_t j = 0; j < c.size(); ++j)
        if (j != i) best = std::min(best, norm(c[j] - c[i]));
      CHECK(net.stiffness()[i] == Approx(best));
    }
    net.set_targets(t);
    CHECK(net.center_residual() < 1e-9);
  }
  RbfNetwork bad;
  CHECK_FALSE(bad.train({{0, 0, 0}, {1, 0, 0}, {0, 0, 0}}));  // coincident centers
}

TEST_CASE("RBF: a known smooth deformation is reproduced away from the centers", "[rbf]") {
  std::vector<Vec3> c, t;
  for (int i = 0; i <= 6; ++i)
    for (int j = 0; j <= 6; ++j)
      for (int k = 0; k <= 3; ++k) c.push_back({i / 6.0, j / 6.0, k / 3.0 * 0.5});
  for (const Vec3& p : c) t.push_back(smooth(p));
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> U(0.1, 0.9);
  for (RbfMode mode : {RbfMode::kPositions, RbfMode::kDisplacements}) {
    RbfNetwork net;
    REQUIRE(net.train(c, mode));
    net.set_targets(t);
    double worst = 0;
    for (int n = 0; n < 2000; ++n) {
      const Vec3 p{U(rng), U(rng), U(rng) * 0.5};
      worst = std::max(worst, norm(net.evaluate(p) - smooth(p)));
    }
    INFO("mode " << int(mode) << ": worst " << worst);
    // Displacements up to ~0.4 over a unit cube; measured 6.4e-3 (positions), below 2e-3 (displacements).
    CHECK(worst < (mode == RbfMode::kPositions ? 1e-2 : 2e-3));
  }
}

TEST_CASE("feature and landmark files: CSV and MeshLab .pp, and every bad one rejected", "[fit][formats]") {
  const auto f = read_features(generic_features(), 468);
  CHECK(f.size() == 68);
  CHECK(std::count_if(f.begin(), f.end(), [](const FeaturePoint& p) { return p.major; }) == 24);
  const auto l = read_landmarks(shared_landmarks("rvcg_humface"));
  REQUIRE(l.size() == 7);
  CHECK(l[0].name == "eye_r0");
  CHECK(l[0].position.x == Approx(-32.9616));
  TempDir t;
  write_file(t.path("p.pp"),
             "<!DOCTYPE PickedPoints>\n<PickedPoints>\n <DocumentData/>\n"
             " <point x=\"1.5\" y=\"-2\" z=\"3e-1\" active=\"1\" name=\"nose_bridge3\"/>\n"
             " <point active=\"0\" x=\"9\" y=\"9\" z=\"9\" name=\"off\"/>\n"
             " <point name='jaw00' x='0' y='1' z='2'/>\n</PickedPoints>\n");
  const auto pp = read_landmarks(t.path("p.pp"));
  REQUIRE(pp.size() == 2);
  CHECK(pp[0].name == "nose_bridge3");
  CHECK(pp[0].position.z == Approx(0.3));
  CHECK(pp[1].name == "jaw00");
  const std::string dir = test_data("bad_landmarks");
  CHECK_THROWS_WITH(read_landmarks(dir + "/nan_value.csv"), Catch::Contains("line 3") && Catch::Contains("non-finite"));
  CHECK_THROWS_WITH(read_landmarks(dir + "/duplicate_names.csv"), Catch::Contains("duplicate name 'jaw00'"));
  CHECK_THROWS_WITH(read_landmarks(dir + "/wrong_field_count.csv"), Catch::Contains("expected 4 fields"));
  CHECK_THROWS_WITH(read_landmarks(dir + "/empty.csv"), Catch::Contains("empty file"));
  CHECK_THROWS_WITH(read_landmarks(dir + "/pp_without_coordinates.pp"), Catch::Contains("no numeric z"));
  CHECK_THROWS_WITH(read_features(dir + "/features_out_of_range.csv", 468), Catch::Contains("line 3") && Catch::Contains("vertex 468"));
  CHECK_THROWS_WITH(read_features(dir + "/features_bad_kind.csv", 468), Catch::Contains("major or minor"));
  CHECK_THROWS_WITH(read_features(dir + "/features_negative.csv", 468), Catch::Contains("vertex -1"));
}

TEST_CASE("fit: the feature-based model puts every feature vertex exactly on the scan's point", "[fit]") {
  TempDir t;
  for (const char* scan : {"ict_face_identity000", "ict_face_identity007"}) {
    FitSettings s;
    s.scan_path = shared_scan(scan);
    s.landmarks_path = shared_landmarks(scan);
    s.generic_path = generic_mesh();
    s.features_path = generic_features();
    s.output_path = t.path("fb.ply");
    const FitReport r = fit_feature_model(s);
    CHECK(r.given.size() == 68);
    CHECK(r.placed.empty());
    const TriangleMesh out = read_mesh(s.output_path);
    const TriangleMesh gen = read_mesh(generic_mesh());
    CHECK(out.triangles == gen.triangles);  // structure kept
    const auto feats = read_features(generic_features(), gen.vertex_count());
    const auto marks = read_landmarks(s.landmarks_path);
    double worst = 0;
    for (const FeaturePoint& f : feats)
      for (const Landmark& l : marks)
        if (l.name == f.name) worst = std::max(worst, norm(load3(out.xyz.data(), f.vertex) - l.position));
    CHECK(worst < 1e-5 * r.scan_diagonal);
  }
}

TEST_CASE("fit: seven landmarks on a real scan, the minor points placed on its surface", "[fit]") {
  TempDir t;
  FitSettings s;
  s.scan_path = shared_scan("rvcg_humface");
  s.landmarks_path = shared_landmarks("rvcg_humface");
  s.generic_path = generic_mesh();
  s.features_path = generic_features();
  s.output_path = t.path("fb.ply");
  s.placed_path = t.path("placed.csv");
  const FitReport r = fit_feature_model(s);
  CHECK(r.given.size() == 7);
  CHECK(r.placed.size() == 44);        // every minor point
  CHECK(r.skipped_major.size() == 17);  // 24 majors, 7 given
  const TriangleMesh scan = read_mesh(s.scan_path);
  const SurfaceQuery q(scan);
  std::size_t placed = 0;
  for (const Landmark& l : read_landmarks(s.placed_path)) {
    if (std::find(r.placed.begin(), r.placed.end(), l.name) == r.placed.end()) continue;
    ++placed;
    CHECK(q.distance(l.position) < 1e-5 * r.scan_diagonal);  // snapped onto the surface
  }
  CHECK(placed == 44);
  CHECK(r.center_residual < 1e-6 * r.scan_diagonal);
}

TEST_CASE("fit: bad feature-point inputs are clear errors", "[fit][bad]") {
  TempDir t;
  FitSettings s;
  s.scan_path = shared_scan("ict_face_identity000");
  s.generic_path = generic_mesh();
  s.features_path = generic_features();
  s.output_path = t.path("fb.ply");
  const std::string dir = test_data("bad_landmarks");
  s.landmarks_path = dir + "/unknown_names_only.csv";
  CHECK_THROWS_WITH(fit_feature_model(s), Catch::Contains("none of its 4 names"));
  s.landmarks_path = dir + "/too_few_points.csv";
  CHECK_THROWS_WITH(fit_feature_model(s), Catch::Contains("only 3 usable feature points"));
  s.landmarks_path = dir + "/far_off_scan.csv";
  CHECK_THROWS_WITH(fit_feature_model(s), Catch::Contains("'nose_bridge3'") && Catch::Contains("from the scan surface"));
  s.landmarks_path = shared_landmarks("ict_face_identity000");
  s.features_path = dir + "/features_out_of_range.csv";
  CHECK_THROWS_AS(fit_feature_model(s), InputError);
  CHECK_FALSE(exists(s.output_path));
}

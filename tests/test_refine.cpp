// Shape refinement by cylindrical and vertex-normal projection (thesis 3.3.2).
#include <catch2/catch.hpp>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/face/detail.hpp"
#include "formats/error.hpp"
#include "engine/face/fit.hpp"
#include "engine/face/refine.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mesh_stats.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {
// A round closed mesh (a Loop-subdivided octahedron pushed onto the sphere), turned by `turn`
// radians about the x and z axes so its vertices do not sit on the rays of another one.
TriangleMesh round_mesh(double radius, int levels, double turn) {
  TriangleMesh oct;
  oct.xyz = {1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1};
  oct.triangles = {0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5};
  TriangleMesh m = loop_subdivide(oct, levels);
  const double c = std::cos(turn), s = std::sin(turn);
  for (std::size_t i = 0; i < m.vertex_count(); ++i) {
    Vec3 p = normalized(load3(m.xyz.data(), i)) * radius;
    p = {p.x, c * p.y - s * p.z, s * p.y + c * p.z};
    p = {c * p.x - s * p.y, s * p.x + c * p.y, p.z};
    store3(m.xyz.data() + 3 * i, p);
  }
  return m;
}
}  // namespace

TEST_CASE("refine: every hit vertex lands on the scan - rays perpendicular to the axis", "[refine]") {
  TempDir t;
  const TriangleMesh scan = round_mesh(1.0, 5, 0.0);
  const TriangleMesh pre = round_mesh(0.8, 3, 0.05);
  write_ply(t.path("scan.ply"), scan);
  write_ply(t.path("pre.ply"), pre);
  for (ProjectionMode mode : {ProjectionMode::kCylindrical, ProjectionMode::kVertexNormal}) {
    RefineSettings s;
    s.preliminary_path = t.path("pre.ply");
    s.scan_path = t.path("scan.ply");
    s.output_path = t.path("out.ply");
    s.mode = mode;
    s.max_displacement = 0.5;
    s.follow = false;  // the thesis's rule: the rays alone
    const RefineReport r = refine_model(s);
    const TriangleMesh out = read_mesh(s.output_path);
    const SurfaceQuery q(scan);
    std::size_t on = 0;
    for (std::size_t i = 0; i < out.vertex_count(); ++i) {
      const Vec3 a = load3(pre.xyz.data(), i), b = load3(out.xyz.data(), i);
      if (norm(a - b) == 0) continue;
      ++on;
      CHECK(q.distance(b) < 1e-5);
      if (mode == ProjectionMode::kCylindrical) CHECK(std::fabs(b.y - a.y) < 1e-5);  // perpendicular to the y axis
    }
    CHECK(on == r.moved);
    // Every ray meets the sphere within the threshold.
    CHECK(r.moved == out.vertex_count());
    // A threshold below the 0.2 gap keeps every vertex where it was (0.01 of the diagonal 3.46).
    s.max_displacement = 0.01;
    const RefineReport tight = refine_model(s);
    CHECK(tight.over_threshold + tight.missed == out.vertex_count());
    // The default: rays that graze the sphere (near its poles, across the vertical axis) give
    // way to the closest point; every vertex still lands on the scan, and nothing folds.
    s.max_displacement = 0.5;
    s.follow = true;
    const RefineReport d = refine_model(s);
    const TriangleMesh def = read_mesh(s.output_path);
    std::size_t off = 0;
    double worst = 0;
    for (std::size_t i = 0; i < def.vertex_count(); ++i) {
      const double dist = q.distance(load3(def.xyz.data(), i));
      worst = std::max(worst, dist);
      off += dist > 1e-5;
    }
    INFO("mode " << int(mode) << ": grazing " << d.grazing << ", followed " << d.followed << ", settled " << d.settled << ", untangled "
                 << d.untangled << ", off the scan " << off << " of " << def.vertex_count() << ", worst " << worst << ", folds thesis "
                 << count_folds(out.xyz, out.triangles));
    CHECK(d.folds_left == 0);
    CHECK(count_folds(def.xyz, def.triangles) == 0);
    CHECK(off == 0);
  }
}

TEST_CASE("refine: a subdivided feature-based face moves onto the scan, nose region by the nose axis", "[refine]") {
  TempDir t;
  FitSettings f;
  f.scan_path = shared_scan("ict_face_identity000");
  f.landmarks_path = shared_landmarks("ict_face_identity000");
  f.generic_path = generic_mesh();
  f.features_path = generic_features();
  f.output_path = t.path("fb.ply");
  fit_feature_model(f);
  write_ply(t.path("pre.ply"), loop_subdivide(read_mesh(f.output_path), 1));
  RefineSettings s;
  s.preliminary_path = t.path("pre.ply");
  s.scan_path = f.scan_path;
  s.output_path = t.path("low.ply");
  s.landmarks_path = f.landmarks_path;
  s.follow = false;  // the thesis's rule: a vertex moves onto the scan or keeps its place
  const RefineReport r = refine_model(s);
  CHECK(r.nose_axis);
  CHECK(r.nose_region > 0);
  CHECK(r.moved > r.vertices * 9 / 10);
  const TriangleMesh scan = read_mesh(s.scan_path), pre = read_mesh(s.preliminary_path), low = read_mesh(s.output_path);
  const double diag = bounding_box(scan.xyz).diagonal();
  const SurfaceQuery q(scan);
  for (std::size_t i = 0; i < low.vertex_count(); ++i)
    if (norm(load3(low.xyz.data(), i) - load3(pre.xyz.data(), i)) > 0) CHECK(q.distance(load3(low.xyz.data(), i)) < 1e-5 * diag);
  CHECK(compare_meshes(low, scan).a_to_b.rms() < 0.5 * compare_meshes(pre, scan).a_to_b.rms());
  CHECK(low.triangles == pre.triangles);

  // The default: grazing rays give way to the closest point, missed vertices past the scan's
  // border go to it, the other missed ones and the corners of turned or folded triangles follow
  // their neighbours, and what folds is left is smoothed out: no fold left (58 by the thesis's rule
  // on this bare fitted model), and not much farther from the scan.
  s.follow = true;
  s.output_path = t.path("low_follow.ply");
  const RefineReport rf = refine_model(s);
  CHECK(rf.followed >= r.missed + r.over_threshold);
  CHECK(rf.turned > 0);
  const TriangleMesh follow = read_mesh(s.output_path);
  const std::size_t folds_thesis = count_folds(low.xyz, low.triangles), folds_follow = count_folds(follow.xyz, follow.triangles);
  INFO("folds: " << folds_thesis << " by the thesis's rule, " << folds_follow << " following");
  CHECK(folds_thesis > 20);
  CHECK(folds_follow == 0);
  CHECK(rf.folds_left == 0);
  CHECK(rf.untangled > 0);
  // Level to scan: measured 1.30x the thesis's rule on this bare fitted model (no border rings:
  // the smoothing that takes its folds out moves vertices off the scan); in dermis hierarchy, with
  // its rings laid on the scan, the levels lie within 0.9 % (RMS) of it (tests/test_hierarchy.cpp).
  CHECK(compare_meshes(follow, scan).a_to_b.rms() <= 1.4 * compare_meshes(low, scan).a_to_b.rms());
  CHECK(compare_meshes(scan, follow).a_to_b.rms() <= 1.05 * compare_meshes(scan, low).a_to_b.rms());
  CHECK(follow.triangles == pre.triangles);
}

TEST_CASE("skin detail: recomposition gives the refined model back bit for bit (eq. 3.12)", "[detail]") {
  TempDir t;
  const TriangleMesh pre = round_mesh(0.8, 3, 0.05);
  TriangleMesh refined = pre;
  for (std::size_t i = 0; i < refined.vertex_count(); ++i)
    store3(refined.xyz.data() + 3 * i, load3(pre.xyz.data(), i) * (1.0 + 0.01 * std::sin(double(i))) + Vec3{100, -50, 1e-3});
  const ControlFingerprint f = fingerprint_of(pre);
  write_detail(t.path("d.detail"), compute_detail(refined, pre, f, "refined"));
  const Detail d = read_detail(t.path("d.detail"));
  const TriangleMesh back = recompose(pre, f, d, "d.detail");
  CHECK(back.xyz == refined.xyz);  // exact
  CHECK(back.triangles == pre.triangles);
  // Another structure is refused; a corrupted file is refused.
  const TriangleMesh other = loop_subdivide(pre);
  CHECK_THROWS_WITH(recompose(other, fingerprint_of(other), d, "d.detail"), Catch::Contains("another structure"));
  CHECK_THROWS_WITH(compute_detail(other, pre, f, "other.ply"), Catch::Contains("not the same structure"));
  std::string bytes = read_file(t.path("d.detail"));
  for (std::size_t at : {std::size_t(0), std::size_t(20), bytes.size() / 2, bytes.size() - 2}) {
    std::string b = bytes;
    b[at] = static_cast<char>(b[at] ^ 1);
    write_file(t.path("bad.detail"), b);
    CHECK_THROWS_AS(read_detail(t.path("bad.detail")), InputError);
  }
  write_file(t.path("short.detail"), bytes.substr(0, bytes.size() - 9));
  CHECK_THROWS_WITH(read_detail(t.path("short.detail")), Catch::Contains("truncated"));
}

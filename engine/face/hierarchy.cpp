// The face hierarchy: levels, details, 3D skins and the manifest, in one pass over one scan.
#include "engine/face/hierarchy.hpp"

#include <map>

#include "kernels/mesh_stats.hpp"

#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <functional>
#include <unistd.h>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "engine/face/fit.hpp"
#include "engine/face/landmarks.hpp"
#include "engine/parallel.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/timing.hpp"
#include "formats/text.hpp"
#include "formats/atomic_file.hpp"
#include "engine/face/detail.hpp"
#include "formats/error.hpp"
#include "formats/interrupt.hpp"
#include "formats/landmarks.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "kernels/border.hpp"

namespace dermis {

namespace {
using json = nlohmann::ordered_json;

json mesh_entry(const std::string& file, const TriangleMesh& m) {
  const ControlFingerprint f = fingerprint_of(m);
  return {{"file", file}, {"vertices", m.vertex_count()}, {"triangles", m.triangle_count()}, {"face_hash", hex64(f.face_hash)}};
}

// One 3D skin of Table 3.3: the scan on a level Loop-subdivided twice.
struct LevelSkin {
  const char* name;
  const char* control;
  const TriangleMesh* mesh;
  const SurfaceQuery* query;
};

json capture_skin(const HierarchySettings& s, const LevelSkin& level, const TriangleMesh& scan,
                  const std::function<std::string(const std::string&)>& path, json* steps, double* coverage) {
  const auto t = Clock::now();
  ParameterizeSettings ps;
  ps.scan_path = s.scan_path;
  ps.control_path = path(level.control);
  ps.control_mesh = level.mesh;  // the level as written
  ps.control_query = level.query;
  ps.scan_mesh = &scan;
  ps.output_path = path(std::string(level.name) + ".skin");
  ps.subdivide_levels = 2;
  ps.expansion_retries = s.skin_retries;
  ps.nearest_fallback = s.skin_fallback;
  ps.fallback_after = s.skin_fallback_after;
  // The sweep for all three: D_O-M and D_O-H have controls denser than most scans, and on
  // D_O-L the wide retries cost the grid's Embree search more (bench face: 2.9 s against 1.9 s).
  ps.search = SearchMode::kSweep;
  const ParameterizeReport pr = parameterize(ps);
  (*steps)[std::string("skin_") + level.name] = since(t);
  *coverage = double(pr.header.mapped_vertices) / double(pr.header.scan_vertices);
  return {{"file", std::string(level.name) + ".skin"}, {"control", level.control}, {"subdivide_control", 2},
          {"control_triangles", pr.header.control.triangles}, {"mapped_vertices", pr.header.mapped_vertices},
          {"unmapped_vertices", pr.header.scan_vertices - pr.header.mapped_vertices},
          {"coverage", *coverage}, {"mapped_by_retry", pr.stats.retried},
          {"mapped_by_fallback", pr.stats.by_fallback}, {"bytes", pr.skin_bytes},
          {"seconds", {{"subdivide", pr.seconds_subdivide}, {"build", pr.seconds_build}, {"stream", pr.seconds_stream}}}};
}

json settings_json(const HierarchySettings& s) {
  namespace fs = std::filesystem;
  return {{"generic", fs::absolute(s.generic_path).lexically_normal().string()},
          {"features", fs::absolute(s.features_path).lexically_normal().string()},
          {"landmarks", s.landmarks_path.empty() ? std::string("derived") : !s.landmarks_name.empty() ? s.landmarks_name : fs::absolute(s.landmarks_path).lexically_normal().string()},
          {"rbf", s.rbf == RbfMode::kPositions ? "positions" : "displacements"},
          {"projection", s.projection == ProjectionMode::kCylindrical ? "cylindrical" : "normal"},
          {"high_from", s.high_from_low ? "low x4" : "medium x2"}, {"max_displacement", s.max_displacement},
          {"border_rings", s.border_rings}, {"border_width", s.border_width}, {"border", s.border_on_scan ? "on scan" : "flat"}, {"skin_retries", s.skin_retries}, {"skin_fallback", s.skin_fallback ? "nearest" : "none"}, {"skin_fallback_after", s.skin_fallback_after},
          {"up", {s.up.x, s.up.y, s.up.z}}, {"forward", {s.forward.x, s.forward.y, s.forward.z}}};
}


}  // namespace

HierarchyReport build_hierarchy(const HierarchySettings& s) {
  const auto t_start = Clock::now();
  namespace fs = std::filesystem;
  StagingFolder folder(s.out_dir);
  const std::function<std::string(const std::string&)> path = [&](const std::string& name) { return folder.path(name); };
  HierarchyReport rep;
  json steps = json::object(), files = json::object(), levels = json::object();

  // The scan, read once, and one scene over it for the fit's snapping, every refinement (rays)
  // and every distance (point queries).
  // The scene is released before the 3D skins (the skin on the high level is the run's peak of
  // memory); the skins cut their tiles from the scan in memory.
  auto t = Clock::now();
  TriangleMesh scan_read;
  if (!s.scan_mesh) scan_read = read_valid_mesh(s.scan_path);
  const TriangleMesh& scan = s.scan_mesh ? *s.scan_mesh : scan_read;
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const double diag = bounding_box(scan.xyz).diagonal();
  auto scan_scene_owner = std::make_unique<TriangleScene>(scan);
  const TriangleScene& scan_scene = *scan_scene_owner;
  auto scan_query_owner = std::make_unique<SurfaceQuery>(scan, scan_scene);
  const SurfaceQuery& scan_query = *scan_query_owner;
  steps["read_scan"] = since(t);

  t = Clock::now();
  FitSettings f;
  f.scan_path = s.scan_path;
  f.landmarks_path = s.landmarks_path;
  if (f.landmarks_path.empty()) {
    t = Clock::now();
    AlignSettings al;
    al.scan_path = s.scan_path;
    al.scan_mesh = &scan;
    al.generic_path = s.generic_path;
    al.features_path = s.features_path;
    al.up = s.up;
    al.forward = s.forward;
    const AlignReport ar = derive_landmarks(al);
    f.landmarks_path = path("landmarks.csv");
    write_landmarks(f.landmarks_path, ar.points);
    files["landmarks"] = {{"file", "landmarks.csv"}, {"derived", true}, {"points", ar.points.size()}, {"icp_iterations", ar.iterations}, {"converged", ar.converged}, {"rms_rel", ar.rms}};
    steps["landmarks"] = since(t);
    t = Clock::now();
  }
  f.generic_path = s.generic_path;
  f.features_path = s.features_path;
  f.output_path = path("feature_based.ply");
  f.placed_path = path("feature_points.csv");
  f.on_model_path = path("feature_points_on_model.csv");
  f.mode = s.rbf;
  f.border_rings = s.border_rings;
  f.border_width = s.border_width;
  f.border_on_scan = s.border_on_scan;
  f.up = s.up;
  f.forward = s.forward;
  FitReport fr = fit_feature_model(f, scan, scan_query, &scan_scene);
  steps["fit"] = since(t);
  const TriangleMesh fb = std::move(fr.model);
  files["feature_based"] = mesh_entry("feature_based.ply", fb);
  files["feature_based"]["border"] = {{"rings", s.border_rings}, {"on_scan", s.border_on_scan},
                                      {"spokes_on_scan", fr.spokes_on_scan}, {"spokes_by_rays", fr.spokes_by_rays}};
  // The run's peak is the 3D skin on the high level subdivided twice, 16 x 1024 triangles per
  // feature-based one: its triangles, and per vertex (about half as many) positions, normals and
  // their double sums, about 38 bytes a triangle. Warmed while the levels and distances run.
  if (s.skins && s.on_expected_peak) s.on_expected_peak(38 * 16 * 1024 * fb.triangle_count());
  // The nose projection axis (eq. 3.6) reads its three points from feature_points_on_model.csv,
  // so a scan with few landmarks still gets one.
  files["feature_points"] = {{"file", "feature_points.csv"}, {"given", fr.given}, {"placed", fr.placed},
                             {"skipped_major", fr.skipped_major}, {"unknown_names", fr.unknown}};

  // One level: subdivide the base, write the preliminary model, refine it.
  json refine_reports = json::object();
  const auto level = [&](const std::string& name, const TriangleMesh& base, int loops) {
    auto t0 = Clock::now();
    const TriangleMesh pre = loop_subdivide(base, loops, tbb_for);
    write_ply(path("preliminary_" + name + ".ply"), pre, false, "dermis hierarchy: preliminary " + name);
    steps["subdivide_" + name] = since(t0);
    t0 = Clock::now();
    RefineSettings r;
    r.preliminary_path = path("preliminary_" + name + ".ply");
    r.scan_path = s.scan_path;
    r.output_path = path(name + ".ply");
    r.mode = s.projection;
    r.up = s.up;
    r.forward = s.forward;
    r.landmarks_path = path("feature_points_on_model.csv");
    r.max_displacement = s.max_displacement;
    r.follow = s.refine_follow;
    TriangleMesh refined;
    const RefineReport rr = refine_model(r, pre, scan, scan_scene, &refined);
    steps["refine_" + name] = since(t0);
    refine_reports[name] = {{"moved", rr.moved}, {"ray_hits_freed", rr.ray_hits_freed}, {"missed", rr.missed}, {"over_threshold", rr.over_threshold},
                            {"nose_region", rr.nose_region}, {"max_move", rr.max_move},
                            {"grazing_to_closest", rr.grazing}, {"past_border_to_closest", rr.past_border},
                            {"followed", rr.followed}, {"turned", rr.turned}, {"extension_sweeps", rr.extension_sweeps},
                            {"settled", rr.settled}, {"untangled", rr.untangled}, {"settled_after_untangling", rr.settled_after_untangling}, {"folds_left", rr.folds_left}};
    files["preliminary_" + name] = mesh_entry("preliminary_" + name + ".ply", pre);
    files[name] = mesh_entry(name + ".ply", refined);
    return std::make_pair(pre, refined);
  };
  const auto [pre_low, low] = level("low", fb, 1);
  const auto [pre_medium, medium] = level("medium", low, 2);
  const auto [pre_high, high] = s.high_from_low ? level("high", low, 4) : level("high", medium, 2);

  // Skin details (Table 3.2), each checked by recomposition.
  t = Clock::now();
  bool exact = true;
  const auto detail = [&](const std::string& name, const TriangleMesh& refined, const TriangleMesh& pre) {
    const ControlFingerprint fp = fingerprint_of(pre);
    const Detail d = compute_detail(refined, pre, fp, name);
    write_detail(path(name + ".detail"), d);
    exact = exact && recompose(pre, fp, read_detail(path(name + ".detail")), name).xyz == refined.xyz;
    files[name] = {{"file", name + ".detail"}, {"vertices", refined.vertex_count()}, {"on", "structure of " + std::to_string(pre.triangle_count()) + " triangles"}};
  };
  detail("D_M-L", medium, pre_medium);
  detail("D_H-M", high, s.high_from_low ? loop_subdivide(medium, 2, tbb_for) : pre_high);
  detail("D_H-L", high, s.high_from_low ? pre_high : loop_subdivide(low, 4, tbb_for));
  steps["details"] = since(t);

  // Distances from each level to the scan.
  t = Clock::now();
  json distances = json::object();
  // A query over each level, kept for the nearest fallback of the skin on it.
  const SurfaceQuery low_query(low), medium_query(medium), high_query(high);
  // Folds (adjacent normals more than 90 degrees apart) of each level beside the generic model's
  // carried through as many Loop subdivisions: what the level may have.
  // Creases (60 degrees) the same way: a crumpled patch has them without folding over.
  std::map<std::string, std::size_t> generic_folds, generic_creases;
  {
    const TriangleMesh g0 = read_valid_mesh(s.generic_path);
    const TriangleMesh g1 = loop_subdivide(g0, 1, tbb_for), g3 = loop_subdivide(g1, 2, tbb_for), g5 = loop_subdivide(g3, 2, tbb_for);
    generic_folds = {{"generic", count_folds(g0.xyz, g0.triangles)}, {"low", count_folds(g1.xyz, g1.triangles)},
                     {"medium", count_folds(g3.xyz, g3.triangles)}, {"high", count_folds(g5.xyz, g5.triangles)}};
    generic_creases = {{"low", count_folds(g1.xyz, g1.triangles, 60)}, {"medium", count_folds(g3.xyz, g3.triangles, 60)},
                       {"high", count_folds(g5.xyz, g5.triangles, 60)}};
  }
  for (const auto& [name, m, q, out] : {std::tuple<const char*, const TriangleMesh*, const SurfaceQuery*, double*>{"low", &low, &low_query, &rep.low_rms},
                                        {"medium", &medium, &medium_query, &rep.medium_rms}, {"high", &high, &high_query, &rep.high_rms}}) {
    const CompareReport c = compare_meshes(*m, scan, *q, scan_query);
    *out = c.a_to_b.rms() / diag;
    distances[name] = {{"level_to_scan_rms_rel", c.a_to_b.rms() / diag}, {"level_to_scan_max_rel", c.a_to_b.max / diag},
                       {"scan_to_level_rms_rel", c.b_to_a.rms() / diag}, {"scan_to_level_max_rel", c.b_to_a.max / diag},
                       {"hausdorff_rel", c.hausdorff() / diag}, {"folds", count_folds(m->xyz, m->triangles)},
                       {"generic_folds_subdivided", generic_folds[name]}, {"creases_60", count_folds(m->xyz, m->triangles, 60)},
                       {"generic_creases_60_subdivided", generic_creases[name]}};
  }
  steps["distances"] = since(t);
  scan_query_owner.reset();
  scan_scene_owner.reset();

  if (s.on_peak) s.on_peak();
  // 3D skins (Table 3.3).
  json skins = json::object();
  if (s.skins) {
    const LevelSkin kSkins[] = {{"D_O-L", "low.ply", &low, &low_query}, {"D_O-M", "medium.ply", &medium, &medium_query},
                                {"D_O-H", "high.ply", &high, &high_query}};
    for (int k = 0; k < 3; ++k) skins[kSkins[k].name] = capture_skin(s, kSkins[k], scan, path, &steps, &rep.skin_coverage[k]);
  }
  for (const char* lv : {"feature_based", "low", "medium", "high"})
    levels[lv] = {{"vertices", files[lv]["vertices"]}, {"triangles", files[lv]["triangles"]}, {"face_hash", files[lv]["face_hash"]}};
  json manifest = {{"schema", "dermis.hierarchy/1"},
                   {"scan", {{"file", fs::absolute(s.scan_path).lexically_normal().string()}, {"vertices", scan.vertex_count()}, {"triangles", scan.triangle_count()}, {"bbox_diagonal", diag}}},
                   {"settings", settings_json(s)},
                   {"files", files}, {"skins", skins}, {"levels", levels}, {"refine", refine_reports},
                   {"recomposition_exact", exact}, {"distances", distances}, {"seconds", steps}};
  rep.seconds = since(t_start);
  manifest["seconds"]["total"] = rep.seconds;
  write_file_atomic(path("manifest.json"), manifest.dump(2, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n");
  folder.commit();
  rep.manifest_path = (fs::path(s.out_dir) / "manifest.json").string();
  return rep;
}

}  // namespace dermis

// dermis fit: the feature-based model by RBF (engine/face/fit.hpp).
#include "engine/cli/verbs.hpp"
#include "formats/mesh_io.hpp"
#include "engine/face/fit.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_fit(CLI::App* app, Common& common) {
  struct Options {
    FitSettings fs;
    std::string mode = "positions";
    std::vector<double> up, forward;
  };
  auto o = std::make_shared<Options>();
  FitSettings& cfg = o->fs;
  app->add_option("scan", cfg.scan_path, "Scan")->required();
  app->add_option("--landmarks", cfg.landmarks_path, "Scan feature points: name,x,y,z CSV or MeshLab .pp")->required();
  app->add_option("--generic", cfg.generic_path, "Generic model mesh")->required();
  app->add_option("--features", cfg.features_path, "Generic model feature points: name,vertex,kind CSV")->required();
  app->add_option("-o,--output", cfg.output_path, "Output feature-based model (.ply .obj .stl .drc, by its extension)")->required();
  app->add_option("--placed", cfg.placed_path, "Also write the scan feature points used (given and placed) as CSV");
  app->add_option("--on-model", cfg.on_model_path, "Also write every feature point as it lies on the model (refine --landmarks reads it for the nose axis)");
  app->add_option("--border-rings", cfg.border_rings, "Border-extension rings added to the model (dermis hierarchy adds 4; default 0: none)")->check(CLI::Range(0, 8))->capture_default_str();
  app->add_option("--border-width", cfg.border_width, "Width of each ring, in boundary-edge lengths")->check(finite_positive())->capture_default_str();
  app->add_flag("!--flat-border", cfg.border_on_scan, "Border rings flat in the border's plane, each --border-width wide; by default each spoke of the rings is walked on the scan and ends half a ring past where the scan does");
  app->add_option("--up", o->up, "Up axis of the model (default 0 1 0): the rings' walks follow the refinement's center axis")->expected(3);
  app->add_option("--forward", o->forward, "Where the face looks (default 0 0 1)")->expected(3);
  app->add_option("--rbf", o->mode, "positions (thesis eq. 3.1) or displacements")->check(CLI::IsMember({"positions", "displacements"}))->capture_default_str();
  app->add_option("--max-off-surface", cfg.max_off_surface, "Largest landmark distance to the scan, relative to its diagonal")->capture_default_str();
  add_common(app, common);
  return [o, &common] {
    FitSettings& fs = o->fs;
    check_mesh_verb_output(fs.output_path, {fs.scan_path, fs.generic_path, fs.landmarks_path, fs.features_path});
    if (!fs.placed_path.empty()) require_extension(fs.placed_path, ".csv", "the feature points");
    if (!fs.on_model_path.empty()) require_extension(fs.on_model_path, ".csv", "the feature points");
    fs.mode = o->mode == "displacements" ? RbfMode::kDisplacements : RbfMode::kPositions;
    if (!o->up.empty()) fs.up = {o->up[0], o->up[1], o->up[2]};
    if (!o->forward.empty()) fs.forward = {o->forward[0], o->forward[1], o->forward[2]};
    const FitReport r = fit_feature_model(fs);
    json j = {{"schema", "dermis.fit/1"}, {"output", fs.output_path}, {"subject_vertices", r.generic_vertices},
              {"subject_triangles", r.generic_triangles}, {"output_triangles", r.generic_triangles},
              {"given", r.given}, {"placed", r.placed}, {"skipped_major", r.skipped_major}, {"unknown_names", r.unknown},
              {"center_residual", r.center_residual}, {"max_landmark_distance", r.max_landmark_distance},
              {"rbf", o->mode}, {"border_rings", fs.border_rings}, {"border", fs.border_on_scan ? "on scan" : "flat"},
              {"spokes_on_scan", r.spokes_on_scan}, {"spokes_by_rays", r.spokes_by_rays}, {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    emit(common, j, "feature-based model: " + std::to_string(r.given.size()) + " feature points given, " +
                        std::to_string(r.placed.size()) + " placed, " + std::to_string(r.skipped_major.size()) +
                        " major points skipped; RBF residual at the centers " + format_number("%.3g", r.center_residual) + "\n");
    return 0;
  };
}

}  // namespace dermis::cli

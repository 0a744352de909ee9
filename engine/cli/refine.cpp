// dermis refine: shape refinement by cylindrical projection (engine/face/refine.hpp).
#include "engine/cli/verbs.hpp"
#include "formats/mesh_io.hpp"
#include "engine/face/refine.hpp"

namespace dermis::cli {

Run attach_refine(CLI::App* app, Common& common) {
  struct Options {
    RefineSettings rf;
    std::string mode = "cylindrical";
    std::vector<double> center, up, forward;
  };
  auto o = std::make_shared<Options>();
  RefineSettings& cfg = o->rf;
  app->add_option("preliminary", cfg.preliminary_path, "Preliminary model (a subdivided feature-based or lower model)")->required();
  app->add_option("--scan", cfg.scan_path, "Scan (or a simplified scan)")->required();
  app->add_option("-o,--output", cfg.output_path, "Refined model (.ply)")->required();
  app->add_option("--projection", o->mode, "cylindrical (thesis) or normal")->check(CLI::IsMember({"cylindrical", "normal"}))->capture_default_str();
  app->add_option("--center", o->center, "A point of the center axis (default: the model's bbox center)")->expected(3);
  app->add_option("--up", o->up, "Up axis of the model (default 0 1 0)")->expected(3);
  app->add_option("--forward", o->forward, "Where the face looks (default 0 0 1)")->expected(3);
  app->add_option("--landmarks", cfg.landmarks_path, "Scan feature points (nose_bridge3, nose_base0/4 give the nose axis, eq. 3.6)");
  app->add_option("--max-displacement", cfg.max_displacement, "Displacement threshold, relative to the scan's diagonal")->capture_default_str();
  app->add_flag("!--keep-missed", cfg.follow, "The thesis's rule alone: vertices the rays miss (or take past the threshold) keep their preliminary positions. By default grazing rays give way to the closest scan point, missed vertices past the scan's border go to it, the others (and the corners of turned or folded triangles) follow their neighbours' displacements and then the scan right behind them, and folds left are smoothed out");
  add_common(app, common);
  return [o, &common] {
    RefineSettings& rf = o->rf;
    check_mesh_verb_output(rf.output_path, {rf.preliminary_path, rf.scan_path});
    rf.mode = o->mode == "normal" ? ProjectionMode::kVertexNormal : ProjectionMode::kCylindrical;
    if (!o->center.empty()) rf.center = Vec3{o->center[0], o->center[1], o->center[2]};
    if (!o->up.empty()) rf.up = {o->up[0], o->up[1], o->up[2]};
    if (!o->forward.empty()) rf.forward = {o->forward[0], o->forward[1], o->forward[2]};
    const RefineReport r = refine_model(rf);
    json j = {{"schema", "dermis.refine/1"}, {"output", rf.output_path}, {"subject_vertices", r.vertices},
              {"moved_vertices", r.moved}, {"ray_hits_freed", r.ray_hits_freed}, {"missed_vertices", r.missed}, {"over_threshold_vertices", r.over_threshold},
              {"nose_region_vertices", r.nose_region}, {"nose_axis", r.nose_axis}, {"projection", o->mode},
              {"center", {r.center.x, r.center.y, r.center.z}}, {"max_move", r.max_move},
              {"followed_vertices", r.followed}, {"turned_triangle_corners", r.turned}, {"follow", rf.follow},
              {"grazing_to_closest", r.grazing}, {"past_border_to_closest", r.past_border}, {"settled_vertices", r.settled},
              {"untangled_vertices", r.untangled}, {"settled_after_untangling", r.settled_after_untangling}, {"folds_left", r.folds_left},
              {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    emit(common, j, "refined: " + std::to_string(r.moved) + " of " + std::to_string(r.vertices) + " vertices moved onto the scan by their rays, " +
                        (r.ray_hits_freed ? std::to_string(r.ray_hits_freed) + " hit but freed as corners of turned triangles, " : std::string()) +
                        std::to_string(r.missed) + " missed, " + std::to_string(r.over_threshold) + " over the threshold" +
                        (r.nose_axis ? ", " + std::to_string(r.nose_region) + " in the nose region" : "") +
                        (rf.follow ? "; " + std::to_string(r.past_border) + " past the scan's border and " + std::to_string(r.grazing) +
                                         " grazing rays put on the closest scan point; " + std::to_string(r.followed) +
                                         " followed their neighbours (" + std::to_string(r.turned) +
                                         " of them corners of turned or folded triangles), " + std::to_string(r.settled) +
                                         " of those then put on the scan behind them; " + std::to_string(r.untangled) +
                                         " smoothed to take folds out (" + std::to_string(r.settled_after_untangling) +
                                         " of them then put back toward the scan), " + std::to_string(r.folds_left) + " folds left"
                                   : std::string()) +
                        "\n");
    return 0;
  };
}

}  // namespace dermis::cli

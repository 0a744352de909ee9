// dermis landmarks: a scan's feature points by similarity ICP of the generic model
// (engine/face/landmarks.hpp).
#include "engine/cli/verbs.hpp"
#include "engine/face/landmarks.hpp"

namespace dermis::cli {

Run attach_landmarks(CLI::App* app, Common& common) {
  struct Options {
    AlignSettings al;
    std::vector<double> up, forward;
  };
  auto o = std::make_shared<Options>();
  AlignSettings& cfg = o->al;
  app->add_option("scan", cfg.scan_path, "Scan")->required();
  app->add_option("--generic", cfg.generic_path, "Generic model")->required();
  app->add_option("--features", cfg.features_path, "Generic model feature points (name,vertex,kind)")->required();
  app->add_option("-o,--output", cfg.output_path, "Output landmarks (name,x,y,z)")->required();
  app->add_option("--up", o->up, "Up axis of both models (default 0 1 0)")->expected(3);
  app->add_option("--forward", o->forward, "Where the faces look (default 0 0 1)")->expected(3);
  app->add_option("--max-iterations", cfg.max_iterations, "ICP iterations at most")->check(CLI::Range(1, 100000))->capture_default_str();
  app->add_option("--trim", cfg.trim, "Drop ICP pairs farther than this many median distances")->check(CLI::Range(1.0, 100.0))->capture_default_str();
  add_common(app, common);
  return [o, &common] {
    AlignSettings& al = o->al;
    require_extension(al.output_path, ".csv", "feature points");
    check_output(al.output_path, {al.scan_path, al.generic_path, al.features_path});
    if (!o->up.empty()) al.up = {o->up[0], o->up[1], o->up[2]};
    if (!o->forward.empty()) al.forward = {o->forward[0], o->forward[1], o->forward[2]};
    const AlignReport r = derive_landmarks(al);
    json j = {{"schema", "dermis.landmarks/1"}, {"output", al.output_path}, {"points", r.points.size()},
              {"iterations", r.iterations}, {"converged", r.converged}, {"last_change", r.last_change}, {"scale", r.scale}, {"rms_rel", r.rms}, {"kept_fraction", r.kept_fraction},
              {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    emit(common, j, "derived " + std::to_string(r.points.size()) + " feature points in " + std::to_string(r.iterations) +
                        " ICP iterations, " + (r.converged ? std::string("converged") : "stopped at --max-iterations without converging (last change " + std::to_string(r.last_change) + "): check them with dermis preview SCAN --landmarks " + al.output_path) +
                        " (scale " + std::to_string(r.scale) + ", rms " + std::to_string(100 * r.rms) +
                        " % of the diagonal, " + std::to_string(100 * r.kept_fraction) + " % of pairs kept) -> " + al.output_path + "\n");
    return 0;
  };
}

}  // namespace dermis::cli

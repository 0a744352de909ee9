// dermis hierarchy: the multi-resolution hierarchy with its details and 3D skins
// (engine/face/hierarchy.hpp). The program faults in the heap of the late peak in idle time.
#include <algorithm>
#include <fstream>

#include "engine/cli/verbs.hpp"
#include "engine/face/hierarchy.hpp"
#include "engine/process/heap_warmer.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_hierarchy(CLI::App* app, Common& common) {
  struct Options {
    HierarchySettings hs;
    bool low4 = false, no_skins = false;
    std::string projection = "cylindrical", rbf = "positions", fallback = "nearest";
    std::vector<double> up, forward;
    double min_coverage = 0.99;
    std::string input_name, landmarks_name;
  };
  auto o = std::make_shared<Options>();
  HierarchySettings& cfg = o->hs;
  app->add_option("scan", cfg.scan_path, "Scan")->required();
  app->add_option("--landmarks", cfg.landmarks_path, "Scan feature points (CSV or .pp); without it they are derived from the generic model (dermis landmarks) and written to OUT/landmarks.csv");
  app->add_option("--generic", cfg.generic_path, "Generic model")->required();
  app->add_option("--features", cfg.features_path, "Generic model feature points")->required();
  app->add_option("-o,--output", cfg.out_dir, "Output folder")->required();
  app->add_flag("--high-from-low", o->low4, "High = refine(Loop^4(low)) instead of refine(Loop^2(medium))");
  app->add_flag("--no-skins", o->no_skins, "Skip the three 3D skins");
  app->add_option("--border-rings", cfg.border_rings, "Border-extension rings added to the feature-based model")->check(CLI::Range(0, 8))->capture_default_str();
  app->add_option("--border-width", cfg.border_width, "Width of each ring, in boundary-edge lengths")->check(finite_positive())->capture_default_str();
  app->add_flag("!--flat-border", cfg.border_on_scan, "Border rings flat in the border's plane, each --border-width wide; by default each spoke of the rings is walked on the scan and ends half a ring past where the scan does");
  app->add_option("--max-displacement", cfg.max_displacement, "Refinement threshold, relative to the scan's diagonal")->capture_default_str();
  app->add_flag("!--keep-missed", cfg.refine_follow, "The thesis's rule alone: vertices the rays miss (or take past the threshold) keep their preliminary positions. By default grazing rays give way to the closest scan point, missed vertices past the scan's border go to it, the others (and the corners of turned or folded triangles) follow their neighbours' displacements and then the scan right behind them, and folds left are smoothed out");
  app->add_option("--projection", o->projection, "Shape refinement: cylindrical (thesis 3.3.2) or normal")->check(CLI::IsMember({"cylindrical", "normal"}))->capture_default_str();
  app->add_option("--rbf", o->rbf, "RBF fit: positions (thesis eq. 3.1) or displacements")->check(CLI::IsMember({"positions", "displacements"}))->capture_default_str();
  app->add_option("--up", o->up, "Up axis of the model (default 0 1 0)")->expected(3);
  app->add_option("--forward", o->forward, "Where the face looks (default 0 0 1)")->expected(3);
  app->add_option("--skin-retries", cfg.skin_retries, "Expansion retries of the 3D skins (2e ... 2^N e)")->check(CLI::Range(0, 8))->capture_default_str();
  app->add_option("--skin-fallback", o->fallback, "After the retries: nearest or none (parameterize --fallback)")->check(CLI::IsMember({"none", "nearest"}))->capture_default_str();
  add_min_coverage(app, &o->min_coverage);
  add_input_name(app, &o->input_name);
  app->add_option("--landmarks-name", o->landmarks_name, "What the manifest calls the --landmarks file (dermis batch hands archive members over as temporary files)");
  add_common(app, common);
  return [o, &common] {
    HierarchySettings& hs = o->hs;
    check_folder_output(hs.out_dir, {hs.scan_path, hs.landmarks_path, hs.generic_path, hs.features_path});
    TriangleMesh scan;
    if (!o->input_name.empty()) {
      scan = read_scan_input(hs.scan_path, o->input_name);
      hs.scan_path = o->input_name;
      hs.scan_mesh = &scan;
    }
    hs.landmarks_name = o->landmarks_name;
    hs.high_from_low = o->low4;
    hs.skin_fallback = o->fallback == "nearest";
    hs.projection = o->projection == "normal" ? ProjectionMode::kVertexNormal : ProjectionMode::kCylindrical;
    hs.rbf = o->rbf == "displacements" ? RbfMode::kDisplacements : RbfMode::kPositions;
    if (!o->up.empty()) hs.up = {o->up[0], o->up[1], o->up[2]};
    if (!o->forward.empty()) hs.forward = {o->forward[0], o->forward[1], o->forward[2]};
    hs.skins = !o->no_skins;
    std::unique_ptr<HeapWarmer> warmer;
    hs.on_expected_peak = [&](std::size_t bytes) { warmer = std::make_unique<HeapWarmer>(bytes); };
    hs.on_peak = [&] {
      if (warmer) warmer->join();
    };
    const HierarchyReport r = build_hierarchy(hs);
    std::ifstream in(r.manifest_path);
    json j = json::parse(in);
    j["manifest"] = r.manifest_path;
    const auto f = [](const char* format, double v) { return format_number(format, v); };
    emit(common, j, "hierarchy in " + hs.out_dir + ": level-to-scan RMS low " + f("%.3e", r.low_rms) + ", medium " +
                        f("%.3e", r.medium_rms) + ", high " + f("%.3e", r.high_rms) + " of the diagonal; " +
                        (hs.skins ? "skins cover " + f("%.4f", 100 * r.skin_coverage[0]) + " / " + f("%.4f", 100 * r.skin_coverage[1]) + " / " +
                                        f("%.4f", 100 * r.skin_coverage[2]) + " %; "
                                  : std::string("no skins (--no-skins); ")) +
                        f("%.2f", r.seconds) + " s\n");
    int code = 0;
    if (hs.skins) {
      const char* names[3] = {"D_O-L", "D_O-M", "D_O-H"};
      for (int k = 0; k < 3; ++k) code = std::max(code, coverage_verdict(names[k], r.skin_coverage[k], o->min_coverage));
    }
    return code;
  };
}

}  // namespace dermis::cli

// dermis capture: simplify + parameterize of one scan into one folder (engine/skin/capture.hpp),
// the unit of work of `dermis batch capture`.
#include <iostream>

#include "engine/cli/verbs.hpp"
#include "engine/process/progress.hpp"
#include "engine/skin/capture.hpp"
#include "engine/timing.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_capture(CLI::App* app, Common& common) {
  struct Options {
    CaptureSettings cs;
    ParameterizeOptions po;
    std::string scan, input_name;
  };
  auto o = std::make_shared<Options>();
  o->po.ps.subdivide_levels = 2;
  app->add_option("scan", o->scan, "Scan (.ply .obj .stl .drc; '-': stdin, named by --input-name)")->required();
  app->add_option("-o,--output", o->cs.out_dir, "Output folder: control.ply, scan.skin, summary.json (replaced whole)")->required();
  CLI::Option* triangles = app->add_option("--triangles", o->cs.triangles, "The control's triangle count (simplify --triangles)")->check(CLI::Range(std::size_t(1), std::size_t(1) << 40));
  app->add_option("--fraction", o->cs.fraction, "The control's triangles as a fraction of the scan's (simplify --fraction)")->check(finite_in(1e-9, 1.0))->excludes(triangles)->capture_default_str();
  app->add_option("--border-extension", o->cs.simplify.border_width, "Extend the control's open borders by this many boundary-edge lengths (simplify)")->check(CLI::Range(0.0, 10.0))->capture_default_str();
  add_parameterize_options(app, &o->po);
  app->get_option("--subdivide-control")->default_str("2");
  add_input_name(app, &o->input_name);
  add_common(app, common);
  return [o, &common] {
    check_folder_output(o->cs.out_dir, {o->scan}, "-o", "a control, its 3D skin and a summary.json");
    resolve_parameterize_options(&o->po);
    const auto t0 = Clock::now();
    const TriangleMesh scan = read_scan_input(o->scan, o->input_name);
    const double t_read = since(t0);
    CaptureSettings cs = o->cs;
    cs.scan_name = o->input_name.empty() ? o->scan : o->input_name;
    cs.scan = &scan;
    cs.parameterize = o->po.ps;
    ProgressBar bar("capture", !common.quiet);
    cs.parameterize.progress = [&](double f) { bar.update(f); };
    json j;
    const CaptureReport r = capture(cs, [&](const CaptureReport& rep) {
      ParameterizeSettings shown = cs.parameterize;
      shown.scan_path = cs.scan_name;
      shown.control_path = rep.control_path;
      shown.output_path = rep.skin_path;
      j = {{"schema", "dermis.capture/1"}, {"scan", cs.scan_name}, {"output", cs.out_dir},
           {"control", {{"file", "control.ply"}, {"target_triangles", rep.target_triangles}, {"vertices", rep.simplify.output_vertices},
                        {"triangles", rep.simplify.output_triangles}, {"relative_error", rep.simplify.relative_error},
                        {"sloppy_fallback", rep.simplify.sloppy}, {"border_triangles", rep.simplify.border_triangles},
                        {"border_extension", cs.simplify.border_width}}},
           {"skin", parameterize_json(shown, rep.parameterize)},
           {"seconds", {{"read", t_read}, {"simplify", rep.seconds_simplify}, {"parameterize", rep.parameterize.seconds_total},
                        {"total", t_read + rep.seconds_total}}}};
      return j.dump(2, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n";
    });
    bar.done();
    emit(common, j, "control: " + std::to_string(r.simplify.output_triangles) + " triangles (" +
                        std::to_string(r.simplify.output_vertices) + " vertices), error " + format_number("%.3g", r.simplify.relative_error) +
                        " of the extent\n" + parameterize_summary(r.parameterize) + "-> " + cs.out_dir + "/{control.ply, scan.skin, summary.json}\n");
    return parameterize_verdict(r.parameterize, o->po.min_coverage);
  };
}

}  // namespace dermis::cli

// The verbs of the program, one file each (engine/cli/<verb>.cpp); main.cpp lists them in its
// table. Each adds its options and returns what runs it (engine/cli/verb.hpp).
#pragma once

#include <memory>

#include "engine/cli/verb.hpp"
#include "engine/skin/parameterize.hpp"

namespace dermis::cli {

Run attach_simplify(CLI::App* app, Common& common);
Run attach_subdivide(CLI::App* app, Common& common);
Run attach_parameterize(CLI::App* app, Common& common);
Run attach_reconstruct(CLI::App* app, Common& common);
Run attach_compare(CLI::App* app, Common& common);
Run attach_info(CLI::App* app, Common& common);
Run attach_fit(CLI::App* app, Common& common);
Run attach_refine(CLI::App* app, Common& common);
Run attach_preview(CLI::App* app, Common& common);
Run attach_report(CLI::App* app, Common& common);
Run attach_landmarks(CLI::App* app, Common& common);
Run attach_hierarchy(CLI::App* app, Common& common);
Run attach_detail(CLI::App* app, Common& common);
Run attach_recompose(CLI::App* app, Common& common);
Run attach_transform(CLI::App* app, Common& common);
Run attach_generate(CLI::App* app, Common& common);
Run attach_capture(CLI::App* app, Common& common);
Run attach_batch(CLI::App* app, Common& common);
Run attach_transfer(CLI::App* app, Common& common);
Run attach_average(CLI::App* app, Common& common);
Run attach_exaggerate(CLI::App* app, Common& common);
Run attach_exaggerate_detail(CLI::App* app, Common& common);

// The options parameterize shares with capture (and batch capture forwards): all but the paths.
struct ParameterizeOptions {
  ParameterizeSettings ps;
  std::string normals = "equal", direction = "exact", search = "auto", fallback = "nearest", codec = "auto", capture_control = "embed";
  double min_coverage = 0.99;
  std::string memory_limit;
};
void add_parameterize_options(CLI::App* app, ParameterizeOptions* o);
void resolve_parameterize_options(ParameterizeOptions* o);  // the strings into o->ps; SettingsError
json parameterize_json(const ParameterizeSettings& ps, const ParameterizeReport& r);
std::string parameterize_summary(const ParameterizeReport& r);
int parameterize_verdict(const ParameterizeReport& r, double min_coverage);  // 0 or kExitLowCoverage

}  // namespace dermis::cli

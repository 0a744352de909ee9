// dermis report: one self-contained HTML page for a folder (engine/pictures/report.hpp).
#include <filesystem>

#include "engine/cli/verbs.hpp"
#include "engine/pictures/report.hpp"
#include "engine/timing.hpp"

namespace dermis::cli {

Run attach_report(CLI::App* app, Common& common) {
  struct Options {
    std::string dir, out;
  };
  auto o = std::make_shared<Options>();
  app->add_option("folder", o->dir, "Folder with a manifest.json (dermis hierarchy) or meshes")->required();
  app->add_option("-o,--output", o->out, "Output .html (default FOLDER/report.html)");
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    if (o->out.empty()) o->out = (std::filesystem::path(o->dir) / "report.html").string();
    require_extension(o->out, ".html", "a report");
    check_output(o->out, {});
    const ReportSummary r = write_report(o->dir, o->out);
    json j = {{"schema", "dermis.report/1"}, {"output", o->out}, {"kind", r.kind}, {"images", r.images},
              {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "wrote " + o->out + " (" + r.kind + ", " + std::to_string(r.images) + " images)\n");
    return 0;
  };
}

}  // namespace dermis::cli

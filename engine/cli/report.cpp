// dermis report: one self-contained HTML page for a folder (engine/pictures/report.hpp).
#include <filesystem>

#include "engine/cli/verbs.hpp"
#include "engine/pictures/report.hpp"
#include "engine/timing.hpp"

namespace dermis::cli {

Run attach_report(CLI::App* app, Common& common) {
  struct Options {
    std::string dir, out, images;
  };
  auto o = std::make_shared<Options>();
  app->add_option("folder", o->dir, "Folder with a manifest.json (dermis hierarchy) or meshes")->required();
  app->add_option("-o,--output", o->out, "Output .html (default FOLDER/report.html)");
  app->add_option("--images", o->images, "Also write each picture of the page as a PNG into this folder (created): NN_caption.png");
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    if (o->out.empty()) o->out = (std::filesystem::path(o->dir) / "report.html").string();
    require_extension(o->out, ".html", "a report");
    check_output(o->out, {});
    if (!o->images.empty()) check_folder_output(o->images, {}, "--images", "PNG pictures");
    const ReportSummary r = write_report(o->dir, o->out, o->images);
    json j = {{"schema", "dermis.report/1"}, {"output", o->out}, {"kind", r.kind}, {"images", r.images}, {"image_files", r.image_files},
              {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "wrote " + o->out + " (" + r.kind + ", " + std::to_string(r.images) + " images" +
                        (o->images.empty() ? std::string() : ", also as PNGs in " + o->images) + ")\n");
    return 0;
  };
}

}  // namespace dermis::cli

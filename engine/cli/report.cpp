// dermis report: one self-contained HTML page for a folder (engine/pictures/report.hpp).
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "engine/cli/verbs.hpp"
#include "engine/pictures/report.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"

namespace dermis::cli {

namespace {
// Refuses now (WriteError, exit 4), not after the rendering, an output that could not be
// written: the page's folder must exist, and the images folder (created if missing) must be
// creatable where its nearest existing ancestor is.
void require_writable_place(const std::string& path, bool create_missing) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path p = fs::absolute(fs::path(path), ec).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  fs::path dir = create_missing ? p : p.parent_path();
  if (!create_missing && !fs::exists(dir, ec)) throw WriteError("cannot write " + path + ": the folder " + dir.string() + " does not exist");
  while (!dir.empty() && !fs::exists(dir, ec) && dir != dir.parent_path()) dir = dir.parent_path();
  if (dir.empty()) return;
  if (!fs::is_directory(dir, ec)) throw WriteError("cannot write " + path + ": " + dir.string() + " is a file, not a folder");
  if (::access(dir.c_str(), W_OK) != 0)
    throw WriteError("cannot write " + path + ": the folder " + dir.string() + " cannot be written in (" + std::strerror(errno) + ")");
}
}  // namespace

Run attach_report(CLI::App* app, Common& common) {
  struct Options {
    std::string dir, out, images;
  };
  auto o = std::make_shared<Options>();
  app->add_option("folder", o->dir, "Folder with a manifest.json (dermis hierarchy, average, exaggerate or exaggerate-detail) or meshes")->required();
  app->add_option("-o,--output", o->out, "Output .html (default FOLDER/report.html)");
  app->add_option("--images", o->images, "Also write each picture of the page as a PNG into this folder (created): NN_caption.png");
  add_common(app, common);
  return [o, &common] {
    const auto t0 = Clock::now();
    if (o->out.empty()) o->out = (std::filesystem::path(o->dir) / "report.html").string();
    require_extension(o->out, ".html", "a report");
    check_output(o->out, {});
    if (!o->images.empty()) check_folder_output(o->images, {}, "--images", "PNG pictures", false);
    require_writable_place(o->out, false);
    if (!o->images.empty()) require_writable_place(o->images, true);
    const ReportSummary r = write_report(o->dir, o->out, o->images);
    json j = {{"schema", "dermis.report/1"}, {"output", o->out}, {"kind", r.kind}, {"images", r.images}, {"image_files", r.image_files},
              {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
    emit(common, j, "wrote " + o->out + " (" + r.kind + ", " + std::to_string(r.images) + " images" +
                        (o->images.empty() ? std::string() : ", also as PNGs in " + o->images) + ")\n");
    return 0;
  };
}

}  // namespace dermis::cli

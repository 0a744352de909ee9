// dermis average: the center face of hierarchies, level by level, and their center details
// (engine/face/applications.hpp, 5.2.1, 5.3.1).
#include "engine/cli/verbs.hpp"
#include "engine/face/applications.hpp"
#include "formats/text.hpp"

#include <iostream>

namespace dermis::cli {

Run attach_average(CLI::App* app, Common& common) {
  struct Options {
    std::vector<std::string> dirs;
    std::string out;
  };
  auto o = std::make_shared<Options>();
  app->add_option("folders", o->dirs, "Hierarchy folders of one structure (a demographic)")->required();
  app->add_option("-o,--output", o->out, "Output folder: <level>.ply, center_D_*.detail, manifest.json")->required();
  add_common(app, common);
  return [o, &common] {
    check_folder_output(o->out, o->dirs, "-o", "level meshes, center details and a manifest.json");
    const CenterReport r = center_faces(o->dirs, o->out);
    json j = {{"schema", "dermis.average/1"}, {"faces", r.faces}, {"output", o->out}, {"levels", r.levels}, {"details", r.details},
              {"vertices", r.vertices}, {"triangles", r.triangles}, {"diagonal_spread", r.diagonal_spread},
              {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    if (r.diagonal_spread > 1.5 && !common.quiet)
      std::cerr << "dermis: note: the faces' sizes differ " << format_number("%.3g", r.diagonal_spread)
                << "x (their high levels' bounding-box diagonals): the center mixes faces of other scales or frames\n";
    emit(common, j, "center face of " + std::to_string(r.faces) + " hierarchies (" + std::to_string(r.levels.size()) + " levels, " +
                        std::to_string(r.details.size()) + " center details) -> " + o->out + " (" + format_number("%.3f", r.seconds) + " s)\n");
    return 0;
  };
}

}  // namespace dermis::cli

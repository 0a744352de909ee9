// dermis transfer: one face's 3D skin rebuilt on another's level (engine/face/applications.hpp, 5.1).
#include "engine/cli/verbs.hpp"
#include "engine/face/applications.hpp"
#include "formats/text.hpp"

#include <filesystem>

namespace dermis::cli {

Run attach_transfer(CLI::App* app, Common& common) {
  struct Options {
    TransferSettings ts;
  };
  auto o = std::make_shared<Options>();
  app->add_option("--skin", o->ts.skin_path, "The donor's 3D skin (a hierarchy's D_O-L.skin, D_O-M.skin or D_O-H.skin)")->required();
  app->add_option("--onto", o->ts.onto_dir, "The recipient's hierarchy folder")->required();
  app->add_option("--level", o->ts.level, "The level the skin was captured on (default: from its name)")->check(CLI::IsMember({"low", "medium", "high"}));
  app->add_option("-o,--output", o->ts.output_path, "Output mesh: the donor's scan connectivity and skin detail on the recipient's shape")->required();
  add_unmapped(app, &o->ts.unmapped);
  add_common(app, common);
  return [o, &common] {
    // Neither the skin nor a level model of the donor's or the recipient's hierarchy is written over.
    std::vector<std::string> inputs = {o->ts.skin_path};
    const std::vector<std::string> dirs = {o->ts.onto_dir, std::filesystem::path(o->ts.skin_path).parent_path().string()};
    for (const std::string& dir : dirs)
      for (const char* level : kLevels) inputs.push_back((std::filesystem::path(dir.empty() ? "." : dir) / (std::string(level) + ".ply")).string());
    check_mesh_verb_output(o->ts.output_path, inputs);
    const TransferReport r = transfer_skin(o->ts);
    json j = {{"schema", "dermis.transfer/1"}, {"skin", o->ts.skin_path}, {"onto", r.control_path}, {"level", r.level},
              {"output", o->ts.output_path}, {"output_vertices", r.rebuild.output_vertices}, {"output_triangles", r.rebuild.output_triangles},
              {"subject_vertices", r.rebuild.header.scan_vertices}, {"subject_triangles", r.rebuild.header.scan_triangles},
              {"unmapped", unmapped_json(r.rebuild, o->ts.unmapped)},
              {"control_triangles", r.rebuild.control_triangles}, {"control_triangles_evaluated", r.rebuild.control_triangles_evaluated},
              {"seconds", {{"subdivide", r.rebuild.seconds_subdivide}, {"compute", r.rebuild.compute_seconds}, {"total", r.rebuild.seconds_total}}},
              {"threads", thread_count()}};
    emit(common, j, unmapped_text(r.rebuild, o->ts.unmapped) + "transferred " + o->ts.skin_path + " onto " + r.control_path + ": " + std::to_string(r.rebuild.output_vertices) +
                        " vertices, " + std::to_string(r.rebuild.output_triangles) + " triangles -> " + o->ts.output_path + " (" +
                        format_number("%.3f", r.rebuild.seconds_total) + " s)\n");
    return 0;
  };
}

}  // namespace dermis::cli

// dermis exaggerate: a level exaggerated against a center face, then the scan rebuilt from the
// person's 3D skin on it (engine/face/applications.hpp, 5.2).
#include "engine/cli/verbs.hpp"
#include "engine/face/applications.hpp"
#include "formats/text.hpp"

#include <filesystem>
#include <fstream>
#include <iostream>

namespace dermis::cli {

namespace {
// Any folder of the same structure is a center mathematically (eq. 5.5); a person's hierarchy
// given as the center is said on stderr, since the thesis's center is an average.
void note_if_not_center(const std::string& center_dir, const Common& common) {
  std::ifstream in(std::filesystem::path(center_dir) / "manifest.json", std::ios::binary);
  const json m = json::parse(in, nullptr, false);
  if (!m.is_discarded() && m.is_object() && m.contains("schema") && m["schema"] == "dermis.hierarchy/1" && !common.quiet)
    std::cerr << "dermis: note: " << center_dir << " is a person's hierarchy, not a center face (dermis average writes one); "
              << "exaggerating against it\n";
}
}  // namespace

Run attach_exaggerate(CLI::App* app, Common& common) {
  auto o = std::make_shared<ExaggerateSettings>();
  app->add_option("person", o->person_dir, "The person's hierarchy folder")->required();
  app->add_option("--center", o->center_dir, "A center face (dermis average) of the same structure")->required();
  app->add_option("--level", o->level, "low, medium or high")->capture_default_str();
  app->add_option("--factor", o->factor, "Exaggeration factor ef: v_c + (1 + ef)(v - v_c); negative: more average")->required()->check(finite_in(-100, 100));
  app->add_option("-o,--output", o->out_dir, "Output folder: <level>_exaggerated.ply, scan_exaggerated.ply, manifest.json")->required();
  add_unmapped(app, &o->unmapped);
  add_common(app, common);
  return [o, &common] {
    o->level = parse_level(o->level);
    check_folder_output(o->out_dir, {o->person_dir, o->center_dir}, "-o", "meshes and a manifest.json");
    note_if_not_center(o->center_dir, common);
    const ExaggerateReport r = exaggerate_and_rebuild(*o);
    json j = {{"schema", "dermis.exaggerate/1"}, {"person", o->person_dir}, {"center", o->center_dir}, {"level", r.level}, {"factor", o->factor},
              {"output", o->out_dir}, {"rebuilt", r.rebuilt}, {"output_vertices", r.scan_vertices}, {"output_triangles", r.scan_triangles},
              {"max_move", r.max_move}, {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    if (r.rebuilt) j["unmapped"] = unmapped_json(r.rebuild, o->unmapped);
    emit(common, j, (r.rebuilt ? unmapped_text(r.rebuild, o->unmapped) : std::string()) + "exaggerated " + r.level + " by " + format_number("%g", o->factor) + " (largest move " + format_number("%.4g", r.max_move) + ")" +
                        (r.rebuilt ? "; scan rebuilt: " + std::to_string(r.scan_vertices) + " vertices, " + std::to_string(r.scan_triangles) + " triangles"
                                   : std::string("; no 3D skin of that level in the folder, so no scan rebuilt")) +
                        " -> " + o->out_dir + " (" + format_number("%.3f", r.seconds) + " s)\n");
    return 0;
  };
}

Run attach_exaggerate_detail(CLI::App* app, Common& common) {
  auto o = std::make_shared<DetailExaggerateSettings>();
  app->add_option("person", o->person_dir, "The person's hierarchy folder")->required();
  app->add_option("--center", o->center_dir, "A center face (dermis average) with its center details")->required();
  app->add_option("--detail", o->detail, "H-L, H-M or M-L")->capture_default_str()->check(CLI::IsMember({"H-L", "H-M", "M-L"}));
  app->add_option("--factor", o->factor, "Exaggeration factor ef: D + ef (|D| - D_center) D / |D|")->required()->check(finite_in(-100, 100));
  app->add_option("-o,--output", o->out_dir, "Output folder: <level>_exaggerated.ply, manifest.json")->required();
  add_common(app, common);
  return [o, &common] {
    check_folder_output(o->out_dir, {o->person_dir, o->center_dir}, "-o", "meshes and a manifest.json");
    const DetailExaggerateReport r = exaggerate_detail_and_recompose(*o);
    json j = {{"schema", "dermis.exaggerate-detail/1"}, {"person", o->person_dir}, {"center", o->center_dir}, {"detail", "D_" + r.detail},
              {"factor", o->factor}, {"output", o->out_dir}, {"base", r.base_level}, {"subdivisions", r.subdivisions}, {"output_vertices", r.vertices},
              {"output_triangles", r.triangles},
              {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
    emit(common, j, "exaggerated D_" + r.detail + " by " + format_number("%g", o->factor) + ", recomposed on " + r.base_level + " x" +
                        std::to_string(r.subdivisions) + ": " + r.output_level + "_exaggerated.ply, " + std::to_string(r.vertices) + " vertices -> " +
                        o->out_dir + " (" + format_number("%.3f", r.seconds) + " s)\n");
    return 0;
  };
}

}  // namespace dermis::cli

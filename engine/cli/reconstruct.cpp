// dermis reconstruct: a scan rebuilt from its 3D skin on a control (engine/skin/reconstruct.hpp).
#include "engine/cli/verbs.hpp"

#include <iostream>

#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "engine/process/progress.hpp"
#include "engine/skin/reconstruct.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

Run attach_reconstruct(CLI::App* app, Common& common) {
  struct Options {
    ReconstructSettings rs;
    int levels = -1;
    std::string direction, offsets = "none";
    double min_coverage = 0.99;
  };
  auto o = std::make_shared<Options>();
  ReconstructSettings& cfg = o->rs;
  app->add_option("skin", cfg.skin_path, "Input .skin")->required();
  app->add_option("--control", cfg.control_path, "Control model (same structure as at capture)")->required();
  app->add_option("-o,--output", cfg.output_path, "Output mesh (.ply .obj .stl .drc, by its extension)")->required();
  app->add_option("--capture-control", cfg.capture_control_path, "The control the skin was captured on, when --control is an edit of it (the same triangles, moved) and the skin holds it by reference (skin 2.4, parameterize --capture-control reference); a skin of positions that carries it checks it is the same. A skin of records needs none (refused)")->check(CLI::Validator([](std::string& v) { return v.empty() ? std::string("an empty file name") : std::string(); }, "FILE"));
  app->add_option("--subdivide-control", o->levels, "Override the skin's subdivision level")->check(CLI::Range(0, 6));
  app->add_option("--direction", o->direction, "thesis (eq. 4.5) or exact (default: the skin's)")->check(CLI::IsMember({"thesis", "exact"}));
  app->add_option("--offset-scale", o->offsets, "none: d is a length (eq. 4.5); control-size: d scales with the control's size (sqrt of its area)")->check(CLI::IsMember({"none", "control-size"}))->capture_default_str();
  add_unmapped(app, &cfg.unmapped);
  add_min_coverage(app, &o->min_coverage);
  add_common(app, common);
  return [o, &common] {
    ReconstructSettings& rs = o->rs;
    check_mesh_verb_output(rs.output_path, {rs.skin_path, rs.control_path, rs.capture_control_path});
    if (is_stream_path(rs.skin_path) && rs.skin_path == rs.control_path)
      throw SettingsError("--control", "the skin and the control cannot both be read from " + rs.skin_path);
    if (is_stream_path(rs.capture_control_path) && (rs.capture_control_path == rs.skin_path || rs.capture_control_path == rs.control_path))
      throw SettingsError("--capture-control", "the capture control cannot be read from " + rs.capture_control_path + " as well");
    if (o->levels >= 0) rs.subdivide_levels = o->levels;
    if (!o->direction.empty()) rs.direction = parse_direction(o->direction);
    if (o->offsets == "control-size") rs.offset_scale = ReconstructSettings::OffsetScale::kControlSize;
    ProgressBar bar("reconstruct", !common.quiet);
    rs.progress = [&](double f) { bar.update(f); };
    const std::string skin_arg = rs.skin_path;
    const SpooledInput skin(skin_arg, rs.output_path);  // a skin from stdin or a pipe, read twice
    rs.skin_path = skin.path();
    ReconstructReport r;
    try {
      r = reconstruct(rs);
    } catch (const InputError& e) {  // errors name the skin as given, not its copy
      if (e.file() != skin.path()) throw;
      throw InputError(skin_arg == "-" ? "<stdin>" : skin_arg, e.where(), e.reason());
    }
    rs.skin_path = skin_arg;
    bar.done();
    const SkinHeader& h = r.header;
    json j = {{"schema", "dermis.reconstruct/1"}, {"skin", rs.skin_path}, {"control", rs.control_path}, {"output", rs.output_path},
              {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
              {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
              {"output_vertices", r.output_vertices}, {"output_triangles", r.output_triangles},
              {"unreferenced_vertices_dropped", r.unreferenced_vertices},
              {"scan_vertices_in_no_triangle", r.scan_vertices_in_no_triangle},
              {"direction", to_string(r.direction)}, {"subdivide_levels", r.subdivide_levels},
              {"offset_scale", o->offsets}, {"offset_factor", r.offset_factor}, {"unmapped", unmapped_json(r, rs.unmapped)},
              {"positions_as_stored", r.positions_as_stored},
              {"control_triangles", r.control_triangles}, {"control_triangles_evaluated", r.control_triangles_evaluated},
              {"seconds", {{"read_control", r.seconds_read_control}, {"subdivide", r.seconds_subdivide},
                           {"compute", r.compute_seconds}, {"stream", r.seconds_stream}, {"total", r.seconds_total}}},
              {"threads", thread_count()}};
    const std::uint64_t removed = h.scan_vertices - h.mapped_vertices - r.holes_filled;
    // The records are the parallel-triangle mapping's (eq. 4.3), whose exact inverse is the exact
    // direction: rebuilt along thesis (eq. 4.5) they do not give the scan back, whichever
    // direction the capture chose, and a --tolerance guarantee was checked along the capture's.
    // A rebuild along the other direction than the capture's says which holds, on stderr (-q too).
    if (r.direction != h.params.direction) {
      const auto flag = [](Direction d) { return std::string(d == Direction::kThesis ? "thesis" : "exact"); };
      std::string note = "dermis: note: the skin was captured along --direction " + flag(h.params.direction) + " and is rebuilt along " +
                         flag(r.direction);
      if (r.direction == Direction::kThesis)
        note += " (eq. 4.5), which is not the inverse of the mapping: the rebuild is not the scan (along exact it is)";
      else
        note += ", the inverse of the mapping: the rebuild is the scan within float precision";
      if (h.tolerance > 0) note += "; its --tolerance guarantee was checked along " + flag(h.params.direction) + " only";
      std::cerr << note << "\n";
    }
    j["skin_direction"] = to_string(h.params.direction);
    emit(common, j, unmapped_text(r, rs.unmapped) + "rebuilt " + std::to_string(r.output_vertices) + " vertices, " + std::to_string(r.output_triangles) +
                        " triangles (" + std::to_string(removed) + " unmapped vertices removed" +
                        (r.unreferenced_vertices ? ", " + std::to_string(r.unreferenced_vertices) + " mapped ones in no kept triangle" +
                                                       (r.scan_vertices_in_no_triangle ? " (" + std::to_string(r.scan_vertices_in_no_triangle) + " of them in no triangle of the scan)" : std::string())
                                                 : "") +
                        ")" + (r.positions_as_stored ? std::string(", the skin's positions as stored (this is the control it was captured on)") : std::string()) +
                        " in " + format_number("%.3f", r.seconds_total) + " s\n");
    // Coverage of the scan's surface: its own vertices in no triangle (which no rebuild keeps) are not counted.
    const std::uint64_t surface = h.scan_vertices - r.scan_vertices_in_no_triangle;
    const double cov = surface ? double(r.output_vertices) / double(surface) : 0;
    return coverage_verdict("the rebuild", cov, o->min_coverage);
  };
}

}  // namespace dermis::cli

// dermis parameterize: a scan captured as a 3D skin on a control (engine/skin/parameterize.hpp).
#include <cstdio>
#include <cstdlib>

#include "engine/cli/verbs.hpp"
#include "engine/process/progress.hpp"
#include "engine/skin/parameterize.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

// The fraction of the scan's vertices the expanded-box searches mapped (the fallback's excluded).
static double searched_coverage(const ParameterizeReport& r) {
  const std::uint64_t n = r.header.scan_vertices;
  return n ? double(r.stats.mapped - r.stats.by_fallback) / double(n) : 0;
}

// Which course mapped the vertices (the human summary), when any needed more than the search with e.
static std::string how_mapped(const ParameterizeReport& r) {
  const MappingStats& m = r.stats;
  if (m.retried == 0 && m.by_fallback == 0) return "";
  const std::uint64_t retries = m.retried - m.by_fallback;
  std::string s = std::to_string(m.mapped - m.retried) + " mapped by the search with e (the bounding-box expansion, header \"expansion\"), " +
                  std::to_string(retries) + " by the retries with 2e, 4e, ..., " + std::to_string(m.by_fallback) + " by the nearest fallback";
  if (m.out_of_range) s += " (" + std::to_string(m.out_of_range) + " of them outside heuristic 2's range, as a last resort)";
  return s + "\n";
}

json parameterize_json(const ParameterizeSettings& ps, const ParameterizeReport& r) {
  const SkinHeader& h = r.header;
  const double cov = h.scan_vertices ? double(h.mapped_vertices) / double(h.scan_vertices) : 0;
  const double diag = h.scan_diagonal > 0 ? h.scan_diagonal : 1;
  return {{"schema", "dermis.parameterize/1"}, {"scan", ps.scan_path}, {"control", ps.control_path}, {"output", ps.output_path},
          {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
          {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
          {"output_triangles", h.kept_triangles}, {"coverage", cov},
          {"mapped_inside", r.stats.inside}, {"mapped_by_retry", r.stats.retried}, {"mapped_by_fallback", r.stats.by_fallback}, {"unmapped_recorded_for_fill", r.hole_vertices}, {"unmapped_without_neighbours", r.holes_without_neighbours}, {"unmapped_not_recorded_table_too_large", r.hole_table_too_large}, {"searched_coverage", searched_coverage(r)}, {"mapped_out_of_range", r.stats.out_of_range}, {"records_polished", r.stats.polished}, {"candidate_pairs", r.stats.candidates}, {"grid_entries_visited", r.stats.visited}, {"candidates_pruned_by_height", r.stats.pruned},
          {"control_vertices", r.control_base_vertices}, {"control_triangles", r.control_base_triangles},
          {"subdivided_control_vertices", h.control.vertices}, {"subdivided_control_triangles", h.control.triangles},
          {"roundtrip_error", {{"direction", to_string(h.params.direction)}, {"max", r.stats.max_error},
                               {"max_rel", r.stats.max_error / diag},
                               {"mean_rel", r.stats.mapped ? r.stats.sum_error / double(r.stats.mapped) / diag : 0},
                               {"thesis_max_rel", r.stats.max_error_thesis / diag},
                               {"thesis_mean_rel", r.stats.mapped ? r.stats.sum_error_thesis / double(r.stats.mapped) / diag : 0},
                               {"exact_max_rel", r.stats.max_error_exact / diag}}},
          {"scan_repeated_index_triangles", r.scan_repeated_index_triangles},
          {"settings", header_json(h)}, {"skin_bytes", r.skin_bytes}, {"skin_bytes_per_vertex", h.scan_vertices ? double(r.skin_bytes) / double(h.scan_vertices) : 0},
          {"tolerance", h.record_encoding == kSkinEncodingGrid
                            ? json{{"relative", h.tolerance_relative}, {"absolute", h.tolerance}, {"records_off_grid", r.grid_escapes},
                                   {"max_error_bound", r.grid_max_error}, {"max_error_bound_rel", r.grid_max_error / diag},
                                   {"exact_rebuild_max", r.exact_rebuild_max}, {"uv_steps", h.grid.uv_steps}, {"d_step", h.grid.d_step},
                                   {"not_through_draco", r.mesh_fallback.empty() ? json(nullptr) : json(r.mesh_fallback)}}
                        : h.record_encoding == kSkinEncodingMesh || (h.record_encoding == kSkinEncodingPositions && h.tolerance > 0)
                            ? json{{"relative", h.tolerance_relative}, {"absolute", h.tolerance},
                                   {"encoding", h.record_encoding == kSkinEncodingMesh ? "draco-mesh" : "positions"},
                                   {"escapes_triangle", r.mesh_escapes_triangle}, {"escapes_exact", r.mesh_escapes_exact}, {"links", r.mesh_links},
                                   {"max_error_bound", r.grid_max_error}, {"max_error_bound_rel", r.grid_max_error / diag},
                                   {"not_through_draco", r.mesh_fallback.empty() ? json(nullptr) : json(r.mesh_fallback)}}
                            : json(nullptr)},
          {"codec", {{"encoding", h.record_encoding == kSkinEncodingPositions ? "positions" : h.record_encoding == kSkinEncodingMesh ? "draco-mesh" : "records"},
                     {"positions_fallback", r.positions_fallback.empty() ? json(nullptr) : json(r.positions_fallback)},
                     {"escapes_triangle", r.positions_coded || r.mesh_coded ? json(r.mesh_escapes_triangle) : json(nullptr)},
                     {"escapes_exact", r.positions_coded || r.mesh_coded ? json(r.mesh_escapes_exact) : json(nullptr)},
                     {"coordinates_matched", r.positions_coded ? json(r.position_coding.matched) : json(nullptr)},
                     {"coordinates_on_lattice", r.positions_coded ? json(r.position_coding.on_lattice) : json(nullptr)},
                     {"lattice_values", r.positions_coded ? json(r.position_coding.lattice_values) : json(nullptr)},
                     {"classes_range_coded", r.positions_coded ? json(r.position_coding.range_coded_classes) : json(nullptr)},
                     {"capture_control", r.positions_coded || r.mesh_coded ? json(r.capture_control_referenced ? "reference" : "embedded") : json(nullptr)}}},
          {"order", h.order == VertexOrder::kReordered ? "reordered" : "file"},
          {"reorder_compared_bytes", ps.reorder && r.reorder_file_bytes ? json{{"file", r.reorder_file_bytes}, {"codec", r.reorder_codec_bytes}} : json(nullptr)}, {"streamed", r.streamed},
          {"search", to_string(r.search)}, {"tile_vertices", r.tile_vertices},
          {"memory_limit_bytes", r.memory_limit}, {"tiles", r.tiles}, {"tiles_flushed_early", r.tiles_flushed_early}, {"tiles_flushed_idle", r.tiles_flushed_idle},
          {"spill_bytes", r.spill_bytes},
          {"seconds", {{"read_control", r.seconds_read_control}, {"subdivide", r.seconds_subdivide}, {"open_scan", r.seconds_open_scan}, {"build", r.seconds_build},
                       {"stream", r.seconds_stream}, {"tiles", r.seconds_tiles}, {"encode", r.seconds_encode}, {"triangles", r.seconds_triangles}, {"map_cpu", r.map_cpu_seconds}, {"write", r.write_seconds},
                       {"total", r.seconds_total}}},
          {"threads", thread_count()}};
}

void add_parameterize_options(CLI::App* app, ParameterizeOptions* o) {
  ParameterizeSettings& cfg = o->ps;
  app->add_option("--subdivide-control", cfg.subdivide_levels, "Loop-subdivide the control N times first (thesis 4.3.2)")->check(CLI::Range(0, 6));
  app->add_option("--normals", o->normals, "Vertex normals: equal (thesis: equal-weight face average) or angle")->check(CLI::IsMember({"equal", "angle"}));
  app->add_option("--direction", o->direction, "Offset direction for the error heuristic and the default rebuild: exact (the exact inverse of the parallel-triangle mapping, sum w_i N_i / (N_i . n)) or thesis (eq. 4.5, V = P + d N_P / |N_P|)")->capture_default_str()->check(CLI::IsMember({"thesis", "exact"}));
  app->add_option("--expansion", cfg.expansion, "Bounding-box expansion e, absolute (default: --expansion-edges x mean control edge)")->check(finite_positive());
  app->add_option("--expansion-edges", cfg.expansion_edges, "e relative to the mean edge length of the control before subdivision")->capture_default_str()->check(finite_positive());
  app->add_option("--expansion-retries", cfg.expansion_retries, "Search again with 2e, 4e, ... for vertices the search with e leaves unmapped")->check(CLI::Range(0, 8))->capture_default_str();
  app->add_option("--alpha", cfg.alpha, "Lower bound of accepted u, v, u+v (Table 4.2; below --beta)")->capture_default_str()->check(finite_in(-10, 10));
  app->add_option("--beta", cfg.beta, "Upper bound of accepted u, v, u+v (Table 4.2; above --alpha)")->capture_default_str()->check(finite_in(-10, 10));
  app->add_option("--max-d", cfg.max_abs_d, "|d| threshold, absolute (default: none, as in Table 4.2)")->check(finite_positive());
  app->add_option("--max-error", cfg.max_error_relative, "Reconstruction-error threshold relative to the control's bbox diagonal")->capture_default_str()->check(finite_positive());
  app->add_option("--fill-radius", cfg.fill_radius, "With --fallback none: the radius, relative to the scan's bbox diagonal, within which each unmapped vertex's mapped neighbours are recorded for a rebuild's --unmapped rbf (0: none recorded; else 1e-6 to 0.1)")->check(CLI::Validator([](std::string& v) -> std::string {
    double x = 0;
    try { x = std::stod(v); } catch (...) { return "not a number: " + v; }
    return x == 0 || (x >= 1e-6 && x <= 0.1) ? std::string() : "must be 0 or within [1e-6, 0.1]: " + v;
  }, "0 or [1e-6, 0.1]"))->capture_default_str();
  app->add_option("--fill-neighbours", cfg.fill_neighbours, "With --fallback none: how many of those neighbours (the nearest) each unmapped vertex keeps")->check(CLI::Range(1, 256))->capture_default_str();
  app->add_option("--fallback-after", cfg.fallback_after, "The fallback runs after the retry with 2^N e (0: after the search with e); later retries follow it")->check(CLI::Range(0, 8))->capture_default_str();
  app->add_option("--fallback", o->fallback, "After the retries: nearest (the subdivided triangles of the control's nearest triangle and its neighbours, through the same heuristics: every vertex mapped) or none (the thesis: vertices no search maps stay holes)")->check(CLI::IsMember({"none", "nearest"}))->capture_default_str();
  app->add_option("--search", o->search, "Candidate search: grid (indexes the control), sweep (indexes the scan; for controls denser than the scan), auto (sweep when the control has more triangles than the scan has vertices, or when an expanded box holds fewer than 8 scan vertices: a dense control given as a file; README, Search for dense controls). Same result")->check(CLI::IsMember({"auto", "grid", "sweep"}))->capture_default_str();
  app->add_option("--tile-vertices", cfg.tile_vertices, "Vertices per streamed tile / skin chunk (default: 65536 for the grid search, 131072 for the sweep)")->check(CLI::Range(1, 1 << 21));
  app->add_option("--tolerance", cfg.tolerance, "Store the skin on a grid instead of bit for bit (the scan's positions on a cube grid, skin 2.4, or with --codec records u, v, d on a grid, 2.0), so that every vertex rebuilt on the unmodified control stays within T (relative to the scan's bbox diagonal) of its position in the scan (each checked; one that would not is stored exactly). Default: lossless")->check(finite_in(1e-8, 1e-2));
  app->add_flag("--reorder", cfg.reorder, "Let the codec choose the vertex and triangle order for the smallest skin: for the records, meshoptimizer's vertex cache and fetch orders, or the file's if that encodes smaller (both are tried; the header says which); for the positions and Draco (--codec positions, --tolerance), Draco's Edgebreaker order. The rebuild comes out in that order. Holds the triangles and records in memory (about 60 bytes per vertex)");
  app->add_option("--codec", o->codec, "How the skin stores the records: records (each triangle id, u, v, d, in tiles; a rebuild reads them), positions (the scan's positions, exact or with --tolerance on a grid, and the capture control: the records found again by the decoder and checked at capture, bit for bit when lossless; skin 2.4: measured (2.3) on 7 real scans 0.61-0.87 of the lossless records skin's size in the file's order, 0.28-0.52 with --reorder; a rebuild on an edited control maps every vertex first (about ten times the records' time), on the capture control gives the positions; up to 2^21 vertices, each in a triangle, --direction exact, else records), draco (with --tolerance --reorder: the scan through Draco, skin 2.1), auto (records lossless, positions with --tolerance; with --tolerance --reorder positions and draco both tried, the smaller written)")->check(CLI::IsMember({"auto", "records", "positions", "draco"}))->capture_default_str();
  app->add_option("--capture-control", o->capture_control, "Where a skin of the scan's positions (--codec positions, --tolerance) keeps the control it was captured on, whose triangles its records are found again on: embed (its positions in the skin, 0.09-0.18 B/vertex on the 2 % controls measured; a rebuild on an edited control needs nothing else) or reference (a 12-byte count and hash, skin 2.4: a rebuild needs the capture control as --control, or beside an edited control as reconstruct --capture-control FILE). No effect on a skin of records")->check(CLI::Validator([](std::string& v) -> std::string {
    return v == "embed" || v == "reference" ? std::string() : "embed or reference, not " + v + " (the capture control's file is reconstruct's --capture-control)";
  }, "embed|reference"))->capture_default_str();
  app->add_option("--zstd-level", cfg.zstd_level, "zstd level of the skin chunks")->check(CLI::Range(-7, 19))->capture_default_str();
  app->add_option("--memory-limit", o->memory_limit, "Bytes (K, M, G suffixes) for scan vertices waiting in their spatial tiles and records waiting to be encoded in vertex order; past it tiles are mapped before they fill and the records spill to OUT.spill-PID beside the output, removed at the end (default: a thirty-second of RAM)");
  add_min_coverage(app, &o->min_coverage);
}

void resolve_parameterize_options(ParameterizeOptions* o) {
  ParameterizeSettings& ps = o->ps;
  if (!(ps.alpha < ps.beta)) throw SettingsError("--alpha", "--alpha " + format_number("%g", ps.alpha) + " must be below --beta " + format_number("%g", ps.beta));
  ps.normals = parse_normals(o->normals);
  ps.direction = parse_direction(o->direction);
  ps.nearest_fallback = o->fallback == "nearest";
  if (!o->memory_limit.empty()) ps.memory_limit = parse_bytes("--memory-limit", o->memory_limit);
  ps.codec = o->codec == "positions" ? ParameterizeSettings::Codec::kPositions
             : o->codec == "records"   ? ParameterizeSettings::Codec::kRecords
             : o->codec == "draco"     ? ParameterizeSettings::Codec::kDraco
                                       : ParameterizeSettings::Codec::kAuto;
  if (ps.codec == ParameterizeSettings::Codec::kDraco && !(ps.tolerance > 0 && ps.reorder))
    throw SettingsError("--codec", "--codec draco needs --tolerance and --reorder (Draco codes the grid's positions in its own order)");
  ps.capture_control_reference = o->capture_control == "reference";
  ps.search = o->search == "grid" ? SearchMode::kGrid : o->search == "sweep" ? SearchMode::kSweep : SearchMode::kAuto;
}

// x (at most t) with enough digits that it does not read as more than t, or as t when below it.
static std::string within(double x, double t) {
  std::string out;
  for (int digits = 4; digits <= 9; ++digits) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.*g", digits, x);
    out = buf;
    const double back = std::strtod(buf, nullptr);
    if (back == x || (back < t && x < t) || (back <= t && x == t)) break;
  }
  return out;
}

// What a tolerance skin keeps to: the bound its records reached on the capture control.
static std::string tolerance_line(const ParameterizeReport& r) {
  const SkinHeader& h = r.header;
  const double diag = h.scan_diagonal > 0 ? h.scan_diagonal : 1;
  if (h.record_encoding == kSkinEncodingPositions)
    return (h.tolerance > 0 ? "; --tolerance " + format_number("%.3g", h.tolerance_relative) + ": every vertex rebuilt within " +
                                  within(r.grid_max_error / diag, h.tolerance_relative) + " of the diagonal, the scan's positions on a grid ("
                            : std::string("; every vertex rebuilt exactly, the scan's positions (")) +
           std::to_string(r.mesh_escapes_triangle + r.mesh_escapes_exact) + " vertices with their triangle or record stored" +
           (r.mesh_fallback.empty() ? std::string() : "; not through Draco: " + r.mesh_fallback) + ")";
  if (!r.positions_fallback.empty() && h.record_encoding != kSkinEncodingMesh && h.record_encoding != kSkinEncodingGrid)
    return "; records (not positions: " + r.positions_fallback + ")";
  if (h.record_encoding != kSkinEncodingGrid && h.record_encoding != kSkinEncodingMesh) return "";
  std::string s = "; --tolerance " + format_number("%.3g", h.tolerance_relative) + ": every vertex rebuilt within " +
                  within(r.grid_max_error / diag, h.tolerance_relative) + " of the diagonal, ";
  if (h.record_encoding == kSkinEncodingMesh)
    return s + "the scan through Draco (" + std::to_string(r.mesh_escapes_triangle + r.mesh_escapes_exact) + " vertices with their triangle stored" +
           (r.positions_fallback.empty() ? std::string(")") : "; not positions: " + r.positions_fallback + ")");
  return s + "records on a grid (" + std::to_string(r.grid_escapes) + " off it" +
         (r.positions_fallback.empty() ? std::string() : "; not positions: " + r.positions_fallback) +
         (r.mesh_fallback.empty() ? std::string(")") : "; not through Draco: " + r.mesh_fallback + ")");
}

// What a rebuild of the skin on the unmodified control gives, first. A skin of records says
// how they were stored and along which direction they rebuild; a skin of positions (or of
// records on a grid) then says how closely the mapping found on the way rebuilds the scan
// (what a rebuild on an edited control starts from).
static std::string stored_error(const ParameterizeReport& r, double diag) {
  const SkinHeader& h = r.header;
  const std::string error = format_number("%.3g", r.stats.max_error / diag) + " of the diagonal";
  const std::string direction = h.params.direction == Direction::kThesis ? "along eq. 4.5, --direction thesis" : "direction exact";
  const std::string stored = tolerance_line(r);
  const bool not_the_records = h.record_encoding == kSkinEncodingPositions || h.record_encoding == kSkinEncodingGrid ||
                               h.record_encoding == kSkinEncodingMesh;
  if (!not_the_records || stored.size() < 2)
    return "round-trip error max " + error + " (the records bit for bit, " + direction + ")" + stored;
  return stored.substr(2) + "; the mapping found on the way, unrounded: round-trip error max " + error + " (" + direction + ")";
}

std::string parameterize_summary(const ParameterizeReport& r) {
  const SkinHeader& h = r.header;
  const double cov = h.scan_vertices ? double(h.mapped_vertices) / double(h.scan_vertices) : 0;
  const double diag = h.scan_diagonal > 0 ? h.scan_diagonal : 1;
  const std::string codec = std::string(h.record_encoding == kSkinEncodingPositions ? "positions" : h.record_encoding == kSkinEncodingMesh ? "the scan through Draco" : "records") +
                            (r.capture_control_referenced ? "; the capture control by reference: a rebuild needs it, as --control or beside an edit as --capture-control"
                             : r.capture_control_unused ? "; --capture-control reference unused: a skin of records holds no capture control" : "");
  return   "captured " + std::to_string(h.mapped_vertices) + " of " + std::to_string(h.scan_vertices) + " vertices (" +
             format_number("%.4f", 100 * cov) + " %) on a control of " + std::to_string(r.control_base_triangles) + " triangles" +
             (h.params.subdivide_levels > 0 ? " (" + std::to_string(h.control.triangles) + " after Loop x" + std::to_string(h.params.subdivide_levels) + ")" : std::string()) +
             "; " +
             std::to_string(h.kept_triangles) + " of " + std::to_string(h.scan_triangles) + " triangles kept\n" +
           (r.hole_table_too_large ? "note: the neighbourhoods of the " + std::to_string(r.hole_table_too_large) +
                                         " unmapped vertices would pass a skin chunk's 64 MiB and were not recorded: a rebuild removes them "
                                         "(lower --fill-neighbours, or map them: --fallback nearest)\n"
                                   : std::string()) +
             how_mapped(r) +
             stored_error(r, diag) + "; skin " + std::to_string(h.major) + "." + std::to_string(h.minor) + " (" + codec + "), " +
             std::to_string(r.skin_bytes) + " bytes (" +
             format_number("%.2f", h.scan_vertices ? double(r.skin_bytes) / double(h.scan_vertices) : 0) + " per vertex); " +
             format_number("%.3f", r.seconds_total) + " s on " + std::to_string(thread_count()) + (thread_count() == 1 ? " thread\n" : " threads\n");
}

int parameterize_verdict(const ParameterizeReport& r, double min_coverage) {
  const SkinHeader& h = r.header;
  const double cov = h.scan_vertices ? double(h.mapped_vertices) / double(h.scan_vertices) : 0;
  if (cov < min_coverage) return coverage_verdict("the skin", cov, min_coverage);
  return searched_coverage_verdict(searched_coverage(r), cov, min_coverage);
}

Run attach_parameterize(CLI::App* app, Common& common) {
  auto o = std::make_shared<ParameterizeOptions>();
  ParameterizeSettings& cfg = o->ps;
  app->add_option("scan", cfg.scan_path, "Scan (subject model): .ply streamed; .obj .stl .drc loaded")->required();
  app->add_option("--control", cfg.control_path, "Control model")->required();
  app->add_option("-o,--output", cfg.output_path, "Output .skin")->required();
  add_parameterize_options(app, o.get());
  add_common(app, common);
  return [o, &common] {
    ParameterizeSettings& ps = o->ps;
    require_extension(ps.output_path, ".skin", "a 3D skin");
    check_output(ps.output_path, {ps.scan_path, ps.control_path});
    resolve_parameterize_options(o.get());
    ProgressBar bar("parameterize", !common.quiet);
    ps.progress = [&](double f) { bar.update(f); };
    const ParameterizeReport r = parameterize(ps);
    bar.done();
    emit(common, parameterize_json(ps, r), parameterize_summary(r));
    return parameterize_verdict(r, o->min_coverage);
  };
}

}  // namespace dermis::cli

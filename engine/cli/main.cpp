// The dermis command line: a thin layer that parses flags into settings structs and calls the
// library (engine/*.hpp). Exit codes: 0 ok, 2 usage, 3 bad input, 4 cannot write, 130 interrupted.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <unistd.h>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "engine/cli/progress.hpp"
#include "engine/compare.hpp"
#include "engine/control.hpp"
#include "engine/align.hpp"
#include "engine/render.hpp"
#include "engine/report.hpp"
#include "engine/fit.hpp"
#include "engine/hierarchy.hpp"
#include "engine/huge_pages.hpp"
#include "engine/parallel.hpp"
#include "engine/refine.hpp"
#include "engine/timing.hpp"
#include "engine/generate.hpp"
#include "engine/interrupt.hpp"
#include "engine/parameterize.hpp"
#include "engine/reconstruct.hpp"
#include "engine/simplify.hpp"
#include "formats/detail.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/skin.hpp"
#include "kernels/mesh_stats.hpp"

using json = nlohmann::ordered_json;
using namespace dermis;

namespace {

constexpr int kExitUsage = 2, kExitInput = 3, kExitWrite = 4, kExitInterrupted = 130;

struct Common {
  bool json = false;
  bool quiet = false;
  int threads = 0;
};


int thread_count() { return tbb::this_task_arena::max_concurrency(); }

// Refuses to overwrite an input.
void check_output(const std::string& out, std::initializer_list<std::string> inputs) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(out, ec)) return;
  for (const std::string& in : inputs)
    if (!in.empty() && fs::equivalent(out, in, ec))
      throw WriteError("refusing to overwrite the input " + in + " with the output");
}

void emit(const Common& c, const json& j, const std::string& human) {
  if (!c.quiet && !human.empty()) std::cout << human;
  if (c.json) std::cout << j.dump() << std::endl;
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}


json stats_json(const DistanceStats& s, double diag) {
  return {{"min", s.min}, {"max", s.max}, {"mean", s.mean()}, {"rms", s.rms()},
          {"min_rel", s.min / diag}, {"max_rel", s.max / diag}, {"mean_rel", s.mean() / diag}, {"rms_rel", s.rms() / diag}};
}

json mesh_stats_json(const MeshStats& s) {
  return {{"vertices", s.vertices}, {"triangles", s.triangles}, {"degenerate_triangles", s.degenerate_triangles},
          {"duplicate_vertices", s.duplicate_vertices}, {"unreferenced_vertices", s.unreferenced_vertices},
          {"boundary_edges", s.boundary_edges}, {"non_manifold_edges", s.non_manifold_edges},
          {"bbox_diagonal", s.bbox_diagonal}, {"mean_edge_length", s.mean_edge_length}};
}

json header_json(const SkinHeader& h) {
  return {{"version", std::to_string(h.major) + "." + std::to_string(h.minor)},
          {"record_encoding", h.record_encoding == kSkinEncodingFloat32 ? "float32-planes" : "unknown"},
          {"subdivide_levels", h.params.subdivide_levels},
          {"normals", to_string(h.params.normals)},
          {"direction", to_string(h.params.direction)},
          {"unmapped", to_string(h.params.unmapped)},
          {"expansion", h.params.expansion},
          {"expansion_retries", h.params.expansion_retries},
          {"alpha", h.params.alpha},
          {"beta", h.params.beta},
          {"max_abs_d", std::isfinite(h.params.max_abs_d) ? json(h.params.max_abs_d) : json("none")},
          {"max_error", h.params.max_error},
          {"max_error_relative", h.params.max_error_relative},
          {"control", {{"vertices", h.control.vertices}, {"triangles", h.control.triangles},
                       {"face_hash", hex64(h.control.face_hash)},
                       {"bbox_diagonal", h.control_diagonal}, {"size", h.control_size}}},
          {"scan", {{"vertices", h.scan_vertices}, {"triangles", h.scan_triangles}, {"mapped_vertices", h.mapped_vertices},
                    {"kept_triangles", h.kept_triangles}, {"bbox_diagonal", h.scan_diagonal}}},
          {"chunk_vertices", h.chunk_vertices}};
}

void add_common(CLI::App* app, Common& c) {
  app->add_flag("--json", c.json, "Print one JSON object as the last line on stdout");
  app->add_flag("-q,--quiet", c.quiet, "No human-readable summary");
  app->add_option("-j,--threads", c.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 1024));
}

NormalWeighting parse_normals(const std::string& s) { return s == "angle" ? NormalWeighting::kAngle : NormalWeighting::kEqual; }
Direction parse_direction(const std::string& s) { return s == "exact" ? Direction::kExact : Direction::kThesis; }

}  // namespace

int main(int argc, char** argv) {
  reexec_with_huge_pages(argv);
  install_interrupt_handlers();
  CLI::App app{"dermis: 3D-skin capture and reconstruction of high-resolution scans (Soon 2006)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "dermis 0.1.0 (skin format 1.0)");
  Common common;
  std::unique_ptr<tbb::global_control> threads_limit;
  std::function<int()> run;

  // simplify
  std::string s_in, s_out;
  std::size_t s_triangles = 0;
  double s_fraction = 0, s_border = 1.0;
  CLI::App* simplify = app.add_subcommand("simplify", "Make a control model from a scan (meshoptimizer, quadric edge collapse)");
  simplify->add_option("input", s_in, "Scan (.ply .obj .stl .drc)")->required();
  simplify->add_option("--triangles", s_triangles, "Target triangle count");
  simplify->add_option("--fraction", s_fraction, "Target as a fraction of the input's triangles (e.g. 0.02)")->check(CLI::Range(1e-9, 1.0));
  simplify->add_option("--border-extension", s_border, "Extend the control's open borders by this many boundary-edge lengths (0: off; thesis 4.3.1)")->check(CLI::Range(0.0, 10.0))->capture_default_str();
  simplify->add_option("-o,--output", s_out, "Output mesh (.ply .obj .drc)")->required();
  add_common(simplify, common);

  // subdivide
  std::string d_in, d_out;
  int d_levels = 1;
  CLI::App* subdivide = app.add_subcommand("subdivide", "Loop subdivision (Loop 1987; crease rules on boundary and non-manifold edges)");
  subdivide->add_option("input", d_in, "Mesh")->required();
  subdivide->add_option("--levels", d_levels, "Subdivision levels")->check(CLI::Range(0, 8));
  subdivide->add_option("-o,--output", d_out, "Output mesh")->required();
  add_common(subdivide, common);

  // parameterize
  ParameterizeSettings ps;
  std::string p_normals = "equal", p_direction = "thesis";
  CLI::App* param = app.add_subcommand("parameterize", "Capture a scan as a 3D skin on a control model (thesis 4.2-4.3)");
  param->add_option("scan", ps.scan_path, "Scan (subject model): .ply streamed; .obj .stl .drc loaded")->required();
  param->add_option("--control", ps.control_path, "Control model")->required();
  param->add_option("-o,--output", ps.output_path, "Output .skin")->required();
  param->add_option("--subdivide-control", ps.subdivide_levels, "Loop-subdivide the control N times first (thesis 4.3.2)")->check(CLI::Range(0, 6));
  param->add_option("--normals", p_normals, "Vertex normals: equal (thesis: equal-weight face average) or angle")->check(CLI::IsMember({"equal", "angle"}));
  param->add_option("--direction", p_direction, "Offset direction for the error heuristic and the default rebuild: thesis (eq. 4.5) or exact")->check(CLI::IsMember({"thesis", "exact"}));
  param->add_option("--expansion", ps.expansion, "Bounding-box expansion e, absolute (default: --expansion-edges x mean control edge)");
  param->add_option("--expansion-edges", ps.expansion_edges, "e relative to the mean edge length of the control before subdivision")->capture_default_str();
  param->add_option("--expansion-retries", ps.expansion_retries, "Search again with 2e, 4e, ... for vertices the search with e leaves unmapped")->check(CLI::Range(0, 8))->capture_default_str();
  param->add_option("--alpha", ps.alpha, "Lower bound of accepted u, v, u+v (Table 4.2)")->capture_default_str();
  param->add_option("--beta", ps.beta, "Upper bound of accepted u, v, u+v (Table 4.2)")->capture_default_str();
  param->add_option("--max-d", ps.max_abs_d, "|d| threshold, absolute (default: none, as in Table 4.2)");
  param->add_option("--max-error", ps.max_error_relative, "Reconstruction-error threshold relative to the control's bbox diagonal")->capture_default_str();
  std::string p_search = "auto", p_fallback = "none";
  param->add_option("--fallback-after", ps.fallback_after, "The fallback runs after the retry with 2^N e (0: after the search with e); later retries follow it")->check(CLI::Range(0, 8))->capture_default_str();
  param->add_option("--fallback", p_fallback, "After the retries: none, or nearest (the subdivided triangles of the control's nearest triangle and its neighbours, through the same heuristics)")->check(CLI::IsMember({"none", "nearest"}))->capture_default_str();
  param->add_option("--search", p_search, "Candidate search: grid (indexes the control), sweep (indexes the scan; for controls denser than the scan), auto (sweep when the control has more triangles than the scan has vertices). Same result")->check(CLI::IsMember({"auto", "grid", "sweep"}))->capture_default_str();
  param->add_option("--tile-vertices", ps.tile_vertices, "Vertices per streamed tile / skin chunk (default: 65536 for the grid search, the scan in tiles of at most 2^21 for the sweep)")->check(CLI::Range(1, 1 << 21));
  param->add_option("--zstd-level", ps.zstd_level, "zstd level of the skin chunks")->check(CLI::Range(-7, 19))->capture_default_str();
  add_common(param, common);

  // reconstruct
  ReconstructSettings rs;
  int r_levels = -1;
  std::string r_direction, r_offsets = "none";
  CLI::App* recon = app.add_subcommand("reconstruct", "Rebuild a scan from its 3D skin on a (possibly edited) control (thesis 4.4)");
  recon->add_option("skin", rs.skin_path, "Input .skin")->required();
  recon->add_option("--control", rs.control_path, "Control model (same structure as at capture)")->required();
  recon->add_option("-o,--output", rs.output_path, "Output .ply")->required();
  recon->add_option("--subdivide-control", r_levels, "Override the skin's subdivision level")->check(CLI::Range(0, 6));
  recon->add_option("--direction", r_direction, "thesis (eq. 4.5) or exact (default: the skin's)")->check(CLI::IsMember({"thesis", "exact"}));
  recon->add_option("--offset-scale", r_offsets, "none: d is a length (eq. 4.5); control-size: d scales with the control's size (sqrt of its area)")->check(CLI::IsMember({"none", "control-size"}))->capture_default_str();
  add_common(recon, common);

  // compare
  std::string c_a, c_b;
  CLI::App* compare = app.add_subcommand("compare", "Metro-style distances between two meshes, both ways, and Hausdorff");
  compare->add_option("a", c_a, "Mesh A")->required();
  compare->add_option("b", c_b, "Mesh B (reference: relative figures use its bbox diagonal)")->required();
  add_common(compare, common);

  // info
  std::string i_in;
  CLI::App* info = app.add_subcommand("info", "Describe a .skin (verifying every chunk) or a mesh (soundness counts)");
  info->add_option("file", i_in, "A .skin or a mesh")->required();
  add_common(info, common);

  // fit
  FitSettings fs;
  std::string f_mode = "positions";
  CLI::App* fit = app.add_subcommand("fit", "Feature-based model: deform a generic model onto a scan's feature points (RBF, thesis 3.2)");
  fit->add_option("scan", fs.scan_path, "Scan")->required();
  fit->add_option("--landmarks", fs.landmarks_path, "Scan feature points: name,x,y,z CSV or MeshLab .pp")->required();
  fit->add_option("--generic", fs.generic_path, "Generic model mesh")->required();
  fit->add_option("--features", fs.features_path, "Generic model feature points: name,vertex,kind CSV")->required();
  fit->add_option("-o,--output", fs.output_path, "Output feature-based model (.ply)")->required();
  fit->add_option("--placed", fs.placed_path, "Also write the scan feature points used (given and placed) as CSV");
  fit->add_option("--rbf", f_mode, "positions (thesis eq. 3.1) or displacements")->check(CLI::IsMember({"positions", "displacements"}))->capture_default_str();
  fit->add_option("--max-off-surface", fs.max_off_surface, "Largest landmark distance to the scan, relative to its diagonal")->capture_default_str();
  add_common(fit, common);

  // refine
  RefineSettings rf;
  std::string rf_mode = "cylindrical";
  std::vector<double> rf_center, rf_up, rf_forward;
  CLI::App* refine = app.add_subcommand("refine", "Shape refinement: project a preliminary model's vertices onto the scan (thesis 3.3.2)");
  refine->add_option("preliminary", rf.preliminary_path, "Preliminary model (a subdivided feature-based or lower model)")->required();
  refine->add_option("--scan", rf.scan_path, "Scan (or a simplified scan)")->required();
  refine->add_option("-o,--output", rf.output_path, "Refined model (.ply)")->required();
  refine->add_option("--projection", rf_mode, "cylindrical (thesis) or normal")->check(CLI::IsMember({"cylindrical", "normal"}))->capture_default_str();
  refine->add_option("--center", rf_center, "A point of the center axis (default: the model's bbox center)")->expected(3);
  refine->add_option("--up", rf_up, "Up axis of the model (default 0 1 0)")->expected(3);
  refine->add_option("--forward", rf_forward, "Where the face looks (default 0 0 1)")->expected(3);
  refine->add_option("--landmarks", rf.landmarks_path, "Scan feature points (nose_bridge3, nose_base0/4 give the nose axis, eq. 3.6)");
  refine->add_option("--max-displacement", rf.max_displacement, "Displacement threshold, relative to the scan's diagonal")->capture_default_str();
  add_common(refine, common);

  // preview
  std::vector<std::string> pv_meshes, pv_views;
  std::string pv_out, pv_against, pv_size = "1200x800", pv_range = "auto";
  double pv_percentile = 0.99;
  bool pv_compare = false;
  std::vector<double> pv_camera, pv_up, pv_forward;
  CLI::App* preview = app.add_subcommand("preview", "Render meshes headless to PNG (Embree ray casting); --against: heat map of the distance to a reference");
  preview->add_option("meshes", pv_meshes, "Mesh(es), drawn side by side")->required();
  preview->add_option("-o,--output", pv_out, "Output .png")->required();
  preview->add_option("--view", pv_views, "front, side, iso, or AZ,EL in degrees; repeat for several rows (default front)");
  preview->add_option("--size", pv_size, "Image size WxH, 1..16384 per side")->capture_default_str();
  preview->add_option("--against", pv_against, "Reference mesh: colour each mesh by its distance to it (exact point queries, full resolution)");
  preview->add_option("--range", pv_range, "Heat-map maximum: auto (a percentile), an absolute distance, or N% of the reference's diagonal")->capture_default_str();
  preview->add_option("--percentile", pv_percentile, "Percentile of the distances for --range auto")->check(CLI::Range(0.5, 1.0))->capture_default_str();
  preview->add_flag("--compare", pv_compare, "With --against: panels reference | mesh | error");
  preview->add_option("--camera", pv_camera, "Eye position X Y Z (aimed at the bounding-box center; must lie outside the mesh's bounding box)")->expected(3);
  preview->add_option("--up", pv_up, "Up axis of the model (default 0 1 0)")->expected(3);
  preview->add_option("--forward", pv_forward, "Where the model looks (default 0 0 1)")->expected(3);
  add_common(preview, common);

  // report
  std::string rp_dir, rp_out;
  CLI::App* report = app.add_subcommand("report", "One self-contained HTML page for a hierarchy folder (or any folder of meshes)");
  report->add_option("folder", rp_dir, "Folder with a manifest.json (dermis hierarchy) or meshes")->required();
  report->add_option("-o,--output", rp_out, "Output .html (default FOLDER/report.html)");
  add_common(report, common);

  // landmarks
  AlignSettings al;
  std::vector<double> al_up, al_forward;
  CLI::App* lmk = app.add_subcommand("landmarks", "Derive a scan's feature points from the generic model (similarity ICP, then snapped to the scan)");
  lmk->add_option("scan", al.scan_path, "Scan")->required();
  lmk->add_option("--generic", al.generic_path, "Generic model")->required();
  lmk->add_option("--features", al.features_path, "Generic model feature points (name,vertex,kind)")->required();
  lmk->add_option("-o,--output", al.output_path, "Output landmarks (name,x,y,z)")->required();
  lmk->add_option("--up", al_up, "Up axis of both models (default 0 1 0)")->expected(3);
  lmk->add_option("--forward", al_forward, "Where the faces look (default 0 0 1)")->expected(3);
  lmk->add_option("--trim", al.trim, "Drop ICP pairs farther than this many median distances")->check(CLI::Range(1.0, 100.0))->capture_default_str();
  add_common(lmk, common);

  // hierarchy
  HierarchySettings hs;
  bool h_low4 = false, h_no_skins = false;
  std::string h_projection = "cylindrical", h_rbf = "positions";
  std::vector<double> h_up, h_forward;
  CLI::App* hier = app.add_subcommand("hierarchy", "The multi-resolution hierarchy: feature-based, low, medium, high, details, 3D skins (thesis ch. 3)");
  hier->add_option("scan", hs.scan_path, "Scan")->required();
  hier->add_option("--landmarks", hs.landmarks_path, "Scan feature points (CSV or .pp)")->required();
  hier->add_option("--generic", hs.generic_path, "Generic model")->required();
  hier->add_option("--features", hs.features_path, "Generic model feature points")->required();
  hier->add_option("-o,--output", hs.out_dir, "Output folder")->required();
  hier->add_flag("--high-from-low", h_low4, "High = refine(Loop^4(low)) instead of refine(Loop^2(medium))");
  hier->add_flag("--no-skins", h_no_skins, "Skip the three 3D skins");
  hier->add_option("--border-rings", hs.border_rings, "Border-extension rings added to the feature-based model")->check(CLI::Range(0, 8))->capture_default_str();
  hier->add_option("--border-width", hs.border_width, "Width of each ring, in boundary-edge lengths")->capture_default_str();
  hier->add_option("--max-displacement", hs.max_displacement, "Refinement threshold, relative to the scan's diagonal")->capture_default_str();
  hier->add_option("--projection", h_projection, "Shape refinement: cylindrical (thesis 3.3.2) or normal")->check(CLI::IsMember({"cylindrical", "normal"}))->capture_default_str();
  hier->add_option("--rbf", h_rbf, "RBF fit: positions (thesis eq. 3.1) or displacements")->check(CLI::IsMember({"positions", "displacements"}))->capture_default_str();
  hier->add_option("--up", h_up, "Up axis of the model (default 0 1 0)")->expected(3);
  hier->add_option("--forward", h_forward, "Where the face looks (default 0 0 1)")->expected(3);
  hier->add_option("--skin-retries", hs.skin_retries, "Expansion retries of the 3D skins (2e ... 2^N e)")->check(CLI::Range(0, 8))->capture_default_str();
  std::string h_fallback = "nearest";
  hier->add_option("--skin-fallback", h_fallback, "After the retries: nearest or none (parameterize --fallback)")->check(CLI::IsMember({"none", "nearest"}))->capture_default_str();
  add_common(hier, common);

  // detail / recompose
  std::string dt_refined, dt_pre, dt_out, rc_pre, rc_detail, rc_out;
  CLI::App* detail = app.add_subcommand("detail", "Skin detail: offsets refined - preliminary (thesis eq. 3.10, 3.11)");
  detail->add_option("refined", dt_refined, "Refined model")->required();
  detail->add_option("preliminary", dt_pre, "Preliminary model of the same structure")->required();
  detail->add_option("-o,--output", dt_out, "Output .detail")->required();
  add_common(detail, common);
  CLI::App* recomp = app.add_subcommand("recompose", "Preliminary model + skin detail (thesis eq. 3.12)");
  recomp->add_option("preliminary", rc_pre, "Preliminary model")->required();
  recomp->add_option("detail", rc_detail, "A .detail computed on the same structure")->required();
  recomp->add_option("-o,--output", rc_out, "Output model (.ply)")->required();
  add_common(recomp, common);

  // transform
  std::string x_in, x_out;
  double x_scale = 1.0;
  std::vector<double> x_translate, x_rotate;
  CLI::App* transform = app.add_subcommand("transform", "Scale, then rotate (degrees about x, y, z), both about the origin, then translate a mesh: an edited control");
  transform->add_option("input", x_in, "Mesh")->required();
  transform->add_option("--scale", x_scale, "Uniform scale about the origin")->capture_default_str();
  transform->add_option("--rotate", x_rotate, "Rotation in degrees about x, then y, then z")->expected(3);
  transform->add_option("--translate", x_translate, "Translation x y z")->expected(3);
  transform->add_option("-o,--output", x_out, "Output mesh")->required();
  add_common(transform, common);

  // generate
  std::string g_out;
  std::size_t g_triangles = 500000;
  std::uint32_t g_seed = 1;
  CLI::App* gen = app.add_subcommand("generate", "Write a procedural scan-like surface (for demos and derived benchmarks)");
  gen->add_option("--triangles", g_triangles, "Approximate triangle count")->capture_default_str();
  gen->add_option("--seed", g_seed, "Noise seed")->capture_default_str();
  gen->add_option("-o,--output", g_out, "Output mesh")->required();
  add_common(gen, common);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  }
  if (common.threads > 0)
    threads_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, common.threads);

  try {
    const auto t0 = std::chrono::steady_clock::now();
    if (simplify->parsed()) {
      check_output(s_out, {s_in});
      TriangleMesh m = read_mesh(s_in);
      validate_mesh(m, s_in);
      const double t_read = since(t0);
      std::size_t target = s_triangles;
      if (!target && s_fraction > 0) target = static_cast<std::size_t>(s_fraction * double(m.triangle_count()));
      if (!target) throw CLI::ValidationError("simplify", "give --triangles or --fraction");
      const auto t1 = std::chrono::steady_clock::now();
      SimplifyReport r;
      SimplifySettings ss;
      ss.target_triangles = target;
      ss.border_width = s_border;
      const TriangleMesh out = simplify_mesh(m, ss, &r);
      const double t_simplify = since(t1);
      write_mesh(s_out, out, "dermis simplify");
      json j = {{"schema", "dermis.simplify/1"}, {"input", s_in}, {"output", s_out},
                {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
                {"target_triangles", target}, {"output_vertices", r.output_vertices}, {"output_triangles", r.output_triangles},
                {"relative_error", r.relative_error}, {"sloppy_fallback", r.sloppy},
                {"boundary_edges", r.boundary_edges}, {"border_extension", s_border}, {"border_triangles", r.border_triangles},
                {"seconds", {{"read", t_read}, {"simplify", t_simplify}, {"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "simplified " + std::to_string(m.triangle_count()) + " -> " + std::to_string(r.output_triangles) +
                          " triangles (" + std::to_string(r.output_vertices) + " vertices), error " + fmt("%.3g", r.relative_error) +
                          " of the extent" + (r.sloppy ? " (sloppy fallback)" : "") +
                          (r.border_triangles ? ", border extended by " + std::to_string(r.border_triangles) + " triangles" : "") + "\n");
      return 0;
    }
    if (subdivide->parsed()) {
      check_output(d_out, {d_in});
      TriangleMesh m = read_mesh(d_in);
      validate_mesh(m, d_in);
      const TriangleMesh out = loop_subdivide(m, d_levels, tbb_for);
      write_mesh(d_out, out, "dermis subdivide --levels " + std::to_string(d_levels));
      json j = {{"schema", "dermis.subdivide/1"}, {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
                {"levels", d_levels}, {"output_vertices", out.vertex_count()}, {"output_triangles", out.triangle_count()},
                {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "Loop x" + std::to_string(d_levels) + ": " + std::to_string(m.triangle_count()) + " -> " +
                          std::to_string(out.triangle_count()) + " triangles\n");
      return 0;
    }
    if (param->parsed()) {
      check_output(ps.output_path, {ps.scan_path, ps.control_path});
      ps.normals = parse_normals(p_normals);
      ps.direction = parse_direction(p_direction);
      ps.nearest_fallback = p_fallback == "nearest";
      ps.search = p_search == "grid" ? SearchMode::kGrid : p_search == "sweep" ? SearchMode::kSweep : SearchMode::kAuto;
      ProgressBar bar("parameterize", !common.quiet);
      ps.progress = [&](double f) { bar.update(f); };
      const ParameterizeReport r = parameterize(ps);
      bar.done();
      const SkinHeader& h = r.header;
      const double cov = h.scan_vertices ? double(h.mapped_vertices) / double(h.scan_vertices) : 0;
      const double diag = h.scan_diagonal > 0 ? h.scan_diagonal : 1;
      json j = {{"schema", "dermis.parameterize/1"}, {"scan", ps.scan_path}, {"control", ps.control_path}, {"output", ps.output_path},
                {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
                {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
                {"output_triangles", h.kept_triangles}, {"coverage", cov},
                {"mapped_inside", r.stats.inside}, {"mapped_by_retry", r.stats.retried}, {"mapped_by_fallback", r.stats.by_fallback}, {"candidate_pairs", r.stats.candidates}, {"grid_entries_visited", r.stats.visited},
                {"control_vertices", r.control_base_vertices}, {"control_triangles", r.control_base_triangles},
                {"subdivided_control_vertices", h.control.vertices}, {"subdivided_control_triangles", h.control.triangles},
                {"roundtrip_error", {{"direction", to_string(h.params.direction)}, {"max", r.stats.max_error},
                                     {"max_rel", r.stats.max_error / diag},
                                     {"mean_rel", r.stats.mapped ? r.stats.sum_error / double(r.stats.mapped) / diag : 0},
                                     {"thesis_max_rel", r.stats.max_error_thesis / diag},
                                     {"thesis_mean_rel", r.stats.mapped ? r.stats.sum_error_thesis / double(r.stats.mapped) / diag : 0},
                                     {"exact_max_rel", r.stats.max_error_exact / diag}}},
                {"scan_repeated_index_triangles", r.scan_repeated_index_triangles},
                {"settings", header_json(h)}, {"skin_bytes", r.skin_bytes}, {"streamed", r.streamed},
                {"search", to_string(r.search)}, {"tile_vertices", r.tile_vertices},
                {"seconds", {{"read_control", r.seconds_read_control}, {"subdivide", r.seconds_subdivide}, {"open_scan", r.seconds_open_scan}, {"build", r.seconds_build},
                             {"stream", r.seconds_stream}, {"map_cpu", r.map_cpu_seconds}, {"write", r.write_seconds},
                             {"total", r.seconds_total}}},
                {"threads", thread_count()}};
      emit(common, j,
           "captured " + std::to_string(h.mapped_vertices) + " of " + std::to_string(h.scan_vertices) + " vertices (" +
               fmt("%.4f", 100 * cov) + " %) on a control of " + std::to_string(h.control.triangles) + " triangles; " +
               std::to_string(h.kept_triangles) + " of " + std::to_string(h.scan_triangles) + " triangles kept\n" +
               "round-trip error max " + fmt("%.3g", r.stats.max_error / diag) + " of the diagonal (" + to_string(h.params.direction) +
               "); skin " + std::to_string(r.skin_bytes) + " bytes; " + fmt("%.3f", r.seconds_total) + " s on " +
               std::to_string(thread_count()) + " threads\n");
      return 0;
    }
    if (recon->parsed()) {
      check_output(rs.output_path, {rs.skin_path, rs.control_path});
      if (r_levels >= 0) rs.subdivide_levels = r_levels;
      if (!r_direction.empty()) rs.direction = parse_direction(r_direction);
      if (r_offsets == "control-size") rs.offset_scale = ReconstructSettings::OffsetScale::kControlSize;
      ProgressBar bar("reconstruct", !common.quiet);
      rs.progress = [&](double f) { bar.update(f); };
      const ReconstructReport r = reconstruct(rs);
      bar.done();
      const SkinHeader& h = r.header;
      json j = {{"schema", "dermis.reconstruct/1"}, {"skin", rs.skin_path}, {"control", rs.control_path}, {"output", rs.output_path},
                {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
                {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
                {"output_vertices", r.output_vertices}, {"output_triangles", r.output_triangles},
                {"direction", to_string(r.direction)}, {"subdivide_levels", r.subdivide_levels},
                {"offset_scale", r_offsets}, {"offset_factor", r.offset_factor},
                {"seconds", {{"read_control", r.seconds_read_control}, {"subdivide", r.seconds_subdivide},
                             {"compute", r.compute_seconds}, {"stream", r.seconds_stream}, {"total", r.seconds_total}}},
                {"threads", thread_count()}};
      emit(common, j, "rebuilt " + std::to_string(r.output_vertices) + " vertices, " + std::to_string(r.output_triangles) +
                          " triangles (" + std::to_string(h.scan_vertices - h.mapped_vertices) + " unmapped vertices removed) in " +
                          fmt("%.3f", r.seconds_total) + " s\n");
      return 0;
    }
    if (compare->parsed()) {
      const TriangleMesh a = read_mesh(c_a);
      validate_mesh(a, c_a);
      const TriangleMesh b = read_mesh(c_b);
      validate_mesh(b, c_b);
      if (a.triangle_count() == 0) throw InputError(c_a, "", "mesh has no triangles");
      if (b.triangle_count() == 0) throw InputError(c_b, "", "mesh has no triangles");
      const CompareReport r = compare_meshes(a, b);
      const double diag = r.diagonal > 0 ? r.diagonal : 1;
      json j = {{"schema", "dermis.compare/1"}, {"a", c_a}, {"b", c_b},
                {"subject_vertices", r.a_vertices}, {"subject_triangles", r.a_triangles},
                {"reference_vertices", r.b_vertices}, {"reference_triangles", r.b_triangles},
                {"bbox_diagonal", r.diagonal}, {"a_to_b", stats_json(r.a_to_b, diag)}, {"b_to_a", stats_json(r.b_to_a, diag)},
                {"hausdorff", r.hausdorff()}, {"hausdorff_rel", r.hausdorff() / diag},
                {"seconds", {{"total", since(t0)}, {"distances", r.seconds}}}, {"threads", thread_count()}};
      std::string human;
      for (const auto& [name, s] : {std::pair<const char*, const DistanceStats&>{"A -> B", r.a_to_b}, {"B -> A", r.b_to_a}})
        human += std::string(name) + ": min " + fmt("%.6g", s.min) + "  max " + fmt("%.6g", s.max) + "  mean " + fmt("%.6g", s.mean()) +
                 "  rms " + fmt("%.6g", s.rms()) + "   (max " + fmt("%.3e", s.max / diag) + ", rms " + fmt("%.3e", s.rms() / diag) +
                 " of the diagonal " + fmt("%.6g", r.diagonal) + ")\n";
      human += "Hausdorff: " + fmt("%.6g", r.hausdorff()) + " (" + fmt("%.3e", r.hausdorff() / diag) + " of the diagonal)\n";
      emit(common, j, human);
      return 0;
    }
    if (info->parsed()) {
      ByteSource probe = ByteSource::open_file(i_in);
      const std::string_view head = probe.peek(8);
      if (head.size() >= 7 && head.substr(0, 7) == "DRMSKIN") {
        SkinReader reader(std::move(probe));
        const SkinHeader h = reader.header();
        SkinChunk c;
        std::uint64_t vchunks = 0, tchunks = 0;
        while (reader.next(&c)) (c.type == SkinChunk::Type::kVertices ? vchunks : tchunks)++;
        json j = {{"schema", "dermis.info/1"}, {"file", i_in}, {"kind", "skin"}, {"bytes", reader.file_size()},
                  {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
                  {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
                  {"output_triangles", h.kept_triangles}, {"vertex_chunks", vchunks}, {"triangle_chunks", tchunks},
                  {"verified", true}, {"header", header_json(h)}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
        std::string human = "dermis skin " + std::to_string(h.major) + "." + std::to_string(h.minor) + ", " +
                            std::to_string(reader.file_size()) + " bytes, all " + std::to_string(vchunks + tchunks) +
                            " chunks verified\n" + header_json(h).dump(2) + "\n";
        emit(common, j, human);
        return 0;
      }
      const TriangleMesh m = read_mesh(i_in);
      validate_mesh(m, i_in);
      const MeshStats s = mesh_stats(m.xyz, m.triangles);
      json j = {{"schema", "dermis.info/1"}, {"file", i_in}, {"kind", "mesh"}, {"subject_vertices", s.vertices},
                {"subject_triangles", s.triangles}, {"stats", mesh_stats_json(s)}, {"seconds", {{"total", since(t0)}}},
                {"threads", thread_count()}};
      emit(common, j, mesh_stats_json(s).dump(2) + "\n");
      return 0;
    }
    if (preview->parsed()) {
      int w = 0, h = 0;
      {
        char x = 0;
        std::istringstream in(pv_size);
        if (!(in >> w >> x >> h) || x != 'x' || !in.eof() || w < 1 || h < 1 || w > 16384 || h > 16384)
          throw CLI::ValidationError("--size", "'" + pv_size + "' is not WxH with 1..16384 per side");
      }
      std::vector<std::string> ins = pv_meshes;
      if (!pv_against.empty()) ins.push_back(pv_against);
      for (const std::string& in : ins)
        if (std::filesystem::exists(in) && std::filesystem::exists(pv_out) && std::filesystem::equivalent(in, pv_out))
          throw WriteError("refusing to overwrite the input " + in);
      Picture pic;
      pic.width = w;
      pic.height = h;
      for (const std::string& v : pv_views.empty() ? std::vector<std::string>{"front"} : pv_views) {
        try {
          pic.views.push_back(parse_view(v));
        } catch (const std::invalid_argument& e) {
          throw CLI::ValidationError("--view", e.what());
        }
      }
      if (!pv_up.empty()) pic.camera.up = {pv_up[0], pv_up[1], pv_up[2]};
      if (!pv_forward.empty()) pic.camera.forward = {pv_forward[0], pv_forward[1], pv_forward[2]};
      if (!pv_camera.empty()) pic.camera.eye = Vec3{pv_camera[0], pv_camera[1], pv_camera[2]};
      std::vector<TriangleMesh> meshes;
      for (const std::string& path : pv_meshes) {
        meshes.push_back(read_mesh(path));
        validate_mesh(meshes.back(), path);
        if (meshes.back().triangle_count() == 0) throw InputError(path, "", "the mesh has no triangles to draw");
      }
      TriangleMesh ref;
      std::vector<std::vector<float>> values(meshes.size());
      double range = 0, ref_diag = 0;
      json metro = json::array();
      if (!pv_against.empty()) {
        ref = read_mesh(pv_against);
        validate_mesh(ref, pv_against);
        if (ref.triangle_count() == 0) throw InputError(pv_against, "", "the reference has no triangles");
        ref_diag = bounding_box(ref.xyz).diagonal();
        const SurfaceQuery q(ref);
        std::vector<float> all;
        for (std::size_t k = 0; k < meshes.size(); ++k) {
          std::vector<double> d(meshes[k].vertex_count());
          q.distances(meshes[k].xyz.data(), d.size(), d.data());
          values[k].assign(d.begin(), d.end());
          all.insert(all.end(), values[k].begin(), values[k].end());
          const CompareReport c = compare_meshes(meshes[k], ref);
          const auto line = [&](const char* dir, const DistanceStats& st) {
            char b[320];
            std::snprintf(b, sizeof b, "%s %s: mean %.4g (%.4g%%)  RMS %.4g (%.4g%%)  max %.4g (%.4g%%)", pv_meshes[k].c_str(), dir,
                          st.mean(), 100 * st.mean() / ref_diag, st.rms(), 100 * st.rms() / ref_diag, st.max, 100 * st.max / ref_diag);
            return std::string(b);
          };
          pic.footer.push_back(line("-> reference", c.a_to_b));
          pic.footer.push_back(line("<- reference", c.b_to_a));
          metro.push_back({{"mesh", pv_meshes[k]}, {"to_reference", {{"mean", c.a_to_b.mean()}, {"rms", c.a_to_b.rms()}, {"max", c.a_to_b.max}}},
                           {"from_reference", {{"mean", c.b_to_a.mean()}, {"rms", c.b_to_a.rms()}, {"max", c.b_to_a.max}}},
                           {"hausdorff", c.hausdorff()}, {"reference_diagonal", ref_diag}});
        }
        if (pv_range == "auto") {
          range = auto_range(all, pv_percentile);
        } else {
          try {
            std::size_t used = 0;
            const bool pct = !pv_range.empty() && pv_range.back() == '%';
            const std::string num = pct ? pv_range.substr(0, pv_range.size() - 1) : pv_range;
            range = std::stod(num, &used);
            if (used != num.size() || !(range > 0) || !std::isfinite(range)) throw std::invalid_argument("");
            if (pct) range *= ref_diag / 100;
          } catch (const std::exception&) {
            throw CLI::ValidationError("--range", "'" + pv_range + "' is not auto, a positive distance or N%");
          }
        }
        pic.relative_to = ref_diag;
        char hd[96];
        std::snprintf(hd, sizeof hd, "colour scale 0 .. %.4g (%.3g%% of the reference diagonal)", range, 100 * range / ref_diag);
        pic.footer.push_back(hd);
      }
      const auto base = [](const std::string& p) { return std::filesystem::path(p).filename().string(); };
      if (!pv_against.empty() && pv_compare) pic.layers.push_back({&ref, nullptr, 1, base(pv_against)});
      for (std::size_t k = 0; k < meshes.size(); ++k) {
        if (pv_against.empty() || pv_compare) pic.layers.push_back({&meshes[k], nullptr, 1, base(pv_meshes[k])});
        if (!pv_against.empty()) pic.layers.push_back({&meshes[k], &values[k], range, "distance of " + base(pv_meshes[k])});
      }
      Image img;
      try {
        img = render_picture(pic);
      } catch (const std::invalid_argument& e) {
        const std::string what = e.what();
        if (what.find("size") != std::string::npos) throw CLI::ValidationError("--size", what);
        throw InputError(pv_meshes.front(), "", what);
      }
      write_png(pv_out, img);
      json j = {{"schema", "dermis.preview/1"}, {"output", pv_out}, {"width", img.width}, {"height", img.height},
                {"panels", pic.layers.size()}, {"views", pv_views.empty() ? std::vector<std::string>{"front"} : pv_views},
                {"subject_vertices", meshes.front().vertex_count()}, {"subject_triangles", meshes.front().triangle_count()},
                {"range", range}, {"metro", metro}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      std::string human = "wrote " + pv_out + " (" + std::to_string(img.width) + "x" + std::to_string(img.height) + ")\n";
      for (const std::string& l : pic.footer) human += "  " + l + "\n";
      emit(common, j, human);
      return 0;
    }
    if (report->parsed()) {
      if (rp_out.empty()) rp_out = (std::filesystem::path(rp_dir) / "report.html").string();
      const ReportSummary r = write_report(rp_dir, rp_out);
      json j = {{"schema", "dermis.report/1"}, {"output", rp_out}, {"kind", r.kind}, {"images", r.images},
                {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "wrote " + rp_out + " (" + r.kind + ", " + std::to_string(r.images) + " images)\n");
      return 0;
    }
    if (lmk->parsed()) {
      check_output(al.output_path, {al.scan_path, al.generic_path, al.features_path});
      if (!al_up.empty()) al.up = {al_up[0], al_up[1], al_up[2]};
      if (!al_forward.empty()) al.forward = {al_forward[0], al_forward[1], al_forward[2]};
      const AlignReport r = derive_landmarks(al);
      json j = {{"schema", "dermis.landmarks/1"}, {"output", al.output_path}, {"points", r.points.size()},
                {"iterations", r.iterations}, {"scale", r.scale}, {"rms_rel", r.rms}, {"kept_fraction", r.kept_fraction},
                {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
      emit(common, j, "derived " + std::to_string(r.points.size()) + " feature points in " + std::to_string(r.iterations) +
                          " ICP iterations (scale " + std::to_string(r.scale) + ", rms " + std::to_string(100 * r.rms) +
                          " % of the diagonal, " + std::to_string(100 * r.kept_fraction) + " % of pairs kept) -> " + al.output_path + "\n");
      return 0;
    }
    if (fit->parsed()) {
      check_output(fs.output_path, {fs.scan_path, fs.generic_path, fs.landmarks_path, fs.features_path});
      fs.mode = f_mode == "displacements" ? RbfMode::kDisplacements : RbfMode::kPositions;
      const FitReport r = fit_feature_model(fs);
      json j = {{"schema", "dermis.fit/1"}, {"output", fs.output_path}, {"subject_vertices", r.generic_vertices},
                {"subject_triangles", r.generic_triangles}, {"output_triangles", r.generic_triangles},
                {"given", r.given}, {"placed", r.placed}, {"skipped_major", r.skipped_major}, {"unknown_names", r.unknown},
                {"center_residual", r.center_residual}, {"max_landmark_distance", r.max_landmark_distance},
                {"rbf", f_mode}, {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
      emit(common, j, "feature-based model: " + std::to_string(r.given.size()) + " feature points given, " +
                          std::to_string(r.placed.size()) + " placed, " + std::to_string(r.skipped_major.size()) +
                          " major points skipped; RBF residual at the centers " + fmt("%.3g", r.center_residual) + "\n");
      return 0;
    }
    if (refine->parsed()) {
      check_output(rf.output_path, {rf.preliminary_path, rf.scan_path});
      rf.mode = rf_mode == "normal" ? ProjectionMode::kVertexNormal : ProjectionMode::kCylindrical;
      if (!rf_center.empty()) rf.center = Vec3{rf_center[0], rf_center[1], rf_center[2]};
      if (!rf_up.empty()) rf.up = {rf_up[0], rf_up[1], rf_up[2]};
      if (!rf_forward.empty()) rf.forward = {rf_forward[0], rf_forward[1], rf_forward[2]};
      const RefineReport r = refine_model(rf);
      json j = {{"schema", "dermis.refine/1"}, {"output", rf.output_path}, {"subject_vertices", r.vertices},
                {"moved_vertices", r.moved}, {"missed_vertices", r.missed}, {"over_threshold_vertices", r.over_threshold},
                {"nose_region_vertices", r.nose_region}, {"nose_axis", r.nose_axis}, {"projection", rf_mode},
                {"center", {r.center.x, r.center.y, r.center.z}}, {"max_move", r.max_move},
                {"seconds", {{"total", r.seconds}}}, {"threads", thread_count()}};
      emit(common, j, "refined: " + std::to_string(r.moved) + " of " + std::to_string(r.vertices) + " vertices moved onto the scan, " +
                          std::to_string(r.missed) + " missed, " + std::to_string(r.over_threshold) + " over the threshold" +
                          (r.nose_axis ? ", " + std::to_string(r.nose_region) + " in the nose region" : "") + "\n");
      return 0;
    }
    if (hier->parsed()) {
      hs.high_from_low = h_low4;
      hs.skin_fallback = h_fallback == "nearest";
      hs.projection = h_projection == "normal" ? ProjectionMode::kVertexNormal : ProjectionMode::kCylindrical;
      hs.rbf = h_rbf == "displacements" ? RbfMode::kDisplacements : RbfMode::kPositions;
      if (!h_up.empty()) hs.up = {h_up[0], h_up[1], h_up[2]};
      if (!h_forward.empty()) hs.forward = {h_forward[0], h_forward[1], h_forward[2]};
      hs.skins = !h_no_skins;
      const HierarchyReport r = build_hierarchy(hs);
      std::ifstream in(r.manifest_path);
      json j = json::parse(in);
      j["manifest"] = r.manifest_path;
      emit(common, j, "hierarchy in " + hs.out_dir + ": level-to-scan RMS low " + fmt("%.3e", r.low_rms) + ", medium " +
                          fmt("%.3e", r.medium_rms) + ", high " + fmt("%.3e", r.high_rms) + " of the diagonal; skins cover " +
                          fmt("%.4f", 100 * r.skin_coverage[0]) + " / " + fmt("%.4f", 100 * r.skin_coverage[1]) + " / " +
                          fmt("%.4f", 100 * r.skin_coverage[2]) + " %; " + fmt("%.2f", r.seconds) + " s\n");
      return 0;
    }
    if (detail->parsed()) {
      check_output(dt_out, {dt_refined, dt_pre});
      const TriangleMesh r = read_mesh(dt_refined), p = read_mesh(dt_pre);
      validate_mesh(r, dt_refined);
      validate_mesh(p, dt_pre);
      const Detail d = compute_detail(r, p, fingerprint_of(p), dt_refined);
      write_detail(dt_out, d);
      double largest = 0;
      for (std::size_t i = 0; i + 2 < d.offsets.size(); i += 3)
        largest = std::max(largest, std::sqrt(d.offsets[i] * d.offsets[i] + d.offsets[i + 1] * d.offsets[i + 1] + d.offsets[i + 2] * d.offsets[i + 2]));
      json j = {{"schema", "dermis.detail/1"}, {"output", dt_out}, {"subject_vertices", r.vertex_count()},
                {"subject_triangles", r.triangle_count()}, {"largest_offset", largest}, {"seconds", {{"total", since(t0)}}},
                {"threads", thread_count()}};
      emit(common, j, "detail of " + std::to_string(r.vertex_count()) + " vertices, largest offset " + fmt("%.6g", largest) + "\n");
      return 0;
    }
    if (recomp->parsed()) {
      check_output(rc_out, {rc_pre, rc_detail});
      const TriangleMesh p = read_mesh(rc_pre);
      validate_mesh(p, rc_pre);
      const TriangleMesh r = recompose(p, fingerprint_of(p), read_detail(rc_detail), rc_detail);
      write_mesh(rc_out, r, "dermis recompose");
      json j = {{"schema", "dermis.recompose/1"}, {"output", rc_out}, {"subject_vertices", p.vertex_count()},
                {"subject_triangles", p.triangle_count()}, {"output_triangles", r.triangle_count()},
                {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "recomposed " + std::to_string(r.vertex_count()) + " vertices\n");
      return 0;
    }
    if (transform->parsed()) {
      check_output(x_out, {x_in});
      TriangleMesh m = read_mesh(x_in);
      validate_mesh(m, x_in);
      const double deg = M_PI / 180.0;
      const double ax = x_rotate.empty() ? 0 : x_rotate[0] * deg, ay = x_rotate.empty() ? 0 : x_rotate[1] * deg,
                   az = x_rotate.empty() ? 0 : x_rotate[2] * deg;
      const Vec3 t = x_translate.empty() ? Vec3{} : Vec3{x_translate[0], x_translate[1], x_translate[2]};
      for (std::size_t i = 0; i < m.vertex_count(); ++i) {
        Vec3 p = load3(m.xyz.data(), i) * x_scale;
        p = {p.x, std::cos(ax) * p.y - std::sin(ax) * p.z, std::sin(ax) * p.y + std::cos(ax) * p.z};
        p = {std::cos(ay) * p.x + std::sin(ay) * p.z, p.y, -std::sin(ay) * p.x + std::cos(ay) * p.z};
        p = {std::cos(az) * p.x - std::sin(az) * p.y, std::sin(az) * p.x + std::cos(az) * p.y, p.z};
        store3(m.xyz.data() + 3 * i, p + t);
      }
      write_mesh(x_out, m, "dermis transform");
      json j = {{"schema", "dermis.transform/1"}, {"subject_vertices", m.vertex_count()}, {"subject_triangles", m.triangle_count()},
                {"output_triangles", m.triangle_count()}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "transformed " + std::to_string(m.vertex_count()) + " vertices\n");
      return 0;
    }
    if (gen->parsed()) {
      const TriangleMesh m = generate_scan_like(g_triangles, g_seed);
      write_mesh(g_out, m, "dermis generate (procedural scan-like surface, derived data)");
      json j = {{"schema", "dermis.generate/1"}, {"output", g_out}, {"output_vertices", m.vertex_count()},
                {"output_triangles", m.triangle_count()}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
      emit(common, j, "wrote " + g_out + ": " + std::to_string(m.vertex_count()) + " vertices, " + std::to_string(m.triangle_count()) + " triangles\n");
      return 0;
    }
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : kExitUsage;
  } catch (const InputError& e) {
    std::cerr << "dermis: error: " << e.what() << "\n";
    return kExitInput;
  } catch (const WriteError& e) {
    std::cerr << "dermis: error: " << e.what() << "\n";
    return kExitWrite;
  } catch (const Interrupted&) {
    std::cerr << "dermis: interrupted; no output was written\n";
    return kExitInterrupted;
  } catch (const std::bad_alloc&) {
    std::cerr << "dermis: error: out of memory\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "dermis: error: " << e.what() << "\n";
    return 1;
  }
  return kExitUsage;
}

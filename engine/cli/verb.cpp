// The flags, output checks and JSON blocks the verbs share.
#include "engine/cli/verb.hpp"

#include <map>

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "formats/error.hpp"
#include "formats/interrupt.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

void add_common(CLI::App* app, Common& c) {
  app->add_flag("--json", c.json, "Print one JSON object as the last line on stdout");
  app->add_flag("-q,--quiet", c.quiet, "No human-readable summary");
  app->add_option("-j,--threads", c.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 1024));
}

int searched_coverage_verdict(double searched, double coverage, double minimum) {
  if (searched >= minimum) return 0;
  std::cerr << "dermis: the expanded-box searches map " << format_number("%.4f", 100 * searched) << " % of the scan's vertices and the nearest fallback "
            << format_number("%.4f", 100 * (coverage - searched)) << " %: below --min-coverage " << format_number("%.4g", 100 * minimum)
            << " %, the control may not lie over the scan (exit " << kExitLowCoverage << "; --min-coverage 0 accepts any)\n";
  return kExitLowCoverage;
}

int coverage_verdict(const char* what, double coverage, double minimum) {
  if (coverage >= minimum) return 0;
  std::cerr << "dermis: " << what << " covers " << format_number("%.4f", 100 * coverage) << " % of the scan's vertices, below --min-coverage "
            << format_number("%.4g", 100 * minimum) << " % (exit " << kExitLowCoverage << "; --min-coverage 0 accepts any)\n";
  return kExitLowCoverage;
}

std::uint64_t parse_bytes(const char* flag, const std::string& text) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  std::string unit = text.substr(used);
  if (!unit.empty() && (unit.back() == 'B' || unit.back() == 'b')) unit.pop_back();
  double scale = 0;
  if (unit.empty()) scale = 1;
  else if (unit == "K" || unit == "k") scale = 1024.0;
  else if (unit == "M" || unit == "m") scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "g") scale = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "t") scale = 1024.0 * 1024 * 1024 * 1024;
  if (used == 0 || scale == 0 || !(v > 0) || v * scale > 1e18)
    throw SettingsError(flag, "'" + text + "' is not a byte count (a positive number, optionally followed by K, M, G or T)");
  return static_cast<std::uint64_t>(v * scale);
}

void add_min_coverage(CLI::App* app, double* minimum) {
  app->add_option("--min-coverage", *minimum, "Smallest acceptable fraction of the scan's vertices (below it: exit 6, outputs kept, JSON printed)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
}

void emit(const Common& c, const json& j, const std::string& human) {
  // An interrupted run reports nothing (if it came after the outputs were complete, the program
  // says so: engine/cli/main.cpp).
  if (interrupt_requested()) return;
  if (!c.quiet && !human.empty()) std::cout << human;
  if (c.json) std::cout << j.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace) << std::endl;
}

int thread_count() {
  return std::min(tbb::this_task_arena::max_concurrency(),
                  static_cast<int>(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism)));
}

CLI::Validator finite_positive() {
  return CLI::Validator(
      [](std::string& s) {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || !end || *end != '\0' || !std::isfinite(v) || !(v > 0)) return std::string("must be a finite number above 0, not " + s);
        return std::string();
      },
      "POSITIVE");
}

CLI::Validator finite_in(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& s) {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || !end || *end != '\0' || !std::isfinite(v) || v < lo || v > hi)
          return "must be a finite number in [" + format_number("%g", lo) + ", " + format_number("%g", hi) + "], not " + s;
        return std::string();
      },
      "[" + format_number("%g", lo) + " - " + format_number("%g", hi) + "]");
}

namespace {

// Removes OUT.part-PID files (or folders) that a process killed before it could clean up left
// beside `out` (PID no longer running), saying so on stderr.
void remove_stale_parts(const std::string& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path p = fs::path(out).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  const fs::path dir = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  // OUT.part-PID (an uncommitted output), OUT.spill-PID (a capture's spill folder) and
  // OUT.stdin-PID (a rebuild's copy of a skin read from stdin).
  const std::string part = p.filename().string() + ".part-", spill = p.filename().string() + ".spill-",
                    piped = p.filename().string() + ".stdin-";
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    std::size_t plen = 0;
    for (const std::string* prefix : {&part, &spill, &piped})
      if (name.compare(0, prefix->size(), *prefix) == 0) plen = prefix->size();
    if (plen == 0) continue;
    const std::string digits = name.substr(plen);
    if (digits.empty() || digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const pid_t pid = static_cast<pid_t>(std::stol(digits));
    if (pid == ::getpid() || ::kill(pid, 0) == 0 || errno != ESRCH) continue;
    std::error_code rm;
    fs::remove_all(it->path(), rm);
    if (!rm) std::cerr << "dermis: note: removed " << it->path().string() << ", left by process " << pid << " (no longer running)\n";
  }
}

}  // namespace

void check_output(const std::string& out, const std::vector<std::string>& inputs, bool file) {
  namespace fs = std::filesystem;
  std::error_code ec;
  // A file's missing folder, said as the folder outputs say it (the .part's open said "No such
  // file or directory").
  const fs::path parent = fs::absolute(out, ec).lexically_normal().parent_path();
  if (file && !parent.empty() && !fs::is_directory(parent, ec))
    throw WriteError("cannot write " + out + ": the folder " + parent.string() + (fs::exists(parent, ec) ? " is a file" : " does not exist"));
  remove_stale_parts(out);
  if (!fs::exists(out, ec)) return;
  for (const std::string& in : inputs)
    if (!in.empty() && fs::equivalent(out, in, ec))
      throw WriteError("refusing to overwrite the input " + in + " with the output");
}

namespace {
// A file output whose name is taken by a folder fails now, not at the final rename.
void refuse_folder(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw WriteError("cannot write " + path + ": a folder has that name (the output is a file)");
}
}  // namespace

void check_folder_output(const std::string& out, const std::vector<std::string>& inputs, const char* flag, const char* contents,
                         bool replaced_whole) {
  namespace fs = std::filesystem;
  std::string name = out;
  while (name.size() > 1 && name.back() == '/') name.pop_back();  // x.ply/ names the same folder
  std::string e = fs::path(name).lexically_normal().filename().extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  static const char* const kFileEndings[] = {".ply", ".obj", ".stl", ".drc", ".skin", ".detail", ".csv", ".pp", ".json",
                                             ".png", ".jpg", ".html", ".txt", ".zip", ".tar", ".tgz", ".gz", ".zst"};
  for (const char* f : kFileEndings)
    if (e == f)
      throw SettingsError(flag, out + ": the output is a folder (of " + std::string(contents) + "), and this name ends in " + e +
                                    " like a file; name a folder");
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec))
    throw WriteError("cannot write " + out + ": a file has that name (the output is a folder)");
  if (replaced_whole) {
    // The folder is replaced whole when the output commits: it must not be, nor hold, an input,
    // whether the names are compared as written (a link inside it is removed with it) or resolved.
    const auto plain = [](const std::string& p) {
      std::error_code err;
      fs::path a = fs::absolute(p, err).lexically_normal();
      if (a.filename().empty()) a = a.parent_path();  // "x/" names x
      return a;
    };
    const auto resolved = [&plain](const std::string& p) {
      std::error_code err;
      const fs::path r = fs::weakly_canonical(plain(p), err);
      return err || r.empty() ? plain(p) : r;
    };
    for (const std::string& in : inputs) {
      if (in.empty()) continue;
      const std::pair<fs::path, fs::path> pairs[] = {{plain(name), plain(in)}, {resolved(name), resolved(in)}};
      for (const auto& [o, i] : pairs)
        if (!o.empty() && std::mismatch(o.begin(), o.end(), i.begin(), i.end()).first == o.end())
          throw WriteError("refusing to replace the folder " + out + " with the output: it " + (i == o ? "is" : "holds") + " the input " + in);
    }
    fs::path self = fs::absolute(name, ec).lexically_normal();
    if (self.filename().empty()) self = self.parent_path();
    const fs::path parent = self.parent_path();
    if (!parent.empty() && !fs::exists(parent, ec))
      throw WriteError("cannot write " + out + ": the folder " + parent.string() + " does not exist");
  }
  check_output(out, inputs, false);
}

void check_mesh_verb_output(const std::string& out, const std::vector<std::string>& inputs) {
  check_mesh_output(out);  // a wrong name is a settings error (exit 2) before anything else
  refuse_folder(out);
  check_output(out, inputs);
}

void require_extension(const std::string& path, const char* extension, const char* what) {
  if (path.empty()) throw SettingsError("-o", std::string("an empty name: ") + what + " is written as a file named *" + extension);
  if (path == "-") throw SettingsError("-o", std::string("-: ") + what + " is written to a file named *" + extension + ", not to stdout");
  std::string e = std::filesystem::path(path).extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  std::error_code ec;
  if (e != extension)
    throw SettingsError("-o", path + ": " + what + " is written as " + extension +
                                  (std::filesystem::is_directory(path, ec) ? std::string(" (that name is a folder)")
                                   : e.empty()                             ? std::string(" (the name has no extension)")
                                                                           : ", not " + e));
  refuse_folder(path);
}

TriangleMesh read_scan_input(const std::string& path, const std::string& name) {
  if (name.empty()) return read_valid_mesh(path);
  TriangleMesh m = read_mesh_bytes(name, read_stream(path));
  validate_mesh(m, name);
  return m;
}

SpooledInput::SpooledInput(const std::string& path, const std::string& out) : path_(path) {
  if (!is_stream_path(path)) return;
  StreamInput in(path);
  const auto cannot_write = [&] {
    return WriteError("cannot write beside " + out + ": " + std::strerror(errno) + " (a skin read from " + in.name() +
                      " is copied there to be read twice)");
  };
  const std::string spool = out + ".stdin-" + std::to_string(::getpid());
  std::FILE* f = std::fopen(spool.c_str(), "wb");
  if (!f) throw cannot_write();
  spool_ = path_ = spool;
  try {
    char buf[1 << 16];
    while (const std::size_t n = in.read_some(buf, sizeof buf))
      if (std::fwrite(buf, 1, n, f) != n) throw cannot_write();
    throw_if_interrupted();
    const int closed = std::fclose(f);
    f = nullptr;
    if (closed != 0) throw cannot_write();
  } catch (...) {
    // The destructor does not run for a constructor that throws: the copy goes here.
    if (f) std::fclose(f);
    ::unlink(spool_.c_str());
    throw;
  }
}

SpooledInput::~SpooledInput() {
  if (!spool_.empty()) ::unlink(spool_.c_str());
}

void add_input_name(CLI::App* app, std::string* name) {
  app->add_option("--input-name", *name, "What the scan is called in errors and outputs, its extension the format (for a scan read from '-', stdin: dermis batch feeds archive members so)");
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
          {"record_encoding", h.record_encoding == kSkinEncodingFloat32  ? "float32-planes"
                              : h.record_encoding == kSkinEncodingLossless ? "lossless"
                              : h.record_encoding == kSkinEncodingGrid     ? "tolerance-grid"
                              : h.record_encoding == kSkinEncodingMesh     ? "tolerance-draco-mesh"
                              : h.record_encoding == kSkinEncodingPositions ? (h.tolerance > 0 ? "tolerance-positions" : "lossless-positions")
                                                                           : "unknown"},
          {"tolerance", h.record_encoding == kSkinEncodingGrid
                            ? json{{"relative", h.tolerance_relative}, {"absolute", h.tolerance}, {"uv_steps", h.grid.uv_steps}, {"d_step", h.grid.d_step}}
                        : h.record_encoding == kSkinEncodingMesh || (h.record_encoding == kSkinEncodingPositions && h.tolerance > 0)
                            ? json{{"relative", h.tolerance_relative}, {"absolute", h.tolerance}}
                            : json(nullptr)},
          {"order", h.order == VertexOrder::kReordered ? "reordered" : "file"},
          {"subdivide_levels", h.params.subdivide_levels},
          {"normals", to_string(h.params.normals)},
          {"direction", to_string(h.params.direction)},
          {"unmapped", to_string(h.params.unmapped)},
          {"fallback", to_string(h.params.fallback)},
          {"fallback_after", h.params.fallback == FallbackPolicy::kNearest ? json(h.params.fallback_after) : json(nullptr)},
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

NormalWeighting parse_normals(const std::string& s) { return s == "angle" ? NormalWeighting::kAngle : NormalWeighting::kEqual; }
Direction parse_direction(const std::string& s) { return s == "exact" ? Direction::kExact : Direction::kThesis; }

void add_unmapped(CLI::App* app, ReconstructSettings::Unmapped* course) {
  static const std::map<std::string, ReconstructSettings::Unmapped> kNames = {{"remove", ReconstructSettings::Unmapped::kRemove},
                                                                               {"rbf", ReconstructSettings::Unmapped::kRbf}};
  app->add_option("--unmapped", *course,
                  "Vertices the capture left unmapped (parameterize --fallback none): remove (thesis 4.4, first course: they and their "
                  "triangles are dropped) or rbf (its second course: each filled by RBF networks over its mapped neighbours in the scan)")
      ->transform(CLI::Transformer(kNames).description(""))
      ->check(CLI::Validator([](std::string& v) -> std::string {
                return v == "0" || v == "1" ? std::string() : "must be remove or rbf, not '" + v + "'";
              }, ""))
      ->type_name("remove|rbf")
      ->default_str("remove");
}

json unmapped_json(const ReconstructReport& r, ReconstructSettings::Unmapped course) {
  json j = {{"course", course == ReconstructSettings::Unmapped::kRbf ? "rbf" : "remove"}};
  if (course == ReconstructSettings::Unmapped::kRbf)
    j.update({{"holes_recorded", r.holes_recorded}, {"fill_radius", r.fill_radius}, {"filled", r.holes_filled},
              {"filled_by_inverse_distance", r.holes_inverse_distance}, {"not_filled_no_neighbour", r.holes_unfilled}});
  return j;
}

std::string unmapped_text(const ReconstructReport& r, ReconstructSettings::Unmapped course) {
  const std::uint64_t unmapped = r.header.scan_vertices - r.header.mapped_vertices;
  if (course != ReconstructSettings::Unmapped::kRbf || unmapped == 0) return "";
  if (!r.holes_recorded)
    return "note: the skin records no neighbourhoods for its " + std::to_string(unmapped) +
           " unmapped vertices (captured before skin 1.3 or with --fill-radius 0): they were removed\n";
  return "RBF fill (4.4): " + std::to_string(r.holes_filled) + " of " + std::to_string(unmapped) + " unmapped vertices filled" +
         (r.holes_unfilled ? ", " + std::to_string(r.holes_unfilled) + " not (no mapped neighbour within " + format_number("%.4g", r.fill_radius) + ")"
                           : std::string()) +
         "\n";
}

}  // namespace dermis::cli

// What the program's verbs share: the verb table's entry, the flags every verb has, output
// checks, JSON emission, and the JSON blocks more than one verb prints. Exit codes are main's.
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <functional>
#include <initializer_list>
#include <vector>
#include <string>

#include "engine/skin/reconstruct.hpp"
#include "formats/skin.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mesh_stats.hpp"
#include "kernels/metrics.hpp"
#include "kernels/normals.hpp"

namespace dermis::cli {

using json = nlohmann::ordered_json;

// Exit code of a run that finished but captured or rebuilt less of the scan than --min-coverage.
constexpr int kExitLowCoverage = 6;

// Prints on stderr why `coverage` (0..1) is below `minimum` and returns kExitLowCoverage, or 0.
int coverage_verdict(const char* what, double coverage, double minimum);
// The same for a capture whose nearest fallback mapped what the searches did not: `searched`,
// the fraction the expanded-box searches mapped, must reach `minimum` (a control misplaced over
// the scan leaves most vertices to the fallback).
int searched_coverage_verdict(double searched, double coverage, double minimum);
void add_min_coverage(CLI::App* app, double* minimum);
// Validators that, unlike CLI::Range, refuse NaN and infinities.
CLI::Validator finite_positive();
CLI::Validator finite_in(double lo, double hi);
// "512M", "2G", "65536", "1.5G": bytes (K, M, G, T: powers of 1024); SettingsError naming `flag` otherwise.
std::uint64_t parse_bytes(const char* flag, const std::string& text);

// Flags of every verb.
struct Common {
  bool json = false;
  bool quiet = false;
  int threads = 0;
};

// A verb adds its options to `app` (bound to settings it owns) and returns what runs it: the
// exit code, or an exception for main to turn into one.
using Run = std::function<int()>;
struct Verb {
  const char* name;
  const char* summary;
  Run (*attach)(CLI::App* app, Common& common);
};

void add_common(CLI::App* app, Common& c);
// The human summary on stdout (unless --quiet), then the JSON object as the last line (--json).
void emit(const Common& c, const json& j, const std::string& human);
int thread_count();
// Refuses (WriteError) to write `out` over one of the inputs, or (`file`) into a folder that
// does not exist. Removes, with a note on stderr, the OUT.part-PID left beside it by a process
// that no longer runs (a SIGKILL, a power cut).
void check_output(const std::string& out, const std::vector<std::string>& inputs, bool file = true);

// check_output, then the checks of a verb that writes a folder: a name ending like a file
// (x.ply, x.skin, x.json...) is refused (SettingsError, exit 2: the user meant a file), and so is
// a regular file of that name (WriteError, exit 4), a folder that is or holds one of the inputs
// (it is replaced whole when the output commits; WriteError), and a folder whose parent does not
// exist (WriteError, as for a file: the output is created, its folder is not). The last two only
// for a folder `replaced_whole` (staged, then renamed over); a folder written into (report's
// --images) is created with its parents.
// `flag` and `contents` ("meshes, skins and a manifest.json") name the option and what it holds.
void check_folder_output(const std::string& out, const std::vector<std::string>& inputs, const char* flag = "-o",
                         const char* contents = "meshes, skins and a manifest.json", bool replaced_whole = true);

// check_output, then check_mesh_output: the checks of a verb that writes a mesh.
void check_mesh_verb_output(const std::string& out, const std::vector<std::string>& inputs);

// Refuses (SettingsError, exit 2) an output name that does not end in `extension` (".png").
void require_extension(const std::string& path, const char* extension, const char* what);

// The scan of a verb that reads it whole: from `path`, or with `name` (--input-name) from `path`
// ("-": stdin, which batch feeds an archive member through) under that name: errors name it and
// its extension gives the format. Validated (formats/mesh_io.hpp).
TriangleMesh read_scan_input(const std::string& path, const std::string& name);
void add_input_name(CLI::App* app, std::string* name);

// A skin given as '-' (stdin) or a pipe is read more than once by a rebuild: it is copied, as it
// streams, into OUT.stdin-PID beside the output `out` (removed when this goes, on an error or an
// interrupt too; a killed run's copy is removed by the next run's check of OUT, as OUT.part-PID
// files are), and path() names that copy. A regular file is used in place.
class SpooledInput {
 public:
  SpooledInput(const std::string& path, const std::string& out);
  ~SpooledInput();
  SpooledInput(const SpooledInput&) = delete;
  SpooledInput& operator=(const SpooledInput&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_, spool_;
};

json stats_json(const DistanceStats& s, double diag);
json mesh_stats_json(const MeshStats& s);
json header_json(const SkinHeader& h);

NormalWeighting parse_normals(const std::string& s);
Direction parse_direction(const std::string& s);
// --unmapped remove|rbf on every verb that rebuilds a scan (thesis 4.4's two courses), and its
// figures in the verb's JSON and text.
void add_unmapped(CLI::App* app, ReconstructSettings::Unmapped* course);
json unmapped_json(const ReconstructReport& r, ReconstructSettings::Unmapped course);
std::string unmapped_text(const ReconstructReport& r, ReconstructSettings::Unmapped course);

}  // namespace dermis::cli

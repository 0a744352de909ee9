// Shared helpers of the tests: paths, temporary folders, running the CLI.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/face/hierarchy.hpp"
#include "engine/skin/parameterize.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mapping.hpp"

namespace dermis::test {

std::string shared_scan(const std::string& name);  // ../shared/data/scans/<name>.ply
std::string test_data(const std::string& rel);     // tests/data/<rel>
std::string shared_landmarks(const std::string& scan);  // ../shared/data/landmarks/<scan>.csv
std::string generic_mesh();                         // the MediaPipe canonical face
std::string generic_features();                     // its 68 feature points

// A fresh directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  std::string path(const std::string& name) const { return dir_ + "/" + name; }
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
};

struct RunResult {
  int exit_code = -1;
  std::string out, err;
  long peak_rss_kb = -1;  // run_dermis_measured only
};
// Runs the dermis binary with the given arguments (no shell), capturing stdout and stderr.
RunResult run_dermis(const std::vector<std::string>& args);
// The same through /usr/bin/time (Debian's `time`, which scripts/setup.sh installs), for the
// program's own peak RSS: a child spawned by this (large) test process would carry the test's
// high-water mark in its rusage, a grandchild forked by `time` does not.
RunResult run_dermis_measured(const std::vector<std::string>& args);
// The JSON object a verb prints as its last line with --json (trailing newlines skipped).
nlohmann::json last_json(const std::string& out);
inline nlohmann::json last_json(const RunResult& r) { return last_json(r.out); }

std::string read_file(const std::string& path);
void write_file(const std::string& path, const std::string& bytes);
bool exists(const std::string& path);

// Hierarchy settings for a scan and its landmarks with the generic face (defaults otherwise).
HierarchySettings face_hierarchy(const std::string& scan_path, const std::string& landmarks_path, const std::string& out_dir);

// A small scan-like mesh: an open, curved height field with detail.
TriangleMesh small_scan(std::size_t triangles);
// small_scan(3000) and its control simplified to `control_triangles`, written into `dir` as
// scan.ply and control.ply (the scan also into *scan when given); settings that capture them
// into dir/x.skin (defaults otherwise).
ParameterizeSettings small_case(const std::string& dir, std::size_t control_triangles, TriangleMesh* scan = nullptr);

// Two records the same to the bit.
bool same_bits(const MappingRecord& a, const MappingRecord& b);
// The InputError a skin's bytes get when every chunk is read ("" when none).
std::string skin_error(const std::string& bytes);
// The records of a skin's vertex chunks, in order (none for a skin of one MESH chunk).
std::vector<MappingRecord> skin_records(const std::string& path);
// The scan triangles of a skin of TRIS chunks, in order (3 indices each).
std::vector<VertexIndex> skin_triangles(const std::string& path);

}  // namespace dermis::test

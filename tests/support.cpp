// Test helpers: temporary folders, running the dermis binary, shared meshes.
#include "support.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

#include "engine/mesh/generate.hpp"
#include "engine/mesh/simplify.hpp"
#include "formats/error.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"

extern char** environ;

namespace dermis::test {

std::string shared_scan(const std::string& name) { return std::string(DERMIS_SHARED_DATA) + "/scans/" + name + ".ply"; }
std::string test_data(const std::string& rel) { return std::string(DERMIS_TEST_DATA) + "/" + rel; }
std::string shared_landmarks(const std::string& scan) { return std::string(DERMIS_SHARED_DATA) + "/landmarks/" + scan + ".csv"; }
std::string generic_mesh() { return std::string(DERMIS_SHARED_DATA) + "/generic/mediapipe_canonical_face.ply"; }
std::string generic_features() { return std::string(DERMIS_SHARED_DATA) + "/generic/mediapipe_canonical_face.features.csv"; }

TempDir::TempDir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "dermis-test-XXXXXX").string();
  if (!::mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
  dir_ = tmpl;
}
TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}
bool exists(const std::string& path) { return std::filesystem::exists(path); }

namespace {
RunResult run_program(const std::string& program, const std::vector<std::string>& args) {
  TempDir io;
  const std::string out = io.path("stdout"), err = io.path("stderr");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  std::vector<std::string> all = {program};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid;
  RunResult r;
  if (posix_spawn(&pid, program.c_str(), &fa, nullptr, argv.data(), environ) != 0) throw std::runtime_error("spawn failed: " + program);
  posix_spawn_file_actions_destroy(&fa);
  int status = 0;
  waitpid(pid, &status, 0);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  r.out = read_file(out);
  r.err = read_file(err);
  return r;
}
}  // namespace

RunResult run_dermis(const std::vector<std::string>& args) { return run_program(DERMIS_BINARY, args); }

RunResult run_dermis_measured(const std::vector<std::string>& args) {
  if (!exists("/usr/bin/time")) throw std::runtime_error("/usr/bin/time is missing (Debian package time; scripts/setup.sh installs it)");
  TempDir t;
  std::vector<std::string> all = {"-f", "%M", "-o", t.path("rss"), DERMIS_BINARY};
  all.insert(all.end(), args.begin(), args.end());
  RunResult r = run_program("/usr/bin/time", all);
  // time exits with the program's status; its file ends with the figure (after a line saying
  // "Command exited with non-zero status N" when there is one).
  std::string text = read_file(t.path("rss"));
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  r.peak_rss_kb = std::stol(text.substr(text.find_last_of('\n') + 1));
  return r;
}

HierarchySettings face_hierarchy(const std::string& scan_path, const std::string& landmarks_path, const std::string& out_dir) {
  HierarchySettings s;
  s.scan_path = scan_path;
  s.landmarks_path = landmarks_path;
  s.generic_path = generic_mesh();
  s.features_path = generic_features();
  s.out_dir = out_dir;
  return s;
}

TriangleMesh small_scan(std::size_t triangles) { return generate_scan_like(triangles, 7); }

bool same_bits(const MappingRecord& a, const MappingRecord& b) {
  return a.triangle == b.triangle && std::memcmp(&a.u, &b.u, 4) == 0 && std::memcmp(&a.v, &b.v, 4) == 0 && std::memcmp(&a.d, &b.d, 4) == 0;
}

std::string skin_error(const std::string& bytes) {
  try {
    SkinReader r(ByteSource::from_bytes("test.skin", bytes));
    SkinChunk c;
    while (r.next(&c)) {
    }
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::vector<MappingRecord> skin_records(const std::string& path) {
  std::vector<MappingRecord> out;
  SkinReader r = SkinReader::open(path);
  SkinChunk c;
  while (r.next(&c))
    if (c.type == SkinChunk::Type::kVertices) out.insert(out.end(), c.records.begin(), c.records.end());
  return out;
}

std::vector<VertexIndex> skin_triangles(const std::string& path) {
  std::vector<VertexIndex> out;
  SkinReader r = SkinReader::open(path);
  SkinChunk c;
  while (r.next(&c))
    if (c.type == SkinChunk::Type::kTriangles) out.insert(out.end(), c.triangles.begin(), c.triangles.end());
  return out;
}

nlohmann::json last_json(const std::string& out) {
  const std::size_t end = out.find_last_not_of('\n');
  if (end == std::string::npos) throw std::runtime_error("no output, so no JSON line");
  const std::size_t start = out.rfind('\n', end);
  const std::size_t from = start == std::string::npos ? 0 : start + 1;
  return nlohmann::json::parse(out.substr(from, end + 1 - from));
}

ParameterizeSettings small_case(const std::string& dir, std::size_t control_triangles, TriangleMesh* scan) {
  const TriangleMesh s = small_scan(3000);
  if (scan) *scan = s;
  write_ply(dir + "/scan.ply", s);
  SimplifySettings ss;
  ss.target_triangles = control_triangles;
  write_ply(dir + "/control.ply", simplify_mesh(s, ss));
  ParameterizeSettings ps;
  ps.scan_path = dir + "/scan.ply";
  ps.control_path = dir + "/control.ply";
  ps.output_path = dir + "/x.skin";
  return ps;
}

}  // namespace dermis::test

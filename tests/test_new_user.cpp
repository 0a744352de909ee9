// What a new user runs into (issue 16), through the dermis program itself: interrupts, simplify
// targets, outputs by extension, controls in any format, --min-coverage, unreferenced vertices,
// hierarchy folders, reports, preview cameras.
#include <catch2/catch.hpp>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "support.hpp"

extern char** environ;

using namespace dermis;
using namespace dermis::test;
using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

const std::string kSmallScan = test_data("golden/small_scan.ply");        // 594 vertices, 1092 triangles, open
const std::string kSmallControl = test_data("golden/small_control.ply");  // 75 vertices, 125 triangles

json last_json(const RunResult& r) {
  const std::size_t end = r.out.find_last_not_of('\n');
  REQUIRE(end != std::string::npos);
  const std::size_t start = r.out.rfind('\n', end);
  return json::parse(r.out.substr(start == std::string::npos ? 0 : start + 1, end + 1));
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

// Nothing named NAME.part-* or NAME.old-* (a staging file or folder) in `dir`.
bool no_staging_left(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (contains(n, ".part-") || contains(n, ".old-")) return false;
  }
  return true;
}

// A started dermis whose stdout and stderr go to files.
struct Child {
  pid_t pid = -1;
  TempDir io;
};

// Starts dermis; with `block_signals`, SIGINT and SIGTERM are blocked in the child from the start
// (they stay pending until the program unblocks them after installing its handlers).
void start_dermis(Child* c, const std::vector<std::string>& args, bool block_signals) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, c->io.path("stdout").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, c->io.path("stderr").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  posix_spawnattr_setsigdefault(&attr, &sigs);  // not ignored, whatever the test runner does
  short flags = POSIX_SPAWN_SETSIGDEF;
  if (block_signals) {
    posix_spawnattr_setsigmask(&attr, &sigs);
    flags |= POSIX_SPAWN_SETSIGMASK;
  }
  posix_spawnattr_setflags(&attr, flags);
  std::vector<std::string> all = {DERMIS_BINARY};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int rc = posix_spawn(&c->pid, DERMIS_BINARY, &fa, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  REQUIRE(rc == 0);
}

// Waits for the child: its exit code, or minus the signal that killed it (never confused with
// an exit code of 128 + N).
RunResult wait_dermis(Child* c) {
  int status = 0;
  REQUIRE(waitpid(c->pid, &status, 0) == c->pid);
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  r.out = read_file(c->io.path("stdout"));
  r.err = read_file(c->io.path("stderr"));
  return r;
}

// Runs dermis with `sig` sent before it could do anything: the interrupt is requested from the
// start, deterministically, whatever the verb's speed.
RunResult run_signalled_from_start(const std::vector<std::string>& args, int sig) {
  Child c;
  start_dermis(&c, args, true);
  ::kill(c.pid, sig);
  return wait_dermis(&c);
}

TriangleMesh load(const std::string& path) { return read_mesh(path); }

// Whether two meshes have the same triangles, corner for corner, in order: true of two files of
// the same triangles whatever their vertex numbering (STL has none of its own).
bool same_triangles(const TriangleMesh& a, const TriangleMesh& b) {
  if (a.triangles.size() != b.triangles.size()) return false;
  for (std::size_t c = 0; c < a.triangles.size(); ++c)
    for (int k = 0; k < 3; ++k)
      if (a.xyz[3 * std::size_t(a.triangles[c]) + k] != b.xyz[3 * std::size_t(b.triangles[c]) + k]) return false;
  return true;
}

double max_abs_difference(const Buffer<float>& a, const Buffer<float>& b) {
  REQUIRE(a.size() == b.size());
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::fabs(double(a[i]) - double(b[i])));
  return worst;
}

double diagonal(const TriangleMesh& m) { return bounding_box(m.xyz).diagonal(); }

json info_of(const std::string& path) {
  const RunResult r = run_dermis({"info", path, "--json"});
  REQUIRE(r.exit_code == 0);
  return last_json(r);
}

std::string ict(const std::string& who) { return shared_scan("ict_face_" + who); }
std::string ict_landmarks(const std::string& who) { return shared_landmarks("ict_face_" + who); }

// ict_face_identity001 simplified to 1,000 triangles and moved by a third of the face's width:
// another person's control, badly placed, for ict_face_identity000's scan (covers ~59 % of it).
std::string misplaced_control(const TempDir& t) {
  const std::string c = t.path("identity001_control.ply"), moved = t.path("identity001_moved.ply");
  REQUIRE(run_dermis({"simplify", ict("identity001"), "--triangles", "1000", "-o", c, "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"transform", c, "--translate", "12", "0", "0", "-o", moved, "-q"}).exit_code == 0);
  return moved;
}

}  // namespace

TEST_CASE("new user: Ctrl-C stops every verb with exit 130, no output and no .part file", "[newuser][interrupt]") {
  TempDir t;
  const std::string scan = ict("identity000"), lm = ict_landmarks("identity000");
  // Inputs made beforehand, without interrupts.
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("small.skin"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"transform", kSmallControl, "--scale", "1.01", "-o", t.path("moved.ply"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"detail", t.path("moved.ply"), kSmallControl, "-o", t.path("moved.detail"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"fit", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "-o",
                      t.path("feature_based.ply"), "-q"})
              .exit_code == 0);
  fs::create_directory(t.path("meshes"));
  REQUIRE(run_dermis({"transform", kSmallControl, "-o", t.path("meshes/control.ply"), "-q"}).exit_code == 0);

  const std::string o = t.path("out");
  fs::create_directory(o);
  const std::vector<std::vector<std::string>> runs = {
      {"simplify", kSmallScan, "--triangles", "200", "-o", o + "/simplified.ply"},
      {"subdivide", kSmallControl, "--levels", "1", "-o", o + "/subdivided.ply"},
      {"transform", kSmallControl, "--scale", "2", "-o", o + "/transformed.ply"},
      {"compare", kSmallScan, kSmallControl},
      {"preview", kSmallControl, "--size", "200x150", "-o", o + "/preview.png"},
      {"info", kSmallScan},
      {"generate", "--triangles", "2000", "-o", o + "/generated.ply"},
      {"parameterize", kSmallScan, "--control", kSmallControl, "-o", o + "/scan.skin"},
      {"reconstruct", t.path("small.skin"), "--control", kSmallControl, "-o", o + "/rebuilt.ply"},
      {"detail", t.path("moved.ply"), kSmallControl, "-o", o + "/d.detail"},
      {"recompose", kSmallControl, t.path("moved.detail"), "-o", o + "/recomposed.ply"},
      {"fit", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "-o", o + "/fb.ply"},
      {"refine", t.path("feature_based.ply"), "--scan", scan, "--landmarks", lm, "-o", o + "/refined.ply"},
      {"landmarks", scan, "--generic", generic_mesh(), "--features", generic_features(), "-o", o + "/landmarks.csv"},
      {"report", t.path("meshes"), "-o", o + "/report.html"},
      {"hierarchy", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "--no-skins", "-o",
       o + "/hierarchy"},
  };
  for (const auto& args : runs) {
    INFO("dermis " + args[0]);
    const RunResult r = run_signalled_from_start(args, SIGINT);
    CHECK(r.exit_code == 130);
    CHECK(contains(r.err, "interrupted"));
    // Nothing at all in the output folder: no output, no NAME.part-PID, no half hierarchy.
    CHECK(fs::is_empty(o));
    fs::remove_all(o);
    fs::create_directory(o);
  }
}

TEST_CASE("new user: SIGTERM stops a verb with exit 143 (128 + 15) and no output", "[newuser][interrupt]") {
  TempDir t;
  const RunResult r = run_signalled_from_start({"subdivide", kSmallControl, "--levels", "1", "-o", t.path("sub.ply")}, SIGTERM);
  CHECK(r.exit_code == 143);
  CHECK_FALSE(exists(t.path("sub.ply")));
  CHECK(no_staging_left(t.dir()));
}

TEST_CASE("new user: Ctrl-C half a second into generating a 20M-triangle scan exits 130 and leaves no file", "[newuser][interrupt]") {
  TempDir t;
  Child c;
  start_dermis(&c, {"generate", "--triangles", "20000000", "-o", t.path("big.ply")}, false);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ::kill(c.pid, SIGINT);
  const RunResult r = wait_dermis(&c);
  CHECK(r.exit_code == 130);  // not killed by the signal (-2): the program's handler had it
  CHECK_FALSE(exists(t.path("big.ply")));
  CHECK(no_staging_left(t.dir()));
}

TEST_CASE("new user: simplify --triangles above the input's count copies the input, with its border extension", "[newuser][simplify]") {
  TempDir t;
  const TriangleMesh in = load(kSmallScan);
  REQUIRE(in.triangle_count() == 1092);

  RunResult r = run_dermis({"simplify", kSmallScan, "--triangles", "5000", "--border-extension", "0", "-o", t.path("copy.ply"), "--json"});
  REQUIRE(r.exit_code == 0);  // was an abort (134)
  const TriangleMesh copy = load(t.path("copy.ply"));
  CHECK(copy.triangle_count() == in.triangle_count());
  CHECK(same_triangles(copy, in));  // the very triangles, in order

  r = run_dermis({"simplify", kSmallScan, "--triangles", "5000", "-o", t.path("extended.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  const json j = last_json(r);
  const TriangleMesh ext = load(t.path("extended.ply"));
  const std::size_t border = j["border_triangles"].get<std::size_t>();
  CHECK(border == 2 * info_of(kSmallScan)["stats"]["boundary_edges"].get<std::size_t>());  // one ring: two per boundary edge
  CHECK(ext.triangle_count() == in.triangle_count() + border);
  CHECK(j["output_triangles"].get<std::size_t>() == ext.triangle_count());
}

TEST_CASE("new user: simplify --triangles N gives at most N triangles, border extension included, and close to N", "[newuser][simplify]") {
  TempDir t;
  struct Case {
    std::string scan;
    std::size_t target;
  };
  // The open scans' controls get a border ring, counted in N; igea is closed (no ring: a guard
  // that the count still holds without one).
  for (const Case& c : {Case{shared_scan("igea"), 5000}, Case{shared_scan("facefuns_hires_avg_f36"), 2000},
                        Case{ict("identity000"), 1000}, Case{kSmallScan, 500}}) {
    INFO(c.scan << " --triangles " << c.target);
    const RunResult r = run_dermis({"simplify", c.scan, "--triangles", std::to_string(c.target), "-o", t.path("c.ply"), "--json"});
    REQUIRE(r.exit_code == 0);
    const std::size_t n = load(t.path("c.ply")).triangle_count();
    CHECK(n <= c.target);
    CHECK(n >= c.target * 9 / 10);
    CHECK(last_json(r)["output_triangles"].get<std::size_t>() == n);
  }
}

TEST_CASE("new user: simplify refuses --triangles with --fraction, and --triangles 0, with exit 2", "[newuser][simplify]") {
  TempDir t;
  RunResult r = run_dermis({"simplify", kSmallScan, "--triangles", "100", "--fraction", "0.1", "-o", t.path("c.ply")});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "--triangles"));
  CHECK(contains(r.err, "--fraction"));
  CHECK_FALSE(exists(t.path("c.ply")));

  r = run_dermis({"simplify", kSmallScan, "--triangles", "0", "-o", t.path("c.ply")});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "--triangles"));
  CHECK(contains(r.err, "range"));  // says what is wrong with 0, not "give --triangles or --fraction"
  CHECK_FALSE(contains(r.err, "give --triangles"));
  CHECK_FALSE(exists(t.path("c.ply")));
}

TEST_CASE("new user: -o x.obj, x.stl, x.drc write that format, the same triangles as x.ply", "[newuser][formats]") {
  TempDir t;
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "--subdivide-control", "1", "-o", t.path("s.skin"), "-q"})
              .exit_code == 0);
  const auto same_as = [&](const std::string& path, const TriangleMesh& ref) {
    INFO(path);
    TriangleMesh m;
    CHECK_NOTHROW(m = load(path));  // read by its extension: PLY bytes named .obj do not parse
    CHECK(m.triangle_count() == ref.triangle_count());
    CHECK(same_triangles(m, ref));
  };

  REQUIRE(run_dermis({"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", t.path("rebuilt.ply"), "-q"}).exit_code == 0);
  const TriangleMesh rebuilt = load(t.path("rebuilt.ply"));
  CHECK(rebuilt.triangle_count() == 1092);
  for (const char* ext : {"obj", "stl", "drc"}) {
    const std::string out = t.path(std::string("rebuilt.") + ext);
    INFO(out);
    CHECK(run_dermis({"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", out, "-q"}).exit_code == 0);
    same_as(out, rebuilt);
  }
  CHECK(read_file(t.path("rebuilt.obj")).rfind("ply", 0) != 0);  // not PLY bytes under an .obj name

  for (const std::vector<std::string>& verb : {std::vector<std::string>{"subdivide", kSmallControl, "--levels", "1"},
                                               std::vector<std::string>{"transform", kSmallControl, "--scale", "2"},
                                               std::vector<std::string>{"generate", "--triangles", "2000"}}) {
    INFO("dermis " + verb[0]);
    std::vector<std::string> ply = verb, stl = verb;
    ply.insert(ply.end(), {"-o", t.path(verb[0] + ".ply"), "-q"});
    stl.insert(stl.end(), {"-o", t.path(verb[0] + ".stl"), "-q"});
    REQUIRE(run_dermis(ply).exit_code == 0);
    CHECK(run_dermis(stl).exit_code == 0);
    same_as(t.path(verb[0] + ".stl"), load(t.path(verb[0] + ".ply")));
  }

  const std::string scan = ict("identity000"), lm = ict_landmarks("identity000");
  REQUIRE(run_dermis({"fit", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "-o", t.path("fb.ply"), "-q"})
              .exit_code == 0);
  CHECK(run_dermis({"fit", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "-o", t.path("fb.obj"), "-q"})
            .exit_code == 0);
  same_as(t.path("fb.obj"), load(t.path("fb.ply")));
}

TEST_CASE("new user: an output name with an extension dermis cannot write exits 2 and writes nothing", "[newuser][formats]") {
  TempDir t;
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("s.skin"), "-q"}).exit_code == 0);
  const std::vector<std::vector<std::string>> runs = {
      {"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", t.path("rebuilt.xyz")},
      {"transform", kSmallControl, "--scale", "2", "-o", t.path("moved.xyz")},
      {"subdivide", kSmallControl, "--levels", "1", "-o", t.path("subdivided")},
      {"preview", kSmallControl, "--size", "200x150", "-o", t.path("picture.jpg")},
      {"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("skin.ply")},
      {"detail", kSmallControl, kSmallControl, "-o", t.path("detail.ply")},
  };
  for (const auto& args : runs) {
    INFO("dermis " + args[0] + " -o " + args.back());
    const RunResult r = run_dermis(args);
    CHECK(r.exit_code == 2);
    CHECK(contains(r.err, fs::path(args.back()).filename().string()));
    CHECK_FALSE(exists(args.back()));
    CHECK(no_staging_left(t.dir()));
  }
}

TEST_CASE("new user: a control saved as .drc, .obj or .stl still matches its skin and rebuilds the same mesh", "[newuser][formats]") {
  TempDir t;
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "--subdivide-control", "1", "-o", t.path("s.skin"), "-q"})
              .exit_code == 0);
  REQUIRE(run_dermis({"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", t.path("on_ply.ply"), "-q"}).exit_code == 0);
  const TriangleMesh ref = load(t.path("on_ply.ply"));
  // .obj always kept the vertices and faces in order; .drc was quantized and renumbered, and
  // .stl could not be written.
  for (const char* ext : {"drc", "obj", "stl"}) {
    INFO("control ." << ext);
    const std::string control = t.path(std::string("control.") + ext), out = t.path(std::string("on_") + ext + ".ply");
    REQUIRE(run_dermis({"transform", kSmallControl, "-o", control, "-q"}).exit_code == 0);  // no change: a format conversion
    const RunResult r = run_dermis({"reconstruct", t.path("s.skin"), "--control", control, "-o", out, "-q"});
    CHECK(r.exit_code == 0);
    INFO(r.err);
    if (r.exit_code != 0) continue;
    const TriangleMesh m = load(out);
    REQUIRE(m.vertex_count() == ref.vertex_count());
    CHECK((m.triangles == ref.triangles));  // the scan's own numbering, whatever the control's
    if (std::string(ext) == "stl")
      CHECK(max_abs_difference(m.xyz, ref.xyz) <= 1e-6 * diagonal(ref));
    else
      CHECK((m.xyz == ref.xyz));
  }
}

TEST_CASE("new user: a skin or rebuild below --min-coverage exits 6, says why, and still prints its JSON", "[newuser][coverage]") {
  TempDir t;
  const std::string control = misplaced_control(t), scan = ict("identity000");
  RunResult r = run_dermis({"parameterize", scan, "--control", control, "-o", t.path("s.skin"), "--json"});
  CHECK(r.exit_code == 6);
  const json j = last_json(r);
  CHECK(j["coverage"].get<double>() < 0.99);
  CHECK(j["coverage"].get<double>() > 0.3);
  CHECK(contains(r.err, "--min-coverage"));
  CHECK(exists(t.path("s.skin")));  // the outputs are kept

  r = run_dermis({"parameterize", scan, "--control", control, "-o", t.path("s0.skin"), "--min-coverage", "0", "-q"});
  CHECK(r.exit_code == 0);

  r = run_dermis({"reconstruct", t.path("s.skin"), "--control", control, "-o", t.path("r.ply"), "--json"});
  CHECK(r.exit_code == 6);
  CHECK(last_json(r)["output_vertices"].get<double>() < 0.99 * 9409);
  CHECK(contains(r.err, "--min-coverage"));
  CHECK(exists(t.path("r.ply")));
  r = run_dermis({"reconstruct", t.path("s.skin"), "--control", control, "-o", t.path("r0.ply"), "--min-coverage", "0", "-q"});
  CHECK(r.exit_code == 0);

  // A control far away from the scan: nothing captured.
  REQUIRE(run_dermis({"transform", control, "--translate", "1000", "0", "0", "-o", t.path("far.ply"), "-q"}).exit_code == 0);
  r = run_dermis({"parameterize", scan, "--control", t.path("far.ply"), "-o", t.path("far.skin"), "--json"});
  CHECK(r.exit_code == 6);
  CHECK(last_json(r)["mapped_vertices"] == 0);
  CHECK(contains(r.err, "0.0000 %"));
}

TEST_CASE("new user: a rebuilt mesh has no unreferenced vertices", "[newuser][unreferenced]") {
  TempDir t;
  // Captures where some mapped vertices lose every triangle (a corner unmapped): a misplaced
  // control of another person, and a tight |d| threshold on the golden pair.
  struct Case {
    std::string name, scan, control;
    std::vector<std::string> extra;
  };
  const std::vector<Case> cases = {{"identity000 on a misplaced control", ict("identity000"), misplaced_control(t), {}},
                                   {"small scan, --max-d 0.01", kSmallScan, kSmallControl, {"--max-d", "0.01"}}};
  for (const Case& c : cases) {
    INFO(c.name);
    std::vector<std::string> args = {"parameterize", c.scan, "--control", c.control, "-o", t.path("s.skin"), "--json"};
    args.insert(args.end(), c.extra.begin(), c.extra.end());
    RunResult r = run_dermis(args);
    REQUIRE((r.exit_code == 0 || r.exit_code == 6));  // 6: below --min-coverage, which is not what is tested here
    REQUIRE(last_json(r)["unmapped_vertices"].get<long>() > 0);
    r = run_dermis({"reconstruct", t.path("s.skin"), "--control", c.control, "-o", t.path("r.ply"), "--json"});
    REQUIRE((r.exit_code == 0 || r.exit_code == 6));
    const json rec = last_json(r);
    const json info = info_of(t.path("r.ply"));
    CHECK(info["stats"]["unreferenced_vertices"] == 0);
    CHECK(info["stats"]["vertices"] == rec["output_vertices"]);
    CHECK(info["stats"]["triangles"] == rec["output_triangles"]);
  }
}

TEST_CASE("new user: compare ignores vertices in no triangle: a mesh is at distance 0 from itself", "[newuser][unreferenced]") {
  TempDir t;
  const std::string bunny = shared_scan("stanford_bunny_common3d");
  REQUIRE(info_of(bunny)["stats"]["unreferenced_vertices"] == 1113);
  RunResult r = run_dermis({"compare", bunny, bunny, "--json"});
  REQUIRE(r.exit_code == 0);
  json j = last_json(r);
  CHECK(j["a_to_b"]["max"].get<double>() == 0.0);
  CHECK(j["hausdorff"].get<double>() == 0.0);

  // The small scan with one vertex in no triangle, far away, numbered first: the same surface,
  // so every figure against another mesh is the scan's own, to the bit.
  const TriangleMesh in = load(kSmallScan);
  TriangleMesh m;
  m.xyz = {100.f, 100.f, 100.f};
  m.xyz.insert(m.xyz.end(), in.xyz.begin(), in.xyz.end());
  for (VertexIndex v : in.triangles) m.triangles.push_back(v + 1);
  write_ply(t.path("lonely.ply"), m);
  REQUIRE(info_of(t.path("lonely.ply"))["stats"]["unreferenced_vertices"] == 1);
  // Against the scan moved a little: every vertex at a distance of its own, none at 0.
  REQUIRE(run_dermis({"transform", kSmallScan, "--translate", "0", "0.05", "0.05", "-o", t.path("moved.ply"), "-q"}).exit_code == 0);
  r = run_dermis({"compare", t.path("lonely.ply"), t.path("moved.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  const json lonely = last_json(r);
  r = run_dermis({"compare", kSmallScan, t.path("moved.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  const json plain = last_json(r);
  for (const char* way : {"a_to_b", "b_to_a"})
    for (const char* figure : {"min", "max", "mean", "rms"}) {
      INFO(way << " " << figure);
      CHECK(lonely[way][figure].get<double>() == plain[way][figure].get<double>());
    }
}

TEST_CASE("new user: a hierarchy that fails leaves no folder; a rerun replaces the previous one whole", "[newuser][hierarchy]") {
  TempDir t;
  const std::string scan = ict("identity000");
  const std::vector<std::string> common = {"--generic", generic_mesh(), "--features", generic_features(), "--no-skins", "-q"};
  const auto hierarchy = [&](const std::string& landmarks, const std::string& out, std::vector<std::string> more = {}) {
    std::vector<std::string> a = {"hierarchy", scan, "--landmarks", landmarks, "-o", out};
    a.insert(a.end(), common.begin(), common.end());
    a.insert(a.end(), more.begin(), more.end());
    return run_dermis(a);
  };
  for (const char* bad : {"far_off_scan.csv", "too_few_points.csv", "nan_value.csv"}) {
    INFO(bad);
    const RunResult r = hierarchy(test_data(std::string("bad_landmarks/") + bad), t.path("OUT"));
    CHECK(r.exit_code == 3);
    CHECK(contains(r.err, bad));
    CHECK_FALSE(exists(t.path("OUT")));
    CHECK(no_staging_left(t.dir()));
  }

  const std::string out = t.path("H");
  REQUIRE(hierarchy(ict_landmarks("identity000"), out).exit_code == 0);
  REQUIRE(exists(out + "/manifest.json"));
  write_file(out + "/left_from_an_earlier_run.ply", read_file(kSmallControl));
  REQUIRE(hierarchy(ict_landmarks("identity000"), out, {"--border-rings", "2"}).exit_code == 0);
  CHECK_FALSE(exists(out + "/left_from_an_earlier_run.ply"));
  CHECK(json::parse(read_file(out + "/manifest.json"))["settings"]["border_rings"] == 2);
  CHECK(no_staging_left(t.dir()));
}

TEST_CASE("new user: report on an unfinished hierarchy folder exits 3 and says the manifest is missing", "[newuser][report]") {
  TempDir t;
  const std::string dir = t.path("H");
  fs::create_directory(dir);
  for (const char* name : {"feature_based.ply", "preliminary_low.ply", "low.ply"})
    REQUIRE(run_dermis({"transform", kSmallControl, "-o", dir + "/" + name, "-q"}).exit_code == 0);
  const RunResult r = run_dermis({"report", dir});
  CHECK(r.exit_code == 3);
  CHECK(contains(r.err, "manifest.json"));
  CHECK(contains(r.err, "hierarchy"));
  CHECK_FALSE(exists(dir + "/report.html"));
}

TEST_CASE("new user: report on a folder lists a mesh it cannot read and shows each skin's coverage", "[newuser][report]") {
  TempDir t;
  const std::string dir = t.path("results");
  fs::create_directory(dir);
  REQUIRE(run_dermis({"transform", kSmallControl, "-o", dir + "/control.ply", "-q"}).exit_code == 0);
  write_file(dir + "/broken.ply", read_file(test_data("bad/truncated_body.ply")));
  RunResult r = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "--max-d", "0.01", "-o", dir + "/scan.skin", "--json"});
  REQUIRE((r.exit_code == 0 || r.exit_code == 6));
  const json j = last_json(r);
  char coverage[32];
  std::snprintf(coverage, sizeof coverage, "%.4f", 100 * j["mapped_vertices"].get<double>() / j["subject_vertices"].get<double>());

  r = run_dermis({"report", dir, "--json"});
  CHECK(r.exit_code == 0);
  CHECK(exists(dir + "/report.html"));
  const std::string html = read_file(dir + "/report.html");
  CHECK(contains(html, "control.ply"));
  CHECK(contains(html, "broken.ply"));
  CHECK(contains(html, "could not be read"));
  CHECK(contains(html, "scan.skin"));
  INFO("coverage " << coverage);
  CHECK(contains(html, coverage));
}

TEST_CASE("new user: preview --camera inside the mesh's bounding box exits 2 naming --camera", "[newuser][preview]") {
  TempDir t;
  const Box3 box = bounding_box(load(kSmallControl).xyz);
  std::vector<std::string> args = {"preview", kSmallControl, "--size", "200x150", "-o", t.path("p.png"), "--camera"};
  for (int k = 0; k < 3; ++k) args.push_back(std::to_string(0.5 * (double(box.lo[k]) + box.hi[k])));
  const RunResult r = run_dermis(args);
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "--camera"));
  CHECK_FALSE(exists(t.path("p.png")));
}

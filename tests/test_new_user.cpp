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
#include <fstream>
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

TEST_CASE("new user: Ctrl-C while generating a 20M-triangle scan exits 130 and leaves no file", "[newuser][interrupt]") {
  TempDir t;
  Child c;
  start_dermis(&c, {"generate", "--triangles", "20000000", "-o", t.path("big.ply")}, false);
  // Interrupted once its output is being written (a fixed half second was not enough: on a warm
  // machine the 20M triangles are written in 0.5 s).
  bool writing = false;
  for (int i = 0; i < 3000 && !writing; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    writing = !no_staging_left(t.dir());
  }
  ::kill(c.pid, SIGINT);
  const RunResult r = wait_dermis(&c);
  REQUIRE(writing);
  INFO(r.out << r.err);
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
  // An empty name says so (it once read "-o: : a mesh is written ...").
  for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
           {"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", ""},
           {"parameterize", kSmallScan, "--control", kSmallControl, "-o", ""},
           {"subdivide", kSmallControl, "--levels", "1", "-o", ""}}) {
    INFO("dermis " + args[0] + " -o ''");
    const RunResult r = run_dermis(args);
    CHECK(r.exit_code == 2);
    CHECK(contains(r.err, "-o: an empty name"));
  }
  // stdout, and a folder of that name, are said as such (both read "the name has no extension").
  fs::create_directories(t.path("folder"));
  for (const char* out : {"-", "folder"}) {
    const std::string o = std::string(out) == "-" ? "-" : t.path(out);
    for (const std::vector<std::string>& args : std::vector<std::vector<std::string>>{
             {"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", o}, {"parameterize", kSmallScan, "--control", kSmallControl, "-o", o}}) {
      INFO("dermis " + args[0] + " -o " + o);
      const RunResult r = run_dermis(args);
      CHECK(r.exit_code == 2);
      CHECK(contains(r.err, std::string(out) == "-" ? "not to stdout" : "(that name is a folder)"));
    }
  }
  {  // an empty input name
    const RunResult r = run_dermis({"info", ""});
    CHECK(r.exit_code == 3);
    CHECK(contains(r.err, "(an empty file name): cannot open"));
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
  // By default the nearest fallback maps every vertex; the searches' share is what is checked.
  RunResult r = run_dermis({"parameterize", scan, "--control", control, "-o", t.path("f.skin"), "--json"});
  CHECK(r.exit_code == 6);
  json j = last_json(r);
  CHECK(j["coverage"].get<double>() == 1.0);
  CHECK(j["searched_coverage"].get<double>() < 0.99);
  CHECK(j["searched_coverage"].get<double>() > 0.3);
  CHECK(contains(r.err, "nearest fallback"));
  CHECK(contains(r.err, "--min-coverage"));
  // The thesis's holes.
  r = run_dermis({"parameterize", scan, "--control", control, "-o", t.path("s.skin"), "--fallback", "none", "--json"});
  CHECK(r.exit_code == 6);
  j = last_json(r);
  CHECK(j["coverage"].get<double>() < 0.99);
  CHECK(j["coverage"].get<double>() > 0.3);
  CHECK(contains(r.err, "--min-coverage"));
  CHECK(exists(t.path("s.skin")));  // the outputs are kept

  r = run_dermis({"parameterize", scan, "--control", control, "-o", t.path("s0.skin"), "--fallback", "none", "--min-coverage", "0", "-q"});
  CHECK(r.exit_code == 0);

  r = run_dermis({"reconstruct", t.path("s.skin"), "--control", control, "-o", t.path("r.ply"), "--json"});
  CHECK(r.exit_code == 6);
  CHECK(last_json(r)["output_vertices"].get<double>() < 0.99 * 9409);
  CHECK(contains(r.err, "--min-coverage"));
  CHECK(exists(t.path("r.ply")));
  r = run_dermis({"reconstruct", t.path("s.skin"), "--control", control, "-o", t.path("r0.ply"), "--min-coverage", "0", "-q"});
  CHECK(r.exit_code == 0);

  // A control far away from the scan: no search maps anything (the fallback maps every vertex,
  // far off its triangle, and the verdict says so); without the fallback nothing is captured.
  REQUIRE(run_dermis({"transform", control, "--translate", "1000", "0", "0", "-o", t.path("far.ply"), "-q"}).exit_code == 0);
  r = run_dermis({"parameterize", scan, "--control", t.path("far.ply"), "-o", t.path("far.skin"), "--json"});
  CHECK(r.exit_code == 6);
  CHECK(last_json(r)["searched_coverage"] == 0);
  CHECK(contains(r.err, "map 0.0000 %"));
  r = run_dermis({"parameterize", scan, "--control", t.path("far.ply"), "-o", t.path("far0.skin"), "--fallback", "none", "--json"});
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
  const std::vector<Case> cases = {{"identity000 on a misplaced control", ict("identity000"), misplaced_control(t), {"--fallback", "none"}},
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

TEST_CASE("new user: a hierarchy that fails leaves no folder - a rerun replaces the previous one whole", "[newuser][hierarchy]") {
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
  // --images: each picture of the page also as a PNG file, in page order.
  r = run_dermis({"report", dir, "-o", t.path("r2.html"), "--images", t.path("pictures"), "--json"});
  CHECK(r.exit_code == 0);
  const json rj = last_json(r);
  REQUIRE(rj["images"].get<int>() > 0);
  REQUIRE(rj["image_files"].size() == rj["images"].get<std::size_t>());
  for (const auto& f : rj["image_files"]) {
    const std::string bytes = read_file(f.get<std::string>());
    CHECK(bytes.size() > 1000);
    CHECK(bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0);
    CHECK(contains(read_file(t.path("r2.html")), "data:image/png;base64,"));
  }
  CHECK(fs::path(rj["image_files"][0].get<std::string>()).filename().string().compare(0, 3, "01_") == 0);
  // A page whose folder does not exist is refused before any rendering, and no PNG is left.
  r = run_dermis({"report", dir, "-o", t.path("no/such/r3.html"), "--images", t.path("pictures3")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "does not exist"));
  CHECK(!fs::exists(t.path("pictures3")));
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

// ---- Issue 16, parts 2 and 3 (412a226, 1406782): unknown verbs, short skins, stdin, names in
// the JSON, the README's step-by-step recipe, ICP convergence, preview --landmarks, one frame for
// panels side by side, stale .part-PID, pictures that fit, quiet interrupts, simplify copies. ----

#include <unistd.h>

#include <set>

#include "engine/pictures/render.hpp"
#include "formats/landmarks.hpp"

namespace {

constexpr std::uint8_t kBackgroundGrey = 246;  // the pictures' background (engine/pictures/render.cpp)

bool background(const Image& img, int x, int y) {
  const std::uint8_t* p = img.at(x, y);
  return p[0] == kBackgroundGrey && p[1] == kBackgroundGrey && p[2] == kBackgroundGrey;
}

// Pixels other than the background in [x0, x1) x [y0, y1).
std::size_t inked(const Image& img, int x0, int y0, int x1, int y1) {
  std::size_t n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) n += background(img, x, y) ? 0 : 1;
  return n;
}

// About the landmark discs' fill (225, 35, 35).
bool landmark_red(const Image& img, int x, int y) {
  const std::uint8_t* p = img.at(x, y);
  return std::abs(int(p[0]) - 225) <= 12 && std::abs(int(p[1]) - 35) <= 12 && std::abs(int(p[2]) - 35) <= 12;
}

// Groups of landmark-red pixels touching (8-neighbours): one per visible disc, unless two overlap.
std::size_t red_blobs(const Image& img, std::size_t* pixels) {
  std::vector<char> seen(std::size_t(img.width) * img.height, 0);
  std::size_t blobs = 0;
  *pixels = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      if (seen[std::size_t(y) * img.width + x] || !landmark_red(img, x, y)) continue;
      ++blobs;
      std::vector<std::pair<int, int>> stack = {{x, y}};
      seen[std::size_t(y) * img.width + x] = 1;
      while (!stack.empty()) {
        const auto [cx, cy] = stack.back();
        stack.pop_back();
        ++*pixels;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int nx = cx + dx, ny = cy + dy;
            if (nx < 0 || ny < 0 || nx >= img.width || ny >= img.height) continue;
            char& s = seen[std::size_t(ny) * img.width + nx];
            if (s || !landmark_red(img, nx, ny)) continue;
            s = 1;
            stack.push_back({nx, ny});
          }
      }
    }
  return blobs;
}

// The colour bar's left column, found on row `y` (between two of its labels) from the right:
// the first run of pixels other than the background.
int colour_bar_left(const Image& img, int y, int* width) {
  int x = img.width - 1;
  while (x >= 0 && background(img, x, y)) --x;
  const int right = x;
  while (x >= 0 && !background(img, x, y)) --x;
  *width = right - x;
  return x + 1;
}

// Runs dermis with `bytes` on its stdin through a pipe (what `cat FILE | dermis ...` does).
RunResult run_dermis_piped(const std::vector<std::string>& args, const std::string& bytes) {
  TempDir io;
  int fds[2];
  REQUIRE(::pipe(fds) == 0);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[0], 0);
  posix_spawn_file_actions_addclose(&fa, fds[0]);
  posix_spawn_file_actions_addclose(&fa, fds[1]);
  posix_spawn_file_actions_addopen(&fa, 1, io.path("stdout").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, io.path("stderr").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<std::string> all = {DERMIS_BINARY};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, DERMIS_BINARY, &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[0]);
  REQUIRE(rc == 0);
  // The child reads while we write; a reader that stops early gives EPIPE, which ends the feed.
  struct sigaction ignore {}, old {};
  ignore.sa_handler = SIG_IGN;
  sigaction(SIGPIPE, &ignore, &old);
  for (std::size_t done = 0; done < bytes.size();) {
    const ssize_t n = ::write(fds[1], bytes.data() + done, bytes.size() - done);
    if (n <= 0) break;
    done += std::size_t(n);
  }
  ::close(fds[1]);
  sigaction(SIGPIPE, &old, nullptr);
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  r.out = read_file(io.path("stdout"));
  r.err = read_file(io.path("stderr"));
  return r;
}

// The PID of a process that ran and is gone (spawned, waited for and reaped).
pid_t finished_pid() {
  pid_t pid = -1;
  char t[] = "/bin/true";
  char* argv[] = {t, nullptr};
  REQUIRE(posix_spawn(&pid, t, nullptr, nullptr, argv, environ) == 0);
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  return pid;
}

std::size_t csv_rows(const std::string& path) { return read_landmarks(path).size(); }

}  // namespace

TEST_CASE("new user: an unknown verb is named, with the verbs there are, exit 2", "[newuser][cli]") {
  for (const std::vector<std::string>& args : {std::vector<std::string>{"frobnicate"}, std::vector<std::string>{"frobnicate", "x.ply", "--json"}}) {
    INFO("dermis " << args.size() << " arguments");
    const RunResult r = run_dermis(args);
    CHECK(r.exit_code == 2);
    CHECK(contains(r.err, "frobnicate"));  // was "A subcommand is required"
    CHECK_FALSE(contains(r.err, "A subcommand is required"));
    for (const char* verb : {"simplify", "subdivide", "compare", "info", "fit", "refine", "preview", "landmarks", "hierarchy", "transform"})
      CHECK(contains(r.err, verb));
    CHECK(r.out.empty());
  }
  // The parser's own errors in the same form as every other error.
  const RunResult r = run_dermis({"reconstruct", "x.skin"});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "dermis: error: --control is required"));
}

TEST_CASE("new user: info on an empty or a 4-byte .skin says the skin is empty or truncated, exit 3", "[newuser][info]") {
  TempDir t;
  write_file(t.path("empty.skin"), "");
  write_file(t.path("four.skin"), "DRMS");
  for (const char* name : {"empty.skin", "four.skin"}) {
    INFO(name);
    const RunResult r = run_dermis({"info", t.path(name)});
    INFO(r.err);
    CHECK(r.exit_code == 3);
    CHECK(contains(r.err, name));
    CHECK_FALSE(contains(r.err, "unknown mesh format"));  // it is a skin, not a mesh
    // What is said of it, the file's name left out (it holds "empty" itself).
    std::string said = r.err;
    for (std::size_t at; (at = said.find(t.path(name))) != std::string::npos;) said.erase(at, t.path(name).size());
    if (std::string(name) == "empty.skin")
      CHECK(contains(said, "empty"));
    else
      CHECK((contains(said, "too short") || contains(said, "truncated")));
  }
  const RunResult r = run_dermis({"info", t.path("four.skin")});
  CHECK(contains(r.err, "4 bytes"));
  CHECK(contains(r.err, "dermis skin"));
}

TEST_CASE("new user: the JSON of transform and subdivide names input and output - preview's lists every mesh drawn", "[newuser][json]") {
  TempDir t;
  RunResult r = run_dermis({"transform", kSmallControl, "--scale", "2", "-o", t.path("t.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  json j = last_json(r);
  CHECK(j.value("input", "") == kSmallControl);
  CHECK(j.value("output", "") == t.path("t.ply"));

  r = run_dermis({"subdivide", kSmallControl, "--levels", "1", "-o", t.path("s.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  CHECK(j.value("input", "") == kSmallControl);
  CHECK(j.value("output", "") == t.path("s.ply"));

  // Two meshes against a reference: three meshes drawn, the reference last.
  r = run_dermis({"preview", kSmallControl, t.path("s.ply"), "--against", kSmallScan, "--compare", "--size", "900x300", "-o",
                  t.path("p.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  REQUIRE(j.contains("meshes"));
  REQUIRE(j["meshes"].size() == 3);
  const std::vector<std::string> files = {kSmallControl, t.path("s.ply"), kSmallScan};
  for (std::size_t k = 0; k < 3; ++k) {
    INFO(files[k]);
    const json info = info_of(files[k]);
    CHECK(j["meshes"][k]["file"] == files[k]);
    CHECK(j["meshes"][k]["vertices"] == info["stats"]["vertices"]);
    CHECK(j["meshes"][k]["triangles"] == info["stats"]["triangles"]);
  }
  // One mesh alone: one entry.
  r = run_dermis({"preview", kSmallScan, "--size", "300x200", "-o", t.path("one.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  REQUIRE(j.contains("meshes"));
  REQUIRE(j["meshes"].size() == 1);
  CHECK(j["meshes"][0]["file"] == kSmallScan);
  CHECK(j["meshes"][0]["triangles"] == 1092);
}

TEST_CASE("new user: the README's step-by-step recipe gives hierarchy's low, medium and high levels exactly", "[newuser][hierarchy][recipe]") {
  TempDir t;
  const std::string scan = ict("identity003"), lm = ict_landmarks("identity003");
  const RunResult h = run_dermis({"hierarchy", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(),
                                  "--no-skins", "-o", t.path("H"), "-q"});
  REQUIRE(h.exit_code == 0);
  // README.md, "The face hierarchy ... step by step", with high as medium is made from low.
  const std::vector<std::vector<std::string>> recipe = {
      {"fit", scan, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "--border-rings", "4", "--on-model",
       t.path("fp.csv"), "-o", t.path("feature_based.ply")},
      {"subdivide", t.path("feature_based.ply"), "--levels", "1", "-o", t.path("preliminary_low.ply")},
      {"refine", t.path("preliminary_low.ply"), "--scan", scan, "--landmarks", t.path("fp.csv"), "-o", t.path("low.ply")},
      {"subdivide", t.path("low.ply"), "--levels", "2", "-o", t.path("preliminary_medium.ply")},
      {"refine", t.path("preliminary_medium.ply"), "--scan", scan, "--landmarks", t.path("fp.csv"), "-o", t.path("medium.ply")},
      {"subdivide", t.path("medium.ply"), "--levels", "2", "-o", t.path("preliminary_high.ply")},
      {"refine", t.path("preliminary_high.ply"), "--scan", scan, "--landmarks", t.path("fp.csv"), "-o", t.path("high.ply")},
  };
  for (const auto& args : recipe) {
    INFO("dermis " + args[0] + " -o " + args.back());
    const RunResult r = run_dermis(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
  }
  for (const char* level : {"feature_based", "low", "medium", "high"}) {
    INFO(level);
    const TriangleMesh mine = load(t.path(std::string(level) + ".ply")), theirs = load(t.path("H/" + std::string(level) + ".ply"));
    REQUIRE(mine.vertex_count() == theirs.vertex_count());
    CHECK((mine.triangles == theirs.triangles));
    CHECK((mine.xyz == theirs.xyz));  // every vertex position, to the bit
  }
}

TEST_CASE("new user: landmarks says whether ICP converged - --max-iterations 1 does not", "[newuser][landmarks]") {
  TempDir t;
  const std::string scan = ict("identity003");
  const std::vector<std::string> common = {"landmarks", scan, "--generic", generic_mesh(), "--features", generic_features()};
  const auto run = [&](const std::string& iterations, const std::string& out) {
    std::vector<std::string> a = common;
    a.insert(a.end(), {"--max-iterations", iterations, "-o", t.path(out), "--json"});
    return run_dermis(a);
  };
  // The default run says one or the other, and the JSON agrees with the text.
  std::vector<std::string> a = common;
  a.insert(a.end(), {"-o", t.path("default.csv"), "--json"});
  RunResult r = run_dermis(a);
  REQUIRE(r.exit_code == 0);
  json j = last_json(r);
  CHECK(j.contains("converged"));
  if (j.contains("converged")) CHECK(contains(r.out, "without converging") == !j["converged"].get<bool>());

  // Settles in about 220 iterations.
  r = run("1000", "settled.csv");
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  REQUIRE(j.contains("converged"));
  CHECK(j["converged"] == true);
  CHECK(j["iterations"].get<int>() < 1000);
  CHECK(contains(r.out, "converged"));
  CHECK_FALSE(contains(r.out, "without converging"));

  r = run("1", "one.csv");
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  REQUIRE(j.contains("converged"));
  CHECK(j["converged"] == false);
  CHECK(j["iterations"] == 1);
  CHECK(contains(r.out, "without converging"));
  CHECK(csv_rows(t.path("one.csv")) == 68);  // the points are still written
}

TEST_CASE("new user: preview --landmarks draws the points, red discs on the face - the JSON counts them", "[newuser][preview]") {
  TempDir t;
  const std::string scan = ict("identity003"), lm = ict_landmarks("identity003");
  const std::size_t points = csv_rows(lm);
  REQUIRE(points == 68);
  RunResult r = run_dermis({"preview", scan, "--size", "600x500", "-o", t.path("plain.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  r = run_dermis({"preview", scan, "--landmarks", lm, "--size", "600x500", "-o", t.path("points.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  const json j = last_json(r);
  CHECK(j.value("landmarks", std::size_t(0)) == points);
  const Image plain = read_png(t.path("plain.png")), marked = read_png(t.path("points.png"));
  REQUIRE(plain.width == marked.width);
  REQUIRE(plain.height == marked.height);
  CHECK((plain.rgb != marked.rgb));
  std::size_t plain_red = 0, red = 0;
  red_blobs(plain, &plain_red);
  const std::size_t blobs = red_blobs(marked, &red);
  INFO(blobs << " red discs, " << red << " red pixels");
  CHECK(plain_red == 0);         // a grey face has none
  CHECK(blobs >= points / 3);    // most points seen from the front, a few merged or hidden (rings)
  CHECK(blobs <= points);
  CHECK(red >= 9 * blobs);       // discs, not stray pixels
  // Each disc on the face: inside the box of the face's pixels in the plain picture (the same
  // frame; the picture with points only adds a footer line, so the face is a little smaller).
  int lo_x = plain.width, hi_x = -1, lo_y = plain.height, hi_y = -1;
  for (int y = 40; y < plain.height; ++y)
    for (int x = 0; x < plain.width; ++x)
      if (!background(plain, x, y)) {
        lo_x = std::min(lo_x, x), hi_x = std::max(hi_x, x);
        lo_y = std::min(lo_y, y), hi_y = std::max(hi_y, y);
      }
  std::size_t outside = 0;
  for (int y = 0; y < marked.height; ++y)
    for (int x = 0; x < marked.width; ++x)
      if (landmark_red(marked, x, y) && (x < lo_x - 5 || x > hi_x + 5 || y < lo_y - 5 || y > hi_y + 5)) ++outside;
  CHECK(outside == 0);

  // One point on the camera's axis in front of the face (front view: aimed at the box's center
  // along +z): one disc, at the middle of the picture's width.
  Box3 box;
  const TriangleMesh face = load(scan);
  for (VertexIndex v : face.triangles) box.extend(face.xyz.data() + 3 * std::size_t(v));
  const double cx = 0.5 * (double(box.lo[0]) + box.hi[0]), cy = 0.5 * (double(box.lo[1]) + box.hi[1]);
  const double z = double(box.hi[2]) + 0.02 * box.diagonal();
  char row[160];
  std::snprintf(row, sizeof row, "name,x,y,z\non_axis,%.6f,%.6f,%.6f\n", cx, cy, z);
  write_file(t.path("one.csv"), row);
  r = run_dermis({"preview", scan, "--landmarks", t.path("one.csv"), "--size", "600x500", "-o", t.path("one.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  CHECK(last_json(r)["landmarks"] == 1);
  const Image one = read_png(t.path("one.png"));
  std::size_t one_red = 0;
  CHECK(red_blobs(one, &one_red) == 1);
  double sx = 0, sy = 0;
  for (int y = 0; y < one.height; ++y)
    for (int x = 0; x < one.width; ++x)
      if (landmark_red(one, x, y)) sx += x, sy += y;
  REQUIRE(one_red > 0);
  const double mx = sx / static_cast<double>(one_red), my = sy / static_cast<double>(one_red);
  INFO("disc at " << mx << ", " << my);
  CHECK(std::fabs(mx - (one.width / 2.0 - 0.5)) < 1.5);
  CHECK(my > 0.4 * one.height);
  CHECK(my < 0.6 * one.height);
}

TEST_CASE("new user: panels side by side share one frame: a mesh scaled 1.2 covers about 1.44 times the pixels", "[newuser][preview]") {
  TempDir t;
  const std::string a = t.path("a.ply"), big = t.path("a_scaled_1.2.ply");
  REQUIRE(run_dermis({"transform", kSmallScan, "-o", a, "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"transform", kSmallScan, "--scale", "1.2", "-o", big, "-q"}).exit_code == 0);
  const auto coverage_ratio = [&](const std::vector<std::string>& more) {
    std::vector<std::string> args = {"preview", a, big, "--size", "800x400", "-o", t.path("p.png"), "-q"};
    args.insert(args.end(), more.begin(), more.end());
    const RunResult r = run_dermis(args);
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const Image img = read_png(t.path("p.png"));
    const int half = img.width / 2, top = 40;  // below the titles
    const double first = double(inked(img, 0, top, half, img.height)), second = double(inked(img, half, top, img.width, img.height));
    REQUIRE(first > 1000);
    return second / first;
  };
  const double shared = coverage_ratio({});
  INFO("one frame: the scaled mesh covers " << shared << " times the pixels");
  CHECK(shared > 1.3);
  CHECK(shared < 1.6);
  const double own = coverage_ratio({"--own-frames"});
  INFO("own frames: " << own);
  CHECK(own > 0.9);
  CHECK(own < 1.1);
}

TEST_CASE("new user: a skin piped to reconstruct ('-') rebuilds what the file does; a bad one is named <stdin>, no copy left", "[newuser][stdin]") {
  TempDir t;
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("s.skin"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", t.path("file.ply"), "-q"}).exit_code == 0);
  RunResult r = run_dermis_piped({"reconstruct", "-", "--control", kSmallControl, "-o", t.path("pipe.ply"), "--json"}, read_file(t.path("s.skin")));
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(read_file(t.path("pipe.ply")) == read_file(t.path("file.ply")));
  CHECK(last_json(r)["skin"] == "-");
  CHECK(no_staging_left(t.dir()));
  r = run_dermis_piped({"reconstruct", "-", "--control", kSmallControl, "-o", t.path("bad.ply")}, read_file(kSmallScan));
  CHECK(r.exit_code == 3);
  CHECK(contains(r.err, "<stdin>"));
  CHECK_FALSE(contains(r.err, ".part-"));
  CHECK_FALSE(exists(t.path("bad.ply")));
  CHECK(no_staging_left(t.dir()));
  // The skin and the control cannot both come from stdin: a usage error.
  r = run_dermis_piped({"reconstruct", "-", "--control", "-", "-o", t.path("both.ply")}, read_file(t.path("s.skin")));
  CHECK(r.exit_code == 2);
  // A killed run's copy of a piped skin is removed by the next run writing that output.
  write_file(t.path("pipe.ply.stdin-999999"), "x");
  r = run_dermis_piped({"reconstruct", "-", "--control", kSmallControl, "-o", t.path("pipe.ply")}, read_file(t.path("s.skin")));
  CHECK(r.exit_code == 0);
  CHECK((contains(r.err, "removed") && contains(r.err, "pipe.ply.stdin-999999")));
  for (const auto& e : fs::directory_iterator(t.dir())) CHECK_FALSE(contains(e.path().filename().string(), ".stdin-"));
}

TEST_CASE("new user: '-' reads stdin: info and compare on a piped mesh give the file's figures", "[newuser][stdin]") {
  const std::string bytes = read_file(kSmallScan);
  RunResult r = run_dermis_piped({"info", "-", "--json"}, bytes);
  INFO(r.err);
  CHECK(r.exit_code == 0);
  if (r.exit_code == 0) {
    const json piped = last_json(r), file = info_of(kSmallScan);
    CHECK(piped["stats"] == file["stats"]);
    CHECK(piped["subject_triangles"] == 1092);
  }

  // An OBJ through the pipe too (told apart by its bytes).
  TempDir t;
  REQUIRE(run_dermis({"transform", kSmallControl, "-o", t.path("c.obj"), "-q"}).exit_code == 0);
  r = run_dermis_piped({"info", "-", "--json"}, read_file(t.path("c.obj")));
  INFO(r.err);
  CHECK(r.exit_code == 0);
  if (r.exit_code == 0) CHECK(last_json(r)["stats"]["triangles"] == 125);

  r = run_dermis_piped({"compare", "-", kSmallControl, "--json"}, bytes);
  INFO(r.err);
  CHECK(r.exit_code == 0);
  if (r.exit_code == 0) {
    const json from_pipe = last_json(r);
    r = run_dermis({"compare", kSmallScan, kSmallControl, "--json"});
    REQUIRE(r.exit_code == 0);
    const json from_file = last_json(r);
    CHECK(from_pipe["a_to_b"] == from_file["a_to_b"]);
    CHECK(from_pipe["b_to_a"] == from_file["b_to_a"]);
    CHECK(from_pipe["subject_vertices"] == from_file["subject_vertices"]);
  }
}

TEST_CASE("new user: a .part-PID of a process that no longer runs is removed with a note - a running one's is kept", "[newuser][staging]") {
  TempDir t;
  const std::string out = t.path("moved.ply");
  const std::string gone = out + ".part-" + std::to_string(finished_pid()), never = out + ".part-999999",
                    mine = out + ".part-" + std::to_string(::getpid()), other = t.path("other.ply.part-999999");
  for (const std::string& p : {gone, never, mine, other}) write_file(p, "half a mesh");
  RunResult r = run_dermis({"transform", kSmallControl, "--scale", "2", "-o", out, "-q"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(exists(out));
  CHECK_FALSE(exists(gone));
  CHECK_FALSE(exists(never));
  CHECK(contains(r.err, fs::path(gone).filename().string()));
  CHECK(contains(r.err, fs::path(never).filename().string()));
  CHECK(exists(mine));   // this test process runs: its file is not stale
  CHECK_FALSE(contains(r.err, fs::path(mine).filename().string()));
  CHECK(exists(other));  // beside another output: not this run's business
  fs::remove(mine);
  fs::remove(other);

  // A hierarchy's staging folder, OUT.part-PID/.
  const std::string h = t.path("H"), stale_dir = h + ".part-" + std::to_string(finished_pid()), live_dir = h + ".part-" + std::to_string(::getpid());
  for (const std::string& d : {stale_dir, live_dir}) {
    fs::create_directory(d);
    write_file(d + "/low.ply", read_file(kSmallControl));
  }
  r = run_dermis({"hierarchy", ict("identity000"), "--landmarks", ict_landmarks("identity000"), "--generic", generic_mesh(), "--features",
                  generic_features(), "--no-skins", "-o", h, "-q"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(exists(h + "/manifest.json"));
  CHECK_FALSE(exists(stale_dir));
  CHECK(contains(r.err, fs::path(stale_dir).filename().string()));
  CHECK(exists(live_dir + "/low.ply"));
  fs::remove_all(live_dir);
}

TEST_CASE("new user: pictures: colour-bar labels inside the image, titles that do not overprint, anti-aliased text", "[newuser][preview][pictures]") {
  TempDir t;
  REQUIRE(run_dermis({"simplify", kSmallScan, "--triangles", "300", "-o", t.path("coarse.ply"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"transform", kSmallControl, "--translate", "0", "0", "0.05", "-o", t.path("moved_control_with_a_long_name.ply"), "-q"})
              .exit_code == 0);

  // A heat map: the top label (">= ... (...%)") ends inside the picture, and so does every
  // footer line: the last columns are background, top to bottom.
  for (const std::string& size : {std::string("1200x800"), std::string("640x400")}) {
    INFO("--size " << size);
    const RunResult r = run_dermis({"preview", t.path("coarse.ply"), "--against", kSmallScan, "--size", size, "-o", t.path("heat.png"), "-q"});
    INFO(r.err);
    REQUIRE(r.exit_code == 0);
    const Image img = read_png(t.path("heat.png"));
    CHECK(inked(img, img.width - 4, 0, img.width, img.height) == 0);
    int bar_width = 0;
    const int bar = colour_bar_left(img, img.height / 3, &bar_width);
    CHECK(bar_width == 20);
    // The labels right of the bar: ink there, all of it before the last columns.
    CHECK(inked(img, bar + 26, 0, img.width - 4, img.height / 2) > 0);
  }

  // Two meshes with --compare at the default size: reference | mesh | error | mesh | error.
  const RunResult r = run_dermis({"preview", t.path("coarse.ply"), t.path("moved_control_with_a_long_name.ply"), "--against", kSmallScan,
                                  "--compare", "-o", t.path("compare.png"), "--json"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const json j = last_json(r);
  const int cols = j["panels"].get<int>();
  REQUIRE(cols == 5);
  const Image img = read_png(t.path("compare.png"));
  int bar_width = 0;
  const int bar = colour_bar_left(img, img.height / 3, &bar_width);
  REQUIRE(bar_width == 20);
  const int cell_w = (bar - 12) / cols;  // render_picture: the bar 12 pixels right of the panels
  const int title_rows = 28;             // within every title row, whatever the font
  for (int c = 0; c < cols; ++c) {
    INFO("panel " << c << " at x " << c * cell_w);
    const int x0 = c * cell_w;
    CHECK(inked(img, x0 + 6, 0, x0 + cell_w - 6, title_rows) > 0);       // a title
    if (c > 0) CHECK(inked(img, x0 - 4, 0, x0 + 4, title_rows) == 0);  // background between it and the title before
  }
  // Anti-aliased TrueType: many grey levels in the titles, not just ink and background.
  std::set<int> greys;
  for (int y = 0; y < title_rows; ++y)
    for (int x = 0; x < cols * cell_w; ++x) {
      const std::uint8_t* p = img.at(x, y);
      greys.insert(p[0] * 65536 + p[1] * 256 + p[2]);
    }
  INFO(greys.size() << " colours in the title rows");
  CHECK(greys.size() >= 10);
}

TEST_CASE("new user: interrupted info and compare print nothing on stdout", "[newuser][interrupt]") {
  const std::vector<std::vector<std::string>> runs = {
      {"info", kSmallScan}, {"info", kSmallScan, "--json"}, {"compare", kSmallScan, kSmallControl}, {"compare", kSmallScan, kSmallControl, "--json"}};
  for (const auto& args : runs) {
    INFO("dermis " << args[0] << " " << args.back());
    const RunResult r = run_signalled_from_start(args, SIGINT);
    CHECK(r.exit_code == 130);
    CHECK(r.out.empty());
    CHECK(contains(r.err, "interrupted"));
  }
}

TEST_CASE("new user: simplify --triangles at or above the input's count copies it, border extension added, \"copied\": true", "[newuser][simplify]") {
  TempDir t;
  const TriangleMesh in = load(kSmallScan);
  REQUIRE(in.triangle_count() == 1092);
  const std::size_t boundary = info_of(kSmallScan)["stats"]["boundary_edges"].get<std::size_t>();
  // The input's own count, one more, and just under the input plus its border ring (these were
  // simplified below the input to make room for the ring).
  for (const std::size_t n : {std::size_t(1092), std::size_t(1093), 1092 + 2 * boundary - 1, 1092 + 2 * boundary, std::size_t(5000)}) {
    INFO("--triangles " << n);
    RunResult r = run_dermis({"simplify", kSmallScan, "--triangles", std::to_string(n), "-o", t.path("c.ply"), "--json"});
    REQUIRE(r.exit_code == 0);
    json j = last_json(r);
    CHECK(j["copied"] == true);
    const TriangleMesh out = load(t.path("c.ply"));
    CHECK(j["border_triangles"] == 2 * boundary);
    CHECK(out.triangle_count() == in.triangle_count() + 2 * boundary);
    CHECK(j["output_triangles"] == out.triangle_count());
    // The input's triangles first, corner for corner, then the ring.
    TriangleMesh core = out;
    core.triangles.resize(in.triangles.size());
    CHECK(same_triangles(core, in));

    r = run_dermis({"simplify", kSmallScan, "--triangles", std::to_string(n), "--border-extension", "0", "-o", t.path("c0.ply"), "--json"});
    REQUIRE(r.exit_code == 0);
    j = last_json(r);
    CHECK(j["copied"] == true);
    CHECK(same_triangles(load(t.path("c0.ply")), in));
  }
}

TEST_CASE("new user: a scan's own vertices in no triangle do not count against reconstruct's --min-coverage", "[newuser][coverage]") {
  TempDir t;
  // The bunny holds 1,113 vertices in no triangle (CATALOG.md): no rebuild keeps them.
  const std::string scan = shared_scan("stanford_bunny_common3d");
  REQUIRE(run_dermis({"simplify", scan, "--fraction", "0.02", "-o", t.path("c.ply"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"parameterize", scan, "--control", t.path("c.ply"), "--subdivide-control", "2", "-o", t.path("s.skin"), "-q"}).exit_code == 0);
  const RunResult r = run_dermis({"reconstruct", t.path("s.skin"), "--control", t.path("c.ply"), "-o", t.path("r.ply"), "--json"});
  CHECK(r.exit_code == 0);
  const json j = last_json(r);
  CHECK(j["scan_vertices_in_no_triangle"] == 1113);
  CHECK(j["output_vertices"].get<long>() == 35947 - 1113);
  CHECK(contains(r.out, "in no triangle of the scan"));
}

TEST_CASE("new user: a scan with vertices and no faces is refused with exit 3, and writes no skin", "[newuser][pointset]") {
  TempDir t;
  TriangleMesh points = read_mesh(kSmallScan);
  points.triangles.clear();
  for (const std::string ext : {".ply", ".obj"}) {
    const std::string path = t.path("points" + ext);
    write_mesh(path, points);
    INFO("a point set as " + ext);
    const RunResult r = run_dermis({"parameterize", path, "--control", kSmallControl, "-o", t.path("p.skin")});
    CHECK(r.exit_code == 3);
    CHECK(contains(r.err, "points" + ext));
    CHECK(contains(r.err, "no triangles"));
    CHECK_FALSE(exists(t.path("p.skin")));
    CHECK(no_staging_left(t.dir()));
  }
}

TEST_CASE("new user: -o naming a folder exits 4 at once - a wrong extension exits 2 even when -o is an input", "[newuser][formats]") {
  TempDir t;
  fs::create_directory(t.path("s.skin"));
  fs::create_directory(t.path("r.ply"));
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("ok.skin"), "-q"}).exit_code == 0);
  RunResult r = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("s.skin")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "a folder has that name"));
  r = run_dermis({"reconstruct", t.path("ok.skin"), "--control", kSmallControl, "-o", t.path("r.ply")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "a folder has that name"));
  CHECK(fs::is_directory(t.path("s.skin")));
  CHECK(fs::is_directory(t.path("r.ply")));
  // The scan itself given as the output of parameterize: the name is wrong first (exit 2).
  const std::string copy = t.path("scan.ply");
  fs::copy_file(kSmallScan, copy);
  r = run_dermis({"parameterize", copy, "--control", kSmallControl, "-o", copy});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, ".skin"));
  CHECK(fs::file_size(copy) == fs::file_size(kSmallScan));
}

TEST_CASE("new user: a folder output named like a file (hierarchy -o x.ply) exits 2, a file in its place exits 4, nothing written",
          "[newuser][formats]") {
  TempDir t;
  RunResult r = run_dermis({"capture", kSmallScan, "-o", t.path("x.ply")});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "the output is a folder"));
  CHECK(contains(r.err, ".ply"));
  CHECK(!fs::exists(t.path("x.ply")));
  r = run_dermis({"hierarchy", kSmallScan, "--generic", generic_mesh(), "--features", generic_features(), "-o", t.path("h.skin")});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "the output is a folder"));
  CHECK(!fs::exists(t.path("h.skin")));
  r = run_dermis({"average", t.path("a"), t.path("b"), "-o", t.path("c.json")});
  CHECK(r.exit_code == 2);
  CHECK(!fs::exists(t.path("c.json")));
  {
    std::ofstream f(t.path("taken"));
    f << "x";
  }
  r = run_dermis({"capture", kSmallScan, "-o", t.path("taken")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "a file has that name"));
  CHECK(fs::file_size(t.path("taken")) == 1);
}

TEST_CASE("new user: a folder output never replaces a folder of the user's own files; an empty one or an earlier output is replaced",
          "[newuser][formats]") {
  TempDir t;
  fs::create_directories(t.path("mine"));
  {
    std::ofstream f(t.path("mine/thesis.tex"));
    f << "chapter 1";
  }
  RunResult r = run_dermis({"capture", kSmallScan, "-o", t.path("mine")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "will not replace"));
  CHECK(contains(r.err, "no manifest.json or summary.json"));
  CHECK(fs::file_size(t.path("mine/thesis.tex")) == 9);
  CHECK(!fs::exists(t.path("mine/scan.skin")));
  // An empty folder, then the capture written there: replaced both times.
  fs::create_directories(t.path("empty"));
  REQUIRE(run_dermis({"capture", kSmallScan, "--fraction", "0.3", "-o", t.path("empty"), "-q"}).exit_code == 0);
  CHECK(fs::exists(t.path("empty/summary.json")));
  REQUIRE(run_dermis({"capture", kSmallScan, "--fraction", "0.3", "-o", t.path("empty"), "-q"}).exit_code == 0);
  CHECK(fs::exists(t.path("empty/scan.skin")));
  for (const auto& e : fs::directory_iterator(t.dir())) CHECK(e.path().filename().string().find(".part-") == std::string::npos);
}

TEST_CASE("new user: preview --range auto of an exact rebuild scales to at least 1e-9 of the diagonal", "[newuser][preview]") {
  TempDir t;
  REQUIRE(run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("s.skin"), "-q"}).exit_code == 0);
  REQUIRE(run_dermis({"reconstruct", t.path("s.skin"), "--control", kSmallControl, "-o", t.path("r.ply"), "-q"}).exit_code == 0);
  const RunResult r = run_dermis({"preview", t.path("r.ply"), "--against", kSmallScan, "--size", "200x150", "-o", t.path("p.png"), "--json"});
  REQUIRE(r.exit_code == 0);
  const double diag = bounding_box(read_mesh(kSmallScan).xyz).diagonal();
  const double range = last_json(r)["range"].get<double>();
  CHECK(range >= 1e-9 * diag * (1 - 1e-12));
  CHECK(range < 1e-3 * diag);
}

TEST_CASE("new user: parameterize says how the vertices were mapped when the searches with e did not map them all", "[newuser][summary]") {
  TempDir t;
  // A control moved off the scan: the retries and the fallback have work to do.
  TriangleMesh c = read_mesh(kSmallControl);
  const double diag = bounding_box(c.xyz).diagonal();
  for (std::size_t i = 2; i < c.xyz.size(); i += 3) c.xyz[i] += static_cast<float>(0.03 * diag);
  write_mesh(t.path("moved.ply"), c);
  const RunResult r = run_dermis({"parameterize", kSmallScan, "--control", t.path("moved.ply"), "-o", t.path("s.skin"), "--min-coverage", "0", "--json"});
  REQUIRE((r.exit_code == 0 || r.exit_code == 6));
  const json j = last_json(r);
  const long retried = j["mapped_by_retry"].get<long>(), fallback = j["mapped_by_fallback"].get<long>();
  REQUIRE(retried + fallback > 0);
  CHECK(contains(r.out, std::to_string(fallback) + " by the nearest fallback"));
  CHECK(contains(r.out, std::to_string(retried - fallback) + " by the retries with 2e, 4e"));
}

TEST_CASE("new user: simplify of a mesh of many small pieces whose border extension passes the target says so, exit 2, and writes nothing", "[newuser][simplify]") {
  TempDir t;
  TriangleMesh m;  // 300 separate triangles in a row: 900 boundary edges, 1800 border triangles
  for (std::uint32_t k = 0; k < 300; ++k) {
    const float x = float(k) * 2.0f;
    m.xyz.insert(m.xyz.end(), {x, 0, 0, x + 1, 0, 0, x, 1, 0});
    m.triangles.insert(m.triangles.end(), {3 * k, 3 * k + 1, 3 * k + 2});
  }
  write_ply(t.path("pieces.ply"), m);
  RunResult r = run_dermis({"simplify", t.path("pieces.ply"), "--triangles", "100", "-o", t.path("c.ply")});
  CHECK(r.exit_code == 2);
  CHECK(contains(r.err, "border extension"));
  CHECK(contains(r.err, "--border-extension 0"));
  CHECK_FALSE(exists(t.path("c.ply")));
  r = run_dermis({"simplify", t.path("pieces.ply"), "--triangles", "100", "--border-extension", "0", "-o", t.path("c.ply")});
  CHECK(r.exit_code == 0);
  CHECK(load(t.path("c.ply")).triangle_count() > 0);
}

TEST_CASE("new user: the summary leads with what the skin rebuilds, then the mapping found on the way; the control before and after Loop; one thread is singular",
          "[newuser][summary]") {
  TempDir t;
  const RunResult r = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("s.skin"), "--tolerance", "1e-5", "-j", "1"});
  REQUIRE(r.exit_code == 0);
  INFO(r.out);
  const std::size_t grid = r.out.find("--tolerance 1e-05: every vertex rebuilt within"), exact = r.out.find("round-trip error max");
  REQUIRE(grid != std::string::npos);
  REQUIRE(exact != std::string::npos);
  CHECK(grid < exact);
  CHECK(contains(r.out, "the mapping found on the way, unrounded: round-trip error max"));
  CHECK(contains(r.out, " s on 1 thread\n"));
  // Lossless records: the records are the skin, their error comes first.
  const RunResult l = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("l.skin"), "-j", "2"});
  REQUIRE(l.exit_code == 0);
  CHECK(contains(l.out, "round-trip error max"));
  CHECK(contains(l.out, "(the records bit for bit, direction exact); skin 2.0 (records)"));
  CHECK(contains(l.out, "on a control of 125 triangles; "));
  const RunResult x2 = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("x2.skin"), "--subdivide-control", "2"});
  REQUIRE(x2.exit_code == 0);
  CHECK(contains(x2.out, "on a control of 125 triangles (2000 after Loop x2); "));
  // A skin of the scan's positions is exact; --direction thesis says which equation rebuilds.
  const RunResult p = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("p.skin"), "--codec", "positions"});
  REQUIRE(p.exit_code == 0);
  CHECK(contains(p.out, "every vertex rebuilt exactly, the scan's positions ("));
  const RunResult th = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("t.skin"), "--direction", "thesis"});
  REQUIRE(th.exit_code == 0);
  CHECK(contains(th.out, "(the records bit for bit, along eq. 4.5, --direction thesis)"));
  CHECK(contains(l.out, " s on 2 threads\n"));
}

TEST_CASE("new user: a file output into a folder that does not exist, or under a file, says so (exit 4) before any work", "[newuser][formats]") {
  TempDir t;
  RunResult r = run_dermis({"parameterize", kSmallScan, "--control", kSmallControl, "-o", t.path("nodir/x.skin")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "cannot write " + t.path("nodir/x.skin") + ": the folder "));
  CHECK(contains(r.err, "nodir does not exist"));
  write_file(t.path("plain"), "x");
  r = run_dermis({"simplify", kSmallScan, "--triangles", "100", "-o", t.path("plain/x.ply")});
  CHECK(r.exit_code == 4);
  CHECK(contains(r.err, "plain is a file"));
  // Nothing written: the folder holds the one file it had.
  std::size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(t.path("."))) entries += e.path().filename() != "plain" ? 100 : 1;
  CHECK(entries == 1);
}

// The dermis command line end to end: verbs, JSON, exit codes, atomic outputs.
#include <catch2/catch.hpp>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "support.hpp"

using namespace dermis::test;
using json = nlohmann::json;

namespace {
bool no_part_files(const std::string& dir) {
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().find(".part-") != std::string::npos) return false;
  return true;
}
}  // namespace

TEST_CASE("CLI: simplify, parameterize, reconstruct on an edited control, compare, info, subdivide", "[cli]") {
  TempDir t;
  const std::string scan = shared_scan("facefuns_hires_avg_f56");
  RunResult r = run_dermis({"simplify", scan, "--fraction", "0.02", "-o", t.path("control.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  json j = last_json(r);
  CHECK(j["output_triangles"].get<int>() > 2000);
  CHECK(j["subject_triangles"] == 119396);

  r = run_dermis({"parameterize", scan, "--control", t.path("control.ply"), "--subdivide-control", "2", "-o", t.path("scan.skin"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  for (const char* key : {"subject_vertices", "subject_triangles", "mapped_vertices", "unmapped_vertices", "output_triangles", "seconds", "threads"})
    CHECK(j.contains(key));
  CHECK(j["subject_vertices"] == 60541);
  CHECK(j["mapped_vertices"].get<double>() / 60541.0 >= 0.999);
  CHECK(j["seconds"].contains("total"));
  CHECK(j["settings"]["normals"] == "equal");
  CHECK(j["settings"]["subdivide_levels"] == 2);

  // An edited control: the same structure, moved. Reconstruct keeps counts, applies N = 2 by default.
  r = run_dermis({"subdivide", t.path("control.ply"), "--levels", "0", "-o", t.path("same.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  r = run_dermis({"reconstruct", t.path("scan.skin"), "--control", t.path("same.ply"), "-o", t.path("rebuilt.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  CHECK(j["subdivide_levels"] == 2);
  CHECK(j["direction"] == "exact");  // the skin's, the default of parameterize
  const auto mapped = j["mapped_vertices"].get<long>();
  CHECK(j["output_vertices"].get<long>() == mapped);

  r = run_dermis({"compare", t.path("rebuilt.ply"), scan, "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  CHECK(j["a_to_b"]["max_rel"].get<double>() < 0.01);
  CHECK(j["hausdorff"].get<double>() > 0);

  r = run_dermis({"reconstruct", t.path("scan.skin"), "--control", t.path("same.ply"), "-o", t.path("exact.ply"), "--direction", "exact", "--json"});
  REQUIRE(r.exit_code == 0);
  r = run_dermis({"compare", t.path("exact.ply"), scan, "--json"});
  j = last_json(r);
  CHECK(j["a_to_b"]["max_rel"].get<double>() < 1e-5);

  // Rebuilt along the other direction than the capture's: said, in the summary and the JSON.
  // (on stderr, with -q too).
  r = run_dermis({"reconstruct", t.path("scan.skin"), "--control", t.path("same.ply"), "-o", t.path("thesis.ply"), "--direction", "thesis", "-q"});
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.err, Catch::Contains("captured along --direction exact and is rebuilt along thesis") &&
                        Catch::Contains("the rebuild is not the scan (along exact it is)"));
  r = run_dermis({"reconstruct", t.path("scan.skin"), "--control", t.path("same.ply"), "-o", t.path("thesis.ply"), "--direction", "thesis", "--json"});
  j = last_json(r);
  CHECK(j["direction"] == "thesis");  // the name --direction takes
  CHECK(j["skin_direction"] == "exact");
  r = run_dermis({"reconstruct", t.path("scan.skin"), "--control", t.path("same.ply"), "-o", t.path("exact.ply")});
  CHECK(r.err.find("is rebuilt along") == std::string::npos);
  // A skin captured along thesis gives the scan back along exact: said so.
  REQUIRE(run_dermis({"parameterize", scan, "--control", t.path("control.ply"), "-o", t.path("thesis.skin"), "--direction", "thesis", "-q"}).exit_code == 0);
  r = run_dermis({"reconstruct", t.path("thesis.skin"), "--control", t.path("same.ply"), "-o", t.path("exact2.ply"), "--direction", "exact"});
  REQUIRE(r.exit_code == 0);
  CHECK_THAT(r.err, Catch::Contains("captured along --direction thesis and is rebuilt along exact, the inverse of the mapping: the rebuild is the scan"));

  r = run_dermis({"info", t.path("scan.skin"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  CHECK(j["kind"] == "skin");
  CHECK(j["verified"] == true);
  CHECK(j["mapped_vertices"].get<long>() == mapped);

  r = run_dermis({"subdivide", t.path("control.ply"), "--levels", "2", "-o", t.path("sub.ply"), "--json"});
  REQUIRE(r.exit_code == 0);
  j = last_json(r);
  CHECK(j["output_triangles"].get<long>() == 16 * j["subject_triangles"].get<long>());

  // Human-readable summary without --json.
  r = run_dermis({"info", scan});
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("non-manifold edges") != std::string::npos);
  CHECK(r.out.find("vertices, ") != std::string::npos);
  CHECK(r.out.find("{") == std::string::npos);  // a summary, not the JSON (that is --json's)
  r = run_dermis({"info", t.path("scan.skin")});
  CHECK(r.exit_code == 0);
  CHECK(r.out.find(std::to_string(mapped) + " mapped (") != std::string::npos);
  CHECK(r.out.find(" unmapped; ") != std::string::npos);
  CHECK(no_part_files(t.dir()));
}

TEST_CASE("CLI: every verb has --help - usage errors exit 2", "[cli]") {
  // The verbs as the program lists them (`dermis --help`, "Subcommands:"), which must be
  // exactly the verbs the README documents: a verb added to engine/cli/main.cpp's table without
  // a line here, or one dropped from it, fails.
  const std::set<std::string> documented = {"simplify",  "subdivide", "parameterize", "reconstruct", "compare",   "info",
                                            "fit",       "refine",    "preview",      "report",      "landmarks", "hierarchy",
                                            "detail",    "recompose", "transform",    "generate",    "capture",   "batch",
                                            "transfer",  "average",   "exaggerate",   "exaggerate-detail"};
  const RunResult top = run_dermis({"--help"});
  REQUIRE(top.exit_code == 0);
  std::set<std::string> listed;
  {
    std::istringstream in(top.out);
    std::string line;
    bool in_list = false;
    while (std::getline(in, line)) {
      if (line.rfind("Subcommands:", 0) == 0) {
        in_list = true;
      } else if (in_list && line.empty()) {
        break;
      } else if (in_list) {
        std::istringstream words(line);
        std::string verb;
        words >> verb;
        listed.insert(verb);
      }
    }
  }
  CHECK(listed == documented);
  CHECK(listed.size() == 22);
  for (const std::string& verb : listed) {
    const RunResult r = run_dermis({verb, "--help"});
    INFO(verb);
    CHECK(r.exit_code == 0);
    // CLI11's usage line of this subcommand ("Usage: .../dermis VERB [OPTIONS] ..."), not the top level's.
    CHECK(r.out.find("dermis " + verb + " [OPTIONS]") != std::string::npos);
    CHECK(r.out.find("Usage") != std::string::npos);
  }
  CHECK(run_dermis({}).exit_code == 2);
  CHECK(run_dermis({"frobnicate"}).exit_code == 2);
  CHECK(run_dermis({"parameterize", "a.ply"}).exit_code == 2);  // --control and -o missing
  CHECK(run_dermis({"simplify", "a.ply", "-o", "b.ply", "--bogus"}).exit_code == 2);
}

TEST_CASE("CLI: bad inputs exit 3 and leave no output - unwritable outputs exit 4", "[cli][bad]") {
  TempDir t;
  std::size_t n = 0;
  for (const auto& e : std::filesystem::directory_iterator(test_data("bad"))) {
    const std::string path = e.path().string();
    const std::string name = e.path().filename().string();
    INFO(name);
    RunResult r = run_dermis({"info", path});
    CHECK(r.exit_code == 3);
    CHECK(r.err.find(name) != std::string::npos);
    if (e.path().extension() != ".skin") {
      r = run_dermis({"parameterize", path, "--control", test_data("golden/small_control.ply"), "-o", t.path("x.skin")});
      CHECK(r.exit_code == 3);
      CHECK_FALSE(exists(t.path("x.skin")));
    } else {
      r = run_dermis({"reconstruct", path, "--control", test_data("golden/small_control.ply"), "-o", t.path("x.ply")});
      CHECK(r.exit_code == 3);
      CHECK_FALSE(exists(t.path("x.ply")));
    }
    ++n;
  }
  CHECK(n >= 30);
  CHECK(no_part_files(t.dir()));
  CHECK(run_dermis({"info", t.path("does-not-exist.ply")}).exit_code == 3);
  const RunResult w = run_dermis({"simplify", test_data("golden/small_scan.ply"), "--triangles", "50", "-o", "/nonexistent/dir/c.ply"});
  CHECK(w.exit_code == 4);
  // Never overwrite an input.
  const RunResult same = run_dermis({"subdivide", test_data("golden/small_control.ply"), "-o", test_data("golden/small_control.ply")});
  CHECK(same.exit_code == 4);
}

TEST_CASE("CLI: an interrupted parameterize exits 130 and leaves nothing under the output name, nor its spill folder", "[cli][interrupt]") {
  TempDir t;
  RunResult g = run_dermis({"generate", "--triangles", "3000000", "-o", t.path("big.ply")});
  REQUIRE(g.exit_code == 0);
  REQUIRE(run_dermis({"simplify", t.path("big.ply"), "--triangles", "3000", "-o", t.path("c.ply")}).exit_code == 0);
  std::vector<std::string> args = {DERMIS_BINARY, "parameterize", t.path("big.ply"), "--control", t.path("c.ply"),
                                   "--subdivide-control", "3", "-o", t.path("big.skin"), "-j", "1", "--memory-limit", "8M"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid;
  REQUIRE(posix_spawn(&pid, DERMIS_BINARY, nullptr, nullptr, argv.data(), nullptr) == 0);
  // Wait until the temporary output and the spill folder (8 MB: the 1.5M records spill) exist,
  // then interrupt.
  bool started = false;
  for (int i = 0; i < 3000 && !started; ++i) {  // up to 30 s (sanitizer builds are slow)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    started = !no_part_files(t.dir()) && exists(t.path("big.skin.spill-" + std::to_string(pid)));
  }
  ::kill(pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(started);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 130);
  CHECK_FALSE(exists(t.path("big.skin")));
  CHECK(no_part_files(t.dir()));
  CHECK_FALSE(exists(t.path("big.skin.spill-" + std::to_string(pid))));
}

// dermis batch: folders, lists and archives alike; bad members; kills and resume; settings that
// change; the memory budget; the ledger's torn lines; Slurm job arrays on a real local Slurm.
#include <archive.h>
#include <archive_entry.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "engine/batch/batch.hpp"
#include "formats/error.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;
using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

bool ends_with(const std::string& s, const std::string& e) { return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0; }

// Writes an archive with libarchive (zip, or tar with gzip or zstd by the name).
void write_archive(const std::string& path, const std::vector<std::pair<std::string, std::string>>& members) {
  archive* a = archive_write_new();
  if (ends_with(path, ".zip")) {
    archive_write_set_format_zip(a);
  } else {
    archive_write_set_format_pax_restricted(a);
    if (ends_with(path, ".tgz") || ends_with(path, ".tar.gz")) archive_write_add_filter_gzip(a);
    if (ends_with(path, ".tar.zst")) archive_write_add_filter_zstd(a);
  }
  REQUIRE(archive_write_open_filename(a, path.c_str()) == ARCHIVE_OK);
  for (const auto& [name, bytes] : members) {
    archive_entry* e = archive_entry_new();
    archive_entry_set_pathname(e, name.c_str());
    archive_entry_set_size(e, la_int64_t(bytes.size()));
    archive_entry_set_filetype(e, AE_IFREG);
    archive_entry_set_perm(e, 0644);
    archive_entry_set_mtime(e, 1700000000, 0);
    REQUIRE(archive_write_header(a, e) == ARCHIVE_OK);
    if (!bytes.empty()) REQUIRE(archive_write_data(a, bytes.data(), bytes.size()) == la_ssize_t(bytes.size()));
    archive_entry_free(e);
  }
  archive_write_close(a);
  archive_write_free(a);
}


const std::vector<std::string> kSmall = {"npm_bunny", "rvcg_humface", "goast_smile"};

// The folder form of the small set: three scans, one of them in a nested folder.
void small_folder(const std::string& dir) {
  fs::create_directories(dir + "/nested");
  fs::create_symlink(shared_scan("npm_bunny"), dir + "/npm_bunny.ply");
  fs::create_symlink(shared_scan("rvcg_humface"), dir + "/rvcg_humface.ply");
  fs::create_symlink(shared_scan("goast_smile"), dir + "/nested/goast_smile.ply");
}

std::vector<std::pair<std::string, std::string>> small_members() {
  return {{"npm_bunny.ply", read_file(shared_scan("npm_bunny"))},
          {"rvcg_humface.ply", read_file(shared_scan("rvcg_humface"))},
          {"nested/goast_smile.ply", read_file(shared_scan("goast_smile"))}};
}

std::vector<json> ledger(const std::string& out) {
  std::vector<json> r;
  std::ifstream in(out + "/ledger.jsonl");
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) r.push_back(json::parse(line));
  return r;
}

// Processes whose command line mentions `needle` (a batch's children).
int processes_mentioning(const std::string& needle) {
  int n = 0;
  for (const auto& p : fs::directory_iterator("/proc")) {
    const std::string name = p.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos || std::to_string(::getpid()) == name) continue;
    std::ifstream in(p.path() / "cmdline", std::ios::binary);
    std::string cmd((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (cmd.find(needle) != std::string::npos) ++n;
  }
  return n;
}

}  // namespace

TEST_CASE("batch: a folder, a list file and zip, tar, tar.gz and tar.zst archives of the same scans give the same skins and controls", "[batch]") {
  TempDir t;
  small_folder(t.path("scans"));
  write_file(t.path("list.txt"), "# the same scans, listed\nscans/npm_bunny.ply\n" + t.path("scans/rvcg_humface.ply") + "\n\nscans/nested/goast_smile.ply\n");
  for (const char* a : {"s.zip", "s.tar", "s.tgz", "s.tar.zst"}) write_archive(t.path(a), small_members());
  const RunResult ref = run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("out_folder"), "--fraction", "0.05", "--json", "-q"});
  REQUIRE(ref.exit_code == 0);
  const json rj = last_json(ref);
  CHECK(rj["done"] == 3);
  CHECK(rj["failed"] == 0);
  CHECK(rj["pending"] == 0);
  CHECK(rj["items"].size() == 3);
  for (const char* in : {"list.txt", "s.zip", "s.tar", "s.tgz", "s.tar.zst"}) {
    const std::string out = t.path(std::string("out_") + in);
    const RunResult r = run_dermis({"batch", "capture", t.path(in), "-o", out, "--fraction", "0.05", "--json", "-q"});
    INFO(in << ": " << r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(last_json(r)["done"] == 3);
    for (const std::string& s : kSmall) {
      INFO(s);
      REQUIRE(exists(out + "/" + s + "/scan.skin"));
      CHECK(read_file(out + "/" + s + "/scan.skin") == read_file(t.path("out_folder/" + s + "/scan.skin")));
      CHECK(read_file(out + "/" + s + "/control.ply") == read_file(t.path("out_folder/" + s + "/control.ply")));
      CHECK(exists(out + "/" + s + "/summary.json"));
      CHECK(exists(out + "/" + s + "/log.txt"));
    }
  }
  // The skins are the capture verb's: the batch adds nothing to them.
  REQUIRE(run_dermis({"capture", shared_scan("rvcg_humface"), "--fraction", "0.05", "-o", t.path("single"), "-q"}).exit_code == 0);
  CHECK(read_file(t.path("single/scan.skin")) == read_file(t.path("out_folder/rvcg_humface/scan.skin")));
}

TEST_CASE("batch: an archive with a corrupt scan, an empty member, a non-mesh file and a nested folder: the good scans done, each bad one failed with its reason, exit 5", "[batch]") {
  TempDir t;
  const std::string goast = read_file(shared_scan("goast_smile"));
  write_archive(t.path("bad.tar.gz"), {{"npm_bunny.ply", read_file(shared_scan("npm_bunny"))},
                                       {"broken/corrupt.ply", goast.substr(0, 5000)},
                                       {"empty.ply", ""},
                                       {"photo.bin", "not a mesh at all"},
                                       {"deep/er/rvcg_humface.ply", read_file(shared_scan("rvcg_humface"))}});
  const RunResult r = run_dermis({"batch", "capture", t.path("bad.tar.gz"), "-o", t.path("out"), "--fraction", "0.05", "--json", "-q"});
  INFO(r.err);
  CHECK(r.exit_code == 5);
  const json j = last_json(r);
  CHECK(j["done"] == 2);
  CHECK(j["failed"] == 3);
  std::map<std::string, json> by_input;
  for (const json& it : j["items"]) by_input[it["input"].get<std::string>().substr(it["input"].get<std::string>().find(':') + 1)] = it;
  CHECK(by_input["npm_bunny.ply"]["status"] == "done");
  CHECK(by_input["deep/er/rvcg_humface.ply"]["status"] == "done");
  CHECK(by_input["broken/corrupt.ply"]["status"] == "failed");
  CHECK_THAT(by_input["broken/corrupt.ply"]["message"].get<std::string>(), Catch::Contains("corrupt.ply") && Catch::Contains("truncated"));
  CHECK_THAT(by_input["empty.ply"]["message"].get<std::string>(), Catch::Contains("empty"));
  CHECK_THAT(by_input["photo.bin"]["message"].get<std::string>(), Catch::Contains("not a scan"));
  CHECK(exists(t.path("out/rvcg_humface/scan.skin")));
  CHECK_FALSE(exists(t.path("out/corrupt")));
  // The human summary names the failures; status says the same.
  const RunResult s = run_dermis({"batch", "status", t.path("out")});
  CHECK(s.exit_code == 5);
  CHECK_THAT(s.out, Catch::Contains("2 done, 3 failed, 0 pending") && Catch::Contains("failed: " + t.path("bad.tar.gz") + ":empty.ply"));
  // Failures are not retried unless asked.
  CHECK(last_json(run_dermis({"batch", "capture", t.path("bad.tar.gz"), "-o", t.path("out"), "--fraction", "0.05", "--json", "-q"}))["ran"] == 0);
  CHECK(last_json(run_dermis({"batch", "capture", t.path("bad.tar.gz"), "-o", t.path("out"), "--fraction", "0.05", "--json", "-q", "--retry-failed"}))["ran"] == 3);
}

TEST_CASE("batch: SIGKILL in the middle, then a rerun runs only the unfinished items, and the outputs equal an uninterrupted run's", "[batch][kill]") {
  TempDir t;
  fs::create_directories(t.path("scans"));
  int k = 0;
  for (const char* who : {"f18", "f36", "f56", "m18", "m36", "m56"})
    for (int copy = 0; copy < 2; ++copy)
      fs::create_symlink(shared_scan(std::string("facefuns_hires_avg_") + who), t.path("scans/s" + std::to_string(++k) + ".ply"));
  const std::string out = t.path("out");
  std::vector<std::string> args = {DERMIS_BINARY, "batch", "capture", t.path("scans"), "-o", out, "--fraction", "0.02", "-q", "--jobs", "2"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid;
  REQUIRE(posix_spawn(&pid, DERMIS_BINARY, nullptr, nullptr, argv.data(), nullptr) == 0);
  std::size_t done_before = 0;
  for (int i = 0; i < 6000; ++i) {  // until three items are done (up to 60 s, sanitizer builds)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    done_before = 0;
    for (const json& r : ledger(out)) done_before += r["status"] == "done";
    if (done_before >= 3) break;
  }
  ::kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(done_before >= 3);
  done_before = 0;
  for (const json& r : ledger(out)) done_before += r["status"] == "done";
  REQUIRE(done_before < 12);
  // The items in flight die with the batch: nothing keeps writing into OUT.
  for (int i = 0; i < 200 && processes_mentioning(out) > 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  CHECK(processes_mentioning(out) == 0);
  const RunResult st = run_dermis({"batch", "status", out, "--json"});
  CHECK(last_json(st)["done"] == done_before);
  CHECK(last_json(st)["pending"] == 12 - done_before);
  const RunResult again = run_dermis({"batch", "capture", t.path("scans"), "-o", out, "--fraction", "0.02", "-q", "--json"});
  REQUIRE(again.exit_code == 0);
  CHECK(last_json(again)["ran"] == 12 - done_before);
  CHECK(last_json(again)["skipped"] == done_before);
  CHECK(last_json(again)["done"] == 12);
  REQUIRE(run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("clean"), "--fraction", "0.02", "-q"}).exit_code == 0);
  for (int i = 1; i <= 12; ++i) {
    const std::string s = "s" + std::to_string(i);
    INFO(s);
    CHECK(read_file(out + "/" + s + "/scan.skin") == read_file(t.path("clean/" + s + "/scan.skin")));
    CHECK(read_file(out + "/" + s + "/control.ply") == read_file(t.path("clean/" + s + "/control.ply")));
  }
  for (const auto& e : fs::directory_iterator(out)) CHECK(e.path().filename().string().find(".part-") == std::string::npos);
}

TEST_CASE("batch: an unchanged rerun runs nothing; a changed input or setting makes its items pending again, and status says why", "[batch]") {
  TempDir t;
  small_folder(t.path("scans"));
  const std::vector<std::string> run = {"batch", "capture", t.path("scans"), "-o", t.path("out"), "--fraction", "0.05", "-q", "--json"};
  REQUIRE(last_json(run_dermis(run))["ran"] == 3);
  const json again = last_json(run_dermis(run));
  CHECK(again["ran"] == 0);
  CHECK(again["skipped"] == 3);
  // Another scan under the same name: pending, "input changed".
  fs::remove(t.path("scans/npm_bunny.ply"));
  fs::copy_file(shared_scan("goast_neutral"), t.path("scans/npm_bunny.ply"));
  const json st = last_json(run_dermis({"batch", "status", t.path("out"), "--json"}));
  CHECK(st["pending"] == 1);
  for (const json& it : st["items"])
    if (it["status"] == "pending") CHECK(it["message"] == "input changed");
  CHECK(last_json(run_dermis(run))["ran"] == 1);
  // The same bytes with a new mtime: still done (the content hash decides).
  fs::last_write_time(t.path("scans/npm_bunny.ply"), fs::file_time_type::clock::now());
  CHECK(last_json(run_dermis(run))["ran"] == 0);
  // A new setting: every item again, recorded.
  std::vector<std::string> changed = run;
  changed[6] = "0.04";
  CHECK(last_json(run_dermis(changed))["ran"] == 3);
  const std::vector<json> l = ledger(t.path("out"));
  CHECK(l.back()["settings"] == json::array({"--fraction", "0.04"}));
  // Flags neither batch's nor capture's are refused before anything runs.
  const RunResult bad = run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("out2"), "--no-such-flag"});
  CHECK(bad.exit_code == 2);
  CHECK_THAT(bad.err, Catch::Contains("--no-such-flag"));
  const RunResult range = run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("out2"), "--subdivide-control", "99"});
  CHECK(range.exit_code == 2);
  CHECK_FALSE(exists(t.path("out2/ledger.jsonl")));
}

TEST_CASE("batch: the memory budget runs items one at a time when two do not fit", "[batch]") {
  TempDir t;
  small_folder(t.path("scans"));
  REQUIRE(run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("out"), "--fraction", "0.05", "-q", "--jobs", "2", "--memory-budget", "1M"}).exit_code == 0);
  int running = 0, most = 0;
  for (const json& r : ledger(t.path("out"))) {
    running += r["status"] == "running" ? 1 : -1;
    most = std::max(most, running);
  }
  CHECK(most == 1);
  REQUIRE(run_dermis({"batch", "capture", t.path("scans"), "-o", t.path("out2"), "--fraction", "0.05", "-q", "--jobs", "2"}).exit_code == 0);
  const std::vector<json> l = ledger(t.path("out2"));
  CHECK(l.size() == 6);
  CHECK(l[0]["status"] == "running");
  CHECK(l[1]["status"] == "running");  // two at once when they fit
  for (const json& r : l)
    if (r["status"] == "done") CHECK(r["peak_rss"].get<std::uint64_t>() > (std::uint64_t(4) << 20));
}

TEST_CASE("batch hierarchy: feature points beside a scan are used, a scan without them gets derived ones", "[batch][hierarchy]") {
  TempDir t;
  fs::create_directories(t.path("faces"));
  fs::create_symlink(shared_scan("ict_face_identity000"), t.path("faces/ict_face_identity000.ply"));
  fs::create_symlink(shared_landmarks("ict_face_identity000"), t.path("faces/ict_face_identity000.csv"));
  fs::create_symlink(shared_scan("rvcg_humface"), t.path("faces/rvcg_humface.ply"));
  const RunResult r = run_dermis({"batch", "hierarchy", t.path("faces"), "-o", t.path("out"), "--generic", generic_mesh(),
                                  "--features", generic_features(), "--no-skins", "-q", "--json"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(last_json(r)["done"] == 2);
  const json ict = json::parse(read_file(t.path("out/ict_face_identity000/manifest.json")));
  CHECK(ict["settings"]["landmarks"] == fs::absolute(t.path("faces/ict_face_identity000.csv")).lexically_normal().string());
  const json rv = json::parse(read_file(t.path("out/rvcg_humface/manifest.json")));
  CHECK(rv["settings"]["landmarks"] == "derived");
  CHECK(rv["files"]["landmarks"]["derived"] == true);
  CHECK(exists(t.path("out/rvcg_humface/landmarks.csv")));
  CHECK(exists(t.path("out/rvcg_humface/high.ply")));
}

TEST_CASE("batch ledger: a line torn by a kill is cut off before the next append; a damaged line is refused naming it", "[batch]") {
  TempDir t;
  const std::string path = t.path("ledger.jsonl");
  {
    batch::LedgerWriter w(path);
    w.append({{"source", "a"}, {"status", "done"}, {"time", 1.0}});
  }
  {
    std::ofstream o(path, std::ios::app);
    o << R"({"source":"b","status":"do)";  // the kill
  }
  CHECK(batch::read_ledger(path).size() == 1);
  {
    batch::LedgerWriter w(path);
    w.append({{"source", "c"}, {"status", "failed"}, {"time", 2.0}});
  }
  const std::vector<batch::json> l = batch::read_ledger(path);
  REQUIRE(l.size() == 2);
  CHECK(l[1]["source"] == "c");
  write_file(path, read_file(path) + "garbage\n" + R"({"source":"d","status":"done"})" + "\n");
  try {
    batch::read_ledger(path);
    FAIL("a damaged ledger line was accepted");
  } catch (const InputError& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains("line 3"));
  }
}

TEST_CASE("batch --slurm: a job array of 2-way concurrency on a real local Slurm gives the local outputs, reports the failing item, and a resubmission runs only the rest", "[batch][slurm]") {
  TempDir t;
  const std::string slurm = fs::absolute(std::string(DERMIS_SHARED_DATA) + "/../tools/slurm-local").lexically_normal().string();
  // munged (user munge) must reach the cluster's folder: not under the test's private one.
  const std::string dir = "/tmp/dermis-test-slurm-" + std::to_string(::getpid());
  const int started = std::system(("'" + slurm + "/start.sh' '" + dir + "' > '" + t.path("start.log") + "' 2>&1").c_str());
  INFO(read_file(t.path("start.log")));
  struct Stop {
    std::string cmd, dir;
    ~Stop() {
      (void)!std::system(cmd.c_str());
      std::error_code ec;
      fs::remove_all(dir, ec);
    }
  } stop{"'" + slurm + "/stop.sh' '" + dir + "' > /dev/null 2>&1", dir};
  REQUIRE(started == 0);
  ::setenv("SLURM_CONF", (dir + "/slurm.conf").c_str(), 1);
  const auto wait_idle = [&] {
    for (int i = 0; i < 600; ++i) {  // up to 120 s
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      FILE* p = ::popen("squeue -h 2>/dev/null", "r");
      char buf[256];
      const bool any = p && std::fgets(buf, sizeof buf, p) != nullptr;
      if (p) ::pclose(p);
      if (!any) return true;
    }
    return false;
  };
  std::vector<std::pair<std::string, std::string>> members = small_members();
  members.push_back({"broken.ply", read_file(shared_scan("goast_smile")).substr(0, 3000)});
  members.push_back({"igea.ply", read_file(shared_scan("igea"))});
  write_archive(t.path("s.tar"), members);
  const RunResult sub = run_dermis({"batch", "capture", t.path("s.tar"), "-o", t.path("out"), "--fraction", "0.05", "--slurm", "--array-limit", "2", "--json", "-q"});
  INFO(sub.err);
  REQUIRE(sub.exit_code == 0);
  const json sj = last_json(sub);
  CHECK(sj["items"] == 5);
  CHECK(sj["tasks"] == 5);
  CHECK_THAT(read_file(sj["script"].get<std::string>()), Catch::Contains("#SBATCH --array=0-4%2"));
  REQUIRE(wait_idle());
  const RunResult st = run_dermis({"batch", "status", t.path("out"), "--json"});
  const json s = last_json(st);
  CHECK(st.exit_code == 5);
  CHECK(s["done"] == 4);
  CHECK(s["failed"] == 1);
  for (const json& it : s["items"])
    if (it["status"] == "failed") CHECK_THAT(it["message"].get<std::string>(), Catch::Contains("broken.ply") && Catch::Contains("truncated"));
  CHECK(exists(t.path("out/summary.json")));  // the merge job ran
  CHECK(exists(t.path("out/ledger.jsonl")));
  CHECK(fs::is_empty(t.path("out/ledger.d")));
  // The same bytes as a local batch.
  REQUIRE(run_dermis({"batch", "capture", t.path("s.tar"), "-o", t.path("local"), "--fraction", "0.05", "-q"}).exit_code == 5);
  for (const std::string& n : {std::string("npm_bunny"), std::string("rvcg_humface"), std::string("goast_smile"), std::string("igea")}) {
    INFO(n);
    CHECK(read_file(t.path("out/" + n + "/scan.skin")) == read_file(t.path("local/" + n + "/scan.skin")));
  }
  // A resubmission has nothing left but the failure, which --retry-failed sends again.
  const RunResult none = run_dermis({"batch", "capture", t.path("s.tar"), "-o", t.path("out"), "--fraction", "0.05", "--slurm", "--json", "-q"});
  CHECK(last_json(none)["items"] == 0);
  const RunResult retry = run_dermis({"batch", "capture", t.path("s.tar"), "-o", t.path("out"), "--fraction", "0.05", "--slurm", "--retry-failed", "--json", "-q"});
  CHECK(last_json(retry)["items"] == 1);
  REQUIRE(wait_idle());
  CHECK(last_json(run_dermis({"batch", "status", t.path("out"), "--json"}))["failed"] == 1);
}

TEST_CASE("batch: what a first trial found - loops, bytes that are not UTF-8, its own outputs, lost outputs, another batch's OUT, damaged archives, equal settings spelt otherwise", "[batch]") {
  TempDir t;
  const std::string bunny = shared_scan("npm_bunny");
  // A list that includes itself: exit 3, naming it.
  write_file(t.path("loop.txt"), "loop.txt\n");
  const RunResult loop = run_dermis({"batch", "capture", t.path("loop.txt"), "-o", t.path("o_loop")});
  CHECK(loop.exit_code == 3);
  CHECK_THAT(loop.err, Catch::Contains("includes itself"));
  // A Latin-1 file name and an OBJ of random bytes: the first done and skipped next time, the second failed.
  fs::create_directories(t.path("odd"));
  fs::copy_file(bunny, t.path("odd/caf\xe9.ply"));
  std::string noise(3000, '\0');
  std::uint32_t x = 2463534242u;
  for (char& c : noise) c = char((x ^= x << 13, x ^= x >> 17, x ^= x << 5) & 0xff);
  write_file(t.path("odd/random.obj"), noise);
  fs::create_symlink(t.path("odd/nowhere.ply"), t.path("odd/dangling.ply"));
  const std::vector<std::string> odd = {"batch", "capture", t.path("odd"), "-o", t.path("odd/out"), "-q", "--json"};
  const RunResult o1 = run_dermis(odd);
  INFO(o1.out << o1.err);
  CHECK(o1.exit_code == 5);
  const json j1 = last_json(o1);
  CHECK(j1["done"] == 1);
  CHECK(j1["failed"] == 2);
  for (const json& it : j1["items"]) {
    const std::string in = it["input"].get<std::string>();
    if (in.find("random.obj") != std::string::npos) CHECK_THAT(it["message"].get<std::string>(), Catch::Contains("random.obj") && Catch::Contains("line 1"));
    if (in.find("dangling") != std::string::npos) CHECK_THAT(it["message"].get<std::string>(), Catch::Contains("does not exist"));
    if (in.find("caf") != std::string::npos) CHECK(in == t.path("odd/caf\\xe9.ply"));
  }
  CHECK(exists(t.path("odd/out/caf\xe9/scan.skin")));
  // Run again (OUT lies inside the scanned folder): nothing new, nothing of OUT taken for a scan.
  const json j2 = last_json(run_dermis(odd));
  CHECK(j2["ran"] == 0);
  CHECK(j2["items"].size() == 3);
  // An output folder deleted: pending again, "output missing", and rebuilt.
  fs::remove_all(t.path("odd/out/caf\xe9"));
  const json st = last_json(run_dermis({"batch", "status", t.path("odd/out"), "--json"}));
  CHECK(st["pending"] == 1);
  CHECK_THAT(st.dump(), Catch::Contains("output missing"));
  CHECK(last_json(run_dermis(odd))["ran"] == 1);
  // The default spelt out, in another spelling, or flags in another order: the same settings.
  fs::create_directories(t.path("one"));
  fs::create_symlink(bunny, t.path("one/bunny.ply"));
  const std::string out = t.path("one_out");
  REQUIRE(last_json(run_dermis({"batch", "capture", t.path("one"), "-o", out, "-q", "--json"}))["ran"] == 1);
  CHECK(last_json(run_dermis({"batch", "capture", t.path("one"), "-o", out, "-q", "--json", "--fraction=2e-2"}))["ran"] == 0);
  CHECK(last_json(run_dermis({"batch", "capture", t.path("one"), "-o", out, "--subdivide-control", "2", "-q", "--json", "--fraction", "0.020"}))["ran"] == 0);
  CHECK(last_json(run_dermis({"batch", "capture", t.path("one"), "-o", out, "-q", "--json", "--subdivide-control", "1"}))["ran"] == 1);
  // Another batch's OUT is not taken over.
  fs::create_directories(t.path("two"));
  fs::create_symlink(shared_scan("goast_smile"), t.path("two/bunny.ply"));
  const RunResult other = run_dermis({"batch", "capture", t.path("two"), "-o", out});
  CHECK(other.exit_code == 2);
  CHECK_THAT(other.err, Catch::Contains("other scans"));
  // More scans on the same OUT are fine.
  CHECK(last_json(run_dermis({"batch", "capture", t.path("one"), t.path("two"), "-o", out, "-q", "--json", "--subdivide-control", "1"}))["ran"] == 1);
  // A truncated archive beside good scans: the scans done, the archive failed with the reason.
  const std::string good = read_file(shared_scan("igea"));
  write_archive(t.path("whole.tar.gz"), {{"igea.ply", good}, {"npm_bunny.ply", read_file(bunny)}});
  const std::string whole = read_file(t.path("whole.tar.gz"));
  write_file(t.path("cut.tar.gz"), whole.substr(0, whole.size() / 2));
  const RunResult cut = run_dermis({"batch", "capture", t.path("one"), t.path("cut.tar.gz"), "-o", t.path("cut_out"), "-q", "--json"});
  CHECK(cut.exit_code == 5);
  const json jc = last_json(cut);
  CHECK(jc["done"].get<int>() >= 1);
  CHECK_THAT(jc.dump(), Catch::Contains("cut.tar.gz"));
}

TEST_CASE("batch hierarchy: changed feature points beside a scan make it pending again", "[batch][hierarchy]") {
  TempDir t;
  fs::create_directories(t.path("faces"));
  fs::create_symlink(shared_scan("ict_face_identity000"), t.path("faces/ict_face_identity000.ply"));
  write_file(t.path("faces/ict_face_identity000.csv"), read_file(shared_landmarks("ict_face_identity000")));
  const std::vector<std::string> run = {"batch", "hierarchy", t.path("faces"), "-o", t.path("out"), "--generic", generic_mesh(),
                                        "--features", generic_features(), "--no-skins", "-q", "--json"};
  REQUIRE(last_json(run_dermis(run))["done"] == 1);
  CHECK(last_json(run_dermis(run))["ran"] == 0);
  std::string csv = read_file(t.path("faces/ict_face_identity000.csv"));
  write_file(t.path("faces/ict_face_identity000.csv"), csv.substr(0, csv.rfind('\n', csv.size() - 2) + 1));  // one point fewer
  const json st = last_json(run_dermis({"batch", "status", t.path("out"), "--json"}));
  CHECK(st["pending"] == 1);
  CHECK(st["items"][0]["message"] == "feature points changed");
  CHECK(last_json(run_dermis(run))["ran"] == 1);
}

TEST_CASE("batch merge: items a dead Slurm task left unfinished are recorded failed, the task ledgers become one", "[batch][slurm]") {
  TempDir t;
  small_folder(t.path("scans"));
  const std::string out = t.path("out");
  batch::Request req;
  req.verb = batch::Verb::kCapture;
  req.scans = {t.path("scans")};
  const std::vector<batch::Item> items = batch::collect_items(req.scans, req.verb, out);
  REQUIRE(items.size() == 3);
  fs::create_directories(out + "/slurm");
  fs::create_directories(out + "/ledger.d");
  write_file(out + "/batch.json", batch::json({{"request", req.to_json()}}).dump());
  batch::json plan_items = batch::json::array();
  for (const batch::Item& it : items) plan_items.push_back(batch::item_json(it));
  write_file(out + "/slurm/plan-test.json", batch::json({{"request", req.to_json()}, {"tasks", 2}, {"items", plan_items}, {"submitted", 1.0}}).dump());
  const auto record = [&](const batch::Item& it, const char* status, double time) {
    return batch::json({{"source", it.source}, {"name", it.name}, {"status", status}, {"time", time}, {"version", batch::program_version()},
                        {"settings_hash", req.settings_hash()}, {"size", it.size}, {"mtime", it.mtime}, {"exit", 0}, {"landmarks", ""},
                        {"landmarks_size", 0}, {"landmarks_mtime", 0}});
  };
  {
    batch::LedgerWriter task0(out + "/ledger.d/7_0.jsonl");
    task0.append(record(items[0], "running", 2.0));
    task0.append(record(items[0], "done", 3.0));
    task0.append(record(items[2], "running", 4.0));  // then the task was killed
  }  // task 1 (items[1]) never started
  fs::create_directories(out + "/" + items[0].name);
  const batch::json st = batch::merge_ledgers(out);
  CHECK(st["done"] == 1);
  CHECK(st["failed"] == 2);
  for (const auto& it : st["items"])
    if (it["status"] == "failed") CHECK_THAT(it["message"].get<std::string>(), Catch::Contains("Slurm task") && Catch::Contains("ended before"));
  CHECK(fs::is_empty(out + "/ledger.d"));
  CHECK(batch::read_ledger(out + "/ledger.jsonl").size() == 5);
  CHECK(exists(out + "/summary.json"));
}

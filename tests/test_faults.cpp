// Faults of the machine, not of the input: a full disk (a small tmpfs, mounted as root), an output
// folder that vanishes or turns read-only mid-run, a SIGKILL in the middle of each writing verb,
// an input truncated by another process while it is read.
#include <fcntl.h>
#include <grp.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <functional>
#include <thread>

#include "support.hpp"

using namespace dermis;
using namespace dermis::test;
namespace fs = std::filesystem;

namespace {

// A tmpfs of `size` on `dir` for the test's lifetime.
class Tmpfs {
 public:
  Tmpfs(const std::string& dir, const char* size) : dir_(dir) {
    fs::create_directories(dir);
    const std::string opts = std::string("size=") + size + ",mode=0777";
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, opts.c_str()) == 0;
    INFO("mount tmpfs on " << dir << ": " << std::strerror(errno) << " (the fault tests run as root, as CI does)");
    REQUIRE(mounted_);
  }
  ~Tmpfs() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }

 private:
  std::string dir_;
  bool mounted_ = false;
};

// Starts the program, as user `uid` when it is not -1; stdout and stderr go to `log`.
pid_t spawn(const std::vector<std::string>& args, const std::string& log, int uid = -1) {
  std::vector<std::string> a = {DERMIS_BINARY};
  a.insert(a.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : a) argv.push_back(s.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    if (uid >= 0 && (::setgroups(0, nullptr) != 0 || ::setgid(gid_t(uid)) != 0 || ::setuid(uid_t(uid)) != 0)) ::_exit(120);
    ::execv(DERMIS_BINARY, argv.data());
    ::_exit(127);
  }
  return pid;
}

// Polls until `ready` or the process has exited (up to `seconds`); true when ready first.
bool wait_until(pid_t pid, const std::function<bool()>& ready, double seconds, int* status, bool* exited) {
  *exited = false;
  for (int i = 0; i < int(seconds * 200); ++i) {
    if (ready()) return true;
    if (::waitpid(pid, status, WNOHANG) == pid) {
      *exited = true;
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

int wait_exit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::vector<std::string> entries(const std::string& dir) {
  std::vector<std::string> r;
  std::error_code ec;
  for (fs::directory_iterator i(dir, ec), end; !ec && i != end; i.increment(ec)) r.push_back(i->path().filename().string());
  std::sort(r.begin(), r.end());
  return r;
}

bool has_part(const std::string& dir) {
  for (const std::string& e : entries(dir))
    if (e.find(".part-") != std::string::npos) return true;
  return false;
}

bool is_mesh_output(const std::string& p) {
  const std::string e = fs::path(p).extension().string();
  return e == ".ply" || e == ".obj" || e == ".stl" || e == ".drc";
}

// The generated scan and its control, shared by the tests below (made once per test).
struct BigScan {
  std::string scan, control;
  explicit BigScan(const TempDir& t, const char* triangles = "2000000") : scan(t.path("big.ply")), control(t.path("c.ply")) {
    REQUIRE(run_dermis({"generate", "--triangles", triangles, "-o", scan}).exit_code == 0);
    REQUIRE(run_dermis({"simplify", scan, "--triangles", "3000", "-o", control}).exit_code == 0);
  }
};

}  // namespace

TEST_CASE("faults: a full disk makes every writing verb exit 4 naming the path, with nothing left on it and the inputs untouched", "[faults]") {
  TempDir t;
  const std::string igea = shared_scan("igea");
  REQUIRE(run_dermis({"simplify", igea, "--triangles", "2000", "-o", t.path("c.ply")}).exit_code == 0);
  REQUIRE(run_dermis({"parameterize", igea, "--control", t.path("c.ply"), "-o", t.path("igea.skin")}).exit_code == 0);
  const std::string control_bytes = read_file(t.path("c.ply")), skin_bytes = read_file(t.path("igea.skin"));
  const std::string full = t.path("full");
  Tmpfs disk(full, "64k");
  const std::vector<std::vector<std::string>> runs = {
      {"parameterize", igea, "--control", t.path("c.ply"), "-o", full + "/igea.skin"},
      {"reconstruct", t.path("igea.skin"), "--control", t.path("c.ply"), "-o", full + "/rebuilt.ply"},
      {"simplify", igea, "--triangles", "100000", "-o", full + "/c.ply"},
      {"subdivide", t.path("c.ply"), "--levels", "3", "-o", full + "/s.obj"},
      {"preview", igea, "-o", full + "/igea.png", "--size", "1600x1200"},
      {"capture", igea, "-o", full + "/cap"},
      {"hierarchy", shared_scan("rvcg_humface"), "--landmarks", shared_landmarks("rvcg_humface"), "--generic", generic_mesh(),
       "--features", generic_features(), "--no-skins", "-o", full + "/h"},
  };
  for (const auto& args : runs) {
    const RunResult r = run_dermis(args);
    INFO(args[0] << ": " << r.err);
    CHECK(r.exit_code == 4);
    CHECK_THAT(r.err, Catch::Contains(full) && Catch::Contains(std::strerror(ENOSPC)));
    CHECK(entries(full).empty());
  }
  CHECK(read_file(t.path("c.ply")) == control_bytes);
  CHECK(read_file(t.path("igea.skin")) == skin_bytes);
  // A batch on the full disk: each item that does not fit fails with the reason, the others go on.
  fs::create_directories(t.path("scans"));
  for (const char* s : {"npm_bunny", "igea", "goast_smile"}) fs::create_symlink(shared_scan(s), t.path(std::string("scans/") + s + ".ply"));
  const RunResult b = run_dermis({"batch", "capture", t.path("scans"), "-o", full + "/b", "--fraction", "0.05", "-q", "--json"});
  INFO(b.out << b.err);
  REQUIRE((b.exit_code == 5 || b.exit_code == 4));
  if (b.exit_code == 5) CHECK_THAT(b.out, Catch::Contains(std::strerror(ENOSPC)));
  else CHECK_THAT(b.err, Catch::Contains(full));
  for (const std::string& e : entries(full + "/b")) {
    INFO(e);
    CHECK(e.find(".part-") == std::string::npos);
    if (fs::is_directory(full + "/b/" + e) && e != "logs") CHECK(exists(full + "/b/" + e + "/summary.json"));  // complete or absent
  }
}

TEST_CASE("faults: an output folder removed mid-run, or made read-only, exits 4 naming the path and leaves no output", "[faults]") {
  TempDir t;
  const BigScan big(t);
  SECTION("removed") {
    const std::string dir = t.path("vanish");
    fs::create_directories(dir);
    const pid_t pid = spawn({"parameterize", big.scan, "--control", big.control, "--subdivide-control", "2", "-o", dir + "/big.skin", "-j", "1"}, t.path("log"));
    int status = 0;
    bool exited = false;
    REQUIRE(wait_until(pid, [&] { return has_part(dir); }, 60, &status, &exited));
    fs::remove_all(dir);
    CHECK(wait_exit(pid) == 4);
    CHECK_THAT(read_file(t.path("log")), Catch::Contains(dir + "/big.skin"));
    CHECK_FALSE(fs::exists(dir));
  }
  SECTION("read-only") {
    // Root writes anywhere: the verb runs as nobody, in a folder nobody owns until it is locked.
    fs::permissions(t.dir(), fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    fs::permissions(big.scan, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read);
    fs::permissions(big.control, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read);
    const std::string dir = t.path("locked");
    fs::create_directories(dir);
    REQUIRE(::chown(dir.c_str(), 65534, 65534) == 0);
    const std::vector<std::string> args = {"parameterize", big.scan, "--control", big.control, "--subdivide-control", "2", "-o", dir + "/big.skin", "-j", "1"};
    const pid_t pid = spawn(args, t.path("log"), 65534);
    int status = 0;
    bool exited = false;
    REQUIRE(wait_until(pid, [&] { return has_part(dir); }, 60, &status, &exited));
    fs::permissions(dir, fs::perms::owner_read | fs::perms::owner_exec | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    CHECK(wait_exit(pid) == 4);
    const std::string log = read_file(t.path("log"));
    CHECK_THAT(log, Catch::Contains(dir + "/big.skin") && Catch::Contains(std::strerror(EACCES)));
    CHECK_FALSE(exists(dir + "/big.skin"));  // at most the .part, which a read-only folder keeps
    // Writable again: the next run removes the leftover with a note and writes the skin.
    fs::permissions(dir, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    const pid_t again = spawn(args, t.path("log2"), 65534);
    CHECK(wait_exit(again) == 0);
    if (log.find(".part-") != std::string::npos) CHECK_THAT(read_file(t.path("log2")), Catch::Contains("removed"));
    CHECK(entries(dir) == std::vector<std::string>{"big.skin"});
  }
}

TEST_CASE("faults: SIGKILL in the middle of each writing verb leaves nothing under the output name but its .part, which the next run removes with a note", "[faults][kill]") {
  TempDir t;
  const BigScan big(t);
  REQUIRE(run_dermis({"parameterize", big.scan, "--control", big.control, "--subdivide-control", "2", "-o", t.path("big.skin")}).exit_code == 0);
  const std::string k = t.path("k");
  fs::create_directories(k);
  struct Case {
    std::string out;
    std::vector<std::string> args;
  };
  const std::vector<Case> cases = {
      {k + "/p.skin", {"parameterize", big.scan, "--control", big.control, "--subdivide-control", "2", "-o", k + "/p.skin", "-j", "1"}},
      {k + "/r.ply", {"reconstruct", t.path("big.skin"), "--control", big.control, "-o", k + "/r.ply", "-j", "1"}},
      // Level 6 (12M triangles, 230 MB): level 5's 60 MB is written and synced within the 50 ms
      // now that its writeback starts as it is written.
      {k + "/s.ply", {"subdivide", big.control, "--levels", "6", "-o", k + "/s.ply", "-j", "1"}},
      {k + "/cap", {"capture", big.scan, "-o", k + "/cap", "-j", "1"}},
      {k + "/h", {"hierarchy", shared_scan("ict_face_identity000"), "--landmarks", shared_landmarks("ict_face_identity000"), "--generic",
                  generic_mesh(), "--features", generic_features(), "-o", k + "/h", "-j", "1"}},
  };
  for (const Case& c : cases) {
    INFO(c.args[0]);
    const pid_t pid = spawn(c.args, t.path("log"));
    int status = 0;
    bool exited = false;
    const bool caught = wait_until(pid, [&] { return has_part(k); }, 60, &status, &exited);
    REQUIRE(caught);  // each verb writes long enough to be caught in the middle
    // Killed 5 ms after its .part appears (50 ms let reconstruct finish and commit first, now and
    // then: its output is written as fast as it is rebuilt).
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
    CHECK_FALSE(fs::exists(c.out));
    for (const std::string& e : entries(k)) CHECK((e.find(".part-" + std::to_string(pid)) != std::string::npos || e.find(".spill-" + std::to_string(pid)) != std::string::npos));
    const RunResult again = run_dermis(c.args);
    CHECK(again.exit_code == 0);
    CHECK_THAT(again.err, Catch::Contains("removed") && Catch::Contains(".part-" + std::to_string(pid)));
    CHECK(fs::exists(c.out));
    CHECK_FALSE(has_part(k));
    fs::remove_all(c.out);
  }
}

TEST_CASE("faults: an input truncated by another process while it is read exits 3 naming it", "[faults]") {
  TempDir t;
  const BigScan big(t, "3000000");
  const std::uint64_t size = fs::file_size(big.scan);
  const std::string out = t.path("o");
  fs::create_directories(out);
  const pid_t pid = spawn({"parameterize", big.scan, "--control", big.control, "--subdivide-control", "2", "-o", out + "/big.skin", "-j", "1"}, t.path("log"));
  int status = 0;
  bool exited = false;
  REQUIRE(wait_until(pid, [&] { return has_part(out); }, 60, &status, &exited));
  REQUIRE(::truncate(big.scan.c_str(), off_t(size * 2 / 5)) == 0);
  CHECK(wait_exit(pid) == 3);
  const std::string log = read_file(t.path("log"));
  CHECK_THAT(log, Catch::Contains(big.scan));
  CHECK(entries(out).empty());
}

TEST_CASE("faults: SIGKILL at any moment of every other writing verb leaves the complete output or none, and at most its .part", "[faults][kill]") {
  TempDir t;
  const BigScan big(t);
  const std::string ict = shared_scan("ict_face_identity000"), lm = shared_landmarks("ict_face_identity000");
  const std::string h = t.path("h");
  REQUIRE(run_dermis({"hierarchy", ict, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "--no-skins", "-o", h}).exit_code == 0);
  const std::string k = t.path("k");
  fs::create_directories(k);
  struct Case {
    std::string out;
    std::vector<std::string> args;
  };
  const std::vector<Case> cases = {
      {k + "/s.ply", {"simplify", big.scan, "--triangles", "5000", "-o", k + "/s.ply"}},
      {k + "/t.drc", {"transform", big.scan, "--scale", "2", "-o", k + "/t.drc"}},
      {k + "/g.ply", {"generate", "--triangles", "20000000", "-o", k + "/g.ply"}},
      {k + "/p.png", {"preview", big.scan, "-o", k + "/p.png", "--size", "1600x1200"}},
      {k + "/d.detail", {"detail", h + "/medium.ply", h + "/preliminary_medium.ply", "-o", k + "/d.detail"}},
      {k + "/rc.ply", {"recompose", h + "/preliminary_medium.ply", h + "/D_M-L.detail", "-o", k + "/rc.ply"}},
      {k + "/fb.ply", {"fit", ict, "--landmarks", lm, "--generic", generic_mesh(), "--features", generic_features(), "-o", k + "/fb.ply"}},
      {k + "/low.ply", {"refine", h + "/preliminary_low.ply", "--scan", ict, "--landmarks", h + "/feature_points_on_model.csv", "-o", k + "/low.ply"}},
      {k + "/lm.csv", {"landmarks", ict, "--generic", generic_mesh(), "--features", generic_features(), "-o", k + "/lm.csv"}},
  };
  for (const Case& c : cases) {
    INFO(c.args[0]);
    const pid_t pid = spawn(c.args, t.path("log"));
    int status = 0;
    bool exited = false;
    const auto t0 = std::chrono::steady_clock::now();
    wait_until(pid, [&] { return has_part(k) || std::chrono::steady_clock::now() - t0 > std::chrono::milliseconds(150); }, 60, &status, &exited);
    if (!exited) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
    }
    if (WIFEXITED(status)) {  // it finished first: the whole output
      CHECK(WEXITSTATUS(status) == 0);
      CHECK(fs::exists(c.out));
      CHECK_FALSE(has_part(k));
    } else {  // killed: the output complete (the kill came after its rename) or absent; at most its .part
      bool part = false;
      for (const std::string& e : entries(k)) {
        if (e == fs::path(c.out).filename().string()) continue;
        CHECK(e.find(".part-" + std::to_string(pid)) != std::string::npos);
        part = true;
      }
      if (fs::exists(c.out)) {
        const std::string bytes = read_file(c.out);
        CHECK_FALSE(bytes.empty());
        if (is_mesh_output(c.out)) CHECK(run_dermis({"info", c.out}).exit_code == 0);
      }
      const RunResult again = run_dermis(c.args);
      CHECK(again.exit_code == 0);
      if (part) CHECK_THAT(again.err, Catch::Contains("removed"));
      CHECK(fs::exists(c.out));
      CHECK_FALSE(has_part(k));
    }
    fs::remove_all(c.out);
  }
}

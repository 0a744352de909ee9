// Running a batch's items: each in a child process of the program (`dermis capture` or
// `dermis hierarchy` into OUT/<item>/), an archive member fed through the child's stdin as the
// archive is read once in order; a ledger record when each starts and ends.
#include <fcntl.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <thread>

#include "engine/batch/batch.hpp"
#include "engine/timing.hpp"
#include "formats/archive.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/interrupt.hpp"

namespace dermis::batch {

namespace fs = std::filesystem;

namespace {

double unix_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string host_name() {
  char b[256] = {};
  ::gethostname(b, sizeof b - 1);
  return b;
}

std::uint64_t physical_memory() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), size = ::sysconf(_SC_PAGE_SIZE);
  return pages > 0 && size > 0 ? std::uint64_t(pages) * std::uint64_t(size) : std::uint64_t(4) << 30;
}

// Why an item's process failed, from its log: the program's own error line, else the last line.
std::string failure_message(const std::string& log, int code) {
  std::ifstream in(log);
  std::string line, error, last;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const std::size_t cr = line.rfind('\r');
    if (cr != std::string::npos) line = line.substr(cr + 1);
    if (line.rfind("dermis: error: ", 0) == 0) error = line.substr(15);
    if (!line.empty()) last = line;
  }
  std::string m = !error.empty() ? error : last;
  if (code > 128 && code < 128 + 65) {
    const int sig = code - 128;
    const char* name = strsignal(sig);
    m = "killed by signal " + std::to_string(sig) + " (" + (name ? name : "?") + ")" + (m.empty() ? "" : "; last words: " + m);
  }
  if (m.empty()) m = "exit " + std::to_string(code) + " without a message";
  if (m.size() > 2000) m = m.substr(0, 2000) + "...";
  return m;
}

struct Running {
  std::size_t index = 0;
  Clock::time_point start;
  std::string log, sidecar;
  std::string hash;
  std::uint64_t estimate = 0;
};

class Runner {
 public:
  Runner(const RunSettings& s, const std::vector<Item>& items, const std::function<void(const Progress&)>& progress)
      : s_(s), items_(items), progress_(progress), ledger_(s.ledger_path.empty() ? (fs::path(s.out_dir) / "ledger.jsonl").string() : s.ledger_path) {
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    jobs_ = s.jobs > 0 ? s.jobs : int(hw);
    threads_ = s.threads > 0 ? s.threads : std::max(1, int(hw) / jobs_);
    limit_ = s.memory_limit ? s.memory_limit : physical_memory() / 2;
    settings_hash_ = s.request.settings_hash();
    logs_ = fs::path(s.out_dir) / "logs";
    std::error_code ec;
    fs::create_directories(logs_, ec);
    if (ec) throw WriteError("cannot create " + logs_.string() + ": " + ec.message());
  }

  RunReport run() {
    const auto t0 = Clock::now();
    const std::vector<ItemStatus> before = item_states(items_, read_ledgers(s_.out_dir), settings_hash_, false, s_.out_dir);
    std::vector<std::size_t> todo;
    RunReport rep;
    for (std::size_t i = 0; i < before.size(); ++i) {
      const State st = before[i].state;
      if (s_.rerun || st == State::kPending || (st == State::kFailed && s_.retry_failed))
        todo.push_back(i);
      else {
        ++rep.skipped;
        rep.skipped_failed += st == State::kFailed;
      }
    }
    progress_state_.skipped = rep.skipped;
    progress_state_.left = todo.size();
    for (std::size_t i = 0; i < todo.size() && !stopping_; ++i) {
      const Item& it = items_[todo[i]];
      wait_for_room(it.memory_estimate);
      if (stopping_) break;
      start(todo[i]);
      ++rep.ran;
    }
    while (!running_.empty()) reap(true);
    reader_.reset();
    rep.seconds = since(t0);
    if (stopping_) throw Interrupted();
    rep.states = item_states(items_, read_ledgers(s_.out_dir), settings_hash_, false, s_.out_dir);
    return rep;
  }

 private:
  json base_record(const Item& it, const char* status) const {
    return {{"source", it.source}, {"name", it.name}, {"status", status}, {"time", unix_now()},
            {"version", program_version()}, {"verb", to_string(s_.request.verb)}, {"settings", s_.request.forwarded},
            {"settings_hash", settings_hash_}, {"size", it.size}, {"mtime", it.mtime}, {"landmarks", it.landmarks},
            {"landmarks_size", it.landmarks_size}, {"landmarks_mtime", it.landmarks_mtime}, {"task", s_.task},
            {"host", host_name()}};
  }

  void wait_for_room(std::uint64_t estimate) {
    while (!running_.empty() && (int(running_.size()) >= jobs_ || memory_used_ + estimate > limit_) && !stopping_) reap(false);
  }

  // Positions the archive reader on `member` of `archive`, reopening it when the member lies
  // behind (or in another archive).
  void seek_member(const std::string& archive, const std::string& member) {
    for (int pass = 0; pass < 2; ++pass) {
      if (!reader_ || reader_path_ != archive) {
        reader_ = std::make_unique<ArchiveReader>(archive);
        reader_path_ = archive;
      }
      ArchiveMember m;
      while (reader_->next(&m))
        if (m.regular && m.name == member) return;
      reader_.reset();
    }
    throw InputError(archive, "member " + member, "the member is no longer in the archive");
  }

  // The bytes of a small member (a sidecar), read by a pass of its own.
  std::string member_bytes(const std::string& archive, const std::string& member) {
    ArchiveReader r(archive);
    ArchiveMember m;
    while (r.next(&m))
      if (m.regular && m.name == member) {
        if (m.size > (std::uint64_t(64) << 20)) throw InputError(archive, "member " + member, "feature points larger than 64 MB");
        std::string bytes;
        char buf[65536];
        for (std::size_t n; (n = r.read(buf, sizeof buf)) > 0;) {
          bytes.append(buf, n);
          if (bytes.size() > (std::size_t(64) << 20)) throw InputError(archive, "member " + member, "feature points larger than 64 MB");
        }
        return bytes;
      }
    throw InputError(archive, "member " + member, "not in the archive");
  }

  void start(std::size_t index) {
    const Item& it = items_[index];
    Running r;
    r.index = index;
    r.start = Clock::now();
    r.estimate = it.memory_estimate;
    r.log = (logs_ / (it.name + ".log")).string();
    if (!it.problem.empty()) {
      json rec = base_record(it, "failed");
      rec["exit"] = 3;
      rec["message"] = it.problem;
      rec["seconds"] = 0;
      ledger_.append(rec);
      ended(it, false, it.problem);
      return;
    }
    ledger_.append(base_record(it, "running"));
    std::vector<std::string> args = {s_.program, to_string(s_.request.verb)};
    const std::string out = (fs::path(s_.out_dir) / it.name).string();
    std::string input_name;
    try {
      if (!it.member.empty()) {
        seek_member(it.path, it.member);
        args.push_back("-");
        input_name = it.source;
      } else {
        args.push_back(it.path);
      }
      if (s_.request.verb == Verb::kHierarchy) {
        args.insert(args.end(), {"--generic", s_.request.generic, "--features", s_.request.features});
        if (!it.landmarks.empty()) {
          if (it.member.empty()) {
            args.insert(args.end(), {"--landmarks", it.landmarks});
          } else {
            // The sidecar is a member too: handed over as a file beside the log, removed at the end.
            r.sidecar = (logs_ / (it.name + ".landmarks" + fs::path(it.landmarks).extension().string())).string();
            write_file_atomic(r.sidecar, member_bytes(it.path, it.landmarks));
            args.insert(args.end(), {"--landmarks", r.sidecar, "--landmarks-name", it.path + ":" + it.landmarks});
          }
        }
      }
    } catch (const InputError& e) {
      reader_.reset();
      json rec = base_record(it, "failed");
      rec["exit"] = 3;
      rec["message"] = e.what();
      rec["seconds"] = since(r.start);
      ledger_.append(rec);
      ended(it, false, e.what());
      return;
    }
    if (!input_name.empty()) args.insert(args.end(), {"--input-name", input_name});
    args.insert(args.end(), {"-o", out, "--threads", std::to_string(threads_)});
    args.insert(args.end(), s_.request.forwarded.begin(), s_.request.forwarded.end());

    const int log_fd = ::open(r.log.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (log_fd < 0) throw WriteError("cannot write " + r.log + ": " + std::strerror(errno));
    int pipe_fd[2] = {-1, -1};
    if (!it.member.empty() && ::pipe2(pipe_fd, O_CLOEXEC) != 0) {
      ::close(log_fd);
      throw WriteError(std::string("cannot make a pipe: ") + std::strerror(errno));
    }
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t parent = ::getpid();
    const pid_t pid = ::fork();
    if (pid < 0) throw WriteError(std::string("cannot start an item's process: ") + std::strerror(errno));
    if (pid == 0) {
      // The child: stops when the batch dies (a SIGKILL of the batch leaves no orphan writing).
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent) ::_exit(143);
      std::signal(SIGPIPE, SIG_DFL);
      const int in = pipe_fd[0] >= 0 ? pipe_fd[0] : ::open("/dev/null", O_RDONLY);
      ::dup2(in, 0);
      ::dup2(log_fd, 1);
      ::dup2(log_fd, 2);
      ::execv(s_.program.c_str(), argv.data());
      const char msg[] = "dermis: error: cannot run the item's program\n";
      (void)!::write(2, msg, sizeof msg - 1);
      ::_exit(127);
    }
    ::close(log_fd);
    if (pipe_fd[0] >= 0) ::close(pipe_fd[0]);
    running_[pid] = r;
    memory_used_ += r.estimate;
    ++progress_state_.running;
    if (!it.member.empty()) {
      running_[pid].hash = feed(pipe_fd[1]);
      ::close(pipe_fd[1]);
    } else {
      running_[pid].hash = file_hash(it.path);
    }
  }

  // Streams the current archive member into the child's stdin, hashing it on the way. A child
  // that stops reading (it failed) ends the feeding; its exit says why.
  std::string feed(int fd) {
    Hasher h;
    std::vector<char> buf(std::size_t(1) << 20);
    bool open = true;
    try {
      for (std::size_t n; (n = reader_->read(buf.data(), buf.size())) > 0;) {
        h.update(buf.data(), n);
        for (std::size_t done = 0; open && done < n;) {
          const ssize_t w = ::write(fd, buf.data() + done, n - done);
          if (w < 0 && errno == EINTR) {
            if (interrupt_requested()) open = false;
            continue;
          }
          if (w <= 0) open = false;  // EPIPE: the child is gone
          else done += std::size_t(w);
        }
      }
    } catch (const InputError&) {
      reader_.reset();  // a damaged member: the child sees a truncated stream and says so
      return "";
    }
    return h.hex();
  }

  void reap(bool all) {
    (void)all;
    for (;;) {
      if (interrupt_requested() && !stopping_) {
        stopping_ = true;
        for (const auto& [pid, r] : running_) ::kill(pid, SIGTERM);
      }
      int status = 0;
      rusage ru {};
      const pid_t pid = ::wait4(-1, &status, WNOHANG, &ru);
      if (pid > 0 && running_.count(pid)) {
        finish(pid, status, ru);
        return;
      }
      if (pid < 0 && errno == ECHILD) {
        running_.clear();
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }

  void finish(pid_t pid, int status, const rusage& ru) {
    const Running r = running_[pid];
    running_.erase(pid);
    memory_used_ -= r.estimate;
    --progress_state_.running;
    const Item& it = items_[r.index];
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::error_code ec;
    if (!r.sidecar.empty()) fs::remove(r.sidecar, ec);
    json rec = base_record(it, "done");
    rec["hash"] = r.hash;
    rec["exit"] = code;
    rec["seconds"] = since(r.start);
    rec["peak_rss"] = std::uint64_t(ru.ru_maxrss) * 1024;
    const fs::path folder = fs::path(s_.out_dir) / it.name;
    if (stopping_ && (code == 130 || code == 143)) {
      rec["status"] = "interrupted";
      rec["message"] = "interrupted";
      ledger_.append(rec);
      return;
    }
    if (code == 0) {
      fs::rename(r.log, folder / "log.txt", ec);
      json outputs = json::array();
      std::vector<std::string> names;
      for (fs::directory_iterator i(folder, ec), end; !ec && i != end; i.increment(ec)) names.push_back(i->path().filename().string());
      std::sort(names.begin(), names.end());
      for (const std::string& n : names) outputs.push_back(n);
      rec["outputs"] = outputs;
      rec["message"] = "";
      ledger_.append(rec);
      ended(it, true, "");
    } else {
      rec["status"] = "failed";
      rec["message"] = failure_message(r.log, code);
      rec["log"] = r.log;
      ledger_.append(rec);
      ended(it, false, rec["message"].get<std::string>());
    }
  }

  void ended(const Item& it, bool ok, const std::string& message) {
    (ok ? progress_state_.done : progress_state_.failed)++;
    if (progress_state_.left) --progress_state_.left;
    progress_state_.last = it.source + (ok ? ": done" : ": failed: " + message);
    progress_state_.seconds = since(t_start_);
    if (progress_) progress_(progress_state_);
  }

  const RunSettings& s_;
  const std::vector<Item>& items_;
  const std::function<void(const Progress&)>& progress_;
  LedgerWriter ledger_;
  int jobs_ = 1, threads_ = 1;
  std::uint64_t limit_ = 0, memory_used_ = 0;
  std::string settings_hash_;
  fs::path logs_;
  std::map<pid_t, Running> running_;
  std::unique_ptr<ArchiveReader> reader_;
  std::string reader_path_;
  bool stopping_ = false;
  Progress progress_state_;
  Clock::time_point t_start_ = Clock::now();
};

}  // namespace

RunReport run_items(const RunSettings& s, const std::vector<Item>& items, const std::function<void(const Progress&)>& progress) {
  std::signal(SIGPIPE, SIG_IGN);  // a child that stops reading its stdin fails on its own
  Runner r(s, items, progress);
  return r.run();
}

}  // namespace dermis::batch

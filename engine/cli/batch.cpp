// dermis batch: capture or hierarchy over many scans, resumable, locally or as a Slurm job array
// (engine/batch/batch.hpp). The flags of the item verb (dermis capture, dermis hierarchy) are
// accepted as they are and recorded; batch's own flags are apart.
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <csignal>
#include <iostream>
#include <set>

#include "engine/batch/batch.hpp"
#include "engine/cli/verbs.hpp"
#include "engine/process/signals.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/interrupt.hpp"
#include "formats/text.hpp"

namespace dermis::cli {

namespace fs = std::filesystem;
using batch::State;

namespace {

constexpr const char* kModes = R"(dermis batch MODE ...: one verb over many scans, resumable.

  dermis batch capture  SCANS... -o OUT [capture's flags: --fraction, --subdivide-control, ...]
  dermis batch hierarchy SCANS... -o OUT --generic G.ply --features G.features.csv [hierarchy's flags]
  dermis batch status OUT [--json]
  dermis batch capture SCANS... -o OUT --slurm [--array-limit 8] [--partition P] [--time 00:30:00]

SCANS: files, folders (walked recursively), text files listing paths (one a line, # comments),
and .zip .tar .tar.gz/.tgz .tar.zst .tar.xz archives, read in place. Each scan gets OUT/<name>/
(the item verb's folder and log.txt); OUT/ledger.jsonl records every start and end. A rerun skips
what is done with the same input, settings and program; --retry-failed redoes failures, --rerun
everything. Exit 0: all done; 5: some failed (named); 2, 3, 4, 130 as for every verb.
Feature points for hierarchy: SCAN.landmarks.csv, SCAN.csv or SCAN.pp beside the scan (or in the
same archive folder), else derived from the generic model.
)";

std::string self_program() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw WriteError("cannot find the program's own path (/proc/self/exe): " + ec.message());
  return p.string();
}

// An exclusive lock on OUT for a local run: two batches on one OUT would run items twice.
class OutLock {
 public:
  OutLock(const std::string& out, bool exclusive) {
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw WriteError("cannot create " + out + ": " + ec.message());
    const std::string p = (fs::path(out) / ".batch.lock").string();
    fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw WriteError("cannot write " + p + ": " + std::strerror(errno));
    held_ = ::flock(fd_, (exclusive ? LOCK_EX : LOCK_SH) | LOCK_NB) == 0;
    if (exclusive && !held_) throw WriteError("another dermis batch is running on " + out + " (it holds " + p + ")");
  }
  ~OutLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  bool held() const { return held_; }

 private:
  int fd_ = -1;
  bool held_ = false;
};

// Whether a batch other than this process runs on OUT.
bool batch_running(const std::string& out) {
  const std::string p = (fs::path(out) / ".batch.lock").string();
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool free = ::flock(fd, LOCK_SH | LOCK_NB) == 0;
  ::close(fd);
  return !free;
}

json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open: not a batch output folder (no batch.json)");
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("request")) throw InputError(path, "", "not a batch description");
  return j;
}

std::string human_status(const json& st, bool verbose) {
  std::string s = std::to_string(st["done"].get<std::size_t>()) + " done, " + std::to_string(st["failed"].get<std::size_t>()) +
                  " failed, " + std::to_string(st["pending"].get<std::size_t>()) + " pending" +
                  (st["running"].get<std::size_t>() ? ", " + std::to_string(st["running"].get<std::size_t>()) + " running" : "") + "\n";
  std::size_t shown = 0;
  for (const json& it : st["items"]) {
    const std::string status = it["status"].get<std::string>();
    if (status == "done") continue;
    if (!verbose && ++shown > 50) {
      s += "  ...\n";
      break;
    }
    const std::string input = it["input"].get<std::string>();
    std::string message = it["message"].get<std::string>();
    if (message.rfind(input + ": ", 0) == 0) message = message.substr(input.size() + 2);  // the reader's message names it too
    s += "  " + status + ": " + input + (message.empty() ? "" : ": " + message) + "\n";
  }
  return s;
}

int status_code(const json& st) { return st["failed"].get<std::size_t>() ? batch::kExitSomeFailed : 0; }

struct BatchOptions {
  std::string out;
  int jobs = 0;
  std::string memory_limit;
  bool retry_failed = false, rerun = false, slurm = false;
  batch::SlurmSettings sl;
  std::string generic, features;
  std::vector<std::string> scans;
};

// The run of `batch capture` / `batch hierarchy`.
int run_batch(batch::Verb verb, const std::vector<std::string>& raw) {
  CLI::App b{std::string("dermis batch ") + batch::to_string(verb) + ": the verb over many scans (dermis batch --help)", std::string("dermis batch ") + batch::to_string(verb)};
  BatchOptions o;
  Common common;
  b.add_option("scans", o.scans, "Scans: files, folders, list files, archives")->required();
  b.add_option("-o,--output", o.out, "Output folder (OUT/<item>/ per scan, OUT/ledger.jsonl)")->required();
  b.add_option("--jobs", o.jobs, "Items at once (default: the machine's cores; each item then gets cores / jobs threads)")->check(CLI::Range(1, 1024));
  b.add_option("--memory-budget", o.memory_limit, "Bytes (K, M, G) the running items' estimated peaks (from each scan's header) may add up to (default: half of RAM); an item above it runs alone. (--memory-limit is the item verb's own, forwarded)");
  b.add_flag("--retry-failed", o.retry_failed, "Run the items that failed again");
  b.add_flag("--rerun", o.rerun, "Run every item again");
  b.add_flag("--slurm", o.slurm, "Submit the pending items as a Slurm job array (sbatch) and a merge job after it");
  b.add_option("--array-limit", o.sl.array_limit, "Array tasks running at once (--array=0-N%LIMIT)")->check(CLI::Range(1, 100000))->capture_default_str();
  b.add_option("--tasks", o.sl.tasks, "Array tasks (default: min(items, 4 x --array-limit)), each a slice of the items")->check(CLI::Range(1, 100000));
  b.add_option("--partition", o.sl.partition, "Slurm partition");
  b.add_option("--time", o.sl.time_limit, "Slurm time limit of each task (--time)");
  b.add_option("--cpus-per-task", o.sl.cpus_per_task, "Slurm CPUs of each task (the item's threads)")->check(CLI::Range(1, 1024))->capture_default_str();
  if (verb == batch::Verb::kHierarchy) {
    b.add_option("--generic", o.generic, "Generic model")->required()->check(CLI::ExistingFile);
    b.add_option("--features", o.features, "Generic model feature points")->required()->check(CLI::ExistingFile);
  }
  add_common(&b, common);
  b.footer(std::string("Every flag of dermis ") + batch::to_string(verb) + " is accepted and forwarded to each item (dermis " +
           batch::to_string(verb) + " --help).");

  // The item verb's parser: which flags are its, and whether the forwarded ones parse.
  CLI::App item{"item"};
  Common item_common;
  // (the options are bound to what the returned Run owns: it must live as long as the parser)
  const Run item_run = (verb == batch::Verb::kCapture ? attach_capture : attach_hierarchy)(&item, item_common);

  std::vector<std::string> mine, forwarded;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const std::string& a = raw[i];
    if (a == "--help" || a == "-h") {
      std::cout << b.help();
      throw CLI::Success();
    }
    if (a.size() < 2 || a[0] != '-' || a == "--" || (std::isdigit(static_cast<unsigned char>(a[1])) != 0)) {
      mine.push_back(a);
      continue;
    }
    const std::size_t eq = a.find('=');
    const std::string name = a.substr(0, eq);
    const auto takes = [&](const CLI::Option* opt) { return eq == std::string::npos && opt->get_items_expected_max() > 0 ? std::max(1, opt->get_items_expected_min()) : 0; };
    std::vector<std::string>* to = nullptr;
    const CLI::Option* opt = b.get_option_no_throw(name);
    if (opt) to = &mine;
    else if ((opt = item.get_option_no_throw(name)) != nullptr && name != "--input-name" && name != "--landmarks" && name != "--generic" && name != "--features")
      to = &forwarded;
    else
      throw SettingsError(name, std::string("neither a flag of dermis batch nor of dermis ") + batch::to_string(verb) + (name == "--landmarks" || name == "--input-name" ? " that batch can forward (batch finds each scan's own)" : ""));
    to->push_back(a);
    for (int k = takes(opt); k > 0 && i + 1 < raw.size(); --k) to->push_back(raw[++i]);
  }
  std::vector<std::string> rev(mine.rbegin(), mine.rend());
  b.parse(rev);
  {  // the forwarded flags must parse as the item verb's
    std::vector<std::string> probe = {"-", "-o", "/nonexistent/probe"};
    if (verb == batch::Verb::kHierarchy) probe.insert(probe.end(), {"--generic", o.generic, "--features", o.features});
    probe.insert(probe.end(), forwarded.begin(), forwarded.end());
    std::vector<std::string> rp(probe.rbegin(), probe.rend());
    try {
      item.parse(rp);
    } catch (const CLI::ParseError& e) {
      throw SettingsError(batch::to_string(verb), e.what());
    }
  }

  batch::RunSettings rs;
  rs.request.verb = verb;
  for (const CLI::Option* opt : item.get_options()) {
    if (opt->get_lnames().empty()) continue;  // the positional scan
    const std::string name = "--" + opt->get_lnames().front();
    if (name == "--output" || name == "--input-name" || name == "--threads" || name == "--json" || name == "--quiet" || name == "--help" ||
        name == "--landmarks" || name == "--landmarks-name" || name == "--generic" || name == "--features")
      continue;
    std::vector<std::string> values = opt->count() ? opt->results() : std::vector<std::string>{opt->get_default_str()};
    if (opt->get_type_size() == 0) values = {opt->count() ? "true" : "false"};  // a flag
    std::string v;
    for (std::string x : values) {
      char* end = nullptr;
      const double d = std::strtod(x.c_str(), &end);
      if (!x.empty() && end && *end == '\0') x = format_number("%.17g", d);
      v += (v.empty() ? "" : " ") + x;
    }
    rs.request.canonical.push_back(name + "=" + v);
  }
  std::sort(rs.request.canonical.begin(), rs.request.canonical.end());
  for (const std::string& s : o.scans) rs.request.scans.push_back(fs::absolute(s).lexically_normal().string());
  rs.request.forwarded = forwarded;
  if (!o.generic.empty()) rs.request.generic = fs::absolute(o.generic).lexically_normal().string();
  if (!o.features.empty()) rs.request.features = fs::absolute(o.features).lexically_normal().string();
  rs.out_dir = o.out;
  rs.program = self_program();
  rs.jobs = o.jobs;
  rs.threads = common.threads;
  rs.retry_failed = o.retry_failed;
  rs.rerun = o.rerun;
  if (!o.memory_limit.empty()) rs.memory_limit = parse_bytes("--memory-limit", o.memory_limit);

  std::error_code ec;
  if (fs::exists(o.out, ec) && !fs::is_directory(o.out, ec)) throw WriteError("cannot write the batch to " + o.out + ": it is a file");
  OutLock lock(o.out, true);
  {  // an OUT of another batch is not taken over: its items would be forgotten, or overwritten
    const std::string desc = (fs::path(o.out) / "batch.json").string();
    std::ifstream in(desc);
    const json old = in ? json::parse(in, nullptr, false) : json();
    if (old.is_object() && old.contains("request") && old["request"].is_object()) {
      const json& r = old["request"];
      std::vector<std::string> missing;
      if (r.value("verb", std::string()) != batch::to_string(verb))
        throw SettingsError("-o", o.out + " holds a batch " + r.value("verb", std::string("?")) + "; give another -o");
      if (r.contains("scans") && r["scans"].is_array())
        for (const json& sc : r["scans"])
          if (sc.is_string() && std::find(rs.request.scans.begin(), rs.request.scans.end(), sc.get<std::string>()) == rs.request.scans.end())
            missing.push_back(sc.get<std::string>());
      if (!missing.empty())
        throw SettingsError("-o", o.out + " holds the batch of other scans (" + missing.front() + (missing.size() > 1 ? ", ..." : "") +
                                      "): give them again to resume it (more may be added), or another -o");
    }
  }
  const std::vector<batch::Item> items = batch::collect_items(rs.request.scans, verb, o.out);
  if (items.empty()) throw InputError(o.scans.front(), "", "no scans found (.ply .obj .stl .drc, in folders, lists or archives)");
  write_file_atomic((fs::path(o.out) / "batch.json").string(),
                    json({{"schema", "dermis.batch-request/1"}, {"request", rs.request.to_json()}, {"items", items.size()}}).dump(1, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n");

  if (o.slurm) {
    std::vector<batch::Item> pending;
    for (const batch::ItemStatus& s : batch::item_states(items, batch::read_ledgers(o.out), rs.request.settings_hash(), false, o.out))
      if (o.rerun || s.state == State::kPending || (s.state == State::kFailed && o.retry_failed)) pending.push_back(s.item);
    const batch::SlurmSubmission sub = batch::submit_slurm(rs, o.sl, pending);
    json j = {{"schema", "dermis.batch-submit/1"}, {"out", o.out}, {"items", sub.items}, {"tasks", sub.tasks},
              {"array_job", sub.array_job}, {"merge_job", sub.merge_job}, {"script", sub.script}, {"plan", sub.plan}};
    emit(common, j, sub.items ? "submitted " + std::to_string(sub.items) + " items as job array " + sub.array_job + " (" +
                                    std::to_string(sub.tasks) + " tasks) and merge job " + sub.merge_job + "; follow with dermis batch status " + o.out + "\n"
                              : "nothing to submit: every item is done (or failed: --retry-failed)\n");
    return 0;
  }

  const bool tty = ::isatty(2) != 0;
  const auto progress = [&](const batch::Progress& p) {
    if (common.quiet) return;
    const std::size_t ended = p.done + p.failed;
    const double rate = p.seconds > 0 ? double(ended) / p.seconds * 60 : 0;
    const double eta = rate > 0 ? double(p.left) / rate : 0;
    const std::string line = "batch: " + std::to_string(p.done) + " done, " + std::to_string(p.failed) + " failed, " +
                             std::to_string(p.left) + " left; " + format_number("%.1f", rate) + " items/min" +
                             (p.left ? ", ETA " + format_number("%.1f", eta) + " min" : "");
    if (tty) std::cerr << "\r\033[K" << line << (p.left ? "" : "\n") << std::flush;
    else std::cerr << line << " (" << p.last << ")\n";
  };
  batch::RunReport rep;
  try {
    rep = batch::run_items(rs, items, progress);
  } catch (const Interrupted&) {
    const json st = batch::status_json(batch::item_states(items, batch::read_ledgers(o.out), rs.request.settings_hash(), false, o.out), o.out);
    std::cerr << "\ndermis: batch interrupted: " << human_status(st, false)
              << "dermis: the items in flight were stopped; the next run of the same command resumes (dermis batch status " << o.out << ")\n";
    return interrupt_signal() == SIGTERM ? 128 + SIGTERM : 130;
  }
  json st = batch::status_json(rep.states, o.out);
  st["ran"] = rep.ran;
  st["skipped"] = rep.skipped;
  st["seconds"] = rep.seconds;
  const std::size_t skipped_done = rep.skipped - rep.skipped_failed;
  emit(common, st, "batch " + std::string(batch::to_string(verb)) + " in " + o.out + ": ran " + std::to_string(rep.ran) + " in " +
                       format_number("%.2f", rep.seconds) + " s, skipped " + std::to_string(skipped_done) + " done before" +
                       (rep.skipped_failed ? " and " + std::to_string(rep.skipped_failed) + " failed before (--retry-failed runs them)" : "") + "; " +
                       human_status(st, false));
  return status_code(st);
}

int run_status(const std::vector<std::string>& raw) {
  CLI::App b{"dermis batch status"};
  std::string out;
  Common common;
  b.add_option("out", out, "A batch's output folder")->required();
  add_common(&b, common);
  std::vector<std::string> rev(raw.rbegin(), raw.rend());
  b.parse(rev);
  const std::string desc_path = (fs::path(out) / "batch.json").string();
  const json desc = read_json_file(desc_path);
  batch::Request req;
  try {
    req = batch::Request::from_json(desc["request"]);
  } catch (const json::exception& e) {
    throw InputError(desc_path, "", std::string("not a batch description: ") + e.what());
  }
  const std::vector<json> records = batch::read_ledgers(out);
  std::vector<batch::Item> items;
  try {
    items = batch::collect_items(req.scans, req.verb, out);
  } catch (const InputError& e) {
    // The inputs are gone (or unreadable): the ledger's own account of its items.
    std::cerr << "dermis: note: " << e.what() << "; the items below are the ledger's, their inputs unchecked\n";
    std::set<std::string> seen;
    for (auto r = records.rbegin(); r != records.rend(); ++r) {
      const std::string src = (*r)["source"].get<std::string>();
      if (!seen.insert(src).second) continue;
      batch::Item it;
      it.source = src;
      it.name = r->value("name", std::string("?"));
      it.size = r->value("size", std::uint64_t(0));
      it.mtime = r->value("mtime", std::int64_t(0));
      it.landmarks = r->value("landmarks", std::string());
      it.landmarks_size = r->value("landmarks_size", std::uint64_t(0));
      it.landmarks_mtime = r->value("landmarks_mtime", std::int64_t(0));
      items.insert(items.begin(), it);
    }
  }
  const bool live = batch_running(out) || batch::slurm_jobs_active(out);
  const json st = batch::status_json(batch::item_states(items, records, req.settings_hash(), live, out), out);
  emit(common, st, human_status(st, true));
  return status_code(st);
}

int run_task(const std::vector<std::string>& raw) {
  CLI::App b{"dermis batch task"};
  std::string out, plan;
  int task = -1;
  Common common;
  b.add_option("out", out, "The batch's output folder")->required();
  b.add_option("--plan", plan, "The plan written at submission")->required();
  b.add_option("--task", task, "The array index")->required()->check(CLI::Range(0, 1 << 30));
  add_common(&b, common);
  std::vector<std::string> rev(raw.rbegin(), raw.rend());
  b.parse(rev);
  const batch::RunReport rep = batch::run_slurm_task(out, plan, task, self_program(), [&](const batch::Progress& p) {
    if (!common.quiet) std::cerr << "batch task " << task << ": " << p.last << "\n";
  });
  std::size_t failed = 0;
  for (const auto& s : rep.states) failed += s.state == State::kFailed;
  std::cerr << "batch task " << task << ": ran " << rep.ran << " items, " << failed << " failed\n";
  return 0;  // the items' failures are in the ledger; the task itself did its work
}

int run_merge(const std::vector<std::string>& raw) {
  CLI::App b{"dermis batch merge"};
  std::string out;
  Common common;
  b.add_option("out", out, "The batch's output folder")->required();
  add_common(&b, common);
  std::vector<std::string> rev(raw.rbegin(), raw.rend());
  b.parse(rev);
  const json st = batch::merge_ledgers(out);
  emit(common, st, "merged the ledgers of " + out + ": " + human_status(st, false));
  return 0;
}

}  // namespace

Run attach_batch(CLI::App* app, Common& common) {
  (void)common;
  app->prefix_command();
  app->allow_extras();
  app->footer(kModes);
  return [app] {
    std::vector<std::string> raw = app->remaining();
    if (raw.empty()) {
      std::cout << kModes;
      throw SettingsError("batch", "give a mode: capture, hierarchy, status");
    }
    const std::string mode = raw.front();
    raw.erase(raw.begin());
    if (mode == "capture") return run_batch(batch::Verb::kCapture, raw);
    if (mode == "hierarchy") return run_batch(batch::Verb::kHierarchy, raw);
    if (mode == "status") return run_status(raw);
    if (mode == "task") return run_task(raw);
    if (mode == "merge") return run_merge(raw);
    throw SettingsError("batch", "unknown mode '" + mode + "' (capture, hierarchy, status)");
  };
}

}  // namespace dermis::cli

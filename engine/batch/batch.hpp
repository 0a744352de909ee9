// `dermis batch`: one verb (capture, hierarchy) over many scans: files, folders, list files and
// archives read in place (engine/batch/items.cpp); each item run by a child process of the
// program into OUT/<item>/ (engine/batch/run.cpp), within --jobs and a memory budget; every start
// and end appended to a ledger that survives a kill (engine/batch/ledger.cpp), from which a rerun
// resumes and `batch status` reports; Slurm job arrays when one machine is not enough
// (engine/batch/slurm.cpp).
//
// OUT holds: <item>/ (the item verb's folder, plus log.txt), ledger.jsonl, batch.json (what the
// last run was asked), logs/<item>.log (the log of an item that failed or runs), and for Slurm
// slurm/ (scripts, plans, task logs) and ledger.d/ (a ledger per array task, merged at the end).
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace dermis::batch {

using json = nlohmann::ordered_json;

constexpr int kExitSomeFailed = 5;

enum class Verb { kCapture, kHierarchy };
const char* to_string(Verb v);
Verb parse_verb(const std::string& s);  // SettingsError

// One scan of the batch.
struct Item {
  std::string name;    // its folder under OUT
  std::string source;  // its identity and what messages call it: a path, or ARCHIVE:MEMBER (absolute)
  std::string path;    // the file, or the archive holding the member
  std::string member;  // inside the archive; empty for a file
  std::uint64_t size = 0;
  std::int64_t mtime = 0;        // nanoseconds for a file, seconds (the member's header) for a member
  std::string landmarks;         // a sidecar file of feature points (a path, or a member of the same archive)
  std::uint64_t landmarks_size = 0;
  std::int64_t landmarks_mtime = 0;
  std::string problem;           // set: the item fails without running (not a mesh, listed but missing)
  std::uint64_t vertices = 0, triangles = 0;  // estimated from the header or the size
  std::uint64_t memory_estimate = 0;          // bytes the item's process is expected to peak at
};

// Expands SCANS (files, folders walked recursively, following links to folders, list files of
// paths, archives) into items in a stable order with unique folder names; `exclude` (the batch's
// OUT) is not walked. Files that cannot be scans (dangling links, damaged archives, members named
// twice, other file types) are items with a problem, which fail without running. Throws
// InputError (an argument that does not exist, a list that includes itself).
std::vector<Item> collect_items(const std::vector<std::string>& scans, Verb verb, const std::string& exclude = "");
json item_json(const Item& it);
Item item_from_json(const json& j);

// What a run was asked: the verb, the scans, the item verb's flags as given, and the files whose
// content is part of the settings (the generic model and its features for hierarchy).
struct Request {
  Verb verb = Verb::kCapture;
  std::vector<std::string> scans;      // absolute
  std::vector<std::string> forwarded;  // flags of the item verb, as given
  // Every setting of the item verb, given or default, as NAME=VALUE in name order with numbers
  // in one spelling: what the settings hash is over, so that "--fraction 0.02", "--fraction=2e-2"
  // and nothing (the default) are one setting.
  std::vector<std::string> canonical;
  std::string generic, features;       // hierarchy; absolute
  json to_json() const;
  static Request from_json(const json& j);
  // The identity of the settings: the verb, the flags, the program's version and the content of
  // generic and features. Items done under another are pending again.
  std::string settings_hash() const;
};

std::string program_version();

// XXH3-128 of content, in hexadecimal: an input's identity.
class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;
  void update(const void* data, std::size_t n);
  std::string hex() const;

 private:
  void* state_;
};
std::string file_hash(const std::string& path);  // "missing" when it cannot be read

// ---- the ledger (engine/batch/ledger.cpp) ----

// Appends records as single lines, each fsynced: a kill loses at most the line being written,
// whose torn remains are cut off when the ledger is next opened.
class LedgerWriter {
 public:
  explicit LedgerWriter(const std::string& path);  // throws WriteError
  ~LedgerWriter();
  LedgerWriter(const LedgerWriter&) = delete;
  LedgerWriter& operator=(const LedgerWriter&) = delete;
  void append(const json& record);  // throws WriteError
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// The records of OUT/ledger.jsonl and OUT/ledger.d/*.jsonl, in time order. A torn last line is
// skipped; any other unreadable line is an InputError naming the file and line.
std::vector<json> read_ledgers(const std::string& out_dir);
std::vector<json> read_ledger(const std::string& path);
// The same on bytes (`name` in errors): every entry the states read checked for its type.
std::vector<json> parse_ledger(std::string_view text, const std::string& name);

// ---- status ----

enum class State { kDone, kFailed, kPending, kRunning };
const char* to_string(State s);

struct ItemStatus {
  Item item;
  State state = State::kPending;
  std::string why;      // pending: new, input changed, settings changed, ...; failed: the message
  int exit_code = 0;
  double seconds = 0;
  std::uint64_t peak_rss = 0;
  std::string hash;     // of the input, when known
  bool unchanged_identity = false;  // size and mtime as recorded (no need to hash again)
};

// Each item's state from the ledgers' last record about it. `live`: records marked running are
// of a batch that still runs (else they were cut off by a kill: pending).
// An item done whose folder is gone, or whose feature points changed, is pending again.
std::vector<ItemStatus> item_states(const std::vector<Item>& items, const std::vector<json>& records,
                                    const std::string& settings_hash, bool live, const std::string& out_dir);
json status_json(const std::vector<ItemStatus>& states, const std::string& out_dir);

// ---- running (engine/batch/run.cpp) ----

struct RunSettings {
  Request request;
  std::string out_dir;
  std::string program;      // the dermis executable the items run in
  int jobs = 0;             // items at once; 0: the machine's cores
  int threads = 0;          // threads of each item; 0: cores / jobs (at least 1)
  std::uint64_t memory_limit = 0;  // the items' estimates running at once stay below it; 0: half of RAM
  bool retry_failed = false, rerun = false;
  std::string ledger_path;  // empty: OUT/ledger.jsonl
  std::string task;         // a Slurm task's id (recorded), empty locally
};

struct Progress {
  std::size_t done = 0, failed = 0, left = 0, running = 0, skipped = 0;
  double seconds = 0;
  std::string last;  // the item that just ended, and how
};

struct RunReport {
  std::vector<ItemStatus> states;  // every item, after the run
  std::size_t ran = 0, skipped = 0;  // skipped: done before, or failed before (without --retry-failed)
  std::size_t skipped_failed = 0;
  double seconds = 0;
};

// Runs the items that are not done (all with rerun, failed ones again with retry_failed). One
// failing item never stops the others. Throws Interrupted (after the children in flight were
// stopped and recorded), WriteError (the ledger or OUT cannot be written).
RunReport run_items(const RunSettings& s, const std::vector<Item>& items, const std::function<void(const Progress&)>& progress);

// The per-item memory estimate of a verb for a scan of v vertices and t triangles.
std::uint64_t memory_estimate(Verb verb, std::uint64_t vertices, std::uint64_t triangles);

// ---- Slurm (engine/batch/slurm.cpp) ----

struct SlurmSettings {
  int array_limit = 8;
  int tasks = 0;  // array tasks; 0: min(items, 4 x array_limit)
  std::string partition, time_limit;
  int cpus_per_task = 1;
};

struct SlurmSubmission {
  std::string array_job, merge_job, script, plan;
  std::size_t items = 0, tasks = 0;
};

// Writes OUT/slurm/batch-STAMP.sbatch and plan-STAMP.json for `pending` and submits the array,
// then the merge job after it (afterany). Throws WriteError, InputError (sbatch refused).
SlurmSubmission submit_slurm(const RunSettings& s, const SlurmSettings& slurm, const std::vector<Item>& pending);
// One array task: its slice of the plan, with its own ledger under OUT/ledger.d/.
RunReport run_slurm_task(const std::string& out_dir, const std::string& plan_path, int task, const std::string& program,
                         const std::function<void(const Progress&)>& progress);
// After the array: items a task left without an end are recorded failed; the ledgers become one
// OUT/ledger.jsonl (rewritten atomically); OUT/summary.json. Returns the status.
json merge_ledgers(const std::string& out_dir);
// Whether a Slurm job of this batch is still queued or running (squeue), for `batch status`.
bool slurm_jobs_active(const std::string& out_dir);

}  // namespace dermis::batch

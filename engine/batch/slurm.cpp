// Slurm: a batch's pending items as a job array (each task a slice, with a ledger of its own),
// and a job after it that merges the ledgers.
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <set>

#include "engine/batch/batch.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"

namespace dermis::batch {

namespace fs = std::filesystem;

namespace {

std::string quote(const std::string& s) {
  std::string r = "'";
  for (char c : s) r += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return r + "'";
}

// Runs a command line through the shell; its stdout, or InputError with its output.
std::string run_command(const std::string& command, const char* what) {
  std::FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) throw WriteError(std::string("cannot run ") + what + ": " + std::strerror(errno));
  std::string out;
  char buf[4096];
  for (std::size_t n; (n = std::fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  const int status = ::pclose(p);
  if (status != 0) throw InputError(what, "", "failed (" + std::to_string(WEXITSTATUS(status)) + "): " + out);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

std::string job_id(const std::string& parsable) {
  const std::string first = parsable.substr(parsable.rfind('\n') == std::string::npos ? 0 : parsable.rfind('\n') + 1);
  return first.substr(0, first.find(';'));
}

json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open");
  json j = json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw InputError(path, "", "not a JSON object");
  return j;
}

std::string stamp() {
  const std::time_t t = std::time(nullptr);
  char b[64];
  std::strftime(b, sizeof b, "%Y%m%d-%H%M%S", std::gmtime(&t));
  return std::string(b) + "-" + std::to_string(::getpid());
}

}  // namespace

SlurmSubmission submit_slurm(const RunSettings& s, const SlurmSettings& slurm, const std::vector<Item>& pending) {
  SlurmSubmission sub;
  sub.items = pending.size();
  if (pending.empty()) return sub;
  const fs::path dir = fs::absolute(fs::path(s.out_dir) / "slurm");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw WriteError("cannot create " + dir.string() + ": " + ec.message());
  const int limit = std::max(1, slurm.array_limit);
  sub.tasks = slurm.tasks > 0 ? std::min<std::size_t>(std::size_t(slurm.tasks), pending.size())
                              : std::min<std::size_t>(pending.size(), std::size_t(4 * limit));
  const std::string st = stamp();
  const std::string out_abs = fs::absolute(s.out_dir).lexically_normal().string();
  json items = json::array();
  for (const Item& it : pending) items.push_back(item_json(it));
  const json plan = {{"schema", "dermis.batch-plan/1"}, {"request", s.request.to_json()}, {"out", out_abs}, {"tasks", sub.tasks},
                     {"items", items}, {"submitted", std::time(nullptr)}};
  sub.plan = (dir / ("plan-" + st + ".json")).string();
  write_file_atomic(sub.plan, plan.dump(1, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n");
  std::string script = "#!/bin/sh\n#SBATCH --job-name=dermis-batch\n";
  script += "#SBATCH --array=0-" + std::to_string(sub.tasks - 1) + "%" + std::to_string(limit) + "\n";
  script += "#SBATCH --output=" + (dir / "%A_%a.out").string() + "\n";
  script += "#SBATCH --cpus-per-task=" + std::to_string(std::max(1, slurm.cpus_per_task)) + "\n";
  if (!slurm.partition.empty()) script += "#SBATCH --partition=" + slurm.partition + "\n";
  if (!slurm.time_limit.empty()) script += "#SBATCH --time=" + slurm.time_limit + "\n";
  script += "# dermis batch: " + std::to_string(pending.size()) + " items of " + out_abs + ", a slice per task\n";
  script += "exec " + quote(s.program) + " batch task " + quote(out_abs) + " --plan " + quote(sub.plan) +
            " --task \"$SLURM_ARRAY_TASK_ID\" --quiet\n";
  sub.script = (dir / ("batch-" + st + ".sbatch")).string();
  write_file_atomic(sub.script, script);
  fs::permissions(sub.script, fs::perms::owner_exec, fs::perm_options::add, ec);
  sub.array_job = job_id(run_command("sbatch --parsable " + quote(sub.script), "sbatch"));
  std::string merge = "sbatch --parsable --job-name=dermis-batch-merge --dependency=afterany:" + sub.array_job +
                      " --output=" + quote((dir / "merge-%j.out").string());
  if (!slurm.partition.empty()) merge += " --partition=" + quote(slurm.partition);
  if (!slurm.time_limit.empty()) merge += " --time=" + quote(slurm.time_limit);
  merge += " --wrap " + quote("exec " + quote(s.program) + " batch merge " + quote(out_abs) + " --quiet");
  sub.merge_job = job_id(run_command(merge, "sbatch (the merge job)"));
  LedgerWriter jobs((dir / "jobs.jsonl").string());
  jobs.append({{"source", "slurm"}, {"status", "submitted"}, {"array", sub.array_job}, {"merge", sub.merge_job}, {"plan", sub.plan},
               {"items", sub.items}, {"tasks", sub.tasks}, {"time", double(std::time(nullptr))}});
  return sub;
}

RunReport run_slurm_task(const std::string& out_dir, const std::string& plan_path, int task, const std::string& program,
                         const std::function<void(const Progress&)>& progress) {
  const json plan = read_json(plan_path);
  std::vector<Item> mine;
  RunSettings s;
  try {
    const std::size_t tasks = plan.at("tasks").get<std::size_t>();
    const json& items = plan.at("items");
    for (std::size_t i = 0; i < items.size(); ++i)
      if (tasks && i % tasks == std::size_t(task)) mine.push_back(item_from_json(items[i]));
    s.request = Request::from_json(plan.at("request"));
  } catch (const json::exception& e) {
    throw InputError(plan_path, "", std::string("not a batch plan: ") + e.what());
  }
  s.out_dir = out_dir;
  s.program = program;
  s.jobs = 1;
  const char* cpus = std::getenv("SLURM_CPUS_PER_TASK");
  s.threads = cpus ? std::max(1, std::atoi(cpus)) : 1;
  s.rerun = true;  // the plan holds only what was pending when it was submitted
  const char* array = std::getenv("SLURM_ARRAY_JOB_ID");
  s.task = std::string(array ? array : "local") + "_" + std::to_string(task);
  s.ledger_path = (fs::path(out_dir) / "ledger.d" / (s.task + ".jsonl")).string();
  return run_items(s, mine, progress);
}

namespace {
json merge_ledgers_of(const std::string& out_dir);
}

json merge_ledgers(const std::string& out_dir) {
  try {
    return merge_ledgers_of(out_dir);
  } catch (const json::exception& e) {
    throw InputError(out_dir, "", std::string("a plan or batch.json that is not batch's: ") + e.what());
  }
}

namespace {
json merge_ledgers_of(const std::string& out_dir) {
  const fs::path out(out_dir);
  std::vector<json> records = read_ledgers(out_dir);
  std::map<std::string, std::string> last_status;
  for (const json& r : records) last_status[r["source"].get<std::string>()] = r["status"].get<std::string>();
  // Items of a plan that no task ended: the task died (a time limit, a node lost) or never ran.
  std::error_code ec;
  const double now = double(std::time(nullptr));
  for (fs::directory_iterator i(out / "slurm", ec), end; !ec && i != end; i.increment(ec)) {
    const std::string name = i->path().filename().string();
    if (name.rfind("plan-", 0) != 0 || i->path().extension() != ".json") continue;
    const json plan = read_json(i->path().string());
    const double submitted = plan.value("submitted", 0.0);
    const std::size_t tasks = plan.value("tasks", std::size_t(1));
    const json& items = plan.at("items");
    for (std::size_t k = 0; k < items.size(); ++k) {
      const Item it = item_from_json(items[k]);
      const auto f = last_status.find(it.source);
      double last_time = 0;
      for (const json& r : records)
        if (r["source"] == it.source) last_time = std::max(last_time, r.value("time", 0.0));
      if (f != last_status.end() && f->second != "running" && last_time >= submitted) continue;
      json rec = {{"source", it.source}, {"name", it.name}, {"status", "failed"}, {"time", now}, {"version", program_version()},
                  {"settings_hash", Request::from_json(plan.at("request")).settings_hash()}, {"size", it.size}, {"mtime", it.mtime},
                  {"exit", 1}, {"message", "its Slurm task (array index " + std::to_string(k % std::max<std::size_t>(1, tasks)) +
                                               ") ended before the item finished; see " + (out / "slurm").string() + "/*_" +
                                               std::to_string(k % std::max<std::size_t>(1, tasks)) + ".out"}};
      records.push_back(rec);
      last_status[it.source] = "failed";
    }
  }
  std::string text;
  for (const json& r : records) text += r.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n";
  write_file_atomic((out / "ledger.jsonl").string(), text);
  for (fs::directory_iterator i(out / "ledger.d", ec), end; !ec && i != end; i.increment(ec))
    if (i->path().extension() == ".jsonl") fs::remove(i->path(), ec);
  const Request req = Request::from_json(read_json((out / "batch.json").string()).at("request"));
  const std::vector<Item> all = collect_items(req.scans, req.verb, out_dir);
  json status = status_json(item_states(all, read_ledgers(out_dir), req.settings_hash(), false, out_dir), out_dir);
  write_file_atomic((out / "summary.json").string(), status.dump(1, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n");
  return status;
}
}  // namespace

bool slurm_jobs_active(const std::string& out_dir) {
  std::vector<json> jobs;
  try {
    jobs = read_ledger((fs::path(out_dir) / "slurm" / "jobs.jsonl").string());
  } catch (const InputError&) {
    return false;
  }
  if (jobs.empty()) return false;
  const std::string ids = jobs.back().value("array", std::string()) + "," + jobs.back().value("merge", std::string());
  try {
    return !run_command("squeue -h -o %i -j " + quote(ids), "squeue").empty();
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace dermis::batch

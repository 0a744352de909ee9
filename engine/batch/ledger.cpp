// The ledger: one JSON record per line, appended and fsynced, read back into each item's state.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "engine/batch/batch.hpp"
#include "formats/error.hpp"

namespace dermis::batch {

namespace fs = std::filesystem;

LedgerWriter::LedgerWriter(const std::string& path) : path_(path) {
  std::error_code ec;
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path(), ec);
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) throw WriteError("cannot open the ledger " + path + ": " + std::strerror(errno));
  // A kill in the middle of an append leaves a line without its end: cut it off, so the next
  // record starts a line of its own.
  struct stat st {};
  if (::fstat(fd_, &st) == 0 && st.st_size > 0) {
    char last = '\n';
    if (::pread(fd_, &last, 1, st.st_size - 1) == 1 && last != '\n') {
      off_t keep = st.st_size - 1;
      char c = 0;
      while (keep > 0 && ::pread(fd_, &c, 1, keep - 1) == 1 && c != '\n') --keep;
      if (::ftruncate(fd_, keep) != 0) throw WriteError("cannot repair the ledger " + path + ": " + std::strerror(errno));
    }
  }
}

LedgerWriter::~LedgerWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void LedgerWriter::append(const json& record) {
  const std::string line = record.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n";
  std::size_t done = 0;
  while (done < line.size()) {
    const ssize_t n = ::write(fd_, line.data() + done, line.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw WriteError("cannot write the ledger " + path_ + ": " + std::strerror(n < 0 ? errno : ENOSPC));
    done += std::size_t(n);
  }
  if (::fsync(fd_) != 0) throw WriteError("cannot write the ledger " + path_ + ": " + std::strerror(errno));
}

namespace {

// The types of the entries the states are computed from; others are the record's own.
const char* record_problem(const json& j) {
  if (!j.is_object()) return "not a JSON object";
  if (!j.contains("source") || !j["source"].is_string()) return "no source";
  if (!j.contains("status") || !j["status"].is_string()) return "no status";
  for (const char* k : {"name", "version", "settings_hash", "hash", "message", "array", "merge", "landmarks"})
    if (j.contains(k) && !j[k].is_string()) return "an entry that should be a string is not";
  for (const char* k : {"time", "seconds"})
    if (j.contains(k) && !j[k].is_number()) return "an entry that should be a number is not";
  for (const char* k : {"size", "peak_rss", "landmarks_size"})
    if (j.contains(k) && !j[k].is_number_unsigned()) return "an entry that should be a count is not";
  for (const char* k : {"mtime", "exit", "landmarks_mtime"})
    if (j.contains(k) && !j[k].is_number_integer()) return "an entry that should be an integer is not";
  return nullptr;
}

}  // namespace

std::vector<json> parse_ledger(std::string_view text, const std::string& name) {
  std::vector<json> out;
  std::size_t pos = 0;
  for (int n = 1; pos < text.size(); ++n) {
    const std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) break;  // torn by a kill: the record being written is lost
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line.empty()) continue;
    json j = json::parse(line.begin(), line.end(), nullptr, false);
    const char* problem = j.is_discarded() ? "not JSON" : record_problem(j);
    if (problem) throw InputError(name, "line " + std::to_string(n), std::string("not a ledger record: ") + problem);
    out.push_back(std::move(j));
  }
  return out;
}

std::vector<json> read_ledger(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return parse_ledger(text, path);
}

std::vector<json> read_ledgers(const std::string& out_dir) {
  std::vector<json> all = read_ledger((fs::path(out_dir) / "ledger.jsonl").string());
  std::error_code ec;
  std::vector<fs::path> parts;
  for (fs::directory_iterator i(fs::path(out_dir) / "ledger.d", ec), end; !ec && i != end; i.increment(ec))
    if (i->path().extension() == ".jsonl") parts.push_back(i->path());
  std::sort(parts.begin(), parts.end());
  for (const fs::path& p : parts)
    for (json& j : read_ledger(p.string())) all.push_back(std::move(j));
  std::stable_sort(all.begin(), all.end(), [](const json& a, const json& b) { return a.value("time", 0.0) < b.value("time", 0.0); });
  return all;
}

const char* to_string(State s) {
  switch (s) {
    case State::kDone: return "done";
    case State::kFailed: return "failed";
    case State::kRunning: return "running";
    case State::kPending: break;
  }
  return "pending";
}

std::vector<ItemStatus> item_states(const std::vector<Item>& items, const std::vector<json>& records,
                                    const std::string& settings_hash, bool live, const std::string& out_dir) {
  std::map<std::string, const json*> last, last_end;
  for (const json& r : records) {
    const std::string src = r["source"].get<std::string>();
    last[src] = &r;
    if (r["status"] != "running") last_end[src] = &r;
  }
  std::vector<ItemStatus> out;
  out.reserve(items.size());
  for (const Item& it : items) {
    ItemStatus st;
    st.item = it;
    const auto f = last.find(it.source);
    if (f == last.end()) {
      st.state = State::kPending;
      st.why = "new";
      out.push_back(std::move(st));
      continue;
    }
    const json& r = *f->second;
    const json* end = last_end.count(it.source) ? last_end[it.source] : nullptr;
    const json& ref = r["status"] == "running" && end ? *end : r;
    st.hash = ref.value("hash", "");
    st.unchanged_identity = ref.value("size", std::uint64_t(0)) == it.size && ref.value("mtime", std::int64_t(0)) == it.mtime;
    const std::string status = r["status"].get<std::string>();
    if (status == "running") {
      st.state = live ? State::kRunning : State::kPending;
      st.why = live ? "running" : "interrupted: its batch stopped while it ran";
      out.push_back(std::move(st));
      continue;
    }
    if (status != "done" && status != "failed") {
      st.state = State::kPending;
      st.why = "interrupted";
      out.push_back(std::move(st));
      continue;
    }
    st.exit_code = r.value("exit", 0);
    st.seconds = r.value("seconds", 0.0);
    st.peak_rss = r.value("peak_rss", std::uint64_t(0));
    if (r.value("version", "") != program_version()) {
      st.state = State::kPending;
      st.why = "program version changed (" + r.value("version", std::string("?")) + " -> " + program_version() + ")";
    } else if (r.value("settings_hash", "") != settings_hash) {
      st.state = State::kPending;
      st.why = "settings changed";
    } else if (!st.unchanged_identity) {
      const std::string now = it.member.empty() ? file_hash(it.path) : "";
      if (!it.member.empty() || now != st.hash) {
        st.state = State::kPending;
        st.why = "input changed";
      } else {
        st.state = status == "done" ? State::kDone : State::kFailed;
        st.why = status == "done" ? "" : r.value("message", "");
      }
    } else {
      st.state = status == "done" ? State::kDone : State::kFailed;
      st.why = status == "done" ? "" : r.value("message", "");
    }
    if (st.state != State::kPending && (r.value("landmarks", std::string()) != it.landmarks ||
                                        r.value("landmarks_size", std::uint64_t(0)) != it.landmarks_size ||
                                        r.value("landmarks_mtime", std::int64_t(0)) != it.landmarks_mtime)) {
      st.state = State::kPending;
      st.why = "feature points changed";
    }
    std::error_code ec;
    if (st.state == State::kDone && !out_dir.empty() && !fs::is_directory(fs::path(out_dir) / it.name, ec)) {
      st.state = State::kPending;
      st.why = "output missing (" + (fs::path(out_dir) / it.name).string() + ")";
    }
    out.push_back(std::move(st));
  }
  return out;
}

json status_json(const std::vector<ItemStatus>& states, const std::string& out_dir) {
  std::size_t done = 0, failed = 0, pending = 0, running = 0;
  json items = json::array();
  for (const ItemStatus& s : states) {
    done += s.state == State::kDone;
    failed += s.state == State::kFailed;
    pending += s.state == State::kPending;
    running += s.state == State::kRunning;
    std::error_code e0;
    const fs::path folder = fs::path(out_dir) / s.item.name;
    json j = {{"input", s.item.source}, {"status", to_string(s.state)}, {"message", s.why},
              {"output", fs::is_directory(folder, e0) ? folder.string() : std::string()}};
    if (s.state == State::kDone || s.state == State::kFailed) {
      j["exit"] = s.exit_code;
      j["seconds"] = s.seconds;
      j["peak_rss"] = s.peak_rss;
    }
    std::error_code ec;
    const fs::path log = fs::path(out_dir) / "logs" / (s.item.name + ".log");
    if (s.state == State::kFailed && fs::exists(log, ec)) j["log"] = log.string();
    items.push_back(std::move(j));
  }
  return {{"schema", "dermis.batch/1"}, {"out", out_dir}, {"done", done}, {"failed", failed}, {"pending", pending},
          {"running", running}, {"items", items}};
}

}  // namespace dermis::batch

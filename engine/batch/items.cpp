// The items of a batch: SCANS expanded into scans with folder names, and what a run was asked.
#include <sys/stat.h>
#include <xxhash.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "engine/batch/batch.hpp"
#include "formats/archive.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis::batch {

namespace fs = std::filesystem;

const char* to_string(Verb v) { return v == Verb::kCapture ? "capture" : "hierarchy"; }

Verb parse_verb(const std::string& s) {
  if (s == "capture") return Verb::kCapture;
  if (s == "hierarchy") return Verb::kHierarchy;
  throw SettingsError("batch", "unknown item verb '" + s + "' (capture or hierarchy)");
}

std::string program_version() { return "dermis 0.1.0 (skin format 1.0)"; }

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

std::string extension_of(const std::string& name) {
  const std::string base = fs::path(name).filename().string();
  const std::size_t dot = base.rfind('.');
  return dot == std::string::npos || dot == 0 ? "" : lower(base.substr(dot));
}

bool is_mesh_name(const std::string& name) {
  const std::string e = extension_of(name);
  return e == ".ply" || e == ".obj" || e == ".stl" || e == ".drc";
}

bool is_landmark_name(const std::string& name) {
  const std::string e = extension_of(name);
  return e == ".csv" || e == ".pp";
}

// Files beside scans that are not scans and not mistakes: feature points, notes, pictures, and
// hidden files.
bool is_ignored_name(const std::string& name) {
  const std::string base = fs::path(name).filename().string();
  if (base.empty() || base[0] == '.') return true;
  const std::string e = extension_of(name);
  for (const char* x : {".csv", ".pp", ".md", ".txt", ".json", ".jsonl", ".html", ".png", ".jpg", ".log", ".skin", ".detail"})
    if (e == x) return true;
  return false;
}

// Vertex and triangle counts from the first bytes of a mesh (a PLY header, a binary STL's count),
// else from its size.
void estimate_counts(Item* it, const std::string& head) {
  std::uint64_t v = 0, t = 0;
  if (head.rfind("ply", 0) == 0) {
    std::size_t pos = 0;
    while (pos < head.size()) {
      std::size_t end = head.find('\n', pos);
      if (end == std::string::npos) end = head.size();
      std::string_view line(head.data() + pos, end - pos);
      std::string_view rest = line;
      if (next_token(rest) == "element") {
        const std::string_view what = next_token(rest);
        const std::string count(next_token(rest));
        const std::uint64_t n = std::strtoull(count.c_str(), nullptr, 10);
        if (what == "vertex") v = n;
        if (what == "face") t = n;
      }
      if (line.rfind("end_header", 0) == 0) break;
      pos = end + 1;
    }
  } else if (extension_of(it->member.empty() ? it->path : it->member) == ".stl" && head.size() >= 84 && head.rfind("solid", 0) != 0) {
    std::uint32_t n = 0;
    std::memcpy(&n, head.data() + 80, 4);
    t = std::min<std::uint64_t>(n, it->size / 50);
    v = t / 2;
  }
  if (!v && !t) {  // text or compressed: a generous guess from the size
    v = it->size / 24;
    t = 2 * v;
  }
  it->vertices = v;
  it->triangles = t;
}

// Invalid UTF-8 bytes as \xNN: JSON holds only UTF-8, and an item's source must come back from
// the ledger as it went in (a Latin-1 file name).
bool valid_utf8(const std::string& s) {
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const int n = c < 0x80 ? 0 : (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : -1;
    if (n < 0) return false;
    for (int k = 1; k <= n; ++k)
      if (i + std::size_t(k) >= s.size() || (static_cast<unsigned char>(s[i + std::size_t(k)]) >> 6) != 2) return false;
    i += std::size_t(n) + 1;
  }
  return true;
}

std::string escape_invalid_utf8(const std::string& s) {
  if (valid_utf8(s)) return s;
  std::string r;
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    const int n = c < 0x80 ? 0 : (c >> 5) == 6 ? 1 : (c >> 4) == 14 ? 2 : (c >> 3) == 30 ? 3 : -1;
    bool ok = n >= 0;
    for (int k = 1; ok && k <= n; ++k) ok = i + std::size_t(k) < s.size() && (static_cast<unsigned char>(s[i + std::size_t(k)]) >> 6) == 2;
    if (ok) {
      r.append(s, i, std::size_t(n) + 1);
      i += std::size_t(n) + 1;
    } else {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", c);
      r += b;
      ++i;
    }
  }
  return r;
}

std::string to_hex(const std::string& s) {
  std::string r;
  char b[4];
  for (unsigned char c : s) {
    std::snprintf(b, sizeof b, "%02x", c);
    r += b;
  }
  return r;
}

std::string from_hex(const std::string& h) {
  std::string r;
  for (std::size_t i = 0; i + 1 < h.size(); i += 2) r += char(std::strtoul(h.substr(i, 2).c_str(), nullptr, 16));
  return r;
}

// A byte string into JSON: as it is when UTF-8, else shown escaped beside its bytes in hex.
void put_bytes(json* j, const char* key, const std::string& v) {
  (*j)[key] = escape_invalid_utf8(v);
  if (!valid_utf8(v)) (*j)[std::string(key) + "_hex"] = to_hex(v);
}

std::string get_bytes(const json& j, const char* key) {
  const std::string hex = std::string(key) + "_hex";
  if (j.contains(hex) && j[hex].is_string()) return from_hex(j[hex].get<std::string>());
  return j.value(key, std::string());
}

// dermis's own outputs inside a folder of scans are not scans: a batch's OUT, a capture's folder,
// a hierarchy's.
bool is_output_folder(const fs::path& d) {
  std::error_code ec;
  return fs::exists(d / ".batch.lock", ec) || (fs::exists(d / "scan.skin", ec) && fs::exists(d / "summary.json", ec)) ||
         (fs::exists(d / "manifest.json", ec) && fs::exists(d / "feature_based.ply", ec));
}

struct Collector {
  Verb verb;
  fs::path exclude;  // the batch's own output folder, when it lies inside a scanned one
  std::vector<Item> items;
  std::set<std::string> seen;  // sources
  std::vector<std::string> lists;  // list files being expanded (a list that includes itself)

  void add(Item it) {
    if (!seen.insert(it.source).second) return;
    items.push_back(std::move(it));
  }

  void add_file(const fs::path& p, const std::string& relative, bool sidecars) {
    Item it;
    it.path = fs::absolute(p).lexically_normal().string();
    it.source = escape_invalid_utf8(it.path);
    it.member = "";
    it.name = relative;  // resolved into a folder name later
    struct stat st {};
    if (::stat(it.path.c_str(), &st) == 0) {
      it.size = std::uint64_t(st.st_size);
      it.mtime = std::int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
    }
    if (!is_mesh_name(it.path)) it.problem = "not a scan: " + (extension_of(it.path).empty() ? std::string("no extension") : extension_of(it.path)) + " (scans are .ply .obj .stl .drc)";
    std::string head(65536, '\0');
    std::ifstream in(it.path, std::ios::binary);
    in.read(head.data(), std::streamsize(head.size()));
    head.resize(std::size_t(in.gcount()));
    estimate_counts(&it, head);
    if (sidecars && verb == Verb::kHierarchy) {
      const std::string stem = (p.parent_path() / p.stem()).string();
      for (const char* ext : {".landmarks.csv", ".csv", ".pp"})
        if (fs::exists(stem + ext)) {
          it.landmarks = fs::absolute(stem + ext).lexically_normal().string();
          struct stat ls {};
          if (::stat(it.landmarks.c_str(), &ls) == 0) {
            it.landmarks_size = std::uint64_t(ls.st_size);
            it.landmarks_mtime = std::int64_t(ls.st_mtim.tv_sec) * 1000000000 + ls.st_mtim.tv_nsec;
          }
          break;
        }
    }
    add(std::move(it));
  }

  void add_folder(const fs::path& root) {
    std::vector<fs::path> files, dangling;
    std::error_code ec;
    for (fs::recursive_directory_iterator i(root, fs::directory_options::skip_permission_denied | fs::directory_options::follow_directory_symlink, ec), end;
         i != end; i.increment(ec)) {
      if (ec) throw InputError(root.string(), "", "cannot walk the folder: " + ec.message());
      std::error_code e2;
      if (i->is_directory(e2)) {
        if (i.depth() >= 32 || (!exclude.empty() && fs::equivalent(i->path(), exclude, e2)) || is_output_folder(i->path())) i.disable_recursion_pending();
        continue;
      }
      if (i->is_regular_file(e2)) files.push_back(i->path());
      else if (i->is_symlink(e2) && !fs::exists(i->path(), e2)) dangling.push_back(i->path());
    }
    std::sort(files.begin(), files.end());
    std::sort(dangling.begin(), dangling.end());
    for (const fs::path& f : dangling) {
      Item it;
      it.path = fs::absolute(f).lexically_normal().string();
      it.source = escape_invalid_utf8(it.path);
      it.name = f.lexically_relative(root).string();
      it.problem = "a symbolic link to " + fs::read_symlink(f, ec).string() + ", which does not exist";
      if (is_mesh_name(it.name) || !is_ignored_name(it.name)) add(std::move(it));
    }
    for (const fs::path& f : files) {
      const std::string rel = f.lexically_relative(root).string();
      if (is_mesh_name(rel) || !is_ignored_name(rel)) add_file(f, rel, true);
    }
  }

  void add_archive(const std::string& path) {
    const std::string abs = fs::absolute(path).lexically_normal().string();
    std::vector<Item> found;
    std::map<std::string, ArchiveMember> landmark_members;
    std::map<std::string, int> copies;
    std::string head;
    try {
    ArchiveReader ar(path);
    ArchiveMember m;
    while (ar.next(&m)) {
      if (!m.regular) continue;
      if (is_landmark_name(m.name)) landmark_members[m.name] = m;
      if (++copies[m.name] > 1) continue;  // the first one names the item, which fails below
      if (!is_mesh_name(m.name) && is_ignored_name(m.name)) continue;
      Item it;
      it.path = abs;
      it.member = m.name;
      it.source = escape_invalid_utf8(abs + ":" + m.name);
      it.name = m.name;
      it.size = m.size;
      it.mtime = m.mtime;
      if (!is_mesh_name(m.name)) it.problem = "not a scan: " + (extension_of(m.name).empty() ? std::string("no extension") : extension_of(m.name)) + " (scans are .ply .obj .stl .drc)";
      head.resize(65536);
      std::size_t got = 0;
      while (got < head.size()) {
        const std::size_t n = ar.read(head.data() + got, head.size() - got);
        if (!n) break;
        got += n;
      }
      head.resize(got);
      estimate_counts(&it, head);
      found.push_back(std::move(it));
    }
    } catch (const InputError& e) {
      // The members before the damage are items; the damage is one more, failed.
      Item bad;
      bad.path = abs;
      bad.source = escape_invalid_utf8(abs);
      bad.name = fs::path(abs).filename().string();
      bad.problem = e.what();
      found.push_back(std::move(bad));
    }
    for (Item& it : found) {
      if (it.member.empty()) {
        add(std::move(it));
        continue;
      }
      if (copies[it.member] > 1)
        it.problem = "the archive holds " + std::to_string(copies[it.member]) + " members named " + it.member + ": which one is meant is ambiguous";
      const std::string stem = (fs::path(it.member).parent_path() / fs::path(it.member).stem()).string();
      for (const char* ext : {".landmarks.csv", ".csv", ".pp"})
        if (verb == Verb::kHierarchy && landmark_members.count(stem + ext)) {
          it.landmarks = stem + ext;
          it.landmarks_size = landmark_members[stem + ext].size;
          it.landmarks_mtime = landmark_members[stem + ext].mtime;
          break;
        }
      add(std::move(it));
    }
  }

  void add_list(const std::string& path) {
    std::error_code ec;
    const std::string canonical = fs::weakly_canonical(path, ec).string();
    for (const std::string& open : lists)
      if (open == canonical) throw InputError(path, "", "the list includes itself (through " + lists.back() + ")");
    if (lists.size() >= 16) throw InputError(path, "", "lists nested more than 16 deep");
    lists.push_back(canonical);
    struct Pop {
      std::vector<std::string>& l;
      ~Pop() { l.pop_back(); }
    } pop{lists};
    std::ifstream in(path);
    if (!in) throw InputError(path, "", std::string("cannot open the list: ") + std::strerror(errno));
    const fs::path dir = fs::absolute(path).parent_path();
    std::string line;
    for (int n = 1; std::getline(in, line); ++n) {
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.pop_back();
      std::size_t b = line.find_first_not_of(" \t");
      if (b == std::string::npos || line[b] == '#') continue;
      line = line.substr(b);
      if (line.find('\0') != std::string::npos) throw InputError(path, "line " + std::to_string(n), "not a list of paths (a NUL byte)");
      const fs::path entry = fs::path(line).is_absolute() ? fs::path(line) : dir / line;
      if (!fs::exists(entry, ec)) {
        Item it;
        it.path = fs::absolute(entry).lexically_normal().string();
        it.source = escape_invalid_utf8(it.path);
        it.name = entry.filename().string();
        it.problem = "listed in " + path + " line " + std::to_string(n) + ": no such file";
        add(std::move(it));
        continue;
      }
      add_argument(entry.string(), false);
    }
  }

  void add_argument(const std::string& arg, bool top) {
    std::error_code ec;
    const fs::path p(arg);
    if (!fs::exists(p, ec)) throw InputError(arg, "", "no such file or folder");
    if (fs::is_directory(p, ec)) return add_folder(p);
    if (is_archive_path(arg)) return add_archive(arg);
    if (is_mesh_name(arg)) return add_file(p, p.filename().string(), true);
    if (top || extension_of(arg) == ".txt" || extension_of(arg) == ".lst" || extension_of(arg) == ".list") return add_list(arg);
    add_file(p, p.filename().string(), false);
  }
};

std::string sanitize(const std::string& s) {
  std::string r;
  for (char c : s) r += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || static_cast<unsigned char>(c) >= 0x80) ? c : '_';
  while (!r.empty() && r.front() == '.') r.erase(0, 1);
  if (r.empty()) r = "scan";
  for (const char* reserved : {"logs", "slurm", "ledger.d", "ledger.jsonl", "batch.json", "summary.json", "inputs"})
    if (r == reserved) r += "_scan";
  return r;
}

std::string without_extension(const std::string& rel) {
  const fs::path p(rel);
  return (p.parent_path() / p.stem()).string();
}

// Folder names: the file's stem; where stems collide, the path inside the argument with '_' for
// '/'; where those collide too, the extension kept after a '_' (a folder named like a file,
// face.obj, is refused by the item verbs); then a counter.
void assign_names(std::vector<Item>* items) {
  std::map<std::string, int> stems;
  for (const Item& it : *items) stems[sanitize(fs::path(it.name).stem().string())]++;
  std::set<std::string> taken;
  for (Item& it : *items) {
    std::string name = sanitize(fs::path(it.name).stem().string());
    if (stems[name] > 1) {
      std::string rel = without_extension(it.name);
      std::replace(rel.begin(), rel.end(), '/', '_');
      name = sanitize(rel);
      if (taken.count(name)) {
        std::string e = extension_of(it.name);
        if (!e.empty() && e[0] == '.') e[0] = '_';
        name = sanitize(rel + e);
      }
    }
    const std::string base = name;
    for (int k = 2; taken.count(name); ++k) name = base + "-" + std::to_string(k);
    taken.insert(name);
    it.name = name;
  }
}

std::string hash_hex(const void* data, std::size_t n) {
  const XXH128_hash_t h = XXH3_128bits(data, n);
  char b[40];
  std::snprintf(b, sizeof b, "%016llx%016llx", static_cast<unsigned long long>(h.high64), static_cast<unsigned long long>(h.low64));
  return b;
}

}  // namespace

std::vector<Item> collect_items(const std::vector<std::string>& scans, Verb verb, const std::string& exclude) {
  Collector c{verb, exclude.empty() ? fs::path() : fs::absolute(exclude).lexically_normal(), {}, {}, {}};
  for (const std::string& s : scans) c.add_argument(s, true);
  assign_names(&c.items);
  for (Item& it : c.items) it.memory_estimate = memory_estimate(verb, it.vertices, it.triangles);
  return c.items;
}

std::uint64_t memory_estimate(Verb verb, std::uint64_t vertices, std::uint64_t triangles) {
  // Fitted to peaks measured with /usr/bin/time on this machine (2 threads): capture 44 MB on
  // facefuns (60K vertices), 94 MB on igea (134K), 154 MB on the dragon (437K), 377 MB on the
  // generated 2M-triangle scan (1M); hierarchy 0.98-1.08 GB on ICT and facefuns faces, the
  // skin on the high level (which depends on the generic model, not the scan) its peak.
  if (verb == Verb::kCapture) return (std::uint64_t(32) << 20) + 160 * vertices + 100 * triangles;
  return (std::uint64_t(1100) << 20) + 200 * vertices + 100 * triangles;
}

json item_json(const Item& it) {
  json j = {{"name", escape_invalid_utf8(it.name)}, {"source", it.source}};
  put_bytes(&j, "name", it.name);
  put_bytes(&j, "path", it.path);
  put_bytes(&j, "member", it.member);
  put_bytes(&j, "landmarks", it.landmarks);
  j.update({{"size", it.size}, {"mtime", it.mtime}, {"problem", escape_invalid_utf8(it.problem)}, {"vertices", it.vertices},
            {"triangles", it.triangles}, {"memory_estimate", it.memory_estimate}, {"landmarks_size", it.landmarks_size},
            {"landmarks_mtime", it.landmarks_mtime}});
  return j;
}

Item item_from_json(const json& j) {
  Item it;
  it.name = get_bytes(j, "name");
  it.source = j.at("source").get<std::string>();
  it.path = get_bytes(j, "path");
  it.member = get_bytes(j, "member");
  it.size = j.value("size", std::uint64_t(0));
  it.mtime = j.value("mtime", std::int64_t(0));
  it.landmarks = get_bytes(j, "landmarks");
  it.problem = j.value("problem", "");
  it.vertices = j.value("vertices", std::uint64_t(0));
  it.triangles = j.value("triangles", std::uint64_t(0));
  it.memory_estimate = j.value("memory_estimate", std::uint64_t(0));
  it.landmarks_size = j.value("landmarks_size", std::uint64_t(0));
  it.landmarks_mtime = j.value("landmarks_mtime", std::int64_t(0));
  return it;
}

json Request::to_json() const {
  json shown = json::array(), hex = json::array();
  bool raw = false;
  for (const std::string& x : scans) {
    shown.push_back(escape_invalid_utf8(x));
    hex.push_back(to_hex(x));
    raw = raw || !valid_utf8(x);
  }
  json j = {{"verb", batch::to_string(verb)}, {"scans", shown}, {"forwarded", forwarded}, {"settings", canonical}, {"generic", generic}, {"features", features}};
  if (raw) j["scans_hex"] = hex;
  return j;
}

Request Request::from_json(const json& j) {
  Request r;
  r.verb = parse_verb(j.at("verb").get<std::string>());
  r.scans = j.at("scans").get<std::vector<std::string>>();
  if (j.contains("scans_hex"))
    for (std::size_t i = 0; i < r.scans.size() && i < j["scans_hex"].size(); ++i) r.scans[i] = from_hex(j["scans_hex"][i].get<std::string>());
  r.forwarded = j.at("forwarded").get<std::vector<std::string>>();
  if (j.contains("settings")) r.canonical = j.at("settings").get<std::vector<std::string>>();
  r.generic = j.value("generic", "");
  r.features = j.value("features", "");
  return r;
}

std::string Request::settings_hash() const {
  json j = {{"verb", batch::to_string(verb)}, {"settings", canonical.empty() ? forwarded : canonical}, {"version", program_version()}};
  if (!generic.empty()) j["generic"] = file_hash(generic);
  if (!features.empty()) j["features"] = file_hash(features);
  const std::string s = j.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace);
  return hash_hex(s.data(), s.size());
}

Hasher::Hasher() : state_(XXH3_createState()) { XXH3_128bits_reset(static_cast<XXH3_state_t*>(state_)); }
Hasher::~Hasher() { XXH3_freeState(static_cast<XXH3_state_t*>(state_)); }
void Hasher::update(const void* data, std::size_t n) { XXH3_128bits_update(static_cast<XXH3_state_t*>(state_), data, n); }
std::string Hasher::hex() const {
  const XXH128_hash_t h = XXH3_128bits_digest(static_cast<XXH3_state_t*>(state_));
  char b[40];
  std::snprintf(b, sizeof b, "%016llx%016llx", static_cast<unsigned long long>(h.high64), static_cast<unsigned long long>(h.low64));
  return b;
}

std::string file_hash(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "missing";
  Hasher h;
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), std::streamsize(buf.size()));
    h.update(buf.data(), std::size_t(in.gcount()));
  }
  return h.hex();
}

}  // namespace dermis::batch

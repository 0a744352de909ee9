// Landmark CSV, MeshLab.pp and the generic model's feature CSV.
#include "formats/landmarks.hpp"

#include <algorithm>
#include <charconv>
#include <set>

#include "formats/atomic_file.hpp"
#include "formats/byte_source.hpp"
#include "formats/error.hpp"

namespace dermis {

namespace {

std::vector<std::string_view> split_csv(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t comma = line.find(',', start);
    std::string_view f = line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\t' || f.back() == '\r')) f.remove_suffix(1);
    out.push_back(f);
    if (comma == std::string_view::npos) return out;
    start = comma + 1;
  }
}

bool to_double(std::string_view s, double* v) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}

std::string attribute(std::string_view tag, std::string_view name) {
  std::size_t at = 0;
  while ((at = tag.find(name, at)) != std::string_view::npos) {
    const bool starts = at == 0 || tag[at - 1] == ' ' || tag[at - 1] == '\t' || tag[at - 1] == '\n';
    std::size_t k = at + name.size();
    while (k < tag.size() && tag[k] == ' ') ++k;
    if (starts && k < tag.size() && tag[k] == '=') {
      ++k;
      while (k < tag.size() && tag[k] == ' ') ++k;
      if (k < tag.size() && (tag[k] == '"' || tag[k] == '\'')) {
        const char q = tag[k];
        const std::size_t end = tag.find(q, k + 1);
        if (end != std::string_view::npos) return std::string(tag.substr(k + 1, end - k - 1));
      }
    }
    at += name.size();
  }
  return "\x01";  // absent
}

std::vector<Landmark> read_pp(const std::string& path, ByteSource& src) {
  std::string text;
  for (std::string_view s = src.peek(1 << 20); !s.empty(); s = src.peek(1 << 20)) {
    text.append(s);
    src.consume(s.size());
  }
  std::vector<Landmark> out;
  std::size_t at = 0;
  while ((at = text.find("<point", at)) != std::string::npos) {
    const std::size_t end = text.find('>', at);
    if (end == std::string::npos) throw InputError(path, at_byte(at), "unterminated <point> element");
    const std::string_view tag(text.data() + at, end - at);
    const std::size_t line = 1 + static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n'));
    at = end;
    if (tag.size() > 6 && tag[6] != ' ' && tag[6] != '\t' && tag[6] != '\n' && tag[6] != '/') continue;  // <pointset...
    const std::string active = attribute(tag, "active");
    if (active == "0") continue;
    Landmark l;
    l.name = attribute(tag, "name");
    if (l.name == "\x01" || l.name.empty()) throw InputError(path, at_line(line), "<point> without a name");
    double c[3];
    const char* keys[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      const std::string v = attribute(tag, keys[k]);
      if (v == "\x01" || !to_double(v, &c[k])) throw InputError(path, at_line(line), "point '" + l.name + "' has no numeric " + keys[k]);
      if (!std::isfinite(c[k])) throw InputError(path, at_line(line), "point '" + l.name + "' has a non-finite coordinate");
    }
    l.position = {c[0], c[1], c[2]};
    out.push_back(std::move(l));
  }
  return out;
}

// Calls row(fields, line number) for each non-blank, non-comment line of a CSV file.
template <class F>
void for_each_csv_row(const std::string& path, ByteSource& src, std::size_t fields, const char* layout, F&& row) {
  std::string_view line;
  std::uint64_t ln = 0;
  while (src.read_line(&line)) {
    ++ln;
    if (line.empty() || line[0] == '#') continue;
    const auto f = split_csv(line);
    if (f.size() != fields)
      throw InputError(path, at_line(ln), "expected " + std::to_string(fields) + " fields " + layout + ", got " + std::to_string(f.size()));
    row(f, ln);
  }
}

void check_unique(const std::string& path, const std::vector<std::string>& names) {
  std::set<std::string> seen;
  for (const std::string& n : names)
    if (!seen.insert(n).second) throw InputError(path, "", "duplicate name '" + n + "'");
}

}  // namespace

std::vector<Landmark> read_landmarks(const std::string& path) { return read_landmarks(ByteSource::open_file(path)); }

std::vector<Landmark> read_landmarks(ByteSource src) {
  const std::string path = src.name();
  if (src.size() == 0) throw InputError(path, at_byte(0), "empty file");
  std::vector<Landmark> out;
  const bool pp = path.size() >= 3 && path.compare(path.size() - 3, 3, ".pp") == 0;
  if (pp || src.peek(64).find("<?xml") == 0 || src.peek(64).find("<!DOCTYPE PickedPoints") == 0) {
    out = read_pp(path, src);
  } else {
    for_each_csv_row(path, src, 4, "name,x,y,z", [&](const std::vector<std::string_view>& f, std::uint64_t ln) {
      double c[3];
      const bool numeric = to_double(f[1], &c[0]) && to_double(f[2], &c[1]) && to_double(f[3], &c[2]);
      if (!numeric) {
        if (ln == 1 || out.empty()) return;  // the header row
        throw InputError(path, at_line(ln), "coordinates of '" + std::string(f[0]) + "' are not numbers");
      }
      for (double v : c)
        if (!std::isfinite(v)) throw InputError(path, at_line(ln), "'" + std::string(f[0]) + "' has a non-finite coordinate");
      if (f[0].empty()) throw InputError(path, at_line(ln), "empty name");
      out.push_back({std::string(f[0]), {c[0], c[1], c[2]}});
    });
  }
  if (out.empty()) throw InputError(path, "", "no landmarks");
  std::vector<std::string> names;
  for (const auto& l : out) names.push_back(l.name);
  check_unique(path, names);
  return out;
}

std::vector<FeaturePoint> read_features(const std::string& path, std::size_t vertex_count) {
  return read_features(ByteSource::open_file(path), vertex_count);
}

std::vector<FeaturePoint> read_features(ByteSource src, std::size_t vertex_count) {
  const std::string path = src.name();
  if (src.size() == 0) throw InputError(path, at_byte(0), "empty file");
  std::vector<FeaturePoint> out;
  for_each_csv_row(path, src, 3, "name,vertex,kind", [&](const std::vector<std::string_view>& f, std::uint64_t ln) {
    std::int64_t v = 0;
    const auto r = std::from_chars(f[1].data(), f[1].data() + f[1].size(), v);
    if (r.ec != std::errc() || r.ptr != f[1].data() + f[1].size()) {
      if (out.empty() && f[1] == "vertex") return;  // header
      throw InputError(path, at_line(ln), "vertex '" + std::string(f[1]) + "' is not an integer");
    }
    if (v < 0 || std::uint64_t(v) >= vertex_count)
      throw InputError(path, at_line(ln), "feature '" + std::string(f[0]) + "' refers to vertex " + std::to_string(v) +
                                              " of a generic model with " + std::to_string(vertex_count) + " vertices");
    if (f[2] != "major" && f[2] != "minor") throw InputError(path, at_line(ln), "kind must be major or minor, not '" + std::string(f[2]) + "'");
    out.push_back({std::string(f[0]), static_cast<VertexIndex>(v), f[2] == "major"});
  });
  if (out.empty()) throw InputError(path, "", "no feature points");
  std::vector<std::string> names;
  for (const auto& p : out) names.push_back(p.name);
  check_unique(path, names);
  return out;
}

void write_landmarks(const std::string& path, const std::vector<Landmark>& points) {
  std::string s = "name,x,y,z\n";
  char b[160];
  for (const auto& p : points) {
    std::snprintf(b, sizeof b, ",%.9g,%.9g,%.9g\n", p.position.x, p.position.y, p.position.z);
    s += p.name + b;
  }
  write_file_atomic(path, s);
}

}  // namespace dermis

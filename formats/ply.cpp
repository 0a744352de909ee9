// PLY reader (ascii, binary both endians, streamed) and writers.
#include "formats/ply.hpp"

#include <algorithm>
#include <cctype>

#include <charconv>
#include <cstring>

#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/text.hpp"

namespace dermis {

namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 20;

std::size_t type_size(PlyType t) {
  switch (t) {
    case PlyType::kInt8: case PlyType::kUInt8: return 1;
    case PlyType::kInt16: case PlyType::kUInt16: return 2;
    case PlyType::kInt32: case PlyType::kUInt32: case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 0;
}

bool parse_type(std::string_view s, PlyType* t) {
  static const struct { const char* name; PlyType type; } kTypes[] = {
      {"char", PlyType::kInt8},     {"int8", PlyType::kInt8},       {"uchar", PlyType::kUInt8},
      {"uint8", PlyType::kUInt8},   {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUInt16}, {"uint16", PlyType::kUInt16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},   {"uint", PlyType::kUInt32},     {"uint32", PlyType::kUInt32},
      {"float", PlyType::kFloat32}, {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& k : kTypes)
    if (s == k.name) { *t = k.type; return true; }
  return false;
}

bool is_integer(PlyType t) { return t != PlyType::kFloat32 && t != PlyType::kFloat64; }

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> out;
  for (std::string_view t = next_token(line); !t.empty(); t = next_token(line)) out.push_back(t);
  return out;
}

// Decodes one binary value as double. `swap`: big-endian file.
inline double decode(const unsigned char* p, PlyType t, bool swap) {
  unsigned char b[8];
  const std::size_t n = type_size(t);
  if (swap) { for (std::size_t i = 0; i < n; ++i) b[i] = p[n - 1 - i]; }
  else std::memcpy(b, p, n);
  switch (t) {
    case PlyType::kInt8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
    case PlyType::kUInt8: return b[0];
    case PlyType::kInt16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::kUInt16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
    case PlyType::kInt32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kUInt32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kFloat32: { float v; std::memcpy(&v, b, 4); return v; }
    case PlyType::kFloat64: { double v; std::memcpy(&v, b, 8); return v; }
  }
  return 0;
}

// Integer value of one binary value (integers only; callers check the type).
inline std::int64_t decode_int(const unsigned char* p, PlyType t, bool swap) {
  return static_cast<std::int64_t>(decode(p, t, swap));
}

bool parse_double(std::string_view s, double* v) {
  const char* end = s.data() + s.size();
  auto r = std::from_chars(s.data(), end, *v);
  if (r.ec == std::errc() && r.ptr == end) return true;
  // from_chars rejects a leading '+'; also accept "inf"/"nan" spellings so they are reported as such.
  if (!s.empty() && s[0] == '+') {
    r = std::from_chars(s.data() + 1, end, *v);
    return r.ec == std::errc() && r.ptr == end;
  }
  return false;
}

bool parse_int(std::string_view s, std::int64_t* v) {
  const char* b = s.data();
  const char* end = s.data() + s.size();
  if (b != end && *b == '+') ++b;
  auto r = std::from_chars(b, end, *v);
  return r.ec == std::errc() && r.ptr == end;
}

}  // namespace

const char* to_string(PlyType t) {
  switch (t) {
    case PlyType::kInt8: return "char";
    case PlyType::kUInt8: return "uchar";
    case PlyType::kInt16: return "short";
    case PlyType::kUInt16: return "ushort";
    case PlyType::kInt32: return "int";
    case PlyType::kUInt32: return "uint";
    case PlyType::kFloat32: return "float";
    case PlyType::kFloat64: return "double";
  }
  return "?";
}

PlyReader::PlyReader(ByteSource source) : src_(std::move(source)) {
  const std::string& file = src_.name();
  if (src_.size() == 0) throw InputError(file, at_byte(0), "empty file");
  std::string_view line;
  bool have_format = false, ended = false;
  while (!ended) {
    const std::uint64_t line_offset = src_.offset();
    if (line_offset > kMaxHeaderBytes)
      throw InputError(file, at_line(line_), "no end_header within the first 1 MiB (garbled header?)");
    if (!src_.read_line(&line)) throw InputError(file, at_line(line_ + 1), "file ends inside the header (no end_header)");
    ++line_;
    const auto where = at_line(line_);
    if (line_ == 1) {
      if (line != "ply") throw InputError(file, where, "not a PLY file: the first line must be 'ply'");
      continue;
    }
    const auto tok = split(line);
    if (tok.empty()) continue;
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "format") {
      if (tok.size() != 3) throw InputError(file, where, "malformed format line");
      if (tok[1] == "ascii") header_.format = PlyFormat::kAscii;
      else if (tok[1] == "binary_little_endian") header_.format = PlyFormat::kBinaryLittleEndian;
      else if (tok[1] == "binary_big_endian") header_.format = PlyFormat::kBinaryBigEndian;
      else throw InputError(file, where, "unknown format '" + std::string(tok[1]) + "'");
      if (tok[2] != "1.0") throw InputError(file, where, "unsupported PLY version '" + std::string(tok[2]) + "'");
      have_format = true;
    } else if (tok[0] == "element") {
      if (tok.size() != 3) throw InputError(file, where, "malformed element line");
      PlyElement e;
      e.name = std::string(tok[1]);
      std::uint64_t count = 0;
      const auto r = std::from_chars(tok[2].data(), tok[2].data() + tok[2].size(), count);
      if (r.ec == std::errc::result_out_of_range)
        throw InputError(file, where, "element count '" + std::string(tok[2]) + "' overflows 64 bits");
      if (r.ec != std::errc() || r.ptr != tok[2].data() + tok[2].size())
        throw InputError(file, where, "element count '" + std::string(tok[2]) + "' is not a non-negative integer");
      e.count = count;
      header_.elements.push_back(std::move(e));
    } else if (tok[0] == "property") {
      if (header_.elements.empty()) throw InputError(file, where, "property before any element");
      PlyProperty p;
      if (tok.size() >= 2 && tok[1] == "list") {
        if (tok.size() != 5) throw InputError(file, where, "malformed list property line");
        if (!parse_type(tok[2], &p.count_type)) throw InputError(file, where, "unknown property type '" + std::string(tok[2]) + "'");
        if (!parse_type(tok[3], &p.type)) throw InputError(file, where, "unknown property type '" + std::string(tok[3]) + "'");
        if (!is_integer(p.count_type)) throw InputError(file, where, "list count type must be an integer type");
        p.is_list = true;
        p.name = std::string(tok[4]);
      } else {
        if (tok.size() != 3) throw InputError(file, where, "malformed property line");
        if (!parse_type(tok[1], &p.type)) throw InputError(file, where, "unknown property type '" + std::string(tok[1]) + "'");
        p.name = std::string(tok[2]);
      }
      header_.elements.back().properties.push_back(std::move(p));
    } else if (tok[0] == "end_header") {
      ended = true;
    } else {
      throw InputError(file, where, "unexpected header line '" + std::string(line.substr(0, 60)) + "'");
    }
  }
  if (!have_format) throw InputError(file, at_line(line_), "header has no format line");
  header_.body_offset = src_.offset();
  header_.header_lines = line_;
  const std::uint64_t body = src_.remaining();
  bool have_vertex = false;
  for (const PlyElement& e : header_.elements) {
    // Smallest number of bytes one record can take: each value one digit plus a separator in
    // ascii; the scalar sizes plus the list counts in binary.
    std::uint64_t min_record = 0;
    for (const PlyProperty& p : e.properties)
      min_record += header_.format == PlyFormat::kAscii ? 2 : type_size(p.is_list ? p.count_type : p.type);
    if (min_record == 0 && e.count > 0)
      throw InputError(file, at_line(header_.header_lines), "element '" + e.name + "' has records but no properties");
    if (min_record && e.count > body / min_record)
      throw InputError(file, at_byte(header_.body_offset),
                       "element '" + e.name + "' declares " + std::to_string(e.count) + " records, needing at least " +
                           (e.count > UINT64_MAX / min_record ? std::string("2^64") : std::to_string(e.count * min_record)) +
                           " bytes, but only " + std::to_string(body) + " bytes follow the header (truncated, or a wrong count)");
    if (e.name == "vertex") {
      if (have_vertex) throw InputError(file, at_line(header_.header_lines), "more than one vertex element");
      have_vertex = true;
      vertex_count_ = e.count;
      if (e.count >= kNoTriangle)
        throw InputError(file, at_line(header_.header_lines), "more than 4294967294 vertices (32-bit indices)");
    }
    if (e.name == "face" || e.name == "tristrips") face_records_ += e.count;
  }
  if (!have_vertex) throw InputError(file, at_line(header_.header_lines), "no vertex element");
}

bool PlyReader::next(Batch* b, std::size_t max_records) {
  while (element_ < header_.elements.size()) {
    const PlyElement& e = header_.elements[element_];
    if (record_ >= e.count) {
      ++element_;
      record_ = 0;
      continue;
    }
    const bool is_faces = e.name == "face" || e.name == "tristrips";
    if ((e.name == "vertex" && !want_vertices_) || (is_faces && !want_faces_)) {
      skip_element(e);
      record_ = e.count;
      continue;
    }
    if (e.name == "vertex") {
      b->kind = Batch::Kind::kVertices;
      b->first = record_;
      read_vertex_element(e, max_records, b->xyz);
      return true;
    }
    if (e.name == "face" || e.name == "tristrips") {
      b->kind = Batch::Kind::kTriangles;
      b->first = record_;
      read_face_element(e, e.name == "tristrips", max_records, b->triangles);
      return true;
    }
    skip_element(e);
    record_ = e.count;
  }
  check_end();
  return false;
}

void PlyReader::check_end() {
  if (end_checked_) return;
  end_checked_ = true;
  const std::string& file = src_.name();
  // Bytes past the declared elements mean a count that is wrong (faces or vertices left unread)
  // or two files joined: refused rather than silently dropped.
  if (header_.format != PlyFormat::kAscii) {
    // A writer's final newline or a few bytes of zero padding are let through.
    const std::uint64_t left = src_.remaining();
    if (left == 0) return;
    if (left <= 64) {
      const std::string_view w = src_.peek(static_cast<std::size_t>(left));
      if (w.size() == left && std::all_of(w.begin(), w.end(), [](char c) { return c == 0 || std::isspace(static_cast<unsigned char>(c)); })) {
        src_.consume(w.size());
        return;
      }
    }
    throw InputError(file, at_byte(src_.offset()),
                     std::to_string(left) + (left == 1 ? " byte follows" : " bytes follow") +
                         " the last element the header declares (a wrong element count, or data appended)");
  }
  // The line of the first text past the last record (line_ is the last line read, its newline
  // consumed: what remains starts the next one).
  std::uint64_t line = line_ + 1;
  while (src_.remaining() > 0) {
    const std::string_view w = src_.peek(std::size_t(64) << 10);
    if (w.empty()) break;
    for (std::size_t k = 0; k < w.size(); ++k) {
      if (w[k] == '\n') {
        ++line;
        continue;
      }
      if (!std::isspace(static_cast<unsigned char>(w[k])))
        throw InputError(file, at_line(line),
                         "data follows the last element the header declares (a wrong element count, or data appended)");
    }
    src_.consume(w.size());
  }
}

bool PlyReader::vertices_before_faces() const {
  bool seen_vertex = false;
  for (const PlyElement& e : header_.elements) {
    if (e.name == "vertex") seen_vertex = true;
    if ((e.name == "face" || e.name == "tristrips") && e.count > 0 && !seen_vertex) return false;
  }
  return true;
}

void PlyReader::read(const Sink& sink, std::size_t batch) {
  Batch b;
  while (next(&b, batch)) {
    if (b.kind == Batch::Kind::kVertices) {
      if (sink.vertices && !b.xyz.empty()) sink.vertices(b.xyz.data(), b.xyz.size() / 3, b.first);
    } else if (sink.triangles && !b.triangles.empty()) {
      sink.triangles(b.triangles.data(), b.triangles.size() / 3);
    }
  }
}

namespace {

// Finds a scalar property by name (first of the names given); -1 if absent.
int find_property(const PlyElement& e, std::initializer_list<const char*> names, bool list) {
  for (const char* n : names)
    for (std::size_t i = 0; i < e.properties.size(); ++i)
      if (e.properties[i].name == n && e.properties[i].is_list == list) return static_cast<int>(i);
  return -1;
}

}  // namespace

std::size_t PlyReader::read_vertex_element(const PlyElement& e, std::size_t max_records, std::vector<float>& out) {
  const std::string& file = src_.name();
  const int ix = find_property(e, {"x"}, false), iy = find_property(e, {"y"}, false), iz = find_property(e, {"z"}, false);
  if (ix < 0 || iy < 0 || iz < 0)
    throw InputError(file, at_line(header_.header_lines), "vertex element lacks scalar x, y and z properties");
  const int idx[3] = {ix, iy, iz};
  out.clear();
  const std::uint64_t begin = record_;
  const std::uint64_t stop = std::min<std::uint64_t>(e.count, record_ + max_records);
  record_ = stop;
  // `where` is only formatted when there is an error to report.
  const auto store = [&](const double v[3], std::uint64_t i, auto&& where) {
    for (int k = 0; k < 3; ++k) {
      const float f = static_cast<float>(v[k]);
      if (!std::isfinite(f))
        throw InputError(file, where(),
                         "vertex " + std::to_string(i) + " has a non-finite coordinate (" + std::to_string(v[k]) + ")");
      out.push_back(f);
    }
  };
  if (header_.format == PlyFormat::kAscii) {
    std::string_view line;
    for (std::uint64_t i = begin; i < stop; ++i) {
      if (!src_.read_line(&line)) throw InputError(file, at_line(line_ + 1), "file ends early: expected vertex " + std::to_string(i));
      ++line_;
      const auto tok = split(line);
      std::size_t t = 0;
      double v[3] = {0, 0, 0};
      for (std::size_t p = 0; p < e.properties.size(); ++p) {
        const PlyProperty& prop = e.properties[p];
        std::size_t n = 1;
        if (prop.is_list) {
          std::int64_t c = 0;
          if (t >= tok.size() || !parse_int(tok[t], &c) || c < 0)
            throw InputError(file, at_line(line_), "bad list count for property '" + prop.name + "'");
          ++t;
          n = static_cast<std::size_t>(c);
        }
        for (std::size_t k = 0; k < n; ++k, ++t) {
          if (t >= tok.size())
            throw InputError(file, at_line(line_), "too few values: expected " + std::to_string(e.properties.size()) + ", got " + std::to_string(tok.size()));
          double x;
          if (!parse_double(tok[t], &x)) {
            if (tok[t] == "nan" || tok[t] == "inf" || tok[t] == "-inf" || tok[t] == "NaN")
              throw InputError(file, at_line(line_), "vertex " + std::to_string(i) + " has a non-finite coordinate (" + std::string(tok[t]) + ")");
            throw InputError(file, at_line(line_), "'" + std::string(tok[t]) + "' is not a number");
          }
          for (int c = 0; c < 3; ++c) if (static_cast<int>(p) == idx[c]) v[c] = x;
        }
      }
      if (t != tok.size())
        throw InputError(file, at_line(line_), "too many values: expected " + std::to_string(t) + ", got " + std::to_string(tok.size()));
      store(v, i, [&] { return at_line(line_); });
    }
    return out.size() / 3;
  }
  const bool swap = header_.format == PlyFormat::kBinaryBigEndian;
  bool fixed = true;
  std::size_t record = 0, off[3] = {0, 0, 0};
  for (std::size_t p = 0; p < e.properties.size(); ++p) {
    if (e.properties[p].is_list) fixed = false;
    for (int c = 0; c < 3; ++c) if (static_cast<int>(p) == idx[c]) off[c] = record;
    record += type_size(e.properties[p].type);
  }
  const PlyType types[3] = {e.properties[ix].type, e.properties[iy].type, e.properties[iz].type};
  if (fixed) {
    const std::size_t per_window = std::max<std::size_t>(1, (src_.window() / 2) / record);
    std::uint64_t i = begin;
    while (i < stop) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(stop - i, per_window));
      const std::uint64_t base_offset = src_.offset();
      const unsigned char* p = src_.need(n * record, "vertex records");
      for (std::size_t k = 0; k < n; ++k, ++i) {
        const unsigned char* r = p + k * record;
        double v[3];
        if (!swap && types[0] == PlyType::kFloat32 && types[1] == PlyType::kFloat32 && types[2] == PlyType::kFloat32) {
          float f[3];
          std::memcpy(&f[0], r + off[0], 4); std::memcpy(&f[1], r + off[1], 4); std::memcpy(&f[2], r + off[2], 4);
          v[0] = f[0]; v[1] = f[1]; v[2] = f[2];
        } else {
          for (int c = 0; c < 3; ++c) v[c] = decode(r + off[c], types[c], swap);
        }
        store(v, i, [&] { return at_byte(base_offset + k * record); });
      }
      src_.consume(n * record);
    }
    return out.size() / 3;
  }
  for (std::uint64_t i = begin; i < stop; ++i) {
    const std::uint64_t rec_offset = src_.offset();
    double v[3] = {0, 0, 0};
    for (std::size_t p = 0; p < e.properties.size(); ++p) {
      const PlyProperty& prop = e.properties[p];
      if (prop.is_list) {
        const std::size_t cs = type_size(prop.count_type);
        const std::int64_t c = decode_int(src_.need(cs, "list count"), prop.count_type, swap);
        src_.consume(cs);
        if (c < 0) throw InputError(file, at_byte(rec_offset), "negative list count");
        const std::uint64_t bytes = std::uint64_t(c) * type_size(prop.type);
        if (bytes > src_.remaining()) throw InputError(file, at_byte(rec_offset), "list count " + std::to_string(c) + " exceeds the rest of the file");
        std::uint64_t left = bytes;
        while (left) { const std::size_t step = static_cast<std::size_t>(std::min<std::uint64_t>(left, src_.window() / 2)); src_.need(step, "list"); src_.consume(step); left -= step; }
      } else {
        const std::size_t s = type_size(prop.type);
        const unsigned char* q = src_.need(s, "vertex property");
        for (int c = 0; c < 3; ++c) if (static_cast<int>(p) == idx[c]) v[c] = decode(q, prop.type, swap);
        src_.consume(s);
      }
    }
    store(v, i, [&] { return at_byte(rec_offset); });
  }
  return out.size() / 3;
}

std::size_t PlyReader::read_face_element(const PlyElement& e, bool strips, std::size_t max_records,
                                         std::vector<VertexIndex>& out) {
  const std::string& file = src_.name();
  const int il = find_property(e, {"vertex_indices", "vertex_index"}, true);
  if (il < 0 && e.count > 0)
    throw InputError(file, at_line(header_.header_lines), "element '" + e.name + "' has no vertex_indices list property");
  if (il >= 0 && !is_integer(e.properties[il].type))
    throw InputError(file, at_line(header_.header_lines), "vertex_indices must have an integer item type");
  out.clear();
  std::vector<std::int64_t>& poly = poly_;
  const std::uint64_t begin = record_;
  const std::uint64_t stop = std::min<std::uint64_t>(e.count, record_ + max_records);
  record_ = stop;
  const auto emit = [&](std::uint64_t rec, auto&& where) {
    for (std::int64_t x : poly) {
      if (strips && x == -1) continue;
      if (x < 0 || std::uint64_t(x) >= vertex_count_)
        throw InputError(file, where(),
                         e.name + " " + std::to_string(rec) + " has vertex index " + std::to_string(x) +
                             (x < 0 ? " (negative)" : " (out of range: " + std::to_string(vertex_count_) + " vertices)"));
    }
    if (!strips) {
      if (poly.size() < 3)
        throw InputError(file, where(),
                         "face " + std::to_string(rec) + " has " + std::to_string(poly.size()) + (poly.size() == 1 ? " vertex" : " vertices") + " (at least 3 needed)");
      for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
        out.push_back(static_cast<VertexIndex>(poly[0]));
        out.push_back(static_cast<VertexIndex>(poly[k]));
        out.push_back(static_cast<VertexIndex>(poly[k + 1]));
      }
    } else {
      std::size_t start = 0;
      while (start < poly.size()) {
        std::size_t end = start;
        while (end < poly.size() && poly[end] != -1) ++end;
        for (std::size_t k = start; k + 2 < end; ++k) {
          VertexIndex a = static_cast<VertexIndex>(poly[k]), b = static_cast<VertexIndex>(poly[k + 1]);
          const VertexIndex c = static_cast<VertexIndex>(poly[k + 2]);
          if ((k - start) & 1) std::swap(a, b);
          if (a == b || b == c || a == c) continue;  // strip join
          out.push_back(a); out.push_back(b); out.push_back(c);
        }
        start = end + 1;
      }
    }
  };
  if (header_.format == PlyFormat::kAscii) {
    std::string_view line;
    for (std::uint64_t i = begin; i < stop; ++i) {
      if (!src_.read_line(&line)) throw InputError(file, at_line(line_ + 1), "file ends early: expected " + e.name + " " + std::to_string(i));
      ++line_;
      const auto tok = split(line);
      std::size_t t = 0;
      poly.clear();
      for (std::size_t p = 0; p < e.properties.size(); ++p) {
        const PlyProperty& prop = e.properties[p];
        std::size_t n = 1;
        if (prop.is_list) {
          std::int64_t c = 0;
          if (t >= tok.size()) throw InputError(file, at_line(line_), "too few values: missing list count for '" + prop.name + "'");
          if (!parse_int(tok[t], &c) || c < 0) throw InputError(file, at_line(line_), "bad list count '" + std::string(tok[t]) + "'");
          ++t;
          if (std::uint64_t(c) > tok.size() - t)
            throw InputError(file, at_line(line_), "too few values: list count " + std::to_string(c) + " but " + std::to_string(tok.size() - t) + " values follow");
          n = static_cast<std::size_t>(c);
        }
        for (std::size_t k = 0; k < n; ++k, ++t) {
          if (t >= tok.size()) throw InputError(file, at_line(line_), "too few values");
          if (static_cast<int>(p) == il) {
            std::int64_t x;
            if (!parse_int(tok[t], &x)) throw InputError(file, at_line(line_), "'" + std::string(tok[t]) + "' is not an integer index");
            poly.push_back(x);
          }
        }
      }
      if (t != tok.size())
        throw InputError(file, at_line(line_), "too many values: expected " + std::to_string(t) + ", got " + std::to_string(tok.size()));
      emit(i, [&] { return at_line(line_); });
    }
    return stop - begin;
  }
  const bool swap = header_.format == PlyFormat::kBinaryBigEndian;
  // The usual face element (a little-endian list of three 32-bit indices after a one-byte count,
  // nothing else): runs of records decoded straight into `out`. A record of another count, an
  // index out of range (a negative int32 reads as one) or the file's end goes the general way
  // below, which reports it or takes it as it is; then the runs resume.
  const bool fast = !swap && !strips && il == 0 && e.properties.size() == 1 && type_size(e.properties[0].count_type) == 1 &&
                    type_size(e.properties[0].type) == 4;
  constexpr std::size_t kFaceBytes = 13;
  if (fast) out.reserve(static_cast<std::size_t>(3 * (stop - begin)));
  const auto fast_run = [&](std::uint64_t i) {
    std::uint64_t done = 0;
    while (i + done < stop) {
      const std::size_t run = static_cast<std::size_t>(std::min<std::uint64_t>(
          {stop - i - done, std::max<std::size_t>(1, src_.window() / 2 / kFaceBytes), src_.remaining() / kFaceBytes}));
      if (run == 0) break;
      const unsigned char* q = src_.need(run * kFaceBytes, "faces");
      std::size_t k = 0;
      for (; k < run; ++k) {
        const unsigned char* r = q + kFaceBytes * k;
        std::uint32_t x[3];
        std::memcpy(x, r + 1, sizeof x);
        if (r[0] != 3 || x[0] >= vertex_count_ || x[1] >= vertex_count_ || x[2] >= vertex_count_) break;
        out.insert(out.end(), x, x + 3);
      }
      src_.consume(k * kFaceBytes);
      done += k;
      if (k < run) break;
    }
    return done;
  };
  for (std::uint64_t i = begin; i < stop; ++i) {
    if (fast) {
      i += fast_run(i);
      if (i >= stop) break;
    }
    const std::uint64_t rec_offset = src_.offset();
    if (src_.remaining() == 0)
      throw InputError(file, at_byte(rec_offset), "file ends early (truncated): " + e.name + " " + std::to_string(i) + " of the " +
                                                     std::to_string(e.count) + " the header declares is missing");
    poly.clear();
    for (std::size_t p = 0; p < e.properties.size(); ++p) {
      const PlyProperty& prop = e.properties[p];
      const std::size_t is = type_size(prop.type);
      if (!prop.is_list) {
        src_.need(is, "face property");
        src_.consume(is);
        continue;
      }
      const std::size_t cs = type_size(prop.count_type);
      const std::int64_t c = decode_int(src_.need(cs, "list count"), prop.count_type, swap);
      src_.consume(cs);
      if (c < 0) throw InputError(file, at_byte(rec_offset), e.name + " " + std::to_string(i) + " has a negative list count");
      const std::uint64_t bytes = std::uint64_t(c) * is;
      if (bytes > src_.remaining())
        throw InputError(file, at_byte(rec_offset),
                         e.name + " " + std::to_string(i) + " has list count " + std::to_string(c) + ", more than the " +
                             std::to_string(src_.remaining()) + " bytes left in the file can hold (truncated or corrupt)");
      if (static_cast<int>(p) == il) {
        std::uint64_t left = static_cast<std::uint64_t>(c);
        const std::size_t step_max = std::max<std::size_t>(1, (src_.window() / 2) / is);
        while (left) {
          const std::size_t step = static_cast<std::size_t>(std::min<std::uint64_t>(left, step_max));
          const unsigned char* q = src_.need(step * is, "vertex indices");
          for (std::size_t k = 0; k < step; ++k) poly.push_back(decode_int(q + k * is, prop.type, swap));
          src_.consume(step * is);
          left -= step;
        }
      } else {
        std::uint64_t left = bytes;
        while (left) { const std::size_t step = static_cast<std::size_t>(std::min<std::uint64_t>(left, src_.window() / 2)); src_.need(step, "list"); src_.consume(step); left -= step; }
      }
    }
    emit(i, [&] { return at_byte(rec_offset); });
  }
  return stop - begin;
}

void PlyReader::skip_element(const PlyElement& e) {
  const std::string& file = src_.name();
  if (header_.format == PlyFormat::kAscii) {
    std::string_view line;
    for (std::uint64_t i = 0; i < e.count; ++i) {
      if (!src_.read_line(&line)) throw InputError(file, at_line(line_ + 1), "file ends early inside element '" + e.name + "'");
      ++line_;
    }
    return;
  }
  const bool swap = header_.format == PlyFormat::kBinaryBigEndian;
  bool fixed = true;
  std::uint64_t record = 0;
  for (const PlyProperty& prop : e.properties) {
    fixed = fixed && !prop.is_list;
    record += type_size(prop.type);
  }
  if (fixed) {  // fixed-size records: skipped at once
    std::uint64_t bytes = record * e.count;
    if (record != 0 && bytes / record != e.count) bytes = ~std::uint64_t(0);
    if (bytes > src_.remaining()) throw InputError(file, at_byte(src_.offset()), "file ends early inside element '" + e.name + "'");
    while (bytes) { const std::size_t step = static_cast<std::size_t>(std::min<std::uint64_t>(bytes, src_.window() / 2)); src_.need(step, e.name.c_str()); src_.consume(step); bytes -= step; }
    return;
  }
  for (std::uint64_t i = 0; i < e.count; ++i) {
    for (const PlyProperty& prop : e.properties) {
      std::uint64_t bytes = type_size(prop.type);
      if (prop.is_list) {
        const std::size_t cs = type_size(prop.count_type);
        const std::int64_t c = decode_int(src_.need(cs, "list count"), prop.count_type, swap);
        if (c < 0) throw InputError(file, at_byte(src_.offset()), "negative list count in element '" + e.name + "'");
        src_.consume(cs);
        bytes *= static_cast<std::uint64_t>(c);
        if (bytes > src_.remaining()) throw InputError(file, at_byte(src_.offset()), "list exceeds the rest of the file");
      }
      while (bytes) { const std::size_t step = static_cast<std::size_t>(std::min<std::uint64_t>(bytes, src_.window() / 2)); src_.need(step, e.name.c_str()); src_.consume(step); bytes -= step; }
    }
  }
}

TriangleMesh read_ply(ByteSource source) {
  PlyReader r(std::move(source));
  TriangleMesh m;
  // Reservations stay below the file's own size: a vertex takes at least 12 bytes in binary and
  // 6 in ascii, a triangle at least 13 and 8.
  const std::uint64_t body = r.file_size() - r.header().body_offset;
  const bool ascii = r.header().format == PlyFormat::kAscii;
  m.xyz.reserve(3 * std::min<std::uint64_t>(r.vertex_count(), body / (ascii ? 6 : 12)));
  m.triangles.reserve(3 * std::min<std::uint64_t>(r.face_records(), body / (ascii ? 8 : 13)));
  PlyReader::Sink sink;
  sink.vertices = [&](const float* p, std::size_t n, std::uint64_t) { m.xyz.insert(m.xyz.end(), p, p + 3 * n); };
  sink.triangles = [&](const VertexIndex* t, std::size_t n) { m.triangles.insert(m.triangles.end(), t, t + 3 * n); };
  r.read(sink);
  return m;
}

struct PlyWriter::Impl {
  AtomicFile file;
  std::uint64_t vertices, triangles, vertices_written = 0, triangles_written = 0;
  std::vector<unsigned char> buf;
  Impl(const std::string& path, std::uint64_t v, std::uint64_t t) : file(path), vertices(v), triangles(t) {}
};

PlyWriter::PlyWriter(const std::string& path, std::uint64_t vertices, std::uint64_t triangles, const std::string& comment)
    : impl_(new Impl(path, vertices, triangles)) {
  std::string h = "ply\nformat binary_little_endian 1.0\n";
  if (!comment.empty()) h += "comment " + comment + "\n";
  h += "element vertex " + std::to_string(vertices) + "\nproperty float x\nproperty float y\nproperty float z\n";
  h += "element face " + std::to_string(triangles) + "\nproperty list uchar int vertex_indices\nend_header\n";
  impl_->file.write(h.data(), h.size());
}

PlyWriter::~PlyWriter() { delete impl_; }

void PlyWriter::write_vertices(const float* xyz, std::size_t count) {
  impl_->file.write(xyz, 12 * count);
  impl_->vertices_written += count;
}

void encode_ply_faces(const VertexIndex* t, std::size_t count, std::vector<unsigned char>* out) {
  auto& b = *out;
  b.resize(13 * count);
  for (std::size_t i = 0; i < count; ++i) {
    b[13 * i] = 3;
    std::memcpy(&b[13 * i + 1], t + 3 * i, 12);
  }
}

void PlyWriter::write_triangles(const VertexIndex* t, std::size_t count) {
  encode_ply_faces(t, count, &impl_->buf);
  write_encoded_triangles(impl_->buf, count);
}

void PlyWriter::write_encoded_triangles(const std::vector<unsigned char>& bytes, std::size_t count) {
  impl_->file.write(bytes.data(), bytes.size());
  impl_->triangles_written += count;
}

void PlyWriter::commit() {
  if (impl_->vertices_written != impl_->vertices || impl_->triangles_written != impl_->triangles)
    throw WriteError("internal: " + impl_->file.path() + " declared " + std::to_string(impl_->vertices) + " vertices / " +
                     std::to_string(impl_->triangles) + " triangles but " + std::to_string(impl_->vertices_written) +
                     " / " + std::to_string(impl_->triangles_written) + " were written");
  impl_->file.commit();
}

void write_ply(const std::string& path, const TriangleMesh& mesh, bool ascii, const std::string& comment) {
  if (!ascii) {
    PlyWriter w(path, mesh.vertex_count(), mesh.triangle_count(), comment);
    w.write_vertices(mesh.xyz.data(), mesh.vertex_count());
    w.write_triangles(mesh.triangles.data(), mesh.triangle_count());
    w.commit();
    return;
  }
  std::string s = "ply\nformat ascii 1.0\n";
  if (!comment.empty()) s += "comment " + comment + "\n";
  s += "element vertex " + std::to_string(mesh.vertex_count()) + "\nproperty float x\nproperty float y\nproperty float z\n";
  s += "element face " + std::to_string(mesh.triangle_count()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  char line[128];
  for (std::size_t i = 0; i < mesh.vertex_count(); ++i) {
    std::snprintf(line, sizeof line, "%.9g %.9g %.9g\n", mesh.xyz[3 * i], mesh.xyz[3 * i + 1], mesh.xyz[3 * i + 2]);
    s += line;
  }
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    std::snprintf(line, sizeof line, "3 %u %u %u\n", mesh.triangles[3 * t], mesh.triangles[3 * t + 1], mesh.triangles[3 * t + 2]);
    s += line;
  }
  write_file_atomic(path, s);
}

}  // namespace dermis

#include "formats/skin_positions.hpp"

#include <algorithm>
#include <cstring>
#include <unordered_map>

#include "formats/range_coder.hpp"

namespace dermis {

std::int64_t ordered_bits(float f) {
  std::uint32_t b;
  std::memcpy(&b, &f, 4);
  return (b & 0x80000000u) ? -std::int64_t(b & 0x7fffffffu) - 1 : std::int64_t(b);
}

float from_ordered_bits(std::int64_t q) {
  const std::uint32_t b = q >= 0 ? static_cast<std::uint32_t>(q) : (static_cast<std::uint32_t>(-(q + 1)) | 0x80000000u);
  float f;
  std::memcpy(&f, &b, 4);
  return f;
}

namespace {

// Each vertex's triangles (CSR, in triangle order).
struct Incidence {
  std::vector<std::uint32_t> offset, tri;
  Incidence(std::size_t n, Span<const VertexIndex> t) : offset(n + 1, 0), tri(t.size()) {
    for (VertexIndex v : t) ++offset[v + 1];
    for (std::size_t i = 0; i < n; ++i) offset[i + 1] += offset[i];
    std::vector<std::uint32_t> at(offset.begin(), offset.end() - 1);
    for (std::size_t c = 0; c < t.size(); ++c) tri[at[t[c]]++] = static_cast<std::uint32_t>(c / 3);
  }
};

std::int64_t rounded_div(std::int64_t s, std::int64_t n) { return s >= 0 ? (s + n / 2) / n : -((-s + n / 2) / n); }

// The prediction of vertex i from the vertices before it (q of those only is read).
void predict(std::size_t i, const Incidence& inc, Span<const VertexIndex> t, const std::int64_t* q, std::int64_t out[3]) {
  std::int64_t s[3] = {0, 0, 0};
  std::int64_t n = 0;
  const VertexIndex vi = static_cast<VertexIndex>(i);
  for (std::uint32_t j = inc.offset[i]; j < inc.offset[i + 1]; ++j) {
    const std::uint32_t f = inc.tri[j];
    const VertexIndex* c = t.data() + 3 * std::size_t(f);
    const int k = c[0] == vi ? 0 : c[1] == vi ? 1 : 2;
    const VertexIndex a = c[(k + 1) % 3], b = c[(k + 2) % 3];
    if (a >= vi || b >= vi || a == b) continue;
    // The triangle across edge ab, its third vertex before i.
    for (std::uint32_t m = inc.offset[a]; m < inc.offset[a + 1]; ++m) {
      const std::uint32_t g = inc.tri[m];
      if (g == f) continue;
      const VertexIndex* d = t.data() + 3 * std::size_t(g);
      if (d[0] != b && d[1] != b && d[2] != b) continue;
      const VertexIndex o = d[0] != a && d[0] != b ? d[0] : d[1] != a && d[1] != b ? d[1] : d[2];
      if (o >= vi || o == a || o == b) continue;
      for (int x = 0; x < 3; ++x) s[x] += q[3 * std::size_t(a) + x] + q[3 * std::size_t(b) + x] - q[3 * std::size_t(o) + x];
      ++n;
      break;
    }
  }
  if (n == 0) {
    for (std::uint32_t j = inc.offset[i]; j < inc.offset[i + 1]; ++j) {
      const VertexIndex* c = t.data() + 3 * std::size_t(inc.tri[j]);
      for (int k = 0; k < 3; ++k)
        if (c[k] < vi) {
          for (int x = 0; x < 3; ++x) s[x] += q[3 * std::size_t(c[k]) + x];
          ++n;
        }
    }
  }
  if (n == 0 && i > 0) {
    for (int x = 0; x < 3; ++x) s[x] = q[3 * (i - 1) + x];
    n = 1;
  }
  for (int x = 0; x < 3; ++x) out[x] = n ? rounded_div(s[x], n) : 0;
}

int bit_length(std::uint64_t z) { return z ? 64 - __builtin_clzll(z) : 0; }

// The vertices near vertex i, for match classes: those before it in its triangles (the first
// ring), then, when asked, those before it in their triangles (the second), each once.
class NearVertices {
 public:
  explicit NearVertices(std::size_t n) : stamp_(n, 0) {}
  void first(std::size_t i, const Incidence& inc, Span<const VertexIndex> t) {
    near_.clear();
    i_ = static_cast<VertexIndex>(i);
    second_ = false;
    add_corners(i_, inc, t);
    first_ = near_.size();
  }
  void second(const Incidence& inc, Span<const VertexIndex> t) {
    if (second_) return;
    second_ = true;
    for (std::size_t k = 0; k < first_ && near_.size() < kMaxNear; ++k) add_corners(near_[k], inc, t);
  }
  // At most this many near vertices (a crafted hub would make the ranking quadratic): the lists
  // stop there on both sides, in the same place.
  static constexpr std::size_t kMaxNear = 64;
  const VertexIndex* ring1_begin() const { return near_.data(); }
  const VertexIndex* ring1_end() const { return near_.data() + first_; }
  const VertexIndex* ring2_end() const { return near_.data() + near_.size(); }

 private:
  void add_corners(VertexIndex v, const Incidence& inc, Span<const VertexIndex> t) {
    const std::uint32_t mark = i_ + 1;
    for (std::uint32_t j = inc.offset[v]; j < inc.offset[v + 1] && near_.size() < kMaxNear; ++j) {
      const VertexIndex* c = t.data() + 3 * std::size_t(inc.tri[j]);
      for (int k = 0; k < 3; ++k)
        if (c[k] < i_ && stamp_[c[k]] != mark && near_.size() < kMaxNear) {
          stamp_[c[k]] = mark;
          near_.push_back(c[k]);
        }
    }
  }
  std::vector<std::uint32_t> stamp_;
  std::vector<VertexIndex> near_;
  std::size_t first_ = 0;
  VertexIndex i_ = 0;
  bool second_ = false;
};

// The ranking of near values on an axis: by distance to the prediction p, then by value (a total
// order on values).
struct Rank {
  std::int64_t p;
  std::pair<std::uint64_t, std::int64_t> key(std::int64_t v) const {
    return {v >= p ? std::uint64_t(v) - std::uint64_t(p) : std::uint64_t(p) - std::uint64_t(v), v};
  }
};

// The distinct values on axis x of the vertices [b, e), sorted (a first ring: a handful).
void distinct_values(const VertexIndex* b, const VertexIndex* e, const std::int64_t* q, int x, std::vector<std::int64_t>* out) {
  out->clear();
  for (const VertexIndex* u = b; u != e; ++u) out->push_back(q[3 * std::size_t(*u) + x]);
  std::sort(out->begin(), out->end());
  out->erase(std::unique(out->begin(), out->end()), out->end());
}

// The rank of `value` among the distinct values on axis x of the vertices [b, e) that are not in
// `skip` (sorted); kNotHeld when none of them holds it.
constexpr std::size_t kNotHeld = ~std::size_t(0);
std::size_t rank_of(const VertexIndex* b, const VertexIndex* e, const std::int64_t* q, int x, std::int64_t p, std::int64_t value,
                    const std::vector<std::int64_t>& skip, std::vector<std::int64_t>* closer) {
  const Rank r{p};
  const auto kv = r.key(value);
  closer->clear();
  bool held = false;
  for (const VertexIndex* u = b; u != e; ++u) {
    const std::int64_t v = q[3 * std::size_t(*u) + x];
    held |= v == value;
    if (r.key(v) < kv && !std::binary_search(skip.begin(), skip.end(), v)) closer->push_back(v);
  }
  if (!held) return kNotHeld;
  std::sort(closer->begin(), closer->end());
  return static_cast<std::size_t>(std::unique(closer->begin(), closer->end()) - closer->begin());
}

// The j-th by rank of the distinct values on axis x of the vertices [b, e) that are not in `skip`;
// false (with *distinct, how many there are) when fewer.
bool ranked_value(const VertexIndex* b, const VertexIndex* e, const std::int64_t* q, int x, std::int64_t p, std::size_t j,
                  const std::vector<std::int64_t>& skip, std::int64_t* out, std::size_t* distinct) {
  const Rank r{p};
  bool have = false;
  std::pair<std::uint64_t, std::int64_t> last{};
  for (std::size_t k = 0; k <= j; ++k) {
    bool found = false;
    std::pair<std::uint64_t, std::int64_t> best{};
    for (const VertexIndex* u = b; u != e; ++u) {
      const std::int64_t v = q[3 * std::size_t(*u) + x];
      const auto kv = r.key(v);
      if ((!have || last < kv) && (!found || kv < best) && !std::binary_search(skip.begin(), skip.end(), v)) {
        best = kv;
        found = true;
      }
    }
    if (!found) {
      *distinct = k;
      return false;
    }
    last = best;
    have = true;
  }
  *out = last.second;
  return true;
}

// The rank of `value` among the ascending `table`'s values by distance to p (then by value), or
// kNotHeld past kLatticeCandidates or when the table lacks it; and the inverse, the value of rank j.
std::size_t lattice_rank(const std::vector<std::int64_t>& table, std::int64_t p, std::int64_t value, std::int64_t* of_rank = nullptr,
                         std::size_t want = kNotHeld) {
  const Rank r{p};
  std::size_t hi = static_cast<std::size_t>(std::lower_bound(table.begin(), table.end(), p) - table.begin()), lo = hi;  // [lo, hi) taken
  for (std::size_t k = 0; k < kLatticeCandidates && (lo > 0 || hi < table.size()); ++k) {
    const bool up = lo == 0 || (hi < table.size() && r.key(table[hi]) < r.key(table[lo - 1]));
    const std::int64_t v = up ? table[hi++] : table[--lo];
    if (of_rank ? k == want : v == value) {
      if (of_rank) *of_rank = v;
      return k;
    }
  }
  return kNotHeld;
}

// The class model of range_code_classes: one per stream, the same on both sides.
class ClassModel {
 public:
  ClassModel(std::size_t n, Span<const VertexIndex> t) : inc_(n, t), t_(t), is_lattice_(3 * 4 * 25, kProbabilityHalf),
        rank_(3 * 4 * 8, kProbabilityHalf), other_(std::size_t(3) * 4 * 24 * 128, kProbabilityHalf) {}
  // Vertex i's earlier neighbours (call once per vertex, before its axes).
  void start(std::size_t i) {
    near_.clear();
    for (std::uint32_t j = inc_.offset[i]; j < inc_.offset[i + 1]; ++j) {
      const VertexIndex* c = t_.data() + 3 * std::size_t(inc_.tri[j]);
      for (int k = 0; k < 3; ++k)
        if (c[k] < i) near_.push_back(c[k]);
    }
    std::sort(near_.begin(), near_.end());
    near_.erase(std::unique(near_.begin(), near_.end()), near_.end());
    earlier_lattice_ = 0;
  }
  // Axis x's contexts from the classes decoded so far (`classes`: 3 planes of n).
  struct Contexts {
    Probability* is_lattice;
    Probability* rank;   // 8 (a 3-level tree)
    Probability* other;  // 128 (a 7-level tree)
  };
  Contexts contexts(int x, const unsigned char* plane) {
    int lattice = 0, others = 0, lengths = 0, sum = 0;
    for (const VertexIndex v : near_) {
      const unsigned c = plane[v];
      if (is_lattice_class(c)) ++lattice;
      else ++others;
      if (c < kMatchClass) sum += int(c), ++lengths;
    }
    const int mean = lengths ? std::min(23, (2 * sum + lengths) / (2 * lengths)) : 23;  // rounded
    const int before = x == 0 ? 0 : x == 1 ? 1 + earlier_lattice_ : std::min(3, 1 + earlier_lattice_);
    const std::size_t a = std::size_t(x) * 4 + std::size_t(before);
    return {&is_lattice_[a * 25 + std::size_t(std::min(lattice, 4) * 5 + std::min(others, 4))], &rank_[a * 8], &other_[(a * 24 + std::size_t(mean)) * 128]};
  }
  void coded(unsigned c) { earlier_lattice_ += is_lattice_class(c); }
  static bool is_lattice_class(unsigned c) { return c >= kLatticeClass && c < kLatticeClass + kLatticeCandidates; }

 private:
  Incidence inc_;
  Span<const VertexIndex> t_;
  std::vector<Probability> is_lattice_, rank_, other_;
  std::vector<VertexIndex> near_;
  int earlier_lattice_ = 0;
};

}  // namespace

std::vector<unsigned char> range_code_classes(const std::vector<unsigned char>& classes, Span<const VertexIndex> triangles, std::size_t n) {
  ClassModel model(n, triangles);
  RangeEncoder rc;
  for (std::size_t i = 0; i < n; ++i) {
    model.start(i);
    for (int x = 0; x < 3; ++x) {
      const unsigned c = classes[x * n + i];
      const ClassModel::Contexts ctx = model.contexts(x, classes.data() + x * n);
      const bool lattice = ClassModel::is_lattice_class(c);
      rc.bit(*ctx.is_lattice, lattice);
      const unsigned value = lattice ? c - kLatticeClass : c;
      const int levels = lattice ? 3 : 7;
      Probability* tree = lattice ? ctx.rank : ctx.other;
      for (int b = levels - 1, node = 1; b >= 0; --b) {
        const int bit = int(value >> b) & 1;
        rc.bit(tree[node], bit);
        node = 2 * node + bit;
      }
      model.coded(c);
    }
  }
  return rc.finish();
}

bool range_decode_classes(const unsigned char* data, std::size_t size, Span<const VertexIndex> triangles, std::size_t n,
                          std::vector<unsigned char>* classes, std::string* why) {
  for (VertexIndex v : triangles)
    if (v >= n) {
      *why = "a triangle refers to vertex " + std::to_string(v) + " of " + std::to_string(n);
      return false;
    }
  ClassModel model(n, triangles);
  RangeDecoder rc(data, size);
  classes->assign(3 * n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    model.start(i);
    for (int x = 0; x < 3; ++x) {
      const ClassModel::Contexts ctx = model.contexts(x, classes->data() + x * n);
      const bool lattice = rc.bit(*ctx.is_lattice) != 0;
      const int levels = lattice ? 3 : 7;
      Probability* tree = lattice ? ctx.rank : ctx.other;
      int node = 1;
      for (int b = 0; b < levels; ++b) node = 2 * node + rc.bit(tree[node]);
      const unsigned c = unsigned(node - (1 << levels)) + (lattice ? kLatticeClass : 0);
      (*classes)[x * n + i] = static_cast<unsigned char>(c);
      model.coded(c);
    }
    if (rc.overran()) {
      *why = "the range-coded classes end before vertex " + std::to_string(i) + " of " + std::to_string(n) + " (truncated)";
      return false;
    }
  }
  return true;
}

LatticeTables lattice_tables(Span<const std::int64_t> q) {
  LatticeTables t;
  const std::size_t n = q.size() / 3;
  if (n < kLatticeMinCount) return t;
  // The candidates from every 8th vertex (a value 50 vertices hold, about 6 of those), each then
  // counted over all: a hash table of an eighth of the values, then of the few candidates.
  constexpr std::size_t kSample = 8;
  for (int x = 0; x < 3; ++x) {
    std::unordered_map<std::int64_t, std::uint32_t> sample, count;
    sample.reserve(n / kSample + 1);
    for (std::size_t i = 0; i < n; i += kSample) ++sample[q[3 * i + x]];
    for (const auto& [v, c] : sample)
      if (c >= 2) count.emplace(v, 0);
    if (count.empty()) continue;
    for (std::size_t i = 0; i < n; ++i)
      if (const auto it = count.find(q[3 * i + x]); it != count.end()) ++it->second;
    for (const auto& [v, c] : count)
      if (c >= kLatticeMinCount) t.axis[x].push_back(v);
    std::sort(t.axis[x].begin(), t.axis[x].end());
  }
  return t;
}

double shared_coordinate_share(Span<const std::int64_t> q, Span<const VertexIndex> triangles) {
  // Over the first 2^17 triangles: the share of their edges whose ends agree on a coordinate.
  const std::size_t nt = std::min<std::size_t>(triangles.size() / 3, std::size_t(1) << 17);
  const std::size_t n = q.size() / 3;
  std::size_t shared = 0, edges = 0;
  for (std::size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const VertexIndex a = triangles[3 * t + k], b = triangles[3 * t + (k + 1) % 3];
      if (a >= n || b >= n || a == b) continue;
      ++edges;
      shared += q[3 * std::size_t(a)] == q[3 * std::size_t(b)] || q[3 * std::size_t(a) + 1] == q[3 * std::size_t(b) + 1] ||
                q[3 * std::size_t(a) + 2] == q[3 * std::size_t(b) + 2];
    }
  return edges ? double(shared) / double(edges) : 0;
}

PositionStreams encode_positions(Span<const std::int64_t> q, Span<const VertexIndex> triangles, bool matches, const LatticeTables* lattice) {
  const std::size_t n = q.size() / 3;
  const Incidence inc(n, triangles);
  NearVertices near(matches ? n : 0);
  std::vector<std::int64_t> ring1, closer;
  const std::vector<std::int64_t> none;
  PositionStreams out;
  out.classes.resize(3 * n);
  out.bits.reserve(4 * n);
  std::uint64_t acc = 0;
  int fill = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t p[3];
    predict(i, inc, triangles, q.data(), p);
    bool listed = false;
    for (int x = 0; x < 3; ++x) {
      const std::int64_t r = q[3 * i + x] - p[x];
      const std::uint64_t z = (std::uint64_t(r) << 1) ^ std::uint64_t(r >> 63);
      const int k = bit_length(z);
      if (lattice && k > 2) {
        const std::size_t j = lattice_rank(lattice->axis[x], p[x], q[3 * i + x]);
        if (j != kNotHeld) {
          out.classes[x * n + i] = static_cast<unsigned char>(kLatticeClass + j);
          ++out.on_lattice;
          continue;
        }
      }
      if (matches && k > 2) {
        // Ranked: the first ring's distinct values, then the second ring's others.
        if (!listed) near.first(i, inc, triangles);
        listed = true;
        std::size_t j = rank_of(near.ring1_begin(), near.ring1_end(), q.data(), x, p[x], q[3 * i + x], none, &closer);
        if (j == kNotHeld) {
          near.second(inc, triangles);
          distinct_values(near.ring1_begin(), near.ring1_end(), q.data(), x, &ring1);
          const std::size_t k2 = rank_of(near.ring1_end(), near.ring2_end(), q.data(), x, p[x], q[3 * i + x], ring1, &closer);
          j = k2 == kNotHeld ? kNotHeld : ring1.size() + k2;
        }
        if (j < kMatchCandidates) {
          out.classes[x * n + i] = static_cast<unsigned char>(kMatchClass + j);
          ++out.matched;
          continue;
        }
      }
      out.classes[x * n + i] = static_cast<unsigned char>(k);
      for (int b = 0; b + 1 < k; ++b) {  // below the leading one
        acc |= ((z >> b) & 1) << fill;
        if (++fill == 64) {
          for (int y = 0; y < 8; ++y) out.bits.push_back(static_cast<unsigned char>(acc >> (8 * y)));
          acc = 0, fill = 0;
        }
      }
    }
  }
  for (int y = 0; 8 * y < fill; ++y) out.bits.push_back(static_cast<unsigned char>(acc >> (8 * y)));
  return out;
}

bool decode_positions(const std::vector<unsigned char>& classes, const std::vector<unsigned char>& bits, Span<const VertexIndex> triangles,
                      std::size_t n, std::int64_t lo, std::int64_t hi, std::vector<std::int64_t>* q, std::string* why, bool matches,
                      const LatticeTables* lattice) {
  if (classes.size() != 3 * n) {
    *why = std::to_string(classes.size()) + " bit lengths for " + std::to_string(n) + " vertices (3 each)";
    return false;
  }
  for (VertexIndex v : triangles)
    if (v >= n) {
      *why = "a triangle refers to vertex " + std::to_string(v) + " of " + std::to_string(n);
      return false;
    }
  const Incidence inc(n, triangles);
  NearVertices near(matches ? n : 0);
  std::vector<std::int64_t> ring1;
  const std::vector<std::int64_t> none;
  q->assign(3 * n, 0);
  std::size_t at = 0;  // bit position
  const std::size_t total = 8 * bits.size();
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t p[3];
    predict(i, inc, triangles, q->data(), p);
    bool listed = false;
    for (int x = 0; x < 3; ++x) {
      const int k = classes[x * n + i];
      if (lattice && k >= int(kLatticeClass) && k < int(kLatticeClass + kLatticeCandidates)) {
        const std::size_t j = std::size_t(k) - kLatticeClass;
        if (lattice_rank(lattice->axis[x], p[x], 0, &(*q)[3 * i + x], j) != j) {
          *why = "vertex " + std::to_string(i) + ": coordinate " + std::to_string(x) + " takes lattice value " + std::to_string(j) + " of " +
                 std::to_string(lattice->axis[x].size());
          return false;
        }
        continue;
      }
      if (matches && k >= int(kMatchClass) && k < int(kMatchClass + kMatchCandidates)) {
        if (!listed) near.first(i, inc, triangles);
        listed = true;
        const std::size_t j = std::size_t(k) - kMatchClass;
        std::size_t d1 = 0, d2 = 0;
        // An earlier vertex's value: in range.
        if (!ranked_value(near.ring1_begin(), near.ring1_end(), q->data(), x, p[x], j, none, &(*q)[3 * i + x], &d1)) {
          near.second(inc, triangles);
          distinct_values(near.ring1_begin(), near.ring1_end(), q->data(), x, &ring1);
          if (!ranked_value(near.ring1_end(), near.ring2_end(), q->data(), x, p[x], j - d1, ring1, &(*q)[3 * i + x], &d2)) {
            *why = "vertex " + std::to_string(i) + ": coordinate " + std::to_string(x) + " takes near value " + std::to_string(j) + " of " +
                   std::to_string(d1 + d2);
            return false;
          }
        }
        continue;
      }
      if (k > 62) {
        *why = "vertex " + std::to_string(i) + ": " + (matches || lattice ? "an unknown class " + std::to_string(k) : "a residual of " + std::to_string(k) + " bits");
        return false;
      }
      std::uint64_t z = 0;
      if (k >= 1) {
        if (total - at < std::size_t(k - 1)) {
          *why = "vertex " + std::to_string(i) + ": the residual bits end early (truncated)";
          return false;
        }
        for (int b = 0; b + 1 < k; ++b, ++at) z |= std::uint64_t((bits[at >> 3] >> (at & 7)) & 1) << b;
        z |= std::uint64_t(1) << (k - 1);
      }
      const std::int64_t r = std::int64_t(z >> 1) ^ -std::int64_t(z & 1);
      const std::int64_t v = p[x] + r;
      if (v < lo || v > hi) {
        *why = "vertex " + std::to_string(i) + ": coordinate " + std::to_string(x) + " decodes out of range";
        return false;
      }
      (*q)[3 * i + x] = v;
    }
  }
  if ((total - at) >= 8) {
    *why = std::to_string((total - at) / 8) + " bytes after the last residual";
    return false;
  }
  return true;
}

}  // namespace dermis

#include "formats/skin_positions.hpp"

#include <algorithm>
#include <cstring>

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

// The vertices before i in its triangles and before i in theirs (each once), for match classes.
class NearVertices {
 public:
  explicit NearVertices(std::size_t n) : stamp_(n, 0) {}
  const std::vector<VertexIndex>& of(std::size_t i, const Incidence& inc, Span<const VertexIndex> t) {
    near_.clear();
    const std::uint32_t mark = static_cast<std::uint32_t>(i) + 1;
    const VertexIndex vi = static_cast<VertexIndex>(i);
    const auto add_corners = [&](VertexIndex v) {
      for (std::uint32_t j = inc.offset[v]; j < inc.offset[v + 1]; ++j) {
        const VertexIndex* c = t.data() + 3 * std::size_t(inc.tri[j]);
        for (int k = 0; k < 3; ++k)
          if (c[k] < vi && stamp_[c[k]] != mark) {
            stamp_[c[k]] = mark;
            near_.push_back(c[k]);
          }
      }
    };
    add_corners(vi);
    const std::size_t first_ring = near_.size();
    for (std::size_t k = 0; k < first_ring; ++k) add_corners(near_[k]);
    return near_;
  }

 private:
  std::vector<std::uint32_t> stamp_;
  std::vector<VertexIndex> near_;
};

// The near vertices' distinct values on axis x, ranked by distance to the prediction p, then by
// value (the ranking is a total order on values, so equal values are adjacent after the sort).
void ranked_values(const std::vector<VertexIndex>& near, const std::int64_t* q, int x, std::int64_t p, std::vector<std::int64_t>* out) {
  out->clear();
  for (VertexIndex u : near) out->push_back(q[3 * std::size_t(u) + x]);
  const auto key = [p](std::int64_t v) { return std::make_pair(v >= p ? std::uint64_t(v - p) : std::uint64_t(p - v), v); };
  std::sort(out->begin(), out->end(), [&](std::int64_t a, std::int64_t b) { return key(a) < key(b); });
  out->erase(std::unique(out->begin(), out->end()), out->end());
}

}  // namespace

PositionStreams encode_positions(Span<const std::int64_t> q, Span<const VertexIndex> triangles, bool matches) {
  const std::size_t n = q.size() / 3;
  const Incidence inc(n, triangles);
  NearVertices near(matches ? n : 0);
  std::vector<std::int64_t> ranked;
  PositionStreams out;
  out.classes.resize(3 * n);
  out.bits.reserve(4 * n);
  std::uint64_t acc = 0;
  int fill = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t p[3];
    predict(i, inc, triangles, q.data(), p);
    const std::vector<VertexIndex>* nv = nullptr;
    for (int x = 0; x < 3; ++x) {
      const std::int64_t r = q[3 * i + x] - p[x];
      const std::uint64_t z = (std::uint64_t(r) << 1) ^ std::uint64_t(r >> 63);
      const int k = bit_length(z);
      if (matches && k > 2) {
        if (!nv) nv = &near.of(i, inc, triangles);
        bool held = false;
        for (VertexIndex u : *nv) held |= q[3 * std::size_t(u) + x] == q[3 * i + x];
        if (held) {
          ranked_values(*nv, q.data(), x, p[x], &ranked);
          const std::size_t j = static_cast<std::size_t>(std::find(ranked.begin(), ranked.end(), q[3 * i + x]) - ranked.begin());
          if (j < kMatchCandidates) {
            out.classes[x * n + i] = static_cast<unsigned char>(kMatchClass + j);
            ++out.matched;
            continue;
          }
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
                      std::size_t n, std::int64_t lo, std::int64_t hi, std::vector<std::int64_t>* q, std::string* why, bool matches) {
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
  std::vector<std::int64_t> ranked;
  q->assign(3 * n, 0);
  std::size_t at = 0;  // bit position
  const std::size_t total = 8 * bits.size();
  for (std::size_t i = 0; i < n; ++i) {
    std::int64_t p[3];
    predict(i, inc, triangles, q->data(), p);
    const std::vector<VertexIndex>* nv = nullptr;
    for (int x = 0; x < 3; ++x) {
      const int k = classes[x * n + i];
      if (matches && k >= int(kMatchClass) && k < int(kMatchClass + kMatchCandidates)) {
        if (!nv) nv = &near.of(i, inc, triangles);
        ranked_values(*nv, q->data(), x, p[x], &ranked);
        const std::size_t j = std::size_t(k) - kMatchClass;
        if (j >= ranked.size()) {
          *why = "vertex " + std::to_string(i) + ": coordinate " + std::to_string(x) + " takes near value " + std::to_string(j) + " of " +
                 std::to_string(ranked.size());
          return false;
        }
        (*q)[3 * i + x] = ranked[j];  // an earlier vertex's value: in range
        continue;
      }
      if (k > 62) {
        *why = "vertex " + std::to_string(i) + ": " + (matches ? "an unknown class " + std::to_string(k) : "a residual of " + std::to_string(k) + " bits");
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

// The order-keeping triangle codec: the state both sides keep, then the encoder and the decoder.
#include "formats/skin_connectivity.hpp"

#include <algorithm>
#include <cstdint>
#include <cstring>

#include "formats/range_coder.hpp"

namespace dermis {

namespace {

constexpr std::uint32_t kNone = 0xffffffffu;
constexpr int kMaxCandidates = 8;
enum Kind { kCandidate = 0, kNew = 1, kBack = 2 };

std::uint32_t zigzag32(std::int64_t v) { return static_cast<std::uint32_t>(v >= 0 ? 2 * v : -2 * v - 1); }
std::int64_t unzigzag32(std::uint32_t z) { return (z & 1) ? -std::int64_t(z >> 1) - 1 : std::int64_t(z >> 1); }

// What both sides know after the triangles before the current one: each vertex's neighbours
// (with which of the two half-edges between them a triangle has used), where each vertex was
// last seen, the previous triangle and the last first use; and the coder's contexts.
class State {
 public:
  explicit State(std::uint32_t range) : slot_(range, kNone) {}

  // The candidate lists (at most kMaxCandidates each). Neighbours are visited newest first.
  int first_candidates(std::uint32_t* out) const {
    if (!have_previous_) return 0;
    std::copy(previous_, previous_ + 3, out);
    return 3;
  }
  // For the second corner given the first, a: the neighbours x with x->a used and a->x not
  // (the triangle across edge (a, x) from this side is still open), then the other neighbours.
  int second_candidates(std::uint32_t a, std::uint32_t* out) const {
    std::uint32_t all[2 * kSlots];
    int n = 0;
    const Vertex& va = at(a);
    // (Every slot visited, the empty ones not counted: loops of fixed length, without branches.)
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = va.next[i];
      n += i < va.count && va.flags[i] == kIn;
    }
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = va.next[i];
      n += i < va.count && va.flags[i] != kIn;
    }
    n = std::min(n, kMaxCandidates);
    std::copy(all, all + n, out);
    return n;
  }
  // For the third given a, b: x with x->b open (closing edge (b, x)), then x with a->x open
  // (closing (x, a)), then the other neighbours of a, then of b.
  // (Without the two corners; a vertex may be listed twice, the first counts.)
  int third_candidates(std::uint32_t a, std::uint32_t b, std::uint32_t* out) const {
    std::uint32_t all[4 * kSlots];
    int n = 0;
    const Vertex& va = at(a);
    const Vertex& vb = at(b);
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = vb.next[i];
      n += i < vb.count && vb.flags[i] == kIn && vb.next[i] != a;
    }
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = va.next[i];
      n += i < va.count && va.flags[i] == kOut && va.next[i] != b;
    }
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = va.next[i];
      n += i < va.count && va.flags[i] != kOut && va.next[i] != b;
    }
    for (int i = kSlots - 1; i >= 0; --i) {
      all[n] = vb.next[i];
      n += i < vb.count && vb.flags[i] != kIn && vb.next[i] != a;
    }
    n = std::min(n, kMaxCandidates);
    std::copy(all, all + n, out);
    return n;
  }
  bool seen(std::uint32_t v) const { return slot_[v] != kNone; }
  bool was_previous(std::uint32_t v) const { return have_previous_ && (v == previous_[0] || v == previous_[1] || v == previous_[2]); }
  // Whether b->a is used and a->b not (a triangle (a, b, .) closes an edge).
  bool open_into(std::uint32_t a, std::uint32_t b) const {
    if (!seen(a)) return false;
    const Vertex& va = at(a);
    const int i = find(va, b);
    return i >= 0 && va.flags[i] == kIn;
  }
  // After corner j (in the file's order) of triangle t is known to be v.
  void saw(std::uint32_t v, std::uint32_t t, int j) {
    if (slot_[v] == kNone) {
      slot_[v] = static_cast<std::uint32_t>(pool_.size());
      pool_.emplace_back();
    }
    Vertex& x = pool_[slot_[v]];
    x.last_triangle = t;
    x.last_corner = static_cast<unsigned char>(j);
  }
  std::uint32_t last_triangle(std::uint32_t v) const { return at(v).last_triangle; }
  int last_corner(std::uint32_t v) const { return at(v).last_corner; }
  void reserve(std::size_t vertices) { pool_.reserve(vertices); }
  // After the whole triangle (coded order a, b, c).
  void close(std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    half_edge(a, b);
    half_edge(b, c);
    half_edge(c, a);
    previous_[0] = a;
    previous_[1] = b;
    previous_[2] = c;
    have_previous_ = true;
  }
  std::int64_t last_first_use = -1;

  // Contexts.
  Probability rotation[3][2];
  Probability in_list[3][3], is_new[3][3], index[3][kMaxCandidates];
  NumberModel fresh[3], back[3];
  int previous_rotation = 0;
  int previous_kind[3] = {0, 0, 0};
  void reset_contexts() {
    for (auto& r : rotation) r[0] = r[1] = kProbabilityHalf;
    for (int k = 0; k < 3; ++k) {
      for (int i = 0; i < 3; ++i) in_list[k][i] = is_new[k][i] = kProbabilityHalf;
      for (Probability& p : index[k]) p = kProbabilityHalf;
    }
  }

 private:
  // Each vertex keeps its first kSlots neighbours (more are not predicted from), with where it
  // was last seen, in one cache line.
  static constexpr int kSlots = 10;
  static constexpr unsigned char kOut = 1, kIn = 2;  // in x's slot for y: x->y used, y->x used
  struct alignas(64) Vertex {
    std::uint32_t last_triangle = kNone;
    unsigned char count = 0, last_corner = 0;
    unsigned char flags[kSlots] = {};
    std::uint32_t next[kSlots] = {kNone, kNone, kNone, kNone, kNone, kNone, kNone, kNone, kNone, kNone};
  };
  // A vertex's state (every vertex of a triangle is seen before its edges are marked).
  const Vertex& at(std::uint32_t v) const { return pool_[slot_[v]]; }
  // The slot of y among v's neighbours, or -1 (every slot compared: no branch on the data;
  // the empty ones hold kNone, which no index is).
  static int find(const Vertex& v, std::uint32_t y) {
    int hit = -1;
    for (int i = 0; i < kSlots; ++i) hit = v.next[i] == y ? i : hit;
    return hit;
  }
  void mark(std::uint32_t x, std::uint32_t y, unsigned char flag) {
    Vertex& vx = pool_[slot_[x]];
    const int i = find(vx, y);
    if (i >= 0) {
      vx.flags[i] = static_cast<unsigned char>(vx.flags[i] | flag);
    } else if (vx.count < kSlots) {
      vx.next[vx.count] = y;
      vx.flags[vx.count] = flag;
      ++vx.count;
    }
  }
  void half_edge(std::uint32_t x, std::uint32_t y) {
    if (x == y) return;
    mark(x, y, kOut);
    mark(y, x, kIn);
  }
  std::vector<std::uint32_t> slot_;  // per vertex of the range: its state in pool_, or kNone
  std::vector<Vertex> pool_;
  std::uint32_t previous_[3] = {0, 0, 0};
  bool have_previous_ = false;
};

int candidates_for(const State& s, int k, const std::uint32_t* coded, std::uint32_t* out) {
  return k == 0 ? s.first_candidates(out) : k == 1 ? s.second_candidates(coded[0], out) : s.third_candidates(coded[0], coded[1], out);
}

}  // namespace

bool encode_ordered_triangles(Span<const VertexIndex> indices, std::vector<unsigned char>* out) {
  const std::size_t n = indices.size() / 3;
  std::uint32_t top = 0;
  for (VertexIndex v : indices) {
    if (v >= (VertexIndex(1) << 31)) return false;
    top = std::max(top, v);
  }
  const std::uint64_t range = n ? std::uint64_t(top) + 1 : 0;
  if (range > 8 * std::uint64_t(n) + (std::uint64_t(1) << 20)) return false;
  State s(static_cast<std::uint32_t>(range));
  s.reset_contexts();
  s.reserve(std::min<std::size_t>(range, 3 * n));
  RangeEncoder rc;
  std::uint32_t cand[kMaxCandidates];
  for (std::size_t t = 0; t < n; ++t) {
    const VertexIndex* f = indices.data() + 3 * t;
    // The rotation to code from: the first corner among the previous triangle's, the second
    // closing an open edge of it (the order tried: the previous triangle's rotation first).
    int r = s.previous_rotation;
    {
      int best = -1;
      for (int q = 0; q < 3; ++q) {
        const int rq = (s.previous_rotation + q) % 3;
        const int score = 2 * s.was_previous(f[rq]) + s.open_into(f[rq], f[(rq + 1) % 3]);
        if (score > best) {
          best = score;
          r = rq;
        }
      }
    }
    rc.bit(s.rotation[s.previous_rotation][0], r != 0);
    if (r != 0) rc.bit(s.rotation[s.previous_rotation][1], r == 2);
    s.previous_rotation = r;
    const std::uint32_t coded[3] = {f[r], f[(r + 1) % 3], f[(r + 2) % 3]};
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = coded[k];
      const int j = (k + r) % 3;  // its corner in the file's order
      const int m = candidates_for(s, k, coded, cand);
      const int at = int(std::find(cand, cand + m, v) - cand);
      const int ctx = s.previous_kind[k];
      Kind kind;
      if (m > 0) rc.bit(s.in_list[k][ctx], at < m ? 0 : 1);
      if (at < m) {
        kind = kCandidate;
        for (int i = 0; i + 1 < m; ++i) {
          rc.bit(s.index[k][i], at == i ? 0 : 1);
          if (at == i) break;
        }
      } else if (!s.seen(v)) {
        kind = kNew;
        rc.bit(s.is_new[k][ctx], 0);
        s.fresh[k].encode(rc, zigzag32(std::int64_t(v) - s.last_first_use - 1));
        s.last_first_use = v;
      } else {
        kind = kBack;
        rc.bit(s.is_new[k][ctx], 1);
        const std::uint64_t dist = t - s.last_triangle(v);
        s.back[k].encode(rc, static_cast<std::uint32_t>(3 * dist + std::uint64_t(s.last_corner(v))));
      }
      s.previous_kind[k] = kind;
      s.saw(v, static_cast<std::uint32_t>(t), j);
    }
    s.close(coded[0], coded[1], coded[2]);
  }
  out->resize(4);
  const auto r32 = static_cast<std::uint32_t>(range);
  std::memcpy(out->data(), &r32, 4);
  const std::vector<unsigned char> body = rc.finish();
  out->insert(out->end(), body.begin(), body.end());
  return true;
}

bool decode_ordered_triangles(const unsigned char* data, std::size_t size, std::size_t n, std::vector<VertexIndex>* indices,
                              std::string* error, std::size_t* error_at) {
  *error_at = 0;
  if (size < 4) {
    *error = "order-kept triangles: the stream's range cut short";
    return false;
  }
  std::uint32_t range = 0;
  std::memcpy(&range, data, 4);
  if (std::uint64_t(range) > 8 * std::uint64_t(n) + (std::uint64_t(1) << 20) || (n > 0 && range == 0)) {
    *error = "order-kept triangles: a range of " + std::to_string(range) + " vertices for " + std::to_string(n) + " triangles (at most 8 a triangle + 2^20)";
    return false;
  }
  State s(range);
  s.reset_contexts();
  s.reserve(std::min<std::size_t>(range, 3 * n));
  RangeDecoder rc(data + 4, size - 4);
  indices->assign(3 * n, 0);
  std::uint32_t cand[kMaxCandidates];
  const auto fail = [&](std::size_t t, const std::string& why) {
    *error = "order-kept triangles: triangle " + std::to_string(t) + " of the chunk: " + why;
    *error_at = 4 + rc.consumed(data + 4);
    return false;
  };
  for (std::size_t t = 0; t < n; ++t) {
    int r = rc.bit(s.rotation[s.previous_rotation][0]);
    if (r) r += rc.bit(s.rotation[s.previous_rotation][1]);
    s.previous_rotation = r;
    VertexIndex* f = indices->data() + 3 * t;
    std::uint32_t coded[3] = {0, 0, 0};
    bool known[3] = {false, false, false};  // file corners of this triangle decoded so far
    for (int k = 0; k < 3; ++k) {
      const int j = (k + r) % 3;
      const int m = candidates_for(s, k, coded, cand);
      const int ctx = s.previous_kind[k];
      const bool listed = m > 0 && rc.bit(s.in_list[k][ctx]) == 0;
      std::uint32_t v;
      Kind kind;
      if (listed) {
        kind = kCandidate;
        int at = 0;
        while (at + 1 < m && rc.bit(s.index[k][at]) == 1) ++at;
        v = cand[at];
      } else if (rc.bit(s.is_new[k][ctx]) == 0) {
        kind = kNew;
        std::uint32_t z = 0;
        if (!s.fresh[k].decode(rc, &z)) return fail(t, "a first use's change of more than 32 bits");
        const std::int64_t x = s.last_first_use + 1 + unzigzag32(z);
        if (x < 0 || x >= std::int64_t(range)) return fail(t, "a first use of vertex " + std::to_string(x) + " outside the range of " + std::to_string(range));
        v = static_cast<std::uint32_t>(x);
        if (s.seen(v)) return fail(t, "a first use of vertex " + std::to_string(v) + ", which an earlier corner used");
        s.last_first_use = x;
      } else {
        kind = kBack;
        std::uint32_t z = 0;
        if (!s.back[k].decode(rc, &z)) return fail(t, "a reference of more than 32 bits");
        const std::uint64_t dist = z / 3, corner = z % 3;
        if (dist > t) return fail(t, "a reference " + std::to_string(dist) + " triangles back");
        if (dist == 0 && !known[corner]) return fail(t, "a reference to one of its own corners not yet decoded");
        v = (*indices)[3 * (t - dist) + corner];
      }
      if (rc.overran()) return fail(t, "the stream ends before its triangles do");
      f[j] = v;
      known[j] = true;
      coded[k] = v;
      s.previous_kind[k] = kind;
      s.saw(v, static_cast<std::uint32_t>(t), j);
    }
    s.close(coded[0], coded[1], coded[2]);
  }
  // The encoder's flush writes exactly the bytes the decoder's last renormalisation reads.
  if (4 + rc.consumed(data + 4) != size) {
    *error = "order-kept triangles: bytes after the chunk's triangles (" + std::to_string(size - 4 - rc.consumed(data + 4)) + ")";
    *error_at = 4 + rc.consumed(data + 4);
    return false;
  }
  return true;
}

}  // namespace dermis

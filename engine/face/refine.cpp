// Shape refinement: cylindrical (and nose-axis) projection of a preliminary model onto the scan.
#include "engine/face/refine.hpp"


#include <algorithm>
#include <chrono>
#include <map>
#include <memory>

#include "engine/parallel.hpp"
#include "engine/skin/control.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "engine/spatial/surface_query.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/landmarks.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "kernels/normals.hpp"

namespace dermis {

namespace {
// A ray whose cosine with the scan's normal is below this grazes it (about 66 degrees).
constexpr double kGrazing = 0.4;

// Distance along +dir and -dir from o to the scan (the nearer), or +inf.
double nearest_hit(RTCScene scene, const Vec3& o, const Vec3& dir, double tfar, Vec3* hit, double* cosine = nullptr) {
  double best = std::numeric_limits<double>::infinity();
  for (double sign : {1.0, -1.0}) {
    const RTCRayHit rh = intersect(scene, o, dir * sign, float(tfar));
    if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID && rh.ray.tfar < best) {
      best = rh.ray.tfar;
      *hit = o + dir * (sign * best);
      if (cosine) *cosine = std::fabs(dot(normalized(Vec3{rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z}), dir));
    }
  }
  return best;
}
// The model's vertex adjacency (CSR, with repeats: each triangle adds its two other corners),
// its edges and its border, shared by the extension and the untangling.
struct Topology {
  std::vector<std::uint32_t> start, nbr;
  std::vector<std::uint32_t> faces;  // each vertex's triangles, from start[v] / 2 (one per corner)
  EdgeTable edges;
  std::vector<unsigned char> border;
  std::vector<std::uint32_t> along;  // a border vertex's two border neighbours (2 per vertex)
  explicit Topology(const TriangleMesh& m) : edges(build_edge_table(m.triangles, tbb_for)) {
    const std::size_t nv = m.vertex_count(), nt = m.triangle_count();
    start.assign(nv + 1, 0);
    for (VertexIndex v : m.triangles) start[v + 1] += 2;
    for (std::size_t i = 0; i < nv; ++i) start[i + 1] += start[i];
    nbr.resize(start.back());
    faces.resize(start.back() / 2);
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t f = 0; f < nt; ++f)
      for (int c = 0; c < 3; ++c) {
        const VertexIndex v = m.triangles[3 * f + c];
        faces[fill[v] / 2] = static_cast<std::uint32_t>(f);
        nbr[fill[v]++] = m.triangles[3 * f + (c + 1) % 3];
        nbr[fill[v]++] = m.triangles[3 * f + (c + 2) % 3];
      }
    border.assign(nv, 0);
    along.assign(2 * nv, kNone);
    std::vector<unsigned char> count(nv, 0);
    for (std::size_t e = 0; e < edges.keys.size(); ++e)
      if (edges.faces[e] == 1)
        for (const auto& [a, b] : {std::make_pair(edges.low(e), edges.high(e)), std::make_pair(edges.high(e), edges.low(e))}) {
          border[a] = 1;
          if (count[a] < 2) along[2 * a + count[a]] = b;
          if (count[a] < 255) ++count[a];
        }
    // A border vertex with other than two border neighbours (where loops touch) has no line to
    // move along: it stays.
    for (std::size_t v = 0; v < nv; ++v)
      if (border[v] && count[v] != 2) along[2 * v] = along[2 * v + 1] = kNone;
  }
  static constexpr std::uint32_t kNone = 0xffffffffu;
};

std::vector<Vec3> face_normals(const Buffer<float>& xyz, const Buffer<VertexIndex>& t) {
  std::vector<Vec3> n(t.size() / 3);
  parallel_for(n.size(), 4096, [&](const IndexRange& r) {
    for (std::size_t f = r.begin(); f < r.end(); ++f) {
      const Vec3 a = load3(xyz.data(), t[3 * f]), b = load3(xyz.data(), t[3 * f + 1]), c = load3(xyz.data(), t[3 * f + 2]);
      n[f] = cross(b - a, c - a);
    }
  });
  return n;
}

// The edges whose two triangles' normals are more than 90 degrees apart (folded pairs), and
// where `pre` is given, only those whose triangles in `pre` were not.
std::vector<std::uint32_t> folded_edges(const Topology& topo, const std::vector<Vec3>& n, const std::vector<Vec3>* pre) {
  const EdgeTable& edges = topo.edges;
  const std::size_t ne = edges.keys.size();
  std::vector<unsigned char> flag(ne, 0);
  parallel_for(ne, 8192, [&](const IndexRange& r) {
    for (std::size_t e = r.begin(); e < r.end(); ++e) {
      if (edges.faces[e] != 2) continue;
      const std::size_t f0 = edges.corners[2 * e] / 3, f1 = edges.corners[2 * e + 1] / 3;
      flag[e] = dot(n[f0], n[f1]) < 0 && (!pre || dot((*pre)[f0], (*pre)[f1]) > 0);
    }
  });
  std::vector<std::uint32_t> out;
  for (std::size_t e = 0; e < ne; ++e)
    if (flag[e]) out.push_back(static_cast<std::uint32_t>(e));
  return out;
}

// The folded pairs of a model whose vertices move a few at a time: face normals and each edge's
// fold kept up to date from the vertices moved (their triangles and those triangles' edges), so
// that a round costs what it moves, not the whole model. folded() gives what folded_edges would.
class FoldTracker {
 public:
  FoldTracker(const Topology& topo, const Buffer<VertexIndex>& t, const Buffer<float>& xyz, const std::vector<Vec3>* pre)
      : topo_(topo), t_(t), pre_(pre), n_(face_normals(xyz, t)), stamp_(n_.size(), 0) {
    for (std::uint32_t e : folded_edges(topo, n_, pre)) list_.push_back(e);
    flag_.assign(topo.edges.keys.size(), 0);
    for (std::uint32_t e : list_) flag_[e] = 1;
    if (pre) {
      turned_flag_.assign(n_.size(), 0);
      for (std::size_t f = 0; f < n_.size(); ++f)
        if (dot(n_[f], (*pre)[f]) < 0) {
          turned_flag_[f] = 1;
          turned_list_.push_back(static_cast<std::uint32_t>(f));
        }
    }
  }
  // The vertices in `moved` have new positions in xyz.
  template <class Ids>
  void moved(const Buffer<float>& xyz, const Ids& moved) {
    ++round_;
    std::vector<std::uint32_t> changed;
    for (std::uint32_t v : moved)
      for (std::uint32_t k = topo_.start[v] / 2; k < topo_.start[v + 1] / 2; ++k) {
        const std::uint32_t f = topo_.faces[k];
        if (stamp_[f] == round_) continue;
        stamp_[f] = round_;
        changed.push_back(f);
        const Vec3 a = load3(xyz.data(), t_[3 * f]), b = load3(xyz.data(), t_[3 * f + 1]), c = load3(xyz.data(), t_[3 * f + 2]);
        n_[f] = cross(b - a, c - a);
        if (pre_) {
          const unsigned char now = dot(n_[f], (*pre_)[f]) < 0;
          if (now && !turned_flag_[f]) turned_list_.push_back(f);
          turned_flag_[f] = now;
        }
      }
    const EdgeTable& edges = topo_.edges;
    for (std::uint32_t f : changed)
      for (int c = 0; c < 3; ++c) {
        const std::uint32_t e = edges.of_corner[3 * std::size_t(f) + c];
        if (edges.faces[e] != 2) continue;
        const std::size_t f0 = edges.corners[2 * e] / 3, f1 = edges.corners[2 * e + 1] / 3;
        const unsigned char now = dot(n_[f0], n_[f1]) < 0 && (!pre_ || dot((*pre_)[f0], (*pre_)[f1]) > 0);
        if (now && !flag_[e]) list_.push_back(e);
        flag_[e] = now;
      }
  }
  // The folded edges, ascending.
  std::vector<std::uint32_t> folded() { return live(&list_, flag_); }
  // The triangles facing against their `pre` selves, ascending (given `pre`).
  std::vector<std::uint32_t> turned() { return live(&turned_list_, turned_flag_); }

 private:
  const Topology& topo_;
  const Buffer<VertexIndex>& t_;
  const std::vector<Vec3>* pre_;
  std::vector<Vec3> n_;
  std::vector<unsigned> stamp_;
  unsigned round_ = 0;
  std::vector<unsigned char> flag_, turned_flag_;
  std::vector<std::uint32_t> list_, turned_list_;
  // The entries of `list` still flagged, ascending and once each (a list gains an entry each
  // time its flag is set again); the list becomes that.
  static std::vector<std::uint32_t> live(std::vector<std::uint32_t>* list, const std::vector<unsigned char>& flag) {
    std::vector<std::uint32_t> out;
    for (std::uint32_t k : *list)
      if (flag[k]) out.push_back(k);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    *list = out;
    return out;
  }
};

// Vertices whose ray missed the scan or went past the threshold, and vertices of triangles the
// projection turned over (a refined triangle facing against its preliminary self: rays of
// neighbouring vertices that crossed, at a nostril, a lip, an ear, the face's silhouette),
// follow their neighbours instead: their displacements from the preliminary model become the
// harmonic extension of the others' (each the mean of its neighbours', Gauss-Seidel sweeps).
// So do the corners of neighbouring triangles the moves folded onto each other (normals more
// than 90 degrees apart, where the preliminary model's were not), and, when those corners follow
// already, their neighbours. Repeated while the extension leaves such triangles, up to `rounds`
// times. Returns the number of vertices so placed; `turned` counts those freed for a triangle.
std::size_t follow_neighbours(const TriangleMesh& pre, const Topology& topo, std::vector<unsigned char>& state, TriangleMesh* out,
                              double tolerance, int rounds, std::size_t* turned, std::size_t* sweeps_total) {
  const std::size_t nv = pre.vertex_count();
  const auto& t = pre.triangles;
  const auto& start = topo.start;
  const auto& nbr = topo.nbr;
  const std::vector<Vec3> pre_n = face_normals(pre.xyz, t);
  std::vector<double> disp(3 * nv, 0.0);
  for (std::size_t i = 0; i < nv; ++i)
    for (int c = 0; c < 3; ++c) disp[3 * i + c] = double(out->xyz[3 * i + c]) - double(pre.xyz[3 * i + c]);
  *turned = 0;
  *sweeps_total = 0;
  std::size_t freed = 0;
  std::unique_ptr<FoldTracker> tracker;
  std::vector<std::uint32_t> free_ids;
  for (int round = 0; round <= rounds; ++round) {
    if (round > 0) {
      // The last round moved free_ids.
      if (!tracker) tracker = std::make_unique<FoldTracker>(topo, t, out->xyz, &pre_n);
      else tracker->moved(out->xyz, free_ids);
      std::size_t added = 0;
      const auto release = [&](std::size_t f) {
        for (int c = 0; c < 3; ++c) {
          const VertexIndex v = t[3 * f + c];
          if (state[v] == 0) {
            state[v] = 3;
            ++added;
          }
        }
      };
      for (std::uint32_t f : tracker->turned()) release(f);
      for (std::uint32_t e : tracker->folded()) {
        const std::size_t f0 = topo.edges.corners[2 * e] / 3, f1 = topo.edges.corners[2 * e + 1] / 3;
        const std::size_t before = added;
        release(f0);
        release(f1);
        if (added == before)  // all four corners follow already: so do their neighbours
          for (std::size_t f : {f0, f1})
            for (int c = 0; c < 3; ++c) {
              const VertexIndex v = t[3 * f + c];
              for (std::uint32_t j = start[v]; j < start[v + 1]; ++j)
                if (state[nbr[j]] == 0) {
                  state[nbr[j]] = 3;
                  ++added;
                }
            }
      }
      *turned += added;
      if (added == 0) break;
    }
    free_ids.clear();
    for (std::size_t i = 0; i < nv; ++i)
      if (state[i] != 0) free_ids.push_back(static_cast<std::uint32_t>(i));
    freed = free_ids.size();
    if (free_ids.size() == nv) break;
    if (free_ids.empty()) continue;  // nothing missed: the next round looks for turned triangles
    for (std::size_t sweep = 0; sweep < 2000; ++sweep) {
      double change = 0;
      for (std::uint32_t v : free_ids) {
        const std::uint32_t n0 = start[v], n1 = start[v + 1];
        if (n0 == n1) continue;
        double m[3] = {0, 0, 0};
        for (std::uint32_t j = n0; j < n1; ++j)
          for (int c = 0; c < 3; ++c) m[c] += disp[3 * nbr[j] + c];
        const double inv = 1.0 / double(n1 - n0);
        for (int c = 0; c < 3; ++c) {
          const double x = m[c] * inv;
          change = std::max(change, std::fabs(x - disp[3 * v + c]));
          disp[3 * v + c] = x;
        }
      }
      ++*sweeps_total;
      if (change < tolerance) break;
    }
    for (std::uint32_t v : free_ids)
      for (int c = 0; c < 3; ++c) out->xyz[3 * v + c] = static_cast<float>(double(pre.xyz[3 * v + c]) + disp[3 * v + c]);
  }
  return freed;
}

// Folds left (neighbouring triangles whose normals are more than 90 degrees apart: inherited
// from a folded preliminary model, or where the scan folds at the model's scale) are smoothed
// out: the corners of each folded pair, widened by a ring a round up to `grow` rings, move to the
// mean of their neighbours' positions, border vertices to the mean of their two border
// neighbours' (so the border does not shrink away from the scan's), ten Gauss-Seidel sweeps a
// round, until no fold is left or `rounds` rounds have run. Returns the number of vertices moved.
std::size_t untangle(const TriangleMesh& pre, const Topology& topo, TriangleMesh* out, int rounds, int grow, std::size_t* folds_left,
                     std::vector<unsigned char>* moved_out = nullptr) {
  const std::size_t nv = pre.vertex_count();
  const auto& t = pre.triangles;
  std::vector<unsigned char> moved(nv, 0);
  std::size_t total = 0;
  *folds_left = 0;
  FoldTracker tracker(topo, t, out->xyz, nullptr);
  for (int round = 0; round <= rounds; ++round) {
    const std::vector<std::uint32_t> folds = tracker.folded();
    *folds_left = folds.size();
    if (folds.empty() || round == rounds) break;
    std::vector<std::uint32_t> set;
    std::vector<unsigned char> in(nv, 0);
    const auto add = [&](std::uint32_t v) {
      if (!in[v]) {
        in[v] = 1;
        set.push_back(v);
      }
    };
    for (std::uint32_t e : folds)
      for (std::size_t f : {std::size_t(topo.edges.corners[2 * e] / 3), std::size_t(topo.edges.corners[2 * e + 1] / 3)})
        for (int c = 0; c < 3; ++c) add(t[3 * f + c]);
    for (int g = 0; g < std::min(round, grow); ++g) {
      const std::size_t n = set.size();
      for (std::size_t k = 0; k < n; ++k)
        for (std::uint32_t j = topo.start[set[k]]; j < topo.start[set[k] + 1]; ++j) add(topo.nbr[j]);
    }
    for (int sweep = 0; sweep < 10; ++sweep)
      for (std::uint32_t v : set) {
        if (topo.border[v]) {
          const std::uint32_t a = topo.along[2 * v], b = topo.along[2 * v + 1];
          if (a == Topology::kNone || b == Topology::kNone) continue;
          for (int c = 0; c < 3; ++c) out->xyz[3 * v + c] = 0.5f * (out->xyz[3 * a + c] + out->xyz[3 * b + c]);
          continue;
        }
        const std::uint32_t n0 = topo.start[v], n1 = topo.start[v + 1];
        if (n0 == n1) continue;
        double m[3] = {0, 0, 0};
        for (std::uint32_t j = n0; j < n1; ++j)
          for (int c = 0; c < 3; ++c) m[c] += out->xyz[3 * topo.nbr[j] + c];
        for (int c = 0; c < 3; ++c) out->xyz[3 * v + c] = static_cast<float>(m[c] / double(n1 - n0));
      }
    for (std::uint32_t v : set)
      if (!moved[v]) {
        moved[v] = 1;
        ++total;
      }
    tracker.moved(out->xyz, set);
  }
  if (moved_out) *moved_out = std::move(moved);
  return total;
}

// Vertices the rays miss (or take past the threshold) in a region that reaches the model's
// border lie past the scan's border (the rings reach half a ring past it): they go to their
// closest scan point, and no longer follow their neighbours. Returns the number so placed.
std::size_t to_closest_past_border(const TriangleMesh& pre, const Topology& topo, const std::vector<unsigned char>& state,
                                   const SurfaceQuery& query, TriangleMesh* out, std::vector<unsigned char>* follow) {
  const std::size_t nv = pre.vertex_count();
  std::vector<std::uint32_t> stack;
  std::vector<unsigned char> reach(nv, 0);
  for (std::size_t v = 0; v < nv; ++v)
    if (topo.border[v] && state[v] != 0) {
      reach[v] = 1;
      stack.push_back(static_cast<std::uint32_t>(v));
    }
  while (!stack.empty()) {
    const std::uint32_t v = stack.back();
    stack.pop_back();
    for (std::uint32_t j = topo.start[v]; j < topo.start[v + 1]; ++j)
      if (state[topo.nbr[j]] != 0 && !reach[topo.nbr[j]]) {
        reach[topo.nbr[j]] = 1;
        stack.push_back(topo.nbr[j]);
      }
  }
  parallel_for(nv, 1024, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      if (!reach[i]) continue;
      Vec3 c;
      query.distance_within(load3(pre.xyz.data(), i), std::numeric_limits<double>::infinity(), &c);
      store3(out->xyz.data() + 3 * i, c);
      (*follow)[i] = 0;
    }
  });
  std::size_t n = 0;
  for (std::size_t i = 0; i < nv; ++i) n += reach[i];
  return n;
}

// The edges of the scan's outer border (its boundary loop with the most edges; the others are
// holes: eyes, mouth), as a mask per triangle: bit i for its edge (i, i+1).
std::vector<unsigned char> outer_border_mask(const TriangleMesh& scan) {
  const EdgeTable e = build_edge_table(scan.triangles, tbb_for);
  std::vector<std::uint32_t> parent(scan.vertex_count());
  for (std::size_t v = 0; v < parent.size(); ++v) parent[v] = static_cast<std::uint32_t>(v);
  const auto root = [&](std::uint32_t v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (std::size_t k = 0; k < e.keys.size(); ++k)
    if (e.faces[k] == 1) {
      const std::uint32_t a = root(e.low(k)), b = root(e.high(k));
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  std::map<std::uint32_t, std::size_t> edges_of;
  for (std::size_t k = 0; k < e.keys.size(); ++k)
    if (e.faces[k] == 1) ++edges_of[root(e.low(k))];
  std::vector<unsigned char> mask(scan.triangle_count(), 0);
  if (edges_of.empty()) return mask;
  std::uint32_t outer = edges_of.begin()->first;
  for (const auto& [r, n] : edges_of)
    if (n > edges_of[outer]) outer = r;
  for (std::size_t k = 0; k < e.keys.size(); ++k)
    if (e.faces[k] == 1 && root(e.low(k)) == outer) mask[e.corners[2 * k] / 3] |= static_cast<unsigned char>(1u << (e.corners[2 * k] % 3));
  return mask;
}

// Whether c (a closest point on scan triangle t) lies on one of t's outer border edges.
bool on_outer_border(const TriangleMesh& scan, const std::vector<unsigned char>& mask, TriangleIndex t, const Vec3& c) {
  if (t >= mask.size() || !mask[t]) return false;
  for (int i = 0; i < 3; ++i) {
    if (!(mask[t] >> i & 1)) continue;
    const Vec3 a = load3(scan.xyz.data(), scan.triangles[3 * std::size_t(t) + i]);
    const Vec3 b = load3(scan.xyz.data(), scan.triangles[3 * std::size_t(t) + (i + 1) % 3]);
    const Vec3 ab = b - a;
    const double L2 = dot(ab, ab);
    if (L2 == 0) continue;
    const double f = std::clamp(dot(c - a, ab) / L2, 0.0, 1.0);
    if (norm(c - (a + ab * f)) <= 1e-6 * std::sqrt(L2)) return true;
  }
  return false;
}

// Vertices placed by following their neighbours go to their closest scan point when the scan
// lies behind or before them (that point within `limit` and within 45 degrees of the model's
// normal there: across a concave corner, under the chin, the extension spans a web the rays
// cannot reach), or when that point is on the scan's outer border (`outer`, outer_border_mask),
// within twice `limit` (the level reaches past the scan's edge, behind an ear). A move that folds
// a triangle pair is shortened instead (halved down to a sixteenth, then taken back). Vertices beside a
// hole (an eye, the mouth) see its rim sideways and stay. Vertices nearer the scan than
// `min_distance` stay too. Returns the number moved (marked in *moved_mask when given).
std::size_t settle_on_scan(const TriangleMesh& pre, const Topology& topo, const std::vector<unsigned char>& followed,
                           const TriangleMesh& scan, const std::vector<unsigned char>& outer, const SurfaceQuery& query, double limit,
                           double min_cosine, TriangleMesh* out, double min_distance = 0,
                           std::vector<unsigned char>* moved_mask = nullptr) {
  const std::size_t nv = pre.vertex_count();
  std::vector<float> normals(out->xyz.size());
  vertex_normals(out->xyz, pre.triangles, NormalWeighting::kEqual, normals, tbb_for);
  std::vector<Vec3> target(nv);
  std::vector<unsigned char> go(nv, 0);
  parallel_for(nv, 1024, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      if (!followed[i]) continue;
      const Vec3 v = load3(out->xyz.data(), i), n = normalized(load3(normals.data(), i));
      Vec3 c;
      TriangleIndex t = kNoTriangle;
      const double d = query.distance_within(v, 2 * limit, &c, &t);
      if (!(d <= 2 * limit) || d == 0 || d < min_distance) continue;
      if (std::fabs(dot((c - v) * (1.0 / d), n)) < min_cosine && !on_outer_border(scan, outer, t, c)) continue;
      if (d > limit && !on_outer_border(scan, outer, t, c)) continue;
      target[i] = c;
      go[i] = 1;
    }
  });
  const Buffer<float> before = out->xyz;
  for (std::size_t i = 0; i < nv; ++i)
    if (go[i]) store3(out->xyz.data() + 3 * i, target[i]);
  // A move that folds a pair is halved, down to a sixteenth, then taken back, over up to ten
  // passes (shortening one can fold another): a vertex the scan's border lies far from comes as
  // close to it as its neighbours allow.
  const std::vector<Vec3> before_n = face_normals(before, pre.triangles);
  std::vector<float> share(nv, 1.0f);
  std::vector<unsigned> seen(nv, 0);
  // Past the tenth pass every move left in a folded pair is taken back, until none is (each pass
  // takes at least one back, so this ends, with no pair folded that was not before).
  FoldTracker tracker(topo, pre.triangles, out->xyz, &before_n);
  for (unsigned pass = 1;; ++pass) {
    std::vector<std::uint32_t> back;
    for (std::uint32_t e : tracker.folded())
      for (std::size_t f : {std::size_t(topo.edges.corners[2 * e] / 3), std::size_t(topo.edges.corners[2 * e + 1] / 3)})
        for (int c = 0; c < 3; ++c) {
          const VertexIndex v = pre.triangles[3 * f + c];
          if (!go[v] || seen[v] == pass) continue;
          seen[v] = pass;
          share[v] = share[v] > 0.1f && pass < 10 ? 0.5f * share[v] : 0.0f;
          if (share[v] == 0) go[v] = 0;
          const Vec3 p = load3(before.data(), v);
          store3(out->xyz.data() + 3 * std::size_t(v), go[v] ? p + (target[v] - p) * double(share[v]) : p);
          back.push_back(v);
        }
    if (back.empty()) break;
    tracker.moved(out->xyz, back);
  }
  std::size_t moved = 0;
  for (std::size_t i = 0; i < nv; ++i) moved += go[i];
  if (moved_mask)
    for (std::size_t i = 0; i < nv; ++i) (*moved_mask)[i] |= go[i];
  return moved;
}

}  // namespace

RefineReport refine_model(const RefineSettings& s) {
  const auto t0 = Clock::now();
  const TriangleMesh pre = read_valid_mesh(s.preliminary_path);
  const TriangleMesh scan = read_valid_mesh(s.scan_path);
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const TriangleScene scene(scan);
  RefineReport rep = refine_model(s, pre, scan, scene);
  rep.seconds = since(t0);
  return rep;
}

RefineReport refine_model(const RefineSettings& s, const TriangleMesh& pre, const TriangleMesh& scan,
                          const TriangleScene& scene, TriangleMesh* refined) {
  const auto t0 = Clock::now();
  RefineReport rep;
  if (scan.triangle_count() == 0) throw InputError(s.scan_path, "", "scan has no triangles");
  const Vec3 up = normalized(s.up), fwd0 = s.forward - up * dot(s.forward, up);
  if (norm(fwd0) < 1e-9) throw InputError(s.preliminary_path, "", "--up and --forward must not be parallel");
  const Vec3 fwd = normalized(fwd0), lat = cross(up, fwd);
  const Box3 box = bounding_box(pre.xyz);
  rep.center = s.center.value_or(Vec3{0.5 * (double(box.lo[0]) + box.hi[0]), 0.5 * (double(box.lo[1]) + box.hi[1]),
                                      0.5 * (double(box.lo[2]) + box.hi[2])});
  // Nose axis (eq. 3.6) and region, from the scan feature points.
  double nose_lat = 0, nose_fwd = 0, w = 0, up_lo = 0, up_hi = 0, a_lat = 0;
  if (!s.landmarks_path.empty()) {
    std::map<std::string, Vec3> m;
    for (const Landmark& l : read_landmarks(s.landmarks_path)) m[l.name] = l.position;
    for (const char* need : {"nose_bridge3", "nose_base0", "nose_base4"})
      if (!m.count(need)) throw InputError(s.landmarks_path, "", std::string("the nose axis needs '") + need + "'");
    const Vec3 A = m["nose_bridge3"], B = m["nose_base0"], C = m["nose_base4"];
    a_lat = dot(A, lat);
    nose_lat = a_lat;
    nose_fwd = 1.25 * std::min(dot(B, fwd), dot(C, fwd)) - 0.25 * dot(A, fwd);
    w = std::fabs(dot(B, lat) - dot(C, lat));
    up_lo = std::numeric_limits<double>::infinity();
    up_hi = -up_lo;
    for (const char* n : {"nose_bridge0", "nose_bridge1", "nose_bridge2", "nose_bridge3", "nose_base0", "nose_base1", "nose_base2",
                          "nose_base3", "nose_base4"})
      if (m.count(n)) {
        up_lo = std::min(up_lo, dot(m[n], up));
        up_hi = std::max(up_hi, dot(m[n], up));
      }
    up_lo -= 0.25 * w;
    up_hi += 0.25 * w;
    rep.nose_axis = true;
    rep.nose_point = lat * nose_lat + up * dot(A, up) + fwd * nose_fwd;
  }
  std::vector<float> normals;
  if (s.mode == ProjectionMode::kVertexNormal) {
    normals.resize(pre.xyz.size());
    vertex_normals(pre.xyz, pre.triangles, NormalWeighting::kEqual, normals, tbb_for);
  }
  const double limit = s.max_displacement * bounding_box(scan.xyz).diagonal();
  const std::size_t nv = pre.vertex_count();
  TriangleMesh out = pre;
  std::vector<unsigned char> state(nv, 0);  // 0 moved, 1 missed, 2 over threshold
  std::vector<unsigned char> in_nose(nv, 0), grazing(nv, 0);
  std::vector<double> moved_by(nv, 0);
  const SurfaceQuery query(scan, scene);
  parallel_for(nv, 1024, [&](const IndexRange& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const Vec3 v = load3(pre.xyz.data(), i);
      Vec3 dir;
      if (s.mode == ProjectionMode::kVertexNormal) {
        dir = load3(normals.data(), i);
      } else {
        Vec3 axis_point = rep.center;
        if (rep.nose_axis) {
          const double vl = dot(v, lat), vu = dot(v, up), vf = dot(v, fwd);
          if (std::fabs(vl - a_lat) <= 0.75 * w && vu >= up_lo && vu <= up_hi && vf > nose_fwd) {
            axis_point = rep.nose_point;
            in_nose[i] = 1;
          }
        }
        const Vec3 radial = v - axis_point;
        dir = normalized(radial - up * dot(radial, up));
      }
      if (dot(dir, dir) == 0) {
        state[i] = 1;
        continue;
      }
      Vec3 hit;
      double cosine = 1;
      double t = nearest_hit(scene.get(), v, dir, limit * 4 + 1e-30, &hit, &cosine);
      if (s.follow && t <= limit && cosine < kGrazing && !in_nose[i]) {
        // The ray grazes the scan (more than about 66 degrees off its normal: under the chin,
        // across a vertical axis), where a neighbour's ray meets it far away: the closest scan
        // point instead (never farther than the hit). Not in the nose region: there the rays
        // come from the nose axis and a grazing hit is a nostril's inside wall, which the closest
        // point would pull out to the nose's outside (on the ten ICT faces that left the scan
        // 0.006-0.056 % of the diagonal further from the high level, most of it from the nostrils).
        Vec3 c;
        const double dc = query.distance_within(v, t, &c);
        if (dc <= t) {
          t = dc;
          hit = c;
          grazing[i] = 1;
        }
      }
      if (!std::isfinite(t)) {
        state[i] = 1;
      } else if (t > limit) {
        state[i] = 2;
      } else {
        store3(out.xyz.data() + 3 * i, hit);
        moved_by[i] = t;
      }
    }
  });
  std::vector<unsigned char> follow = state;
  if (s.follow) {
    const Topology topo(pre);
    rep.past_border = to_closest_past_border(pre, topo, state, query, &out, &follow);
    // Three rounds of release: each round's extension turns triangles at the edge of what it
    // moved, and releasing their corners again and again flattened whole nostrils and ears (30
    // rounds: the scan 0.617-0.669 % of the diagonal from the ICT faces' high levels; 3 rounds:
    // 0.553-0.590 %, the facefuns composites' within 0.01 % of before, every level still without
    // folds and within 4.9 % of the scan). What the rounds leave turned, the smoothing below
    // untangles locally.
    rep.followed = follow_neighbours(pre, topo, follow, &out, limit * 1e-2, 3, &rep.turned, &rep.extension_sweeps);
    std::vector<unsigned char> followed(nv, 0);
    for (std::size_t i = 0; i < nv; ++i) followed[i] = follow[i] != 0;
    const std::vector<unsigned char> outer = outer_border_mask(scan);
    rep.settled = settle_on_scan(pre, topo, followed, scan, outer, query, limit, std::sqrt(0.5), &out);
    // The smoothing spans webs across concave corners (under the chin): what it moved goes back
    // toward the scan as far as no pair folds; then folds left are smoothed again, and put back
    // again (twice at most). The smoothed region grows a ring a round up to 40: a crumpled patch
    // of the scan spans more rings at the high level than below, and 8 rings left folds there
    // (ict_face_identity002 and 004: 4 and 12 folded pairs under the chin, now none; the other
    // 14 faces' levels are as before within 0.004 % of the diagonal).
    // The counts are of vertices: smoothed in either round, and of those, put back in any pass.
    std::vector<unsigned char> ever_smoothed(nv, 0), ever_settled(nv, 0);
    for (int round = 0; round < 2; ++round) {
      std::vector<unsigned char> smoothed;
      const std::size_t n = untangle(pre, topo, &out, 40, 40, &rep.folds_left, &smoothed);
      if (n == 0) break;
      for (std::size_t i = 0; i < nv; ++i) ever_smoothed[i] |= smoothed[i];
      // A vertex whose move back would fold a pair stays; once its neighbours have gone back it
      // often can follow, so the settle runs again (up to eight passes, while one moves any) for
      // the vertices still a fifth of the threshold (1 % of the diagonal) or more off the scan.
      // Measured on the 16 faces: the worst level-to-scan distance of the ICT faces 5.05 ->
      // 4.92 %, their low levels' RMS 0.28-0.51 -> 0.25-0.39 %; passes for every distance also
      // put back vertices a hair off a crumpled scan, which added 20-30 % creases at high.
      for (int pass = 0; pass < 8; ++pass) {
        const std::size_t n_back =
            settle_on_scan(pre, topo, smoothed, scan, outer, query, 2 * limit, 0.5, &out, pass == 0 ? 0.0 : 0.2 * limit, &ever_settled);
        if (n_back == 0) break;
      }
      rep.folds_left = folded_edges(topo, face_normals(out.xyz, pre.triangles), nullptr).size();
      if (rep.folds_left == 0) break;
    }
    for (std::size_t i = 0; i < nv; ++i) {
      rep.untangled += ever_smoothed[i];
      rep.settled_after_untangling += ever_smoothed[i] && ever_settled[i];
    }
  }
  for (std::size_t i = 0; i < nv; ++i) rep.grazing += grazing[i];
  rep.vertices = nv;
  for (std::size_t i = 0; i < nv; ++i) {
    rep.moved += state[i] == 0 && follow[i] == 0;
    rep.ray_hits_freed += state[i] == 0 && follow[i] != 0;
    rep.missed += state[i] == 1;
    rep.over_threshold += state[i] == 2;
    rep.nose_region += in_nose[i];
    rep.max_move = std::max(rep.max_move, moved_by[i]);
  }
  write_mesh(s.output_path, out, std::string("dermis refine: ") +
                                           (s.mode == ProjectionMode::kCylindrical ? "cylindrical" : "vertex-normal") + " projection");
  if (refined) *refined = std::move(out);
  rep.seconds = since(t0);
  return rep;
}

}  // namespace dermis

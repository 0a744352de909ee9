#include "engine/control.hpp"

#include <tbb/combinable.h>
#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <exception>
#include <thread>
#include <unordered_map>

#include "engine/compare.hpp"
#include "engine/embree_scene.hpp"
#include "engine/parallel.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "kernels/mesh_stats.hpp"

namespace dermis {

namespace {
// Height of one search slice, in triangle widths (measured on the dragon and igea: 2 balances
// build time against candidates per vertex; 1 builds twice as long, 4 maps 40 % slower).
constexpr double kSliceHeight = 2.0;
}  // namespace

void validate_mesh(const TriangleMesh& m, const std::string& name) {
  const std::size_t nv = m.vertex_count();
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
    if (m.triangles[i] >= nv)
      throw InputError(name, "", "triangle " + std::to_string(i / 3) + " refers to vertex " + std::to_string(m.triangles[i]) +
                                     " of " + std::to_string(nv));
  for (float x : m.xyz)
    if (!std::isfinite(x)) throw InputError(name, "", "non-finite vertex coordinate");
}

ControlFingerprint fingerprint_of(const TriangleMesh& m) {
  ControlFingerprint f;
  f.vertices = m.vertex_count();
  f.triangles = m.triangle_count();
  f.face_hash = fnv1a64(m.triangles.data(), m.triangles.size() * sizeof(VertexIndex));
  return f;
}

Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting) {
  Control c;
  c.base_mean_edge = mean_edge_length(base.xyz, base.triangles);
  c.base = base;
  c.mesh = loop_subdivide(base, levels, tbb_for);
  c.levels = levels;
  c.weighting = weighting;
  c.normals.resize(c.mesh.xyz.size());
  // The normals (parallel inside) beside the statistics, which are serial sums. The normals run
  // on this thread: their large buffers then come from the main heap, whose freed pages the
  // next arrays reuse (a worker thread's arena would map them afresh: glibc's arenas other
  // than the main one hold at most 64 MB).
  tbb::task_group side;
  side.run([&] {
    c.fingerprint = fingerprint_of(c.mesh);
    c.diagonal = bounding_box(c.mesh.xyz).diagonal();
  });
  side.run([&] {
    // mean_edge_length and the area in one pass over the triangles (each sum in its own order,
    // as the separate loops take them).
    const float* X = c.mesh.xyz.data();
    double edges = 0, area = 0;
    std::size_t n = 0;
    for (std::size_t t = 0; t < c.mesh.triangle_count(); ++t) {
      const VertexIndex* f = &c.mesh.triangles[3 * t];
      const Vec3 p[3] = {load3(X, f[0]), load3(X, f[1]), load3(X, f[2])};
      for (int k = 0; k < 3; ++k) edges += norm(p[k] - p[(k + 1) % 3]);
      n += 3;
      area += 0.5 * norm(cross(p[1] - p[0], p[2] - p[0]));
    }
    c.mean_edge = n ? edges / double(n) : 0;
    c.size = std::sqrt(area);
  });
  vertex_normals(c.mesh.xyz, c.mesh.triangles, weighting, c.normals, tbb_for);
  side.wait();
  return c;
}

void MappingStats::merge(const MappingStats& o) {
  vertices += o.vertices;
  mapped += o.mapped;
  inside += o.inside;
  candidates += o.candidates;
  retried += o.retried;
  by_fallback += o.by_fallback;
  visited += o.visited;
  max_error = std::max(max_error, o.max_error);
  sum_error += o.sum_error;
  max_error_thesis = std::max(max_error_thesis, o.max_error_thesis);
  max_error_exact = std::max(max_error_exact, o.max_error_exact);
  sum_error_thesis += o.sum_error_thesis;
}

std::vector<MappingTriangle> mapping_triangles(const Control& control) {
  const TriangleMesh& m = control.mesh;
  std::vector<MappingTriangle> t(m.triangle_count());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, t.size(), 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      const VertexIndex* f = m.triangles.data() + 3 * i;
      t[i] = make_mapping_triangle(load3(m.xyz.data(), f[0]), load3(m.xyz.data(), f[1]), load3(m.xyz.data(), f[2]),
                                   load3(control.normals.data(), f[0]), load3(control.normals.data(), f[1]),
                                   load3(control.normals.data(), f[2]));
    }
  });
  return t;
}

int search_slices(const MappingTriangle& t, const Box3& expanded, const HeuristicSettings& heuristics, Box3* out) {
  const double width = std::max({norm(load3(t.e1)), norm(load3(t.e2)), 1e-30});
  const Box3& b = expanded;
  const double tall = std::max({double(b.hi[0]) - b.lo[0], double(b.hi[1]) - b.lo[1], double(b.hi[2]) - b.lo[2]});
  const int k = std::clamp(static_cast<int>(std::ceil(tall / (kSliceHeight * width))), 1, kMaxSearchSlices);
  return accepted_region_boxes(t, b, heuristics.alpha, heuristics.beta, k, out);
}

CandidateGrid build_candidate_grid(const Control& control, const std::vector<MappingTriangle>& triangles_,
                                   double expansion, const HeuristicSettings& heuristics) {
  // The grid lists each triangle under the cells of its search boxes: its expanded box clipped
  // to where heuristic 2 can pass, in height slices about as tall as the triangle is wide
  // (kernels/mapping.hpp: accepted_region_boxes). Candidates are still tested against the full
  // expanded box, so the chosen mapping is the exhaustive search's.
  std::vector<Box3> expanded = expanded_triangle_boxes(control.mesh.xyz, control.mesh.triangles, expansion);
  const std::size_t nt = expanded.size();
  const auto slices_of = [&](std::size_t i, Box3* out) { return search_slices(triangles_[i], expanded[i], heuristics, out); };
  // Slices are computed once, block by block, then joined in triangle order.
  constexpr std::size_t kBlock = 8192;
  const std::size_t blocks = (nt + kBlock - 1) / kBlock;
  std::vector<std::vector<Box3>> block_boxes(blocks);
  std::vector<std::uint32_t> offsets(nt + 1, 0);
  tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t k) {
    Box3 tmp[kMaxSearchSlices];
    std::vector<Box3>& out = block_boxes[k];
    for (std::size_t i = k * kBlock; i < std::min(nt, (k + 1) * kBlock); ++i) {
      const int n = slices_of(i, tmp);
      offsets[i + 1] = static_cast<std::uint32_t>(n);
      out.insert(out.end(), tmp, tmp + n);
    }
  });
  for (std::size_t i = 0; i < nt; ++i) offsets[i + 1] += offsets[i];
  std::vector<Box3> search;
  search.reserve(offsets[nt]);
  for (auto& b : block_boxes) {
    search.insert(search.end(), b.begin(), b.end());
    std::vector<Box3>().swap(b);
  }
  return CandidateGrid::build(std::move(expanded), search, offsets);
}

// The retries are rare (vertices far from the control), so they do without a grid: an Embree BVH
// over the control's triangles, built on first use, answers "which triangles lie within L-inf
// distance e of V" through a point query of radius e * sqrt(3), whose callback applies the exact
// expanded-box test; the triangles found are then visited in ascending order, as the bins would.
struct Mapper::Retry {
  std::once_flag once;
  std::unique_ptr<TriangleScene> scene;
};

namespace {
struct RetryQuery {
  const float* xyz;
  const VertexIndex* triangles;
  const float* p;
  float e;
  std::vector<TriangleIndex>* found;
};
bool retry_callback(RTCPointQueryFunctionArguments* args) {
  const RetryQuery* q = static_cast<const RetryQuery*>(args->userPtr);
  if (expanded_triangle_box(q->xyz, q->triangles + 3 * std::size_t(args->primID), q->e).contains(q->p))
    q->found->push_back(args->primID);
  return false;
}
}  // namespace

Mapper::Mapper(const Control& control, const MappingSettings& settings)
    : control_(control),
      settings_(settings),
      triangles_(mapping_triangles(control)),
      grid_(build_candidate_grid(control, triangles_, settings.expansion, settings.heuristics)),
      retry_(std::make_unique<Retry>()),
      fallback_(control) {}

Mapper::~Mapper() = default;

bool Mapper::map_with_retry(const float* p, double expansion, Candidate* best, MappingStats* s) const {
  Retry& r = *retry_;
  // Built from inside a task of the mapping pipeline. Embree commits with TBB tasks that would
  // belong to the pipeline's task group: if the pipeline were cancelled (bad input further on)
  // the build would stop half done and a query abort. A thread of its own has no task group.
  std::call_once(r.once, [&] {
    std::exception_ptr failure;
    std::thread builder([&] {
      try {
        r.scene = std::make_unique<TriangleScene>(control_.mesh);
      } catch (...) {
        failure = std::current_exception();
      }
    });
    builder.join();
    if (failure) std::rethrow_exception(failure);
  });
  std::vector<TriangleIndex> found;
  RetryQuery q{control_.mesh.xyz.data(), control_.mesh.triangles.data(), p, static_cast<float>(expansion), &found};
  RTCPointQuery pq;
  pq.x = p[0];
  pq.y = p[1];
  pq.z = p[2];
  pq.time = 0;
  pq.radius = static_cast<float>(expansion * 1.7320508075688772 * (1 + 1e-5)) + 1e-30f;
  RTCPointQueryContext ctx;
  rtcInitPointQueryContext(&ctx);
  rtcPointQuery(r.scene->get(), &pq, &ctx, retry_callback, &q);
  std::sort(found.begin(), found.end());
  found.erase(std::unique(found.begin(), found.end()), found.end());
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  for (TriangleIndex t : found) {
    ++s->candidates;
    if (!map_point(triangles_[t], t, V, settings_.direction, &cand, &settings_.heuristics)) continue;
    if (heuristics_accept(settings_.heuristics, have ? best : nullptr, cand)) {
      *best = cand;
      have = true;
    }
  }
  return have;
}

// Rings of vertex-adjacent triangles around the nearest one (measured on ict_face_identity003's
// D_O-H: 1 ring maps 736 of the 837 vertices the retries leave, 2 rings 2).
constexpr int kFallbackRings = 2;

struct NearestFallback::Impl {
  std::once_flag once;
  std::unique_ptr<SurfaceQuery> own;             // over the control as given, unless it has one
  const SurfaceQuery* query = nullptr;
  std::vector<std::uint32_t> ring_start, ring;  // triangles around each vertex of the base
  std::uint64_t children = 1;                   // subdivided triangles per base triangle

  // The nearest triangle grown by kFallbackRings rings of vertex-adjacent triangles, ascending.
  void coarse_set(const TriangleMesh& base, TriangleIndex nearest, std::vector<std::uint32_t>* coarse) const {
    coarse->assign(1, static_cast<std::uint32_t>(nearest));
    for (int r = 0; r < kFallbackRings; ++r) {
      const std::size_t before = coarse->size();
      for (std::size_t i = 0; i < before; ++i)
        for (int k = 0; k < 3; ++k) {
          const VertexIndex v = base.triangles[3 * std::size_t((*coarse)[i]) + k];
          coarse->insert(coarse->end(), ring.begin() + ring_start[v], ring.begin() + ring_start[v + 1]);
        }
      std::sort(coarse->begin(), coarse->end());
      coarse->erase(std::unique(coarse->begin(), coarse->end()), coarse->end());
    }
  }
};

NearestFallback::NearestFallback(const Control& control) : control_(control), impl_(std::make_unique<Impl>()) {}
NearestFallback::~NearestFallback() = default;

const NearestFallback::Impl& NearestFallback::ready() const {
  Impl& im = *impl_;
  const TriangleMesh& base = control_.base;
  // Built on a thread of its own, for the reason given in map_with_retry.
  std::call_once(im.once, [&] {
    std::exception_ptr failure;
    std::thread builder([&] {
      try {
        if (!control_.base_query) im.own = std::make_unique<SurfaceQuery>(base);
        im.query = control_.base_query ? control_.base_query : im.own.get();
        const std::size_t nv = base.vertex_count(), nt = base.triangle_count();
        im.ring_start.assign(nv + 1, 0);
        for (VertexIndex v : base.triangles) ++im.ring_start[v + 1];
        for (std::size_t v = 0; v < nv; ++v) im.ring_start[v + 1] += im.ring_start[v];
        im.ring.resize(base.triangles.size());
        std::vector<std::uint32_t> fill(im.ring_start.begin(), im.ring_start.end() - 1);
        for (std::size_t t = 0; t < nt; ++t)
          for (int k = 0; k < 3; ++k) im.ring[fill[base.triangles[3 * t + k]]++] = static_cast<std::uint32_t>(t);
        im.children = std::uint64_t(1) << (2 * control_.levels);
      } catch (...) {
        failure = std::current_exception();
      }
    });
    builder.join();
    if (failure) std::rethrow_exception(failure);
  });
  return im;
}

namespace {
MappingTriangle subdivided_mapping_triangle(const Control& c, std::uint64_t t) {
  const VertexIndex* f = c.mesh.triangles.data() + 3 * t;
  const float* X = c.mesh.xyz.data();
  const float* N = c.normals.data();
  return make_mapping_triangle(load3(X, f[0]), load3(X, f[1]), load3(X, f[2]), load3(N, f[0]), load3(N, f[1]), load3(N, f[2]));
}
}  // namespace

bool NearestFallback::map(const float* p, const MappingSettings& settings, Candidate* best, MappingStats* s) const {
  const Impl& im = ready();
  TriangleIndex nearest = kNoTriangle;
  im.query->distance(load3(p), &nearest);
  if (nearest == kNoTriangle) return false;
  std::vector<std::uint32_t> coarse;
  im.coarse_set(control_.base, nearest, &coarse);
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  for (std::uint32_t ct : coarse)
    for (std::uint64_t t = ct * im.children; t < (ct + 1) * im.children; ++t) {
      ++s->candidates;
      const MappingTriangle mt = subdivided_mapping_triangle(control_, t);
      if (!map_point(mt, static_cast<TriangleIndex>(t), V, settings.direction, &cand, &settings.heuristics)) continue;
      if (heuristics_accept(settings.heuristics, have ? best : nullptr, cand)) {
        *best = cand;
        have = true;
      }
    }
  return have;
}

void NearestFallback::map_many(const float* xyz, const std::vector<std::uint32_t>& ids, const MappingSettings& settings,
                               Candidate* best, char* have, MappingStats* stats) const {
  if (ids.empty()) return;
  const Impl& im = ready();
  // Each point's candidates depend only on its nearest base triangle: points are taken in the
  // order of that triangle, and each worker keeps the mapping data of the subdivided triangles
  // it has built, which its next points (the same or neighbouring triangles) mostly reuse.
  std::vector<TriangleIndex> nearest_of(ids.size());
  im.query->nearest_triangles(xyz, ids, nearest_of.data());
  std::vector<std::uint64_t> order(ids.size());
  for (std::size_t k = 0; k < ids.size(); ++k) order[k] = std::uint64_t(nearest_of[k]) << 32 | k;  // kNoTriangle sorts last
  std::sort(order.begin(), order.end());
  const std::size_t children = static_cast<std::size_t>(im.children);
  tbb::combinable<MappingStats> part;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 512), [&](const tbb::blocked_range<std::size_t>& r) {
    MappingStats& s = part.local();
    std::unordered_map<std::uint32_t, std::size_t> slot_of;  // base triangle -> its children's data
    std::vector<MappingTriangle> data;
    // Per slot: the bound of its children's heuristic-2 regions, then one per child.
    std::vector<RegionCone> cones;
    std::vector<std::uint32_t> coarse;
    std::vector<const MappingTriangle*> group;
    std::vector<const RegionCone*> group_cones;  // per coarse triangle: its bound, then its children's
    TriangleIndex group_of = kNoTriangle;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      const TriangleIndex nearest = static_cast<TriangleIndex>(order[k] >> 32);
      if (nearest == kNoTriangle) break;
      if (nearest != group_of) {
        group_of = nearest;
        im.coarse_set(control_.base, nearest, &coarse);
        if (slot_of.size() + coarse.size() > 4096) {
          slot_of.clear();
          data.clear();
          cones.clear();
        }
        group.clear();
        for (std::uint32_t ct : coarse) {
          auto [it, added] = slot_of.try_emplace(ct, data.size());
          if (added) {
            for (std::size_t c = 0; c < children; ++c) data.push_back(subdivided_mapping_triangle(control_, std::uint64_t(ct) * children + c));
            const MappingTriangle* mts = data.data() + it->second;
            cones.push_back(region_cone(mts, children, settings.heuristics.alpha, settings.heuristics.beta));
            for (std::size_t c = 0; c < children; ++c)
              cones.push_back(region_cone(mts + c, 1, settings.heuristics.alpha, settings.heuristics.beta));
          }
          group.push_back(nullptr);  // pointers are taken once data stops growing
        }
        group_cones.resize(coarse.size());
        for (std::size_t g = 0; g < coarse.size(); ++g) {
          const std::size_t slot = slot_of[coarse[g]];
          group[g] = data.data() + slot;
          group_cones[g] = cones.data() + slot / children * (children + 1);
        }
      }
      const std::uint32_t id = ids[static_cast<std::uint32_t>(order[k])];
      const float* pv = xyz + 3 * std::size_t(id);
      const Vec3 V = load3(pv);
      Candidate cand, incumbent;
      bool mapped = false;
      for (std::size_t g = 0; g < coarse.size(); ++g) {
        s.candidates += children;
        // A point outside a bound fails heuristic 2 on every triangle it covers (region_cone).
        const RegionCone* cone = group_cones[g];
        if (!may_be_in_region(cone[0], pv)) continue;
        for (std::size_t c = 0; c < children; ++c) {
          if (!may_be_in_region(cone[1 + c], pv)) continue;
          const TriangleIndex t = static_cast<TriangleIndex>(std::uint64_t(coarse[g]) * children + c);
          if (!map_point(group[g][c], t, V, settings.direction, &cand, &settings.heuristics)) continue;
          if (heuristics_accept(settings.heuristics, mapped ? &incumbent : nullptr, cand)) {
            incumbent = cand;
            mapped = true;
          }
        }
      }
      if (mapped) {
        best[id] = incumbent;
        have[id] = 1;
      }
    }
  });
  part.combine_each([&](const MappingStats& s) { stats->merge(s); });
}

std::size_t Mapper::memory_bytes() const { return triangles_.size() * sizeof(MappingTriangle) + grid_.memory_bytes(); }

// Reconstruction error of a chosen mapping with the other direction, for the report.
void record_mapping(const Candidate* best, const MappingTriangle* t, const float* p, Direction chosen, bool retried,
                    MappingStats* s, MappingRecord* out) {
  ++s->vertices;
  if (!best) {
    *out = {kNoTriangle, 0, 0, 0};
    return;
  }
  *out = {best->triangle, static_cast<float>(best->u), static_cast<float>(best->v), static_cast<float>(best->d)};
  ++s->mapped;
  s->retried += retried;
  s->inside += best->inside;
  s->max_error = std::max(s->max_error, best->error);
  s->sum_error += best->error;
  const Vec3 V = load3(p);
  Candidate other;
  const Direction o = chosen == Direction::kExact ? Direction::kThesis : Direction::kExact;
  const double e_other = map_point(*t, best->triangle, V, o, &other) ? other.error : 0;
  const double e_thesis = chosen == Direction::kThesis ? best->error : e_other;
  const double e_exact = chosen == Direction::kExact ? best->error : e_other;
  s->max_error_thesis = std::max(s->max_error_thesis, e_thesis);
  s->max_error_exact = std::max(s->max_error_exact, e_exact);
  s->sum_error_thesis += e_thesis;
}

bool Mapper::map_with_grid(const float* p, Candidate* best, MappingStats* s) const {
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  s->visited += grid_.for_each_candidate(p, [&](TriangleIndex t) {
    ++s->candidates;
    if (!map_point(triangles_[t], t, V, settings_.direction, &cand, &settings_.heuristics)) return;
    if (heuristics_accept(settings_.heuristics, have ? best : nullptr, cand)) {
      *best = cand;
      have = true;
    }
  });
  return have;
}

void Mapper::map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const {
  MappingStats s;
  // Vertices are visited cell by cell, so each cell's list is read from cache by all the vertices
  // in it; every vertex is mapped on its own, so the order changes no result.
  std::vector<std::uint64_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = (std::uint64_t(grid_.cell_of(xyz + 3 * i)) << 24) | i;
  if (n < (std::size_t(1) << 24)) {
    std::sort(order.begin(), order.end());
  } else {
    for (std::size_t i = 0; i < n; ++i) order[i] = i;  // tiles this large keep file order
  }
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = n < (std::size_t(1) << 24) ? static_cast<std::size_t>(order[k] & 0xffffff) : k;
    const float* p = xyz + 3 * i;
    Candidate best;
    bool have = map_with_grid(p, &best, &s);
    int level = 1;
    bool fell_back = false;
    const auto try_fallback = [&] {
      if (!settings_.nearest_fallback || fell_back) return;
      fell_back = true;
      if (fallback_.map(p, settings_, &best, &s)) {
        have = true;
        ++s.by_fallback;
      }
    };
    for (; level <= settings_.expansion_retries && !have; ++level) {
      if (level == settings_.fallback_after + 1) {
        try_fallback();
        if (have) break;
      }
      have = map_with_retry(p, settings_.expansion * double(1 << level), &best, &s);
    }
    if (!have) try_fallback();
    record_mapping(have ? &best : nullptr, have ? &triangles_[best.triangle] : nullptr, p, settings_.direction,
                   level > 1, &s, out + i);  // level is one past the search that mapped it
  }
  stats->merge(s);
}

void Mapper::map_brute_force(const Control& control, const MappingSettings& settings, const float* xyz, std::size_t n,
                             MappingRecord* out) {
  const std::vector<MappingTriangle> tris = mapping_triangles(control);
  std::vector<Candidate> incumbent(n);
  std::vector<char> have(n, 0);
  std::unique_ptr<NearestFallback> fallback;
  const auto run_fallback = [&] {
    if (!settings.nearest_fallback || fallback) return;
    fallback = std::make_unique<NearestFallback>(control);
    MappingStats unused;
    for (std::size_t i = 0; i < n; ++i)
      if (!have[i]) have[i] = fallback->map(xyz + 3 * i, settings, &incumbent[i], &unused);
  };
  for (int level = 0; level <= std::max(0, settings.expansion_retries); ++level) {
  if (level == settings.fallback_after + 1) run_fallback();
  const std::vector<Box3> boxes =
      expanded_triangle_boxes(control.mesh.xyz, control.mesh.triangles, settings.expansion * double(1 << level));
  std::vector<char> done(have);  // vertices mapped at an earlier level take no part
  // Literal section 4.3.1: bins per triangle, pairs visited triangle by triangle.
  std::vector<std::uint32_t> bin;
  for (std::size_t t = 0; t < tris.size(); ++t) {
    bin.clear();
    for (std::size_t i = 0; i < n; ++i)
      if (!done[i] && boxes[t].contains(xyz + 3 * i)) bin.push_back(static_cast<std::uint32_t>(i));
    for (std::uint32_t i : bin) {
      Candidate c;
      if (!map_point(tris[t], static_cast<TriangleIndex>(t), load3(xyz + 3 * std::size_t(i)), settings.direction, &c)) continue;
      if (heuristics_accept(settings.heuristics, have[i] ? &incumbent[i] : nullptr, c)) {
        incumbent[i] = c;
        have[i] = 1;
      }
    }
  }
  }
  run_fallback();
  for (std::size_t i = 0; i < n; ++i)
    out[i] = have[i] ? MappingRecord{incumbent[i].triangle, static_cast<float>(incumbent[i].u), static_cast<float>(incumbent[i].v),
                                     static_cast<float>(incumbent[i].d)}
                     : MappingRecord{kNoTriangle, 0, 0, 0};
}

}  // namespace dermis

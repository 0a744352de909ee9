// The grid search: candidate grid build, the search with e, the Embree retries.
#include "engine/skin/grid_search.hpp"

#include <tbb/combinable.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <unordered_map>

#include "engine/parallel.hpp"
#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/triangle_scene.hpp"
#include "formats/checksum.hpp"
#include "formats/error.hpp"
#include "kernels/mesh_stats.hpp"

namespace dermis {

namespace {
// Height of one search slice, in triangle widths (measured on the dragon and igea: 2 balances
// build time against candidates per vertex; 1 builds twice as long, 4 maps 40 % slower).
constexpr double kSliceHeight = 2.0;
}  // namespace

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
  parallel_each(blocks, [&](std::size_t k) {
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
  // the build would stop half done and a query abort. run_isolated cuts it off from that group.
  std::call_once(r.once, [&] {
    run_isolated([&] {
      r.scene = std::make_unique<TriangleScene>(control_.mesh);
    });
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

std::size_t Mapper::memory_bytes() const { return triangles_.size() * sizeof(MappingTriangle) + grid_.memory_bytes(); }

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
  // Vertices are visited in Morton order of their positions (13 bits per axis over the batch's
  // box), so consecutive vertices share grid cells and candidate triangles whatever the file's
  // order (a shuffled batch in index order mapped 30-40 % slower); every vertex is mapped on its
  // own, so the order changes no result.
  std::vector<std::uint64_t> order(n);
  if (n < (std::size_t(1) << 24)) {
    Box3 box;
    for (std::size_t i = 0; i < n; ++i) box.extend(xyz + 3 * i);
    double scale = 0;
    for (int k = 0; k < 3; ++k) scale = std::max(scale, double(box.hi[k]) - box.lo[k]);
    const double q = scale > 0 ? 8191.0 / scale : 0;
    const auto spread = [](std::uint64_t v) {  // 13 bits to every third of 39
      std::uint64_t r = 0;
      for (int b = 0; b < 13; ++b) r |= ((v >> b) & 1) << (3 * b);
      return r;
    };
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = xyz + 3 * i;
      std::uint64_t c[3];
      for (int k = 0; k < 3; ++k) c[k] = static_cast<std::uint64_t>(std::clamp((double(p[k]) - box.lo[k]) * q, 0.0, 8191.0));
      order[i] = ((spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2) << 24) | i;
    }
    std::sort(order.begin(), order.end());
  } else {
    for (std::size_t i = 0; i < n; ++i) order[i] = i;  // batches this large keep their order
  }
  // The positions gathered in that order and the records written in it, then put back: the
  // loop reads and writes memory in sequence.
  std::vector<float> local(3 * n);
  std::vector<MappingRecord> records(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = static_cast<std::size_t>(order[k] & 0xffffff);
    std::copy_n(xyz + 3 * (n < (std::size_t(1) << 24) ? i : k), 3, &local[3 * k]);
  }
  for (std::size_t k = 0; k < n; ++k) {
    const float* p = &local[3 * k];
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
    record_mapping(control_, have ? &best : nullptr, have ? &triangles_[best.triangle] : nullptr, p, settings_.direction,
                   level > 1, &s, &records[k]);  // level is one past the search that mapped it
  }
  for (std::size_t k = 0; k < n; ++k) out[n < (std::size_t(1) << 24) ? static_cast<std::size_t>(order[k] & 0xffffff) : k] = records[k];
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
  MappingStats unused;
  for (std::size_t i = 0; i < n; ++i)
    record_mapping(control, have[i] ? &incumbent[i] : nullptr, have[i] ? &tris[incumbent[i].triangle] : nullptr, xyz + 3 * i,
                   settings.direction, false, &unused, out + i);
}


}  // namespace dermis

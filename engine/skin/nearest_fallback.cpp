// The nearest fallback: rings around the nearest base triangle, one point or many.
#include "engine/skin/nearest_fallback.hpp"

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


// Rings of vertex-adjacent triangles around the nearest one (measured on ict_face_identity003's
// D_O-H: 1 ring maps 736 of the 837 vertices the retries leave, 2 rings 2).
constexpr int kFallbackRings = 2;

namespace {
// How far u, v or u + v lie outside [alpha, beta] (0: heuristic 2 passes).
double range_violation(const Candidate& c, const HeuristicSettings& h) {
  const double w = c.u + c.v;
  return std::max({0.0, h.alpha - c.u, c.u - h.beta, h.alpha - c.v, c.v - h.beta, h.alpha - w, w - h.beta});
}
// The fallback's last resort, for a point no candidate of its rings passes: heuristic 2 waived,
// the candidate whose (u, v) lies least far outside the accepted range (then the smallest |d|),
// among those passing the |d| and error thresholds. `each(fn)` calls fn(mapping data, id) for
// the candidates.
template <class ForEach>
bool last_resort(ForEach&& each, const Vec3& V, const MappingSettings& settings, Candidate* best) {
  const HeuristicSettings& h = settings.heuristics;
  double best_violation = std::numeric_limits<double>::infinity();
  bool have = false;
  each([&](const MappingTriangle& mt, TriangleIndex t) {
    Candidate c;
    if (!map_point(mt, t, V, settings.direction, &c)) return;
    if (std::fabs(c.d) > h.max_abs_d || c.error > h.max_error) return;
    const double violation = range_violation(c, h);
    if (violation < best_violation || (violation == best_violation && std::fabs(c.d) < std::fabs(best->d))) {
      best_violation = violation;
      *best = c;
      have = true;
    }
  });
  return have;
}
}  // namespace

struct NearestFallback::Impl {
  std::once_flag once;
  std::unique_ptr<SurfaceQuery> own;             // over the control as given, unless it has one
  const SurfaceQuery* query = nullptr;
  std::vector<std::uint32_t> ring_start;  // into ring, per vertex of the base
  std::vector<BaseTriangle> ring;          // triangles around each vertex of the base
  std::uint64_t children = 1;              // subdivided triangles per base triangle

  // The nearest triangle grown by kFallbackRings rings of vertex-adjacent triangles, ascending.
  void coarse_set(const TriangleMesh& base, BaseTriangle nearest, std::vector<BaseTriangle>* coarse) const {
    coarse->assign(1, nearest);
    for (int r = 0; r < kFallbackRings; ++r) {
      const std::size_t before = coarse->size();
      for (std::size_t i = 0; i < before; ++i)
        for (int k = 0; k < 3; ++k) {
          const VertexIndex v = base.triangles[3 * std::size_t((*coarse)[i].value()) + k];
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
  // Built apart from the calling task, for the reason given in Mapper::map_with_retry.
  std::call_once(im.once, [&] {
    run_isolated([&] {
      if (!control_.base_query) im.own = std::make_unique<SurfaceQuery>(base);
      im.query = control_.base_query ? control_.base_query : im.own.get();
      const std::size_t nv = base.vertex_count(), nt = base.triangle_count();
      im.ring_start.assign(nv + 1, 0);
      for (VertexIndex v : base.triangles) ++im.ring_start[v + 1];
      for (std::size_t v = 0; v < nv; ++v) im.ring_start[v + 1] += im.ring_start[v];
      im.ring.resize(base.triangles.size());
      std::vector<std::uint32_t> fill(im.ring_start.begin(), im.ring_start.end() - 1);
      for (std::size_t t = 0; t < nt; ++t)
        for (int k = 0; k < 3; ++k) im.ring[fill[base.triangles[3 * t + k]]++] = BaseTriangle(static_cast<std::uint32_t>(t));
      im.children = children_per_triangle(control_.levels);
    });
  });
  return im;
}

bool NearestFallback::map(const float* p, const MappingSettings& settings, Candidate* best, MappingStats* s) const {
  const Impl& im = ready();
  TriangleIndex nearest = kNoTriangle;
  im.query->distance(load3(p), &nearest);
  if (nearest == kNoTriangle) return false;
  std::vector<BaseTriangle> coarse;
  im.coarse_set(control_.base, BaseTriangle(nearest), &coarse);
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  for (BaseTriangle ct : coarse)
    for (std::uint64_t t = first_child(ct, control_.levels).value(), e = t + im.children; t < e; ++t) {
      ++s->candidates;
      const MappingTriangle mt = mapping_triangle(control_, static_cast<TriangleIndex>(t));
      if (!map_point(mt, static_cast<TriangleIndex>(t), V, settings.direction, &cand, &settings.heuristics)) continue;
      if (heuristics_accept(settings.heuristics, have ? best : nullptr, cand)) {
        *best = cand;
        have = true;
      }
    }
  if (!have) {
    const auto each = [&](auto&& fn) {
      for (BaseTriangle ct : coarse)
        for (std::uint64_t t = first_child(ct, control_.levels).value(), e = t + im.children; t < e; ++t)
          fn(mapping_triangle(control_, static_cast<TriangleIndex>(t)), static_cast<TriangleIndex>(t));
    };
    have = last_resort(each, V, settings, best);
    s->out_of_range += have;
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
  parallel_for(order.size(), 512, [&](const IndexRange& r) {
    MappingStats& s = part.local();
    std::unordered_map<std::uint32_t, std::size_t> slot_of;  // base triangle's value -> its children's data
    std::vector<MappingTriangle> data;
    // Per slot: the bound of its children's heuristic-2 regions, then one per child.
    std::vector<RegionCone> cones;
    std::vector<BaseTriangle> coarse;
    std::vector<const MappingTriangle*> group;
    std::vector<const RegionCone*> group_cones;  // per coarse triangle: its bound, then its children's
    TriangleIndex group_of = kNoTriangle;
    for (std::size_t k = r.begin(); k < r.end(); ++k) {
      const TriangleIndex nearest = static_cast<TriangleIndex>(order[k] >> 32);
      if (nearest == kNoTriangle) break;
      if (nearest != group_of) {
        group_of = nearest;
        im.coarse_set(control_.base, BaseTriangle(nearest), &coarse);
        if (slot_of.size() + coarse.size() > 4096) {
          slot_of.clear();
          data.clear();
          cones.clear();
        }
        group.clear();
        for (BaseTriangle ct : coarse) {
          auto [it, added] = slot_of.try_emplace(ct.value(), data.size());
          if (added) {
            const std::uint64_t first = first_child(ct, control_.levels).value();
            for (std::size_t c = 0; c < children; ++c) data.push_back(mapping_triangle(control_, static_cast<TriangleIndex>(first + c)));
            const MappingTriangle* mts = data.data() + it->second;
            cones.push_back(region_cone(mts, children, settings.heuristics.alpha, settings.heuristics.beta));
            for (std::size_t c = 0; c < children; ++c)
              cones.push_back(region_cone(mts + c, 1, settings.heuristics.alpha, settings.heuristics.beta));
          }
          group.push_back(nullptr);  // pointers are taken once data stops growing
        }
        group_cones.resize(coarse.size());
        for (std::size_t g = 0; g < coarse.size(); ++g) {
          const std::size_t slot = slot_of[coarse[g].value()];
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
          const TriangleIndex t = static_cast<TriangleIndex>(first_child(coarse[g], control_.levels).value() + c);
          if (!map_point(group[g][c], t, V, settings.direction, &cand, &settings.heuristics)) continue;
          if (heuristics_accept(settings.heuristics, mapped ? &incumbent : nullptr, cand)) {
            incumbent = cand;
            mapped = true;
          }
        }
      }
      if (!mapped) {
        const auto each = [&](auto&& fn) {
          for (std::size_t g = 0; g < coarse.size(); ++g)
            for (std::size_t c = 0; c < children; ++c)
              fn(group[g][c], static_cast<TriangleIndex>(first_child(coarse[g], control_.levels).value() + c));
        };
        mapped = last_resort(each, V, settings, &incumbent);
        s.out_of_range += mapped;
      }
      if (mapped) {
        best[id] = incumbent;
        have[id] = 1;
      }
    }
  });
  part.combine_each([&](const MappingStats& s) { stats->merge(s); });
}

}  // namespace dermis

// The swept bins: the scan indexed, the control visited in runs of 16 triangles.
#include "engine/skin/sweep.hpp"

#include <tbb/combinable.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include "engine/parallel.hpp"
#include "engine/skin/grid_search.hpp"

namespace dermis {

namespace {

// The points in columns: a uniform grid over (y, z), the points of each column sorted by x, so a
// box visits its columns and, in each, only the points inside its x range (binary search).
// Without x cells the grid is two-dimensional: fine cells fit in little memory.
struct PointGrid {
  Box3 all;
  double origin[3] = {0, 0, 0};
  double inv_cell = 1;
  int dims[3] = {1, 1, 1};             // dims[0] = 1: x is sorted, not gridded
  std::vector<std::uint32_t> offsets;  // per column, into pts / xs / slots
  std::vector<float> pts;              // xyz, column by column, by x within a column
  std::vector<float> xs;               // the same x, packed for the binary search
  std::vector<std::uint32_t> slots;    // index into the pass's id list

  PointGrid(const float* xyz, const std::vector<std::uint32_t>& ids, double cell) {
    for (std::uint32_t i : ids) all.extend(xyz + 3 * std::size_t(i));
    double size[3];
    for (int k = 0; k < 3; ++k) {
      origin[k] = all.lo[k];
      size[k] = std::max(double(all.hi[k]) - all.lo[k], 0.0);
    }
    // Columns about as wide as an expanded triangle box; at most 4 per point plus 2^21 (dense
    // offsets: 8 MB at most beyond the points).
    cell = std::max(cell, 1e-30);
    const double max_cells = 4.0 * double(ids.size()) + double(1 << 21);
    for (;;) {
      const double n = (std::floor(size[1] / cell) + 1) * (std::floor(size[2] / cell) + 1);
      if (n <= max_cells) break;
      cell *= 1.25;
    }
    for (int k = 1; k < 3; ++k) dims[k] = static_cast<int>(std::floor(size[k] / cell)) + 1;
    inv_cell = 1.0 / cell;
    const std::size_t ncell = std::size_t(dims[1]) * dims[2];
    std::vector<std::uint32_t> cell_of(ids.size());
    offsets.assign(ncell + 1, 0);
    for (std::size_t s = 0; s < ids.size(); ++s) {
      const float* p = xyz + 3 * std::size_t(ids[s]);
      cell_of[s] = static_cast<std::uint32_t>(index(2, p[2]) * dims[1] + index(1, p[1]));
      ++offsets[cell_of[s] + 1];
    }
    for (std::size_t c = 0; c < ncell; ++c) offsets[c + 1] += offsets[c];
    std::vector<std::uint32_t> order(ids.size());
    {
      std::vector<std::uint32_t> fill(offsets.begin(), offsets.end() - 1);
      for (std::size_t s = 0; s < ids.size(); ++s) order[fill[cell_of[s]]++] = static_cast<std::uint32_t>(s);
    }
    // Each column sorted by x (ties by slot), then the points copied in that order: in parallel
    // over columns, the same result as one after the other.
    parallel_for(ncell, 256, [&](const IndexRange& r) {
      for (std::size_t c = r.begin(); c < r.end(); ++c)
        std::sort(order.begin() + offsets[c], order.begin() + offsets[c + 1], [&](std::uint32_t a, std::uint32_t b) {
          const float xa = xyz[3 * std::size_t(ids[a])], xb = xyz[3 * std::size_t(ids[b])];
          return xa < xb || (xa == xb && a < b);
        });
    });
    pts.resize(3 * ids.size());
    xs.resize(ids.size());
    slots = order;
    parallel_for(order.size(), 8192, [&](const IndexRange& r) {
      for (std::size_t at = r.begin(); at < r.end(); ++at) {
        const float* p = xyz + 3 * std::size_t(ids[order[at]]);
        std::copy(p, p + 3, pts.begin() + 3 * at);
        xs[at] = p[0];
      }
    });
  }
  std::size_t index(int k, double x) const {
    const double c = (x - origin[k]) * inv_cell;
    return c <= 0 ? 0 : (c >= dims[k] - 1 ? std::size_t(dims[k] - 1) : static_cast<std::size_t>(c));
  }
  // Calls fn(i) for every point i inside b (in column order); stops when fn returns true.
  // Returns the number of points looked at.
  template <class F>
  std::uint64_t for_each_in(const Box3& b, F&& fn) const {
    std::uint64_t seen = 0;
    if (!b.valid() || !overlaps(b)) return 0;
    const std::size_t y0 = index(1, b.lo[1]), y1 = index(1, b.hi[1]), z0 = index(2, b.lo[2]), z1 = index(2, b.hi[2]);
    for (std::size_t z = z0; z <= z1; ++z)
      for (std::size_t y = y0; y <= y1; ++y) {
        const std::size_t c = z * dims[1] + y;
        const float* first = xs.data() + offsets[c];
        const float* last = xs.data() + offsets[c + 1];
        for (const float* x = std::lower_bound(first, last, b.lo[0]); x != last && *x <= b.hi[0]; ++x) {
          ++seen;
          const std::uint32_t i = static_cast<std::uint32_t>(x - xs.data());
          if (b.contains(pts.data() + 3 * std::size_t(i)) && fn(i)) return seen;
        }
      }
    return seen;
  }
  bool any_in(const Box3& b) const {
    bool found = false;
    for_each_in(b, [&](std::uint32_t) { return found = true; });
    return found;
  }
  bool overlaps(const Box3& b) const {
    for (int k = 0; k < 3; ++k)
      if (b.hi[k] < all.lo[k] || b.lo[k] > all.hi[k]) return false;
    return true;
  }
};

struct Pair {
  std::uint32_t slot;
  Candidate c;
};

}  // namespace

SweepMapper::SweepMapper(const Control& control, const MappingSettings& settings)
    : control_(control), settings_(settings), fallback_(control) {
  const TriangleMesh& m = control.mesh;
  const std::size_t nt = m.triangle_count();
  clusters_.resize((nt + kCluster - 1) / kCluster);
  parallel_for(clusters_.size(), 1024, [&](const IndexRange& r) {
    for (std::size_t c = r.begin(); c < r.end(); ++c) {
      Box3 b;
      for (std::size_t t = c * kCluster; t < std::min(nt, (c + 1) * kCluster); ++t)
        for (int k = 0; k < 3; ++k) b.extend(m.xyz.data() + 3 * std::size_t(m.triangles[3 * t + k]));
      clusters_[c] = b;
    }
  });
  blocks_.resize((nt + kBlock - 1) / kBlock);
  for (std::size_t c = 0; c < clusters_.size(); ++c) blocks_[c * kCluster / kBlock].extend(clusters_[c]);
}

void SweepMapper::pass(const float* xyz, const std::vector<std::uint32_t>& ids, double e, std::vector<Candidate>* best,
                       std::vector<char>* have, MappingStats* s) const {
  if (ids.empty()) return;
  const PointGrid grid(xyz, ids, control_.mean_edge + 2 * e);
  const TriangleMesh& m = control_.mesh;
  const std::size_t nt = m.triangle_count();
  constexpr std::size_t kBatch = 64;
  const std::size_t blocks = (nt + kBlock - 1) / kBlock;
  std::vector<std::vector<Pair>> pairs(blocks);
  std::atomic<std::uint64_t> box_pairs{0}, tested{0};
  const float ef = static_cast<float>(e);
  const HeuristicSettings& h = settings_.heuristics;
  parallel_for(blocks, 1, [&](const IndexRange& r) {
    std::uint64_t in_box = 0, seen = 0;
    std::vector<std::uint32_t> near, in_box_ids;  // in_box_ids: positions in near
    std::vector<float> near_x, near_y, near_z;    // the run's points, by coordinate
    near.reserve(kBatch);
    Box3 slices[kMaxSearchSlices];
    MappingTriangle run[kCluster];
    for (std::size_t b = r.begin(); b < r.end(); ++b) {
      // A block whose runs' boxes, expanded by e, hold no point has no pair (most of the
      // control in the wide retries, where few points are left).
      {
        Box3 bb = blocks_[b];
        for (int k = 0; k < 3; ++k) {
          bb.lo[k] -= ef;
          bb.hi[k] += ef;
        }
        if (!grid.any_in(bb)) continue;
      }
      std::vector<Pair>& out = pairs[b];
      const auto try_pair = [&](const MappingTriangle& mt, std::size_t t, std::uint32_t i) {
        Pair pr;
        if (!map_point(mt, static_cast<TriangleIndex>(t), load3(grid.pts.data() + 3 * std::size_t(i)), settings_.direction, &pr.c, &h))
          return;
        pr.slot = grid.slots[i];
        out.push_back(pr);
      };
      for (std::size_t t0 = b * kBlock; t0 < std::min(nt, (b + 1) * kBlock); t0 += kCluster) {
        // The run's points: its box expanded by e in float bounds every member's expanded box
        // (rounding is monotonic), so a run without points has no pair, and each member's points
        // are among the run's. Up to kBatch of them are gathered once for the whole run.
        Box3 cb = clusters_[t0 / kCluster];
        for (int k = 0; k < 3; ++k) {
          cb.lo[k] -= ef;
          cb.hi[k] += ef;
        }
        near.clear();
        bool many = false;
        seen += grid.for_each_in(cb, [&](std::uint32_t i) {
          if (near.size() == kBatch) return many = true;
          near.push_back(i);
          return false;
        });
        if (near.empty()) continue;
        const std::size_t t1 = std::min(nt, t0 + kCluster);
        if (many) {
          // Crowded (the wide retries): the run's points that may lie in one of its triangles'
          // heuristic-2 regions (kernels/mapping.hpp: region_cone), then each triangle's among
          // them, with its heuristic-2 slices when there are many.
          for (std::size_t t = t0; t < t1; ++t) run[t - t0] = mapping_triangle(control_, static_cast<TriangleIndex>(t));
          const RegionCone cone = region_cone(run, t1 - t0, h.alpha, h.beta);
          if (cone.none) continue;
          near.clear();
          // Only the part of the box the cone can reach (the same points, fewer looked at).
          seen += grid.for_each_in(region_cone_box(cone, cb), [&](std::uint32_t i) {
            if (may_be_in_region(cone, grid.pts.data() + 3 * std::size_t(i))) near.push_back(i);
            return false;
          });
        }
        // Each member's box tests the run's points without branches, from packed coordinates
        // (the same points, in the same order, as Box3::contains).
        const std::size_t nn = near.size();
        near_x.resize(nn);
        near_y.resize(nn);
        near_z.resize(nn);
        for (std::size_t j = 0; j < nn; ++j) {
          const float* p = grid.pts.data() + 3 * std::size_t(near[j]);
          near_x[j] = p[0];
          near_y[j] = p[1];
          near_z[j] = p[2];
        }
        in_box_ids.resize(nn);
        for (std::size_t t = t0; t < t1; ++t) {
          const Box3 box = expanded_triangle_box(m.xyz.data(), m.triangles.data() + 3 * t, ef);
          std::size_t found = 0;
          for (std::size_t j = 0; j < nn; ++j) {
            in_box_ids[found] = static_cast<std::uint32_t>(j);
            found += (near_x[j] >= box.lo[0]) & (near_x[j] <= box.hi[0]) & (near_y[j] >= box.lo[1]) & (near_y[j] <= box.hi[1]) &
                     (near_z[j] >= box.lo[2]) & (near_z[j] <= box.hi[2]);
          }
          if (found == 0) continue;
          in_box += found;
          const MappingTriangle mt = many ? run[t - t0] : mapping_triangle(control_, static_cast<TriangleIndex>(t));
          // Many points in the box: the heuristic-2 slices reject most of them for less than
          // map_point would cost (measured: not worth it below about 32 points).
          const int ns = found >= 32 ? search_slices(mt, box, h, slices) : -1;
          for (std::size_t f = 0; f < found; ++f) {
            const std::uint32_t j = in_box_ids[f];
            if (ns >= 0) {
              const float x = near_x[j], y = near_y[j], z = near_z[j];
              bool in_slice = false;
              for (int k = 0; k < ns && !in_slice; ++k) {
                const Box3& sb = slices[k];
                in_slice = (x >= sb.lo[0]) & (x <= sb.hi[0]) & (y >= sb.lo[1]) & (y <= sb.hi[1]) & (z >= sb.lo[2]) & (z <= sb.hi[2]);
              }
              if (!in_slice) continue;
            }
            try_pair(mt, t, near[j]);
          }
        }
      }
    }
    box_pairs += in_box;
    tested += seen;
  });
  s->candidates += box_pairs;
  s->visited += tested;

  // The sequential heuristics: blocks in order, each in triangle order, give every vertex its
  // pairs in ascending triangle order.
  for (auto& blk : pairs) {
    for (const Pair& p : blk) {
      const std::uint32_t v = ids[p.slot];
      if (heuristics_accept(h, (*have)[v] ? &(*best)[v] : nullptr, p.c)) {
        (*best)[v] = p.c;
        (*have)[v] = 1;
      }
    }
    std::vector<Pair>().swap(blk);
  }
}

void SweepMapper::map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const {
  std::vector<Candidate> best(n);
  std::vector<char> have(n, 0), retried(n, 0);
  std::vector<std::uint32_t> ids(n);
  for (std::size_t i = 0; i < n; ++i) ids[i] = static_cast<std::uint32_t>(i);
  MappingStats s;
  tbb::combinable<MappingStats> part;
  std::vector<char> by_fallback(n, 0);
  bool fell_back = false;
  const auto run_fallback = [&] {
    if (!settings_.nearest_fallback || fell_back) return;
    fell_back = true;
    std::vector<std::uint32_t> left;
    for (std::size_t i = 0; i < n; ++i)
      if (!have[i]) left.push_back(static_cast<std::uint32_t>(i));
    fallback_.map_many(xyz, left, settings_, best.data(), have.data(), &s);
      for (std::uint32_t i : left) by_fallback[i] = have[i];
  };
  pass(xyz, ids, settings_.expansion, &best, &have, &s);
  for (int level = 1; level <= settings_.expansion_retries; ++level) {
    if (level == settings_.fallback_after + 1) run_fallback();
    ids.clear();
    for (std::size_t i = 0; i < n; ++i)
      if (!have[i]) ids.push_back(static_cast<std::uint32_t>(i));
    if (ids.empty()) break;
    pass(xyz, ids, settings_.expansion * double(1 << level), &best, &have, &s);
    for (std::uint32_t i : ids) retried[i] = have[i];
  }
  run_fallback();
  parallel_for(n, 4096, [&](const IndexRange& r) {
    MappingStats& ps = part.local();
    FrameCache frames;
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      ps.by_fallback += by_fallback[i];
      if (!have[i]) {
        record_mapping(control_, nullptr, nullptr, xyz + 3 * i, settings_.direction, false, &ps, out + i);
        continue;
      }
      const MappingTriangle mt = mapping_triangle(control_, best[i].triangle);
      record_mapping(control_, &best[i], &mt, xyz + 3 * i, settings_.direction, retried[i] != 0 || by_fallback[i] != 0, &ps, out + i,
                     &frames);
    }
  });
  part.combine_each([&](const MappingStats& ps) { s.merge(ps); });
  stats->merge(s);
}

}  // namespace dermis

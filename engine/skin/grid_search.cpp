// The grid search: per-tile candidate grids, the search with e, the retries, the fallback.
#include "engine/skin/grid_search.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>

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

Mapper::Mapper(const Control& control, const MappingSettings& settings)
    : control_(control),
      settings_(settings),
      bins_(control.mesh.xyz, control.mesh.triangles),
      fallback_(control) {}

Mapper::~Mapper() = default;

std::size_t Mapper::memory_bytes() const { return bins_.memory_bytes(); }

namespace {
// `box` grown by e and a little more: a triangle whose box expanded by e (in float) meets `box`
// has its plain box meeting this one.
Box3 grown(const Box3& box, double expansion) {
  const float pad = static_cast<float>(expansion * (1 + 1e-4)) + 1e-30f;
  Box3 reach = box;
  for (int k = 0; k < 3; ++k) {
    const float m = pad + 1e-6f * std::max(std::fabs(box.lo[k]), std::fabs(box.hi[k]));
    reach.lo[k] -= m;
    reach.hi[k] += m;
  }
  return reach;
}
// How many of a tile's points lie in a box, or at least whether any may: the points counted on a
// lattice of at most 32 cells a side over their box, as 3D prefix sums; a query sums the cells
// the box overlaps (eight lookups), so it never says 0 for a box that holds a point.
class PointCounts {
 public:
  PointCounts(const Box3& box, const float* xyz, std::size_t n) {
    double ext = 0;
    for (int k = 0; k < 3; ++k) ext = std::max(ext, double(box.hi[k]) - box.lo[k]);
    const double cell = std::max(ext / kSide, 1e-30);
    for (int k = 0; k < 3; ++k) {
      origin_[k] = box.lo[k];
      dims_[k] = std::clamp(static_cast<int>(std::floor((double(box.hi[k]) - box.lo[k]) / cell)) + 1, 1, kSide);
    }
    inv_ = 1.0 / cell;
    // sum_[(z + 1, y + 1, x + 1)]: the points in cells [0, x] x [0, y] x [0, z].
    sum_.assign(std::size_t(dims_[0] + 1) * (dims_[1] + 1) * (dims_[2] + 1), 0);
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = xyz + 3 * i;
      ++sum_[at(coord(0, p[0]) + 1, coord(1, p[1]) + 1, coord(2, p[2]) + 1)];
    }
    for (int z = 1; z <= dims_[2]; ++z)
      for (int y = 1; y <= dims_[1]; ++y)
        for (int x = 1; x <= dims_[0]; ++x)
          sum_[at(x, y, z)] += sum_[at(x - 1, y, z)] + sum_[at(x, y - 1, z)] + sum_[at(x, y, z - 1)] - sum_[at(x - 1, y - 1, z)] -
                               sum_[at(x - 1, y, z - 1)] - sum_[at(x, y - 1, z - 1)] + sum_[at(x - 1, y - 1, z - 1)];
  }
  bool any(const Box3& b) const {
    const int x0 = coord(0, b.lo[0]), y0 = coord(1, b.lo[1]), z0 = coord(2, b.lo[2]);
    const int x1 = coord(0, b.hi[0]) + 1, y1 = coord(1, b.hi[1]) + 1, z1 = coord(2, b.hi[2]) + 1;
    const std::int64_t c = std::int64_t(sum_[at(x1, y1, z1)]) - sum_[at(x0, y1, z1)] - sum_[at(x1, y0, z1)] - sum_[at(x1, y1, z0)] +
                           sum_[at(x0, y0, z1)] + sum_[at(x0, y1, z0)] + sum_[at(x1, y0, z0)] - sum_[at(x0, y0, z0)];
    return c > 0;
  }

 private:
  static constexpr int kSide = 32;
  // The cell of a coordinate (monotone, clamped: a point inside a box has its cell in the box's).
  int coord(int k, float v) const {
    const double c = (double(v) - origin_[k]) * inv_;
    return !(c > 0) ? 0 : c >= dims_[k] - 1 ? dims_[k] - 1 : static_cast<int>(c);
  }
  std::size_t at(int x, int y, int z) const { return (std::size_t(z) * (dims_[1] + 1) + y) * (dims_[0] + 1) + x; }
  double origin_[3] = {0, 0, 0}, inv_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> sum_;
};
}  // namespace

Mapper::Local Mapper::local_search(const Box3& box, double expansion, const float* points, std::size_t n_points) const {
  Local local;
  if (!box.valid()) return local;
  const std::unique_ptr<PointCounts> counts = points ? std::make_unique<PointCounts>(box, points, n_points) : nullptr;
  // Triangles whose box expanded by e meets `box` (the exact test follows).
  const float ef = static_cast<float>(expansion);
  std::vector<TriangleIndex> found;
  bins_.gather(grown(box, expansion), &found);
  std::vector<Box3> expanded, search;
  std::vector<std::uint32_t> offsets(1, 0);
  local.ids.reserve(found.size());
  local.triangles.reserve(found.size());
  local.filters.reserve(found.size());
  expanded.reserve(found.size());
  const float* X = control_.mesh.xyz.data();
  const VertexIndex* T = control_.mesh.triangles.data();
  Box3 slices[kMaxSearchSlices];
  for (TriangleIndex t : found) {
    const Box3 eb = expanded_triangle_box(X, T + 3 * std::size_t(t), ef);
    if (!boxes_meet(eb, box)) continue;
    const MappingTriangle mt = mapping_triangle(control_, t);
    const int n = search_slices(mt, eb, settings_.heuristics, slices);
    // Only the part of each search box inside `box` can hold a vertex of this tile.
    std::size_t kept = 0;
    for (int i = 0; i < n; ++i) {
      Box3 c = slices[i];
      for (int k = 0; k < 3; ++k) {
        c.lo[k] = std::max(c.lo[k], box.lo[k]);
        c.hi[k] = std::min(c.hi[k], box.hi[k]);
      }
      if (c.valid() && (!counts || counts->any(c))) {
        search.push_back(c);
        ++kept;
      }
    }
    if (kept == 0) continue;  // heuristic 2 rejects it for every vertex of the tile
    local.ids.push_back(t);
    local.triangles.push_back(mt);
    local.filters.push_back(make_range_filter(mt, settings_.heuristics.alpha, settings_.heuristics.beta));
    expanded.push_back(eb);
    offsets.push_back(static_cast<std::uint32_t>(search.size()));
  }
  local.grid = CandidateGrid::build(std::move(expanded), search, offsets);
  return local;
}

bool Mapper::map_with(const Local& local, const float* p, Candidate* best, std::uint32_t* best_local, MappingStats* s) const {
  const Vec3 V = load3(p);
  Candidate cand;
  bool have = false;
  s->visited += local.grid.for_each_candidate(p, [&](TriangleIndex i) {
    ++s->candidates;
    const RangeFilter& f = local.filters[i];
    // Heuristic 5 before the mapping: d = h |M| with M . n = 1 (M interpolates N_i / (N_i . n)),
    // so |d| >= |h|, the height above the triangle's plane; a candidate that far (with room for
    // the floats' rounding) loses to the incumbent whatever its u, v.
    if (have && std::fabs(dot(V - load3(f.a), load3(f.n))) * (1 - 1e-5) > std::fabs(best->d)) {
      ++s->pruned;
      return;
    }
    // Heuristic 2's necessary test, then the mapping, which decides (on the 100M scan, x4
    // control, map_point's share of the CPU fell from 23 % to 7 % with it).
    if (!may_pass_range(f, V, settings_.heuristics.alpha, settings_.heuristics.beta)) return;
    const MappingTriangle& t = local.triangles[i];
    if (!map_point(t, local.ids[i], V, settings_.direction, &cand, &settings_.heuristics)) return;
    if (heuristics_accept(settings_.heuristics, have ? best : nullptr, cand)) {
      *best = cand;
      *best_local = i;
      have = true;
    }
  });
  return have;
}

void Mapper::sweep(const float* points, std::vector<std::uint32_t>* left, double expansion, MappingRecord* records,
                   MappingStats* s) const {
  std::vector<std::uint32_t>& ids = *left;
  if (ids.empty()) return;
  Box3 box;
  for (std::uint32_t k : ids) box.extend(points + 3 * std::size_t(k));
  std::vector<TriangleIndex> found;
  bins_.gather(grown(box, expansion), &found);
  // The points in a uniform grid of cells about 2e wide (at most twice as many cells as points
  // plus 4096), listed per cell.
  double extent[3], cell = std::max(2 * expansion, 1e-30);
  for (int k = 0; k < 3; ++k) extent[k] = std::max(double(box.hi[k]) - box.lo[k], 0.0);
  const double max_cells = 2.0 * double(ids.size()) + 4096;
  int dims[3];
  for (;;) {
    double cells = 1;
    for (int k = 0; k < 3; ++k) cells *= std::floor(extent[k] / cell) + 1;
    if (cells <= max_cells) break;
    cell *= 1.25;
  }
  for (int k = 0; k < 3; ++k) dims[k] = static_cast<int>(std::floor(extent[k] / cell)) + 1;
  const double inv = 1.0 / cell;
  const auto coord = [&](int k, float x) {
    const double c = std::floor((double(x) - box.lo[k]) * inv);
    return static_cast<int>(std::clamp(c, 0.0, double(dims[k] - 1)));
  };
  const auto cell_index = [&](int x, int y, int z) { return (std::size_t(z) * dims[1] + y) * dims[0] + x; };
  const std::size_t ncell = static_cast<std::size_t>(dims[0]) * dims[1] * dims[2];
  std::vector<std::uint32_t> offsets(ncell + 1, 0), slots(ids.size());
  std::vector<std::uint32_t> cell_of(ids.size());
  for (std::size_t j = 0; j < ids.size(); ++j) {
    const float* p = points + 3 * std::size_t(ids[j]);
    cell_of[j] = static_cast<std::uint32_t>(cell_index(coord(0, p[0]), coord(1, p[1]), coord(2, p[2])));
    ++offsets[cell_of[j] + 1];
  }
  for (std::size_t c = 0; c + 1 < offsets.size(); ++c) offsets[c + 1] += offsets[c];
  {
    std::vector<std::uint32_t> fill(offsets.begin(), offsets.end() - 1);
    for (std::size_t j = 0; j < ids.size(); ++j) slots[fill[cell_of[j]]++] = static_cast<std::uint32_t>(j);
  }
  // The literal bins: triangles ascending, each with the points inside its expanded box.
  std::vector<Candidate> best(ids.size());
  std::vector<char> have(ids.size(), 0);
  const float ef = static_cast<float>(expansion);
  const float* X = control_.mesh.xyz.data();
  const VertexIndex* T = control_.mesh.triangles.data();
  MappingTriangle mt;
  Candidate cand;
  for (TriangleIndex t : found) {
    const Box3 eb = expanded_triangle_box(X, T + 3 * std::size_t(t), ef);
    if (!boxes_meet(eb, box)) continue;
    int lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
      lo[k] = coord(k, eb.lo[k]);
      hi[k] = coord(k, eb.hi[k]);
    }
    bool ready = false;
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y)
        for (int x = lo[0]; x <= hi[0]; ++x) {
          const std::size_t c = cell_index(x, y, z);
          s->visited += offsets[c + 1] - offsets[c];
          for (std::uint32_t i = offsets[c]; i < offsets[c + 1]; ++i) {
            const std::uint32_t j = slots[i];
            const float* p = points + 3 * std::size_t(ids[j]);
            if (!eb.contains(p)) continue;
            if (!ready) {
              mt = mapping_triangle(control_, t);
              ready = true;
            }
            ++s->candidates;
            if (have[j] && std::fabs(dot(load3(p) - load3(mt.a), load3(mt.n))) * (1 - 1e-5) > std::fabs(best[j].d)) {
              ++s->pruned;  // heuristic 5 by the height alone, as in map_with
              continue;
            }
            if (!map_point(mt, t, load3(p), settings_.direction, &cand, &settings_.heuristics)) continue;
            if (heuristics_accept(settings_.heuristics, have[j] ? &best[j] : nullptr, cand)) {
              best[j] = cand;
              have[j] = 1;
            }
          }
        }
  }
  std::size_t kept = 0;
  for (std::size_t j = 0; j < ids.size(); ++j) {
    const std::uint32_t k = ids[j];
    if (have[j]) {
      const MappingTriangle m = mapping_triangle(control_, best[j].triangle);
      record_mapping(control_, &best[j], &m, points + 3 * std::size_t(k), settings_.direction, true, s, &records[k]);
    } else {
      ids[kept++] = k;
    }
  }
  ids.resize(kept);
}

void Mapper::map(const float* xyz, std::size_t n, MappingRecord* out, MappingStats* stats) const {
  if (n == 0) return;
  MappingStats s;
  // Vertices are visited in Morton order of their positions (13 bits per axis over the batch's
  // box), so consecutive vertices share grid cells and candidate triangles whatever the file's
  // order (a shuffled batch in index order mapped 30-40 % slower); every vertex is mapped on its
  // own, so the order changes no result.
  Box3 box;
  for (std::size_t i = 0; i < n; ++i) box.extend(xyz + 3 * i);
  const bool sorted = n < (std::size_t(1) << 24);
  std::vector<std::uint64_t> order(n);
  if (sorted) {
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
    // Sorted on the 39 code bits, 13 a pass (LSD radix; stable, so equal codes keep their index
    // order): std::sort's order of the whole keys, without its n log n.
    std::vector<std::uint64_t> sorted_keys(n);
    std::vector<std::uint32_t> count(std::size_t(1) << 13);
    for (int pass = 0; pass < 3; ++pass) {
      const int shift = 24 + 13 * pass;
      std::fill(count.begin(), count.end(), 0u);
      for (std::uint64_t k : order) ++count[(k >> shift) & 8191];
      std::uint32_t sum = 0;
      for (std::uint32_t& c : count) sum += std::exchange(c, sum);
      for (std::uint64_t k : order) sorted_keys[count[(k >> shift) & 8191]++] = k;
      order.swap(sorted_keys);
    }
  } else {
    for (std::size_t i = 0; i < n; ++i) order[i] = i;  // batches this large keep their order
  }
  const auto index = [&](std::size_t k) { return sorted ? static_cast<std::size_t>(order[k] & 0xffffff) : k; };
  // The positions gathered in that order and the records written in it, then put back: the
  // loop reads and writes memory in sequence.
  std::vector<float> local(3 * n);
  std::vector<MappingRecord> records(n);
  for (std::size_t k = 0; k < n; ++k) std::copy_n(xyz + 3 * index(k), 3, &local[3 * k]);
  const Direction dir = settings_.direction;
  const auto point = [&](std::uint32_t k) { return &local[3 * std::size_t(k)]; };
  // The search with e over the whole tile; `left`: the vertices it does not map.
  std::vector<std::uint32_t> left;
  {
    const Local l = local_search(box, settings_.expansion, local.data(), n);
    FrameCache frames;
    for (std::size_t j = 0; j < n; ++j) {
      const std::uint32_t k = static_cast<std::uint32_t>(j);
      Candidate best;
      std::uint32_t i = 0;
      if (map_with(l, point(k), &best, &i, &s)) {
        record_mapping(control_, &best, &l.triangles[i], point(k), dir, false, &s, &records[k], &frames);
      } else {
        left.push_back(k);
      }
    }
  }
  // The vertices it left: retries with 2e, 4e, ... swept over their own box, and the nearest fallback
  // after the retry with 2^fallback_after e. Each vertex meets the searches in the thesis's
  // order; which vertices share a search changes no result.
  bool fell_back = false;
  const auto fallback = [&] {
    fell_back = true;
    if (!settings_.nearest_fallback) return;
    std::size_t kept = 0;
    for (std::uint32_t k : left) {
      Candidate best;
      if (fallback_.map(point(k), settings_, &best, &s)) {
        ++s.by_fallback;
        const MappingTriangle mt = mapping_triangle(control_, best.triangle);
        record_mapping(control_, &best, &mt, point(k), dir, true, &s, &records[k]);
      } else {
        left[kept++] = k;
      }
    }
    left.resize(kept);
  };
  for (int level = 1; level <= settings_.expansion_retries && !left.empty(); ++level) {
    if (level == settings_.fallback_after + 1) {
      fallback();
      if (left.empty()) break;
    }
    sweep(local.data(), &left, settings_.expansion * double(1 << level), records.data(), &s);
  }
  if (!fell_back && !left.empty()) fallback();
  for (std::uint32_t k : left) record_mapping(control_, nullptr, nullptr, point(k), dir, false, &s, &records[k]);
  for (std::size_t k = 0; k < n; ++k) out[index(k)] = records[k];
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

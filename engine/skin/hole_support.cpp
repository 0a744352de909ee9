#include "engine/skin/hole_support.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace dermis {

namespace {
std::uint64_t pack(std::int64_t x, std::int64_t y, std::int64_t z) {
  const auto u = [](std::int64_t v) { return std::uint64_t(v + (std::int64_t(1) << 20)) & ((std::uint64_t(1) << 21) - 1); };
  return u(x) | u(y) << 21 | u(z) << 42;
}
bool closer(const HoleCollector::Candidate& a, const HoleCollector::Candidate& b) {
  return a.dist2 < b.dist2 || (a.dist2 == b.dist2 && a.vertex < b.vertex);
}
// Keeps the `k` nearest in `heap` (a max-heap on closer).
void keep_nearest(std::vector<HoleCollector::Candidate>& heap, const HoleCollector::Candidate& x, std::size_t k) {
  if (heap.size() < k) {
    heap.push_back(x);
    std::push_heap(heap.begin(), heap.end(), closer);
  } else if (closer(x, heap.front())) {
    std::pop_heap(heap.begin(), heap.end(), closer);
    heap.back() = x;
    std::push_heap(heap.begin(), heap.end(), closer);
  }
}
}  // namespace

void HoleCollector::add(std::uint32_t id, const float* xyz) {
  std::lock_guard<std::mutex> lock(mu_);
  ids_.push_back(id);
  xyz_.insert(xyz_.end(), xyz, xyz + 3);
}

namespace {
// A grid coordinate, clamped (a far outlier shares a cell with others; the distance test sorts them).
std::int64_t cell(double x) { return static_cast<std::int64_t>(std::floor(std::clamp(x, -1e9, 1e9))); }
}  // namespace

std::uint64_t HoleCollector::key(const float* p) const {
  return pack(cell(p[0] * inv_cell_), cell(p[1] * inv_cell_), cell(p[2] * inv_cell_));
}

void HoleCollector::prepare(double radius, std::size_t neighbours) {
  std::vector<std::uint32_t> order(ids_.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return ids_[a] < ids_[b]; });
  std::vector<std::uint32_t> ids(ids_.size());
  std::vector<float> xyz(xyz_.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    ids[k] = ids_[order[k]];
    std::copy_n(&xyz_[3 * order[k]], 3, &xyz[3 * k]);
  }
  ids_.swap(ids);
  xyz_.swap(xyz);
  radius_ = radius;
  inv_cell_ = 1.0 / radius;
  neighbours_ = std::max<std::size_t>(1, neighbours);
  grid_.clear();
  for (std::uint32_t k = 0; k < ids_.size(); ++k) grid_[key(&xyz_[3 * k])].push_back(k);
  best_.assign(ids_.size(), {});
}

void HoleCollector::candidates(std::uint64_t first, const MappingRecord* records, const float* xyz, std::size_t n,
                               std::vector<Candidate>* out) const {
  // Each hole's nearest `neighbours_` within this chunk only (a bounded heap per hole touched), so
  // a chunk holds at most neighbours_ candidates per hole whatever the radius.
  std::unordered_map<std::uint32_t, std::vector<Candidate>> best;
  const auto offer = [&](const Candidate& x) { keep_nearest(best[x.hole], x, neighbours_); };
  const double r2 = radius_ * radius_;
  for (std::size_t i = 0; i < n; ++i) {
    if (records[i].triangle == kNoTriangle) continue;
    const float* p = xyz + 3 * i;
    const std::int64_t cx = cell(p[0] * inv_cell_), cy = cell(p[1] * inv_cell_), cz = cell(p[2] * inv_cell_);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid_.find(pack(cx + dx, cy + dy, cz + dz));
          if (it == grid_.end()) continue;
          for (std::uint32_t h : it->second) {
            const float* q = &xyz_[3 * h];
            const double ex = double(p[0]) - q[0], ey = double(p[1]) - q[1], ez = double(p[2]) - q[2];
            const double d2 = ex * ex + ey * ey + ez * ez;
            if (d2 > r2) continue;
            offer({h, static_cast<float>(d2), static_cast<std::uint32_t>(first + i), {p[0], p[1], p[2]}});
          }
        }
  }
  for (auto& [h, heap] : best) out->insert(out->end(), heap.begin(), heap.end());
}

void HoleCollector::merge(const std::vector<Candidate>& c) {
  for (const Candidate& x : c) keep_nearest(best_[x.hole], x, neighbours_);
}

HoleTable HoleCollector::table() const {
  HoleTable t;
  t.radius = radius_;
  t.holes = ids_;
  t.hole_xyz = xyz_;
  // The support: every neighbour of any hole once, ascending.
  std::vector<std::pair<std::uint32_t, const float*>> all;
  for (const auto& heap : best_)
    for (const Candidate& c : heap) all.emplace_back(c.vertex, c.xyz);
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  all.erase(std::unique(all.begin(), all.end(), [](const auto& a, const auto& b) { return a.first == b.first; }), all.end());
  for (const auto& a : all) {
    t.support.push_back(a.first);
    t.support_xyz.insert(t.support_xyz.end(), a.second, a.second + 3);
  }
  t.offsets.push_back(0);
  for (const auto& heap : best_) {
    std::vector<Candidate> h = heap;
    std::sort(h.begin(), h.end(), closer);
    for (const Candidate& c : h)
      t.refs.push_back(static_cast<std::uint32_t>(
          std::lower_bound(t.support.begin(), t.support.end(), c.vertex) - t.support.begin()));
    t.offsets.push_back(static_cast<std::uint32_t>(t.refs.size()));
  }
  return t;
}

}  // namespace dermis

// The candidate grid's build: search boxes listed per cell, ascending.
#include "engine/skin/candidate_grid.hpp"

#include <algorithm>
#include <cmath>

namespace dermis {

std::vector<Box3> expanded_triangle_boxes(Span<const float> xyz, Span<const VertexIndex> triangles, double e) {
  const std::size_t nt = triangles.size() / 3;
  std::vector<Box3> boxes(nt);
  const float ef = static_cast<float>(e);
  for (std::size_t t = 0; t < nt; ++t) boxes[t] = expanded_triangle_box(xyz.data(), triangles.data() + 3 * t, ef);
  return boxes;
}

CandidateGrid CandidateGrid::build(std::vector<Box3> expanded, const std::vector<Box3>& search,
                                   const std::vector<std::uint32_t>& search_offsets, double cells_per_entry) {
  CandidateGrid g;
  g.boxes_ = std::move(expanded);
  const std::size_t nt = g.boxes_.size();
  Box3 all;
  double extent_sum = 0;
  for (const Box3& b : search) {
    all.extend(b);
    extent_sum += std::max({double(b.hi[0]) - b.lo[0], double(b.hi[1]) - b.lo[1], double(b.hi[2]) - b.lo[2]});
  }
  g.all_ = all;
  if (search.empty() || !all.valid()) {
    g.offsets_.assign(2, 0);
    g.all_ = Box3{};
    return g;
  }
  double size[3];
  for (int k = 0; k < 3; ++k) {
    g.origin_[k] = all.lo[k];
    size[k] = std::max(double(all.hi[k]) - all.lo[k], 1e-30);
  }
  // Cell edge: half the mean search-box extent, grown until there are at most cells_per_entry
  // cells per search box (a surface fills few cells of its bounding volume). Measured on a
  // generated 1.1M-vertex scan: half-extent cells and 8 cells per box visit 4x fewer list
  // entries than extent-sized cells and 2 per box, for 40 % more build time.
  double cell = std::max(0.5 * extent_sum / double(search.size()), 1e-30);
  const double max_cells = std::max(1.0, cells_per_entry * double(search.size()));
  for (;;) {
    double cells = 1;
    for (int k = 0; k < 3; ++k) cells *= std::floor(size[k] / cell) + 1;
    if (cells <= max_cells) break;
    cell *= 1.1;
  }
  for (int k = 0; k < 3; ++k) g.dims_[k] = static_cast<int>(std::floor(size[k] / cell)) + 1;
  g.inv_cell_ = 1.0 / cell;
  const std::size_t ncell = std::size_t(g.dims_[0]) * g.dims_[1] * g.dims_[2];
  for (int k = 0; k < 3; ++k) g.qscale_[k] = 65535.0 / size[k];
  // Each search box's corners on the lattice.
  std::vector<std::int16_t> corners(6 * search.size());
  std::vector<TriangleIndex> owner(search.size());
  for (std::size_t t = 0; t < nt; ++t)
    for (std::uint32_t s = search_offsets[t]; s < search_offsets[t + 1]; ++s) {
      for (int k = 0; k < 3; ++k) {
        corners[6 * s + k] = g.lattice(k, search[s].lo[k]);
        corners[6 * s + 3 + k] = g.lattice(k, search[s].hi[k]);
      }
      owner[s] = static_cast<TriangleIndex>(t);
    }
  const auto for_cells = [&](const Box3& b, auto&& fn) {
    int lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::clamp(static_cast<int>(std::floor((double(b.lo[k]) - g.origin_[k]) * g.inv_cell_)), 0, g.dims_[k] - 1);
      hi[k] = std::clamp(static_cast<int>(std::floor((double(b.hi[k]) - g.origin_[k]) * g.inv_cell_)), 0, g.dims_[k] - 1);
    }
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y)
        for (int x = lo[0]; x <= hi[0]; ++x) fn((std::size_t(z) * g.dims_[1] + y) * g.dims_[0] + x);
  };
  g.offsets_.assign(ncell + 1, 0);
  for (const Box3& b : search) for_cells(b, [&](std::size_t c) { ++g.offsets_[c + 1]; });
  for (std::size_t c = 0; c < ncell; ++c) g.offsets_[c + 1] += g.offsets_[c];
  const std::size_t n = g.offsets_[ncell];
  g.stride_ = n;
  g.planes_.resize(6 * n);
  g.owners_.resize(n);
  std::vector<std::uint32_t> fill(g.offsets_.begin(), g.offsets_.end() - 1);
  for (std::size_t s = 0; s < search.size(); ++s)
    for_cells(search[s], [&](std::size_t c) {
      const std::uint32_t at = fill[c]++;
      for (int k = 0; k < 6; ++k) g.planes_[std::size_t(k) * g.stride_ + at] = corners[6 * s + k];
      g.owners_[at] = owner[s];
    });
  return g;
}

std::size_t CandidateGrid::memory_bytes() const {
  return boxes_.size() * sizeof(Box3) + offsets_.size() * 4 + planes_.size() * 2 + owners_.size() * sizeof(TriangleIndex);
}

}  // namespace dermis

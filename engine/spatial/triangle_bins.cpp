// The coarse triangle grid: sized by triangle count over the surface, filled in two passes.
#include "engine/spatial/triangle_bins.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "engine/parallel.hpp"

namespace dermis {

namespace {
Box3 triangle_box(const float* xyz, const VertexIndex* t) {
  Box3 b;
  for (int k = 0; k < 3; ++k) b.extend(xyz + 3 * std::size_t(t[k]));
  return b;
}
}  // namespace

TriangleBins::TriangleBins(Span<const float> xyz, Span<const VertexIndex> triangles, std::size_t per_cell)
    : xyz_(xyz), triangles_(triangles) {
  const std::size_t nt = triangles.size() / 3;
  Box3 all;
  double area = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const VertexIndex* f = triangles.data() + 3 * t;
    all.extend(triangle_box(xyz.data(), f));
    const Vec3 a = load3(xyz.data(), f[0]);
    area += 0.5 * norm(cross(load3(xyz.data(), f[1]) - a, load3(xyz.data(), f[2]) - a));
  }
  if (nt == 0 || !all.valid()) {
    offsets_.assign(2, 0);
    return;
  }
  // Cells about as large as `per_cell` triangles of the mean area cover (the surface crosses
  // few cells of its volume), at most 2^21 of them.
  double cell = std::max(std::sqrt(area * double(per_cell) / double(nt)), 1e-30);
  double extent[3];
  for (int k = 0; k < 3; ++k) {
    origin_[k] = all.lo[k];
    extent[k] = std::max(double(all.hi[k]) - all.lo[k], 0.0);
  }
  constexpr double kMaxCells = double(std::size_t(1) << 21);
  for (;;) {
    double cells = 1;
    for (int k = 0; k < 3; ++k) cells *= std::floor(extent[k] / cell) + 1;
    if (cells <= kMaxCells) break;
    cell *= 1.25;
  }
  for (int k = 0; k < 3; ++k) dims_[k] = static_cast<int>(std::floor(extent[k] / cell)) + 1;
  inv_cell_ = 1.0 / cell;
  const std::size_t ncell = std::size_t(dims_[0]) * dims_[1] * dims_[2];
  // Each triangle's cell range, in parallel; then counted and filled in triangle order, so that
  // every cell lists its triangles ascending.
  std::vector<std::array<std::int32_t, 6>> ranges(nt);
  parallel_for(nt, 16384, [&](const IndexRange& r) {
    for (std::size_t t = r.begin(); t < r.end(); ++t) {
      int lo[3], hi[3];
      cell_range(triangle_box(xyz.data(), triangles.data() + 3 * t), lo, hi);
      ranges[t] = {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]};
    }
  });
  offsets_.assign(ncell + 1, 0);
  const auto for_cells = [&](const std::array<std::int32_t, 6>& c, auto&& fn) {
    for (int z = c[2]; z <= c[5]; ++z)
      for (int y = c[1]; y <= c[4]; ++y)
        for (int x = c[0]; x <= c[3]; ++x) fn((std::size_t(z) * dims_[1] + y) * dims_[0] + x);
  };
  for (const auto& c : ranges) for_cells(c, [&](std::size_t k) { ++offsets_[k + 1]; });
  for (std::size_t k = 0; k < ncell; ++k) offsets_[k + 1] += offsets_[k];
  items_.resize(offsets_[ncell]);
  std::vector<std::uint32_t> fill(offsets_.begin(), offsets_.end() - 1);
  for (std::size_t t = 0; t < nt; ++t)
    for_cells(ranges[t], [&](std::size_t k) { items_[fill[k]++] = static_cast<TriangleIndex>(t); });
}

void TriangleBins::cell_range(const Box3& b, int lo[3], int hi[3]) const {
  for (int k = 0; k < 3; ++k) {
    const double a = std::floor((double(b.lo[k]) - origin_[k]) * inv_cell_);
    const double z = std::floor((double(b.hi[k]) - origin_[k]) * inv_cell_);
    lo[k] = static_cast<int>(std::clamp(a, 0.0, double(dims_[k] - 1)));
    hi[k] = static_cast<int>(std::clamp(z, 0.0, double(dims_[k] - 1)));
  }
}

void TriangleBins::gather(const Box3& query, std::vector<TriangleIndex>* out) const {
  if (!query.valid() || items_.empty()) return;
  int lo[3], hi[3];
  cell_range(query, lo, hi);
  const std::size_t first = out->size();
  std::size_t cells = 0;
  for (int z = lo[2]; z <= hi[2]; ++z)
    for (int y = lo[1]; y <= hi[1]; ++y)
      for (int x = lo[0]; x <= hi[0]; ++x) {
        const std::size_t c = (std::size_t(z) * dims_[1] + y) * dims_[0] + x;
        for (std::uint32_t i = offsets_[c]; i < offsets_[c + 1]; ++i) {
          const TriangleIndex t = items_[i];
          if (boxes_meet(triangle_box(xyz_.data(), triangles_.data() + 3 * std::size_t(t)), query)) out->push_back(t);
        }
        ++cells;
      }
  if (cells > 1) {
    std::sort(out->begin() + static_cast<std::ptrdiff_t>(first), out->end());
    out->erase(std::unique(out->begin() + static_cast<std::ptrdiff_t>(first), out->end()), out->end());
  }
}

}  // namespace dermis

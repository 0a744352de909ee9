// A coarse uniform grid over a mesh's triangles: each triangle listed under the cells its
// bounding box overlaps (about a thousand triangles per cell, about one cell per triangle, 4
// bytes per listing). It answers "which triangles may have their box within r of this box" for
// the per-tile searches of the capture (engine/skin/grid_search.hpp), which build their own fine
// structures for only those triangles: the whole control costs this index and nothing more.
#pragma once

#include <vector>

#include "kernels/types.hpp"

namespace dermis {

class TriangleBins {
 public:
  TriangleBins() = default;
  // `xyz`, `triangles`: the mesh (not copied; it must outlive the bins).
  TriangleBins(Span<const float> xyz, Span<const VertexIndex> triangles, std::size_t triangles_per_cell = 1024);

  // Appends to `out` every triangle whose bounding box meets `query`, ascending, without repeats.
  void gather(const Box3& query, std::vector<TriangleIndex>* out) const;

  std::size_t cell_count() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t entry_count() const { return items_.size(); }
  std::size_t memory_bytes() const { return offsets_.size() * 4 + items_.size() * 4; }

 private:
  void cell_range(const Box3& b, int lo[3], int hi[3]) const;
  Span<const float> xyz_;
  Span<const VertexIndex> triangles_;
  double origin_[3] = {0, 0, 0};
  double inv_cell_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> offsets_;
  std::vector<TriangleIndex> items_;  // ascending within each cell
};

// Whether two boxes meet (closed).
inline bool boxes_meet(const Box3& a, const Box3& b) {
  return a.lo[0] <= b.hi[0] && b.lo[0] <= a.hi[0] && a.lo[1] <= b.hi[1] && b.lo[1] <= a.hi[1] && a.lo[2] <= b.hi[2] &&
         b.lo[2] <= a.hi[2];
}

}  // namespace dermis

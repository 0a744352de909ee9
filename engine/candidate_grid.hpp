// Candidate search for model parameterization (section 4.3.1).
//
// The thesis puts every subject vertex into the bin of each control triangle whose bounding box,
// expanded by e on every side, contains it, then visits the (triangle, vertex) pairs triangle by
// triangle. For one vertex that is: every triangle whose expanded box contains it, in increasing
// triangle order. This grid yields exactly that set in exactly that order: each triangle is
// listed in every cell its expanded box overlaps (lists ascending), and a query tests the exact
// box of each triangle listed in the vertex's cell. Tests check it against the literal bins.
#pragma once

#include <vector>

#include "kernels/types.hpp"

namespace dermis {

class CandidateGrid {
 public:
  // `boxes`: one expanded box per triangle. `cells_per_triangle`: grid resolution target.
  static CandidateGrid build(std::vector<Box3> boxes, double cells_per_triangle = 2.0);

  // Calls fn(triangle) for every triangle whose expanded box contains p, ascending.
  template <class F>
  void for_each_candidate(const float p[3], F&& fn) const {
    if (!all_.contains(p)) return;
    int c[3];
    for (int k = 0; k < 3; ++k) {
      const double x = (double(p[k]) - origin_[k]) * inv_cell_;
      c[k] = x <= 0 ? 0 : (x >= dims_[k] - 1 ? dims_[k] - 1 : static_cast<int>(x));
    }
    const std::size_t cell = (std::size_t(c[2]) * dims_[1] + c[1]) * dims_[0] + c[0];
    for (std::uint32_t i = offsets_[cell], e = offsets_[cell + 1]; i < e; ++i) {
      const TriangleIndex t = items_[i];
      if (boxes_[t].contains(p)) fn(t);
    }
  }

  const Box3& box(TriangleIndex t) const { return boxes_[t]; }
  std::size_t triangle_count() const { return boxes_.size(); }
  std::size_t cell_count() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t entry_count() const { return items_.size(); }
  std::size_t memory_bytes() const;

 private:
  std::vector<Box3> boxes_;
  Box3 all_;
  double origin_[3] = {0, 0, 0};
  double inv_cell_ = 1;
  int dims_[3] = {0, 0, 0};
  std::vector<std::uint32_t> offsets_;
  std::vector<TriangleIndex> items_;
};

// Expanded bounding boxes (each side moved out by e) of the triangles of a mesh.
std::vector<Box3> expanded_triangle_boxes(Span<const float> xyz, Span<const VertexIndex> triangles, double e);

}  // namespace dermis

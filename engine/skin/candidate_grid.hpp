// Candidate search for model parameterization (section 4.3.1).
//
// The thesis puts every subject vertex into the bin of each control triangle whose bounding box,
// expanded by e on every side, contains it, then visits the (triangle, vertex) pairs triangle by
// triangle. For one vertex that is: every triangle whose expanded box contains it, in increasing
// triangle order. This grid yields that sequence minus only pairs that heuristic 2 rejects
// whatever the incumbent (so the chosen mapping is the same):
//   * each triangle has *search boxes* covering the part of its expanded box where u, v, u + v
//     can lie in [alpha, beta] (kernels/mapping.hpp: accepted_region_boxes); each search box is
//     listed in the grid cells it overlaps, lists ascending;
//   * a query visits the list of the vertex's cell and keeps the triangles with a search box
//     containing the vertex and whose full expanded box contains it (the thesis's bin test).
// Tests check the result against the literal bins on real scans.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "kernels/types.hpp"

namespace dermis {

class CandidateGrid {
 public:
  // `expanded`: the expanded box of every triangle (the exact bin test).
  // `search`, `search_offsets`: the search boxes of triangle t are
  // search[search_offsets[t] .. search_offsets[t + 1]) (none: never a candidate).
  // `cells_per_entry`: grid resolution target, in cells per search box.
  static CandidateGrid build(std::vector<Box3> expanded, const std::vector<Box3>& search,
                             const std::vector<std::uint32_t>& search_offsets, double cells_per_entry = 8.0);

  // Calls fn(triangle) for the candidates of p, in ascending triangle order.
  // The cell of p, or cell_count() when p is outside the grid.
  std::size_t cell_of(const float p[3]) const {
    if (!all_.contains(p)) return cell_count();
    int c[3];
    for (int k = 0; k < 3; ++k) {
      const double x = (double(p[k]) - origin_[k]) * inv_cell_;
      c[k] = x <= 0 ? 0 : (x >= dims_[k] - 1 ? dims_[k] - 1 : static_cast<int>(x));
    }
    return (std::size_t(c[2]) * dims_[1] + c[1]) * dims_[0] + c[0];
  }

  // Returns the number of list entries visited.
  template <class F>
  std::size_t for_each_candidate(const float p[3], F&& fn) const {
    const std::size_t cell = cell_of(p);
    if (cell == cell_count()) return 0;
    const std::uint16_t q0 = quantize(0, p[0]), q1 = quantize(1, p[1]), q2 = quantize(2, p[2]);
    TriangleIndex last = kNoTriangle;
    // The lattice test without a branch (about one entry in four passes, unpredictably): the
    // owners of the entries that pass, a block at a time, then the exact tests on those.
    constexpr std::ptrdiff_t kBlock = 64;
    TriangleIndex hit[kBlock];
    for (const Entry *e = entries_.data() + offsets_[cell], *end = entries_.data() + offsets_[cell + 1]; e != end;) {
      const Entry* stop = e + std::min(kBlock, end - e);
      int n = 0;
      for (; e != stop; ++e) {
        hit[n] = e->owner;
        n += int(q0 >= e->lo[0]) & int(q0 <= e->hi[0]) & int(q1 >= e->lo[1]) & int(q1 <= e->hi[1]) & int(q2 >= e->lo[2]) &
             int(q2 <= e->hi[2]);
      }
      for (int i = 0; i < n; ++i) {
        const TriangleIndex t = hit[i];
        if (t == last || !boxes_[t].contains(p)) continue;
        last = t;  // a triangle's search boxes are adjacent in a cell's list
        fn(t);
      }
    }
    return offsets_[cell + 1] - offsets_[cell];
  }

  const Box3& box(TriangleIndex t) const { return boxes_[t]; }
  std::size_t triangle_count() const { return boxes_.size(); }
  std::size_t cell_count() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t entry_count() const { return entries_.size(); }
  std::size_t list_length(std::size_t cell) const { return offsets_[cell + 1] - offsets_[cell]; }
  std::size_t memory_bytes() const;

 private:
  std::vector<Box3> boxes_;
  Box3 all_;
  double origin_[3] = {0, 0, 0};
  double inv_cell_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> offsets_;
  // A search box as listed in a cell: its corners on the grid's 16-bit lattice (quantize, which
  // is monotone, so a point inside the box is inside the lattice box: the test keeps every
  // candidate the float test keeps, and the few more fail heuristic 2 as the others outside do),
  // inline so that a query reads its cell's list in sequence.
  struct Entry {
    std::uint16_t lo[3], hi[3];
    TriangleIndex owner;
  };
  std::uint16_t quantize(int k, float x) const {
    const double q = (double(x) - origin_[k]) * qscale_[k];
    return static_cast<std::uint16_t>(!(q > 0) ? 0.0 : q >= 65535.0 ? 65535.0 : std::floor(q));
  }
  double qscale_[3] = {0, 0, 0};
  std::vector<Entry> entries_;  // per cell, ascending search-box ids (so triangles ascending)
};

// The expanded bounding box (each side moved out by e, in float) of one triangle.
inline Box3 expanded_triangle_box(const float* xyz, const VertexIndex* tri, float e) {
  Box3 b;
  for (int k = 0; k < 3; ++k) b.extend(xyz + 3 * std::size_t(tri[k]));
  for (int k = 0; k < 3; ++k) {
    b.lo[k] -= e;
    b.hi[k] += e;
  }
  return b;
}

// Expanded bounding boxes (each side moved out by e) of the triangles of a mesh.
std::vector<Box3> expanded_triangle_boxes(Span<const float> xyz, Span<const VertexIndex> triangles, double e);

}  // namespace dermis

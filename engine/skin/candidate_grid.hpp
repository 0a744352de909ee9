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

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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
    const std::uint32_t begin = offsets_[cell], end = offsets_[cell + 1];
    const std::int16_t q[3] = {lattice(0, p[0]), lattice(1, p[1]), lattice(2, p[2])};
    TriangleIndex last = kNoTriangle;
    const auto visit = [&](std::uint32_t i) {
      const TriangleIndex t = owners_[i];
      if (t == last || !boxes_[t].contains(p)) return;
      last = t;  // a triangle's search boxes are adjacent in a cell's list
      fn(t);
    };
    std::uint32_t i = begin;
#if defined(__SSE2__)
    // The lattice test eight entries at a time (about one entry in four passes,
    // unpredictably): a mask of the entries whose box holds q, then the exact tests on those,
    // in list order.
    const __m128i q0 = _mm_set1_epi16(q[0]), q1 = _mm_set1_epi16(q[1]), q2 = _mm_set1_epi16(q[2]);
    const auto plane = [&](int k, std::uint32_t at) {
      return _mm_loadu_si128(reinterpret_cast<const __m128i*>(planes_.data() + std::size_t(k) * stride_ + at));
    };
    for (; i + 8 <= end; i += 8) {
      __m128i out = _mm_or_si128(_mm_cmpgt_epi16(plane(0, i), q0), _mm_cmpgt_epi16(q0, plane(3, i)));
      out = _mm_or_si128(out, _mm_or_si128(_mm_cmpgt_epi16(plane(1, i), q1), _mm_cmpgt_epi16(q1, plane(4, i))));
      out = _mm_or_si128(out, _mm_or_si128(_mm_cmpgt_epi16(plane(2, i), q2), _mm_cmpgt_epi16(q2, plane(5, i))));
      unsigned pass = ~static_cast<unsigned>(_mm_movemask_epi8(out)) & 0x5555u;  // one bit per entry
      while (pass) {
        visit(i + (static_cast<unsigned>(__builtin_ctz(pass)) >> 1));
        pass &= pass - 1;
      }
    }
#endif
    // The rest (every entry without SSE2) one at a time.
    for (; i < end; ++i) {
      bool in = true;
      for (int k = 0; k < 3; ++k) in &= planes_[std::size_t(k) * stride_ + i] <= q[k] && q[k] <= planes_[std::size_t(k + 3) * stride_ + i];
      if (in) visit(i);
    }
    return end - begin;
  }

  const Box3& box(TriangleIndex t) const { return boxes_[t]; }
  std::size_t triangle_count() const { return boxes_.size(); }
  std::size_t cell_count() const { return offsets_.empty() ? 0 : offsets_.size() - 1; }
  std::size_t entry_count() const { return owners_.size(); }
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
  // stored as six planes (lo x, y, z, hi x, y, z; each `stride_` long, biased to signed so that
  // SSE2's signed compares order them) beside the owners, so that a query reads its cell's
  // list in sequence, eight entries a load.
  std::uint16_t quantize(int k, float x) const {
    const double q = (double(x) - origin_[k]) * qscale_[k];
    return static_cast<std::uint16_t>(!(q > 0) ? 0.0 : q >= 65535.0 ? 65535.0 : std::floor(q));
  }
  std::int16_t lattice(int k, float x) const { return static_cast<std::int16_t>(int(quantize(k, x)) - 32768); }
  double qscale_[3] = {0, 0, 0};
  std::size_t stride_ = 0;              // the entry count
  std::vector<std::int16_t> planes_;    // 6 x stride_
  std::vector<TriangleIndex> owners_;   // per cell, ascending search-box ids (so triangles ascending)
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

// A procedural scan-like surface for demos and derived benchmarks: an open height field
// shaped like a face (a dome, a nose ridge, eye sockets) with fine "skin" detail (two sine
// octaves and hashed noise), triangulated on a regular grid in row-major order.
#pragma once

#include <string>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

// The surface's grid: rows of `cols` vertices, and between consecutive rows 2 (cols - 1)
// triangles, so that it can be written a band of rows at a time (dermis generate streams).
struct ScanLikeGrid {
  std::size_t cols = 2, rows = 2;
  std::uint32_t seed = 1;
  std::size_t vertices() const { return cols * rows; }
  std::size_t triangles() const { return 2 * (cols - 1) * (rows - 1); }
  // The vertices of rows [j0, j1): 3 (j1 - j0) cols floats.
  void vertex_rows(std::size_t j0, std::size_t j1, float* out) const;
  // The triangles between row j and j + 1 for j in [j0, j1), j1 <= rows - 1: 6 (j1 - j0)(cols - 1) indices.
  void triangle_rows(std::size_t j0, std::size_t j1, VertexIndex* out) const;
};
ScanLikeGrid scan_like_grid(std::size_t target_triangles, std::uint32_t seed = 1);

// Writes the surface as a binary PLY a band of rows at a time, each band computed in parallel:
// memory for one band (about 1M vertices), whatever the size.
void write_scan_like_ply(const std::string& path, const ScanLikeGrid& grid, const std::string& comment);

// The whole surface in memory (the same vertices and triangles, in the same order).
TriangleMesh generate_scan_like(std::size_t target_triangles, std::uint32_t seed = 1);

}  // namespace dermis

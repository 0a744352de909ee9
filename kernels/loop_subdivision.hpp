// Loop subdivision (C. Loop, "Smooth Subdivision Surfaces Based on Triangles", 1987), the scheme
// the thesis uses (sections 3.3.1 and 4.3.2).
//
// Variant, stated exactly:
//   * interior edge (two incident faces, ends a, b, opposite c, d): 3/8 (a + b) + 1/8 (c + d);
//   * boundary or non-manifold edge (one, or three and more, incident faces): (a + b) / 2;
//   * interior vertex of valence n: (1 - n beta) v + beta * sum(neighbours), with Loop's
//     beta = (1/n) (5/8 - (3/8 + 1/4 cos(2 pi / n))^2);
//   * vertex on exactly two boundary/non-manifold edges (ends b1, b2): 3/4 v + 1/8 (b1 + b2);
//   * vertex on one or more than two such edges (a corner), and unreferenced vertices: unchanged.
// Connectivity: old vertices keep their indices; the vertex of edge k (edges numbered in
// increasing (min, max) index order) is vertex_count + k; triangle t = (a, b, c) becomes four
// triangles 4t..4t+3 = (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca). The result depends only
// on the input face list, so two controls with identical face lists subdivide to identical ones.
#pragma once

#include <vector>

#include "kernels/parallel.hpp"
#include "kernels/types.hpp"

namespace dermis {

struct TriangleMesh {
  Buffer<float> xyz;              // 3 floats per vertex
  Buffer<VertexIndex> triangles;  // 3 indices per triangle
  std::size_t vertex_count() const { return xyz.size() / 3; }
  std::size_t triangle_count() const { return triangles.size() / 3; }
};

// Unique undirected edges of a triangle list, sorted by (min, max), with incidence counts.
struct EdgeTable {
  Buffer<std::uint64_t> keys;   // (min << 32) | max, ascending
  Buffer<std::uint32_t> faces;  // incident face count per edge
  Buffer<std::uint32_t> of_corner;  // edge id of each triangle corner's edge: 3 per triangle, edge (i, i+1)
  // The first two corners of each edge, ascending (2 per edge; kNoCorner when it has one).
  static constexpr std::uint32_t kNoCorner = 0xffffffffu;
  Buffer<std::uint32_t> corners;
  // The ends of edge e: smaller, larger.
  VertexIndex low(std::size_t e) const { return static_cast<VertexIndex>(keys[e] >> 32); }
  VertexIndex high(std::size_t e) const { return static_cast<VertexIndex>(keys[e] & 0xffffffffu); }
};
// `pf` may sort the buckets and write the table in parallel (same result for any split).
EdgeTable build_edge_table(Span<const VertexIndex> triangles, const ParallelFor& pf = serial_for);

// The edge table of loop_subdivide(mesh) derived from mesh's own (`edges` = build_edge_table of
// mesh.triangles) in linear time, without sorting: the same table build_edge_table would return
// for the subdivided triangles. It needs a clean mesh: no triangle repeats a vertex, no edge has
// more than two faces, and no two triangles share all three vertices; false (and `fine` left
// empty) otherwise, and the caller builds the table from the subdivided triangles.
bool subdivided_edge_table(const TriangleMesh& mesh, const EdgeTable& edges, EdgeTable* fine,
                           const ParallelFor& pf = serial_for);

// One level of Loop subdivision. Indices must be < the vertex count (the caller validates).
// `pf` may run the per-edge, per-vertex and per-triangle rules in parallel: each writes its own
// outputs and every sum keeps its order, so the result is the same bits for any split.
TriangleMesh loop_subdivide(const TriangleMesh& mesh, const ParallelFor& pf = serial_for);
// The same with the mesh's edge table given (build_edge_table of mesh.triangles).
TriangleMesh loop_subdivide(const TriangleMesh& mesh, const EdgeTable& edges, const ParallelFor& pf = serial_for);

// `levels` levels of Loop subdivision (0 returns a copy).
TriangleMesh loop_subdivide(const TriangleMesh& mesh, int levels, const ParallelFor& pf = serial_for);

}  // namespace dermis

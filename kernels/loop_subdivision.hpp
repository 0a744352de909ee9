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

#include <cmath>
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

// Each vertex's edges in the order loop_subdivide sums them (edge order): the edges where it is
// the larger end (hi_edges[hi_start[v] .. hi_start[v + 1]), ascending), then those where it is
// the smaller one (lo_start[v] .. lo_start[v + 1], a run of the table).
struct VertexEdges {
  Buffer<std::uint32_t> hi_start, lo_start, hi_edges;
};
VertexEdges vertex_edges(const EdgeTable& edges, std::size_t vertex_count);

// The point of edge e and the new position of vertex v, as loop_subdivide computes them (the same
// bits): `X` the positions, `T` the triangles of the mesh the tables were built from.
inline Vec3 loop_edge_point(const float* X, const VertexIndex* T, const EdgeTable& edges, std::size_t e) {
  const Vec3 pa = load3(X, edges.low(e));
  const Vec3 pb = load3(X, edges.high(e));
  if (edges.faces[e] != 2) return (pa + pb) * 0.5;
  // An interior edge's opposite vertices, summed in corner order (its two corners, ascending).
  Vec3 opposite;
  for (int k = 0; k < 2; ++k) {
    const std::uint32_t c = edges.corners[2 * e + k];
    const std::size_t t = c / 3;
    opposite += load3(X, T[3 * t + (c - 3 * t + 2) % 3]);
  }
  return (pa + pb) * 0.375 + opposite * 0.125;
}
// Neighbour sums over all edges, boundary-neighbour sums over crease edges, in edge order.
inline Vec3 loop_vertex_point(const float* X, const EdgeTable& edges, const VertexEdges& ve, std::size_t i) {
  Vec3 ring, crease_ring;
  std::uint32_t valence = 0, crease_count = 0;
  const auto add = [&](std::uint32_t e, VertexIndex other) {
    const Vec3 q = load3(X, other);
    ring += q;
    ++valence;
    if (edges.faces[e] != 2) {
      crease_ring += q;
      ++crease_count;
    }
  };
  for (std::uint32_t k = ve.hi_start[i]; k < ve.hi_start[i + 1]; ++k) add(ve.hi_edges[k], edges.low(ve.hi_edges[k]));
  for (std::uint32_t e = ve.lo_start[i]; e < ve.lo_start[i + 1]; ++e) add(e, edges.high(e));
  const Vec3 p = load3(X, i);
  Vec3 q = p;
  if (crease_count == 0 && valence > 0) {
    const double n = valence;
    const double c = 0.375 + 0.25 * std::cos(2.0 * M_PI / n);
    const double beta = (0.625 - c * c) / n;
    q = p * (1.0 - n * beta) + ring * beta;
  } else if (crease_count == 2) {
    q = p * 0.75 + crease_ring * 0.125;
  }
  return q;
}

// One level of Loop subdivision. Indices must be < the vertex count (the caller validates).
// `pf` may run the per-edge, per-vertex and per-triangle rules in parallel: each writes its own
// outputs and every sum keeps its order, so the result is the same bits for any split.
TriangleMesh loop_subdivide(const TriangleMesh& mesh, const ParallelFor& pf = serial_for);
// The same with the mesh's edge table given (build_edge_table of mesh.triangles).
TriangleMesh loop_subdivide(const TriangleMesh& mesh, const EdgeTable& edges, const ParallelFor& pf = serial_for);

// `levels` levels of Loop subdivision (0 returns a copy).
TriangleMesh loop_subdivide(const TriangleMesh& mesh, int levels, const ParallelFor& pf = serial_for);

}  // namespace dermis

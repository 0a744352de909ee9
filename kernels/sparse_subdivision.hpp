// The last level of a Loop subdivision, with its vertex normals, evaluated only at the triangles
// asked for: what a rebuild on a control far denser than its scan reads (a face hierarchy's high
// level subdivided twice has 33 triangles per scan vertex on the bench face, and its records name
// 3 % of them). The same bits as loop_subdivide followed by vertex_normals over the whole mesh.
#pragma once

#include "kernels/loop_subdivision.hpp"
#include "kernels/normals.hpp"

namespace dermis {

// The mesh `levels` - 1 levels of Loop subdivision above `base` (base itself for 1) and its edge
// table, derived level by level as loop_subdivide derives them.
void subdivide_keeping_edges(const TriangleMesh& base, int levels, TriangleMesh* mesh, EdgeTable* edges,
                             const ParallelFor& pf = serial_for);

struct SparseLevel {
  // Fine triangle j of `wanted` has corners triangles[3j .. 3j + 2], indices into xyz and
  // normals, which hold those corners only (as many as the wanted triangles use).
  Buffer<float> xyz, normals;
  Buffer<VertexIndex> triangles;
};

// One more level of Loop subdivision of `coarse` (edge table `edges`), at the fine triangles
// `wanted` only (ascending, distinct, each < 4 x coarse triangles; numbered as loop_subdivide
// numbers them), with the normals vertex_normals(weighting) would give their corners on the whole
// subdivided mesh. False when the mesh has an edge of more than two faces or a triangle that
// repeats a vertex (the caller subdivides it whole).
bool subdivide_sparse(const TriangleMesh& coarse, const EdgeTable& edges, Span<const std::uint32_t> wanted,
                      NormalWeighting weighting, SparseLevel* out, const ParallelFor& pf = serial_for);

}  // namespace dermis

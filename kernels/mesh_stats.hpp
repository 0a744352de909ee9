// Soundness figures of a triangle mesh. Scans are allowed to have every one of these.
#pragma once

#include "kernels/types.hpp"

namespace dermis {

struct MeshStats {
  std::size_t vertices = 0;
  std::size_t triangles = 0;
  std::size_t degenerate_triangles = 0;  // repeated index or zero area
  std::size_t duplicate_vertices = 0;    // vertices at exactly the position of an earlier one
  std::size_t unreferenced_vertices = 0;
  std::size_t boundary_edges = 0;        // edges with one incident face
  std::size_t non_manifold_edges = 0;    // edges with three or more incident faces
  double bbox_diagonal = 0;
  double mean_edge_length = 0;
};

// Indices must be < vertex count (the caller validates).
MeshStats mesh_stats(Span<const float> xyz, Span<const VertexIndex> triangles);

// Mean length of the triangle edges (each triangle's three edges, shared edges counted twice).
double mean_edge_length(Span<const float> xyz, Span<const VertexIndex> triangles);

// Folds: pairs of triangles sharing an edge (with opposite orientation along it, as a
// consistently oriented surface has) whose normals are more than `degrees` apart (90: folded
// over; 60: a sharp crease, such as a crumpled patch). Pairs with a zero-area triangle are not
// counted.
std::size_t count_folds(Span<const float> xyz, Span<const VertexIndex> triangles, double degrees = 90);

}  // namespace dermis

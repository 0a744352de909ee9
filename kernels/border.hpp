// Border extension of a control model (thesis 4.3.1, "Model Parameterization in Practice":
// "the control model can be constructed such that its borders extend beyond those of the
// subject model to ensure proper detection").
//
// Every boundary edge (a -> b, oriented as in its one face) gets a strip of two triangles
// (b, a, a'), (b, a', b') whose outer vertices are the boundary vertices moved by `width` times
// the mean length of their boundary edges along the average outward edge normal
// (cross(b - a, n_face), in the plane of the face). Vertices keep their indices; the new ones
// are appended in increasing original-index order, so the result depends on the input only.
#pragma once

#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct BorderExtension {
  std::size_t boundary_edges = 0;
  std::size_t added_vertices = 0;
  std::size_t added_triangles = 0;
  // For each added vertex (index original_vertices + k): the boundary vertex of the input mesh
  // its spoke starts from, and its ring (1 = next to the input's boundary). A caller may move a
  // spoke's vertices (onto a surface, say) without changing the structure.
  std::vector<VertexIndex> root;
  std::vector<std::uint8_t> ring;
};

// Returns the extended mesh; `rings` strips are added, each `width` edge lengths wide.
TriangleMesh extend_border(const TriangleMesh& mesh, double width, int rings = 1, BorderExtension* report = nullptr);

}  // namespace dermis

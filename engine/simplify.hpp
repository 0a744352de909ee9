// `dermis simplify`: a control model from a scan with meshoptimizer's edge-collapse simplifier
// (quadric error), after welding vertices at identical positions so seams do not block it.
// If the collapses stop above the target (topology locks them), meshopt_simplifySloppy finishes.
#pragma once

#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct SimplifyReport {
  std::size_t input_triangles = 0, output_triangles = 0, output_vertices = 0;
  double relative_error = 0;  // meshoptimizer's error estimate, relative to the mesh extent
  bool sloppy = false;
};

TriangleMesh simplify_mesh(const TriangleMesh& mesh, std::size_t target_triangles, SimplifyReport* report = nullptr);

}  // namespace dermis

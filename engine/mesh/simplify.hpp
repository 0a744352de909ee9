// `dermis simplify`: a control model from a scan with meshoptimizer's edge-collapse simplifier
// (quadric error), after welding vertices at identical positions so seams do not block it.
// If the collapses stop above the target (topology locks them), meshopt_simplifySloppy finishes.
// The target counts the triangles the border extension adds (the result has at most that many
// when the collapses can reach it); a target at or above the input's triangle count copies the
// (welded) input, to which the extension then adds its border.
#pragma once

#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct SimplifySettings {
  std::size_t target_triangles = 0;  // of the result, border extension included
  // Border extension (kernels/border.hpp) after simplification, in mean boundary-edge lengths;
  // 0 disables it. The thesis advises controls whose borders extend beyond the scan's (4.3.1).
  double border_width = 1.0;
};

struct SimplifyReport {
  std::size_t input_triangles = 0, output_triangles = 0, output_vertices = 0;
  double relative_error = 0;  // meshoptimizer's error estimate, relative to the mesh extent
  bool sloppy = false;
  bool copied = false;  // the target is at or above the input's count: nothing collapsed
  std::size_t boundary_edges = 0, border_triangles = 0;  // of the simplified mesh; added by the extension
};

TriangleMesh simplify_mesh(const TriangleMesh& mesh, const SimplifySettings& settings, SimplifyReport* report = nullptr);

}  // namespace dermis

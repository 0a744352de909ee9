// The control model as the engine uses it: the control as given and Loop-subdivided, with unit
// vertex normals, the fingerprint of its structure, its size figures, and the per-triangle
// mapping data of the subdivided mesh (kernels/mapping.hpp).
#pragma once

#include <string>
#include <vector>

#include "formats/skin.hpp"
#include "kernels/loop_subdivision.hpp"
#include "kernels/mapping.hpp"
#include "kernels/normals.hpp"

namespace dermis {

class SurfaceQuery;  // engine/spatial/surface_query.hpp

struct Control {
  TriangleMesh base;           // as given, before subdivision (the nearest fallback's index)
  TriangleMesh mesh;           // after subdivision
  Buffer<float> normals;  // unit vertex normals, 3 per vertex
  ControlFingerprint fingerprint;
  double diagonal = 0;
  double size = 0;            // sqrt of the surface area (rotation-invariant length)
  double mean_edge = 0;       // after subdivision
  double base_mean_edge = 0;  // of the control as given, before subdivision
  NormalWeighting weighting = NormalWeighting::kEqual;
  int levels = 0;
  // A closest-point query over a mesh equal to `base` that the caller already has (it must
  // outlive the control's mappers); null: the nearest fallback builds its own.
  const SurfaceQuery* base_query = nullptr;
};

ControlFingerprint fingerprint_of(const TriangleMesh& m);

// Subdivides `base` `levels` times (Loop) and computes normals and fingerprint.
Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting);

// The mapping data (kernels/mapping.hpp) of triangle t of the subdivided control, and of all of
// them in triangle order (in parallel).
MappingTriangle mapping_triangle(const Control& control, TriangleIndex t);
std::vector<MappingTriangle> mapping_triangles(const Control& control);

}  // namespace dermis

// Vertex normals of a triangle mesh.
#pragma once

#include "kernels/parallel.hpp"
#include "kernels/types.hpp"

namespace dermis {

enum class NormalWeighting : std::uint8_t {
  // Thesis default (section 4.2): the equal-weight average of the unit normals of the
  // faces adjacent to a vertex, renormalized.
  kEqual = 0,
  // Unit face normals weighted by the corner angle at the vertex (Thürmer & Wüthrich 1998).
  kAngle = 1,
};

const char* to_string(NormalWeighting w);

// Unit normal of triangle (a, b, c), counter-clockwise front; zero for a degenerate triangle.
Vec3 face_normal(const Vec3& a, const Vec3& b, const Vec3& c);
// The angle at p of triangle (p, q, r), in radians (the angle weighting's weight).
double corner_angle(const Vec3& p, const Vec3& q, const Vec3& r);

// Writes one unit normal per vertex into `normals` (3 * vertex_count floats).
// `xyz`: 3 * vertex_count floats; `triangles`: 3 * triangle_count indices, each < vertex_count
// (the caller validates). Degenerate faces contribute nothing; a vertex with no non-degenerate
// adjacent face, or whose face normals cancel (|sum| <= 1e-6 of their count), gets the zero
// vector, which the mapping treats as unusable. `pf` may run the per-face and per-vertex work in
// parallel; the sums are taken in triangle order whatever it does, so the result is the same.
void vertex_normals(Span<const float> xyz, Span<const VertexIndex> triangles, NormalWeighting weighting,
                    Span<float> normals, const ParallelFor& pf = serial_for);

}  // namespace dermis

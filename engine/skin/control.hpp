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
#include "kernels/ranked_bits.hpp"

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
  // A sparse control: `mesh` holds the named subdivided triangles only (mesh triangle j is
  // subdivided triangle named[j]) and their corners, `normals` theirs; diagonal is 0.
  RankedBits named;  // one bit per subdivided triangle; mesh triangle named.rank(t) is triangle t
  bool sparse() const { return !named.words.empty(); }
};

// The structure of a mesh: its counts and the FNV-1a 64 hash of its face list with the vertices
// renumbered by first use (skin format 1.1, .detail files), so the same triangles with their
// corners in order match whatever the vertex numbering: a control read back from any format
// (STL keeps no vertex list) has the fingerprint it was written with.
ControlFingerprint fingerprint_of(const TriangleMesh& m);
// The hash of skin format 1.0: the face list as it is numbered.
std::uint64_t face_hash_as_listed(const TriangleMesh& m);
// Whether a mesh (of fingerprint `fingerprint`) is the structure a skin of minor version
// `skin_minor` (or a .detail file, minor 1) recorded.
bool same_structure(const ControlFingerprint& recorded, std::uint16_t skin_minor, const TriangleMesh& mesh,
                    const ControlFingerprint& fingerprint);

// Subdivides `base` `levels` times (Loop) and computes normals and fingerprint: the subdivided
// counts, and fingerprint_of(base)'s hash with the level count hashed after it (levels > 0), the
// subdivided structure being a function of those two. Without `statistics`, mean_edge and size
// (a pass over every subdivided triangle, which a rebuild needs only to scale offsets) stay 0.
// With `named` (subdivided triangles, ascending, distinct) and levels > 0, the control may come
// out sparse: the last level evaluated at those triangles only (kernels/sparse_subdivision.hpp),
// for a rebuild whose records name few of a dense control's triangles. Not with `statistics`.
Control prepare_control(const TriangleMesh& base, int levels, NormalWeighting weighting, bool statistics = true,
                        Span<const std::uint32_t> named = {});

// The records rebuilt on the control (reconstruct_points; through the named triangles of a
// sparse control, where a record naming another triangle is an InputError naming `source`).
void reconstruct_records(const Control& control, Span<const MappingRecord> records, Direction direction, Span<float> out,
                         double d_scale, const std::string& source);

// The mapping data (kernels/mapping.hpp) of triangle t of the subdivided control, and of all of
// them in triangle order (in parallel).
MappingTriangle mapping_triangle(const Control& control, TriangleIndex t);
std::vector<MappingTriangle> mapping_triangles(const Control& control);

}  // namespace dermis

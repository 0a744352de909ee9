// Wavefront OBJ reader: `v x y z [w]` (w ignored), `vt`/`vn` ignored, faces `f` with v, v/vt,
// v//vn and v/vt/vn forms, negative (relative) indices, polygons fan-triangulated; other
// statements (o, g, s, usemtl, mtllib, l, p) are skipped. Errors name the line.
#pragma once

#include "formats/byte_source.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh read_obj(ByteSource source);
void write_obj(const std::string& path, const TriangleMesh& mesh);

}  // namespace dermis

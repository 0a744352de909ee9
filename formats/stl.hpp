// STL reader, ascii and binary. Binary is recognized by size: 84 + 50 * n bytes for the n
// triangles its header declares; otherwise a file starting with "solid" is parsed as ascii, and
// anything else is an error. Facets carry their own corners: vertices at exactly equal
// positions are welded (first occurrence order), so the mesh has shared connectivity.
#pragma once

#include <string>

#include "formats/byte_source.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh read_stl(ByteSource source);

// Binary little-endian STL: an 80-byte header, the count, each triangle's unit normal and
// corners in order. STL has no vertex list: reading welds equal positions, so the triangles
// come back in their order with their corners, the vertices renumbered by first use.
void write_stl(const std::string& path, const TriangleMesh& mesh);

}  // namespace dermis

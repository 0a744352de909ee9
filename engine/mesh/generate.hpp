// A procedural scan-like surface for demos and derived benchmarks: an open height field
// shaped like a face (a dome, a nose ridge, eye sockets) with fine "skin" detail (two sine
// octaves and hashed noise), triangulated on a regular grid in row-major order.
#pragma once

#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh generate_scan_like(std::size_t target_triangles, std::uint32_t seed = 1);

}  // namespace dermis

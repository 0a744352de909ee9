// The order-keeping triangle codec (TRIS indices mode 4): triangles in the file's order, each
// with its corners in the file's order, every index exact, for files whose triangle order is
// their own (marching cubes' slices and rows, a stitched or merged scan), where meshoptimizer's
// codecs, built for vertex-cache orders, pay 3 bytes a triangle (the dragon's 6.18 bytes per
// vertex).
//
// Each triangle is coded from one of its corners (the rotation, coded per triangle), then corner
// by corner: as one of a short list of candidates the triangles before it predict (for the first
// corner the previous triangle's corners; for the second the first's neighbours, first those
// across an edge no triangle has yet closed from this side; for the third the vertices that close
// such an edge of the first two), else as a vertex used for the first time (its number's change
// from the previous first use), else as a corner of an earlier triangle (how far back, which
// corner). Every decision goes through an adaptive binary range coder (formats/range_coder.hpp)
// in its own context.
//
// Stream: u32 range R (every index below it; R <= 8 n + 2^20 for n triangles), then the range
// coder's bytes. Decoding holds 4 bytes per vertex of the range and at most 64 per vertex used.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "kernels/types.hpp"

namespace dermis {

// The 3 n indices (below 2^31) in order; false when their range is beyond what the stream allows.
bool encode_ordered_triangles(Span<const VertexIndex> indices, std::vector<unsigned char>* out);

// n triangles from `size` bytes; false with *error (and *error_at, the byte at fault: the
// stream's start, or about where the range coder was reading) on a stream that is not one.
bool decode_ordered_triangles(const unsigned char* data, std::size_t size, std::size_t n, std::vector<VertexIndex>* indices,
                              std::string* error, std::size_t* error_at);

}  // namespace dermis

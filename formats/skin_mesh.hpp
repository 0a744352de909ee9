// A `--tolerance --reorder` skin's scan as one Draco mesh (skin 2.1, record encoding 4, one
// MESH chunk): the scan's vertices quantized on a cube grid whose corner error is the tolerance,
// its triangles through Draco's Edgebreaker, in the order Draco's decoder gives them. The
// records are not stored: the decoder maps each vertex onto the control it was captured on
// (whose positions the chunk carries) by a walk from the previous vertex's triangle
// (engine/skin/mesh_records.hpp); the few vertices a walk would map elsewhere are escapes.
#pragma once

#include <cstdint>
#include <vector>

#include "formats/skin.hpp"

namespace dermis {

// A mesh through Draco and back.
struct DracoRoundTrip {
  std::vector<unsigned char> bytes;           // the Draco buffer
  std::vector<std::uint32_t> input_of_point;  // decoded point -> input vertex
  std::vector<VertexIndex> faces;             // decoded faces (3 each), in decoded points
  std::vector<float> xyz;                     // decoded positions, 3 per point
};
// Encodes `triangles` over `xyz` with Edgebreaker (Draco speed 0, its smallest), positions on the grid of
// `step` from `origin` (the cube grid: every position moves by at most step * sqrt(3) / 2), and
// decodes the buffer back. False (nothing promised in *out) when Draco refuses the mesh or its
// decoding does not give every vertex and every triangle, with the same corners in the same
// cyclic order, back.
bool draco_round_trip(Span<const float> xyz, Span<const VertexIndex> triangles, double step, const float origin[3],
                      DracoRoundTrip* out);

// The MESH chunk. `control_xyz`: the capture control's positions before subdivision; `links`:
// (decoded point, earlier decoded point) pairs, ascending, for points that are the same scan
// vertex (Draco splits a non-manifold vertex); the other points are the scan's vertices in
// order.
EncodedChunk encode_mesh_chunk(std::uint64_t vertices, Span<const float> control_xyz, const std::vector<unsigned char>& draco,
                               const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links,
                               const std::vector<MeshEscape>& escapes, int zstd_level, bool control_reference = false);

// How a MESH chunk's positions were coded: coordinates as near values (match classes) and as
// lattice values (2.4), and the lattice tables' values (0: none written).
struct PositionCoding {
  std::size_t matched = 0, on_lattice = 0, lattice_values = 0;
  bool range_coded_classes = false;  // 2.4: the classes range-coded (else zstd's planes)
};
// The MESH chunk of skin 2.2 (record encoding 5): the capture control; the triangles through
// meshoptimizer's codec in their order (`draco` null: the file's order kept) or the Draco buffer
// of their connectivity (positions 0) with its `links`; `q`, the vertices' exact positions
// (ordered_bits, 3 per vertex, in the skin's order) coded through `triangles` (in the skin's
// numbering, formats/skin_positions.hpp): exact (ordered_bits), or with `grid_origin` (3 floats,
// then the first 12 bytes of the bit lengths' section) steps of the header's grid; the escapes.
// The positions are coded with and without lattice values and match classes (skin 2.4 and 2.3,
// formats/skin_positions.hpp), where they can hit, and the smallest kept: *coded says how many
// coordinates each took.
// `control_reference` (either chunk; skin 2.4): the capture control section holds only its
// vertex count and capture_control_hash(control_xyz); a decoder takes the positions from the
// control it is given (formats/skin.hpp, "2.4").
EncodedChunk encode_positions_chunk(Span<const float> control_xyz, Span<const VertexIndex> triangles, const std::vector<unsigned char>* draco,
                                    const std::vector<std::pair<std::uint32_t, std::uint32_t>>& links, Span<const std::int64_t> q,
                                    const float* grid_origin, const std::vector<MeshEscape>& escapes, int zstd_level, PositionCoding* coded,
                                    bool control_reference = false);

}  // namespace dermis

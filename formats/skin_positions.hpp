// A scan's vertex positions as integers (binary32 bits in a monotone order, or grid steps),
// coded against the positions before them through the scan's own triangles: each vertex is
// predicted by the mean of the parallelograms its triangles complete with earlier vertices
// (Touma-Gotsman), else by the mean of its earlier neighbours, else by the vertex before it.
// The residuals go out as a bit length per coordinate (one byte, three planes: they compress)
// and the bits below each residual's leading one (which do not). Any vertex order codes; a
// coherent one codes smaller. Used by skin 2.2 (formats/skin.hpp, record encoding 5).
//
// With `matches` (skin 2.3): a coordinate may instead equal one of the values the vertices near
// it hold on the same axis, coded by its rank. A scan made by marching cubes (VRIP, Poisson)
// puts each vertex on an edge of a voxel lattice, so two of its three coordinates are lattice
// values its neighbours share bit for bit; its residuals cannot know that. The near values on
// an axis: the distinct values of the vertices before it in its triangles, then the other
// distinct values of the vertices before it in theirs, each group ranked by distance to the
// prediction, then by value; at most 64 near vertices, as met (the vertex's triangles in
// triangle order, corners in order, then each first-ring vertex's likewise). Class
// kMatchClass + j is the j-th (j < kMatchCandidates), no residual bits.
//
// With `lattice` (skin 2.4): before the near values, a coordinate may be one of its axis's
// lattice values, coded by its rank among them by distance to the prediction (class
// kLatticeClass + j, j < kLatticeCandidates, no bits). A lattice value is one that at least
// kLatticeMinCount vertices hold on that axis: a marching-cubes scan's voxel planes (the
// dragon: about 600 values an axis, held by 1.4 of its 3 coordinates a vertex), which the near
// values miss wherever a vertex's lattice coordinate is new to its neighbours (one voxel on).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "kernels/types.hpp"

namespace dermis {

// A binary32's bits as an integer in the order of the values (-0 below +0), and back.
std::int64_t ordered_bits(float f);
float from_ordered_bits(std::int64_t q);  // q in [-2^31, 2^31)

struct PositionStreams {
  std::vector<unsigned char> classes;  // 3 planes of `vertices` bytes: x, y, z
  std::vector<unsigned char> bits;     // the residuals' low bits, least significant first
  std::size_t matched = 0;             // coordinates coded as a near vertex's value
  std::size_t on_lattice = 0;          // coordinates coded as a lattice value
};
constexpr unsigned kMatchClass = 64, kMatchCandidates = 16;
constexpr unsigned kLatticeClass = 96, kLatticeCandidates = 8;
constexpr std::size_t kLatticeMinCount = 50;

// Each axis's lattice values, ascending.
struct LatticeTables {
  std::vector<std::int64_t> axis[3];
  bool empty() const { return axis[0].empty() && axis[1].empty() && axis[2].empty(); }
};
// The values at least kLatticeMinCount of the vertices hold, on each axis (found among those
// that two of every eighth vertex hold: a value that barely reaches the count may be missed).
LatticeTables lattice_tables(Span<const std::int64_t> q);
constexpr double kMatchEdgeShare = 0.05;  // match classes tried from this shared_coordinate_share on

// `q`: 3 integers per vertex; `triangles`: indices below q.size() / 3. With `matches`, a
// coordinate whose residual has more than 2 bits and whose value a near vertex holds is coded
// as that value's rank.
// With `lattice` (non-null), a coordinate (whose residual has more than 2 bits) that is among the
// kLatticeCandidates lattice values nearest its prediction on its axis is coded as such first.
PositionStreams encode_positions(Span<const std::int64_t> q, Span<const VertexIndex> triangles, bool matches = false,
                                 const LatticeTables* lattice = nullptr);
// The share of the scan's edges (over its first 2^17 triangles) whose ends agree bit for bit on
// a coordinate: high on a lattice scan (marching cubes, a height field on a grid), where match
// classes pay, near 0 on others.
double shared_coordinate_share(Span<const std::int64_t> q, Span<const VertexIndex> triangles);
// The classes (3 planes of n bytes, as encode_positions gives them) through an adaptive binary
// range coder (skin 2.4), each in the context of its axis, whether its vertex's earlier axes
// took lattice classes, and its earlier neighbours' classes on that axis (how many are lattice
// classes and how many not, the mean bit length of those that are lengths): first whether it is
// a lattice class, then its rank (3 bits) or its class (7 bits). On the dragon's classes 0.87x
// (within a tolerance) and 0.82x (lossless) of zstd's planes; on a grid's, whose planes repeat,
// more (the writer keeps the smaller).
std::vector<unsigned char> range_code_classes(const std::vector<unsigned char>& classes, Span<const VertexIndex> triangles, std::size_t n);
// The inverse: false with *why when the stream does not decode to 3 n classes within its bytes
// (or a triangle names a vertex past n).
bool range_decode_classes(const unsigned char* data, std::size_t size, Span<const VertexIndex> triangles, std::size_t n,
                          std::vector<unsigned char>* classes, std::string* why);
// The inverse. `lo`, `hi`: the range every decoded integer must lie in. False with *why (the
// first vertex that fails and how) on streams that do not decode to `vertices` positions in range.
bool decode_positions(const std::vector<unsigned char>& classes, const std::vector<unsigned char>& bits, Span<const VertexIndex> triangles,
                      std::size_t vertices, std::int64_t lo, std::int64_t hi, std::vector<std::int64_t>* q, std::string* why,
                      bool matches = false, const LatticeTables* lattice = nullptr);

}  // namespace dermis

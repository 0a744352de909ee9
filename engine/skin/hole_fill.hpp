// Thesis 4.4, second course: each vertex the capture left unmapped is rebuilt by RBF networks
// (section 3.2.2, Hardy multiquadrics) whose centers are its mapped neighbours within a radius
// in the original scan (the skin's HOLE chunk, engine/skin/hole_support.hpp): trained on their
// positions in the scan, weighted by their rebuilt positions, evaluated at the vertex's position
// in the scan. The networks interpolate the neighbours' displacements (RbfMode::kDisplacements,
// so that a rebuild on the unmodified control gives the vertex back exactly where the
// thesis's position networks would bend it); a neighbourhood whose centers are degenerate
// falls back to the inverse-distance mean of the displacements.
#pragma once

#include <cstdint>
#include <vector>

#include "formats/skin.hpp"

namespace dermis {

struct HoleFill {
  std::vector<std::uint32_t> vertices;  // filled scan vertices, ascending
  std::vector<float> xyz;               // 3 per filled vertex
  std::uint64_t unfilled = 0;           // holes with no neighbour in reach
  std::uint64_t inverse_distance = 0;   // filled by the inverse-distance fallback
};

// `support_rebuilt`: 3 floats per table.support entry, its rebuilt position. In parallel.
HoleFill fill_holes(const HoleTable& table, const std::vector<float>& support_rebuilt);

// Whether hole k of the table can be filled (it has a neighbour).
inline bool fillable(const HoleTable& t, std::size_t k) { return t.offsets[k + 1] > t.offsets[k]; }

}  // namespace dermis

// A similarity applied to packed xyz positions: uniform scale about the origin, then rotations
// about x, then y, then z (degrees, right-handed), then a translation (`dermis transform`: an
// edited control of the same structure).
#pragma once

#include "kernels/types.hpp"

namespace dermis {

struct Similarity {
  double scale = 1;
  Vec3 rotate_degrees;  // about x, then y, then z
  Vec3 translate;
};

// Applies `t` to every position of `xyz` (3 floats per vertex), in place.
void apply_similarity(const Similarity& t, Span<float> xyz);

}  // namespace dermis

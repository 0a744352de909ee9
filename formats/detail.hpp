// Skin detail (thesis 3.3.3): per-vertex offset vectors between a refined model and its
// preliminary model of the same structure, D = refined - preliminary (eq. 3.10, 3.11);
// recomposition preliminary + D gives the refined model back (eq. 3.12); the math is in
// engine/face/detail.hpp, the file here.
//
// The `.detail` file: "DRMDETL\x1a", u16 major = 1, u16 minor = 0, the structure's fingerprint
// (u64 vertices, u64 triangles, u64 FNV-1a face hash), u32 CRC-32 of those 32 bytes; then one
// zstd frame of the offsets as IEEE-754 binary64 (x, y, z per vertex), u32 stored size before
// it and u32 CRC-32 of the frame after it. Offsets are kept in double: (r - p) of two floats is
// exact in double, so recomposition returns the refined floats bit for bit.
#pragma once

#include "formats/byte_source.hpp"

#include <string>
#include <vector>

#include "formats/skin.hpp"
#include "kernels/loop_subdivision.hpp"

namespace dermis {

struct Detail {
  ControlFingerprint structure;
  std::vector<double> offsets;  // 3 per vertex
};

void write_detail(const std::string& path, const Detail& d);
Detail read_detail(const std::string& path);
Detail read_detail(ByteSource source);  // its name stands for the path in errors

}  // namespace dermis

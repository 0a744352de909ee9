// Draco (.drc) meshes through the Draco library. Draco decodes from one buffer, so the whole
// file is read (its size is the bound). Point attributes other than POSITION are ignored.
#pragma once

#include <string>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh read_drc(const std::string& path);
// Encodes a mesh losslessly enough for interchange (14-bit position quantization, Draco's
// default for its encoder tool); `quantization_bits` 0 keeps float positions uncompressed-quantized.
void write_drc(const std::string& path, const TriangleMesh& mesh, int quantization_bits = 14);

}  // namespace dermis

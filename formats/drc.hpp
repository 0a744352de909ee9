// Draco (.drc) meshes through the Draco library. Draco decodes from one buffer, so the whole
// file is read (its size is the bound). Point attributes other than POSITION are ignored.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "kernels/loop_subdivision.hpp"

namespace dermis {

TriangleMesh read_drc(const std::string& path);
// The same from bytes in memory; `path` names them in errors.
TriangleMesh read_drc_bytes(const std::string& path, std::string_view bytes);
// Refuses (InputError naming `name`) a Draco buffer whose header declares more points, faces or
// attribute values than its bytes can hold, or, given `most` (a count the caller knows, which then
// bounds them instead of the bytes), vertices or faces beyond it, before Draco's decoder
// allocates for them.
void check_draco_counts(const std::string& name, std::string_view bytes, std::uint64_t most = ~std::uint64_t(0));
// Encodes a mesh losslessly enough for interchange (14-bit position quantization, Draco's
// default for its encoder tool); `quantization_bits` 0 keeps float positions uncompressed-quantized.
// Writes the mesh with Draco's sequential connectivity: every vertex and face in its order, so a
// control read back has the same fingerprint. quantization_bits 0 (the default) keeps the float32
// positions exactly; N > 0 quantizes them to N bits (lossy).
void write_drc(const std::string& path, const TriangleMesh& mesh, int quantization_bits = 0);

}  // namespace dermis

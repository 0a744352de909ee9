// Skin detail math (thesis 3.3.3): D = refined - preliminary per vertex (eq. 3.10, 3.11), in
// double so that recomposition (eq. 3.12) returns the refined floats bit for bit. The `.detail`
// file is formats/detail.hpp.
#pragma once

#include <string>

#include "formats/detail.hpp"

namespace dermis {

// Throws InputError when the two meshes differ in structure.
Detail compute_detail(const TriangleMesh& refined, const TriangleMesh& preliminary, const ControlFingerprint& structure,
                      const std::string& refined_name);
// preliminary + detail; throws InputError when the structure differs.
TriangleMesh recompose(const TriangleMesh& preliminary, const ControlFingerprint& structure, const Detail& d,
                       const std::string& detail_name);

// The largest offset's length.
double largest_offset(const Detail& d);

}  // namespace dermis

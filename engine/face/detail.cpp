// Skin detail math: offsets, recomposition, the largest offset.
#include "engine/face/detail.hpp"

#include <algorithm>
#include <cmath>

#include "engine/skin/control.hpp"
#include "formats/error.hpp"

namespace dermis {

Detail compute_detail(const TriangleMesh& refined, const TriangleMesh& preliminary, const ControlFingerprint& structure,
                      const std::string& refined_name) {
  if (refined.vertex_count() != preliminary.vertex_count() || refined.triangles != preliminary.triangles)
    throw InputError(refined_name, "", "not the same structure as the preliminary model (vertex count or face list differ)");
  Detail d;
  d.structure = structure;
  d.offsets.resize(refined.xyz.size());
  for (std::size_t i = 0; i < refined.xyz.size(); ++i) d.offsets[i] = double(refined.xyz[i]) - double(preliminary.xyz[i]);
  return d;
}

TriangleMesh recompose(const TriangleMesh& preliminary, const ControlFingerprint& structure, const Detail& d,
                       const std::string& detail_name) {
  // .detail files written before skin format 1.1 hold the face list's hash as listed.
  ControlFingerprint listed = structure;
  listed.face_hash = face_hash_as_listed(preliminary);
  if (structure != d.structure && listed != d.structure)
    throw InputError(detail_name, "", "the detail was computed on another structure (" + std::to_string(d.structure.vertices) +
                                          " vertices, " + std::to_string(d.structure.triangles) + " triangles) than this preliminary model (" +
                                          std::to_string(structure.vertices) + ", " + std::to_string(structure.triangles) + ")");
  TriangleMesh r = preliminary;
  for (std::size_t i = 0; i < r.xyz.size(); ++i) r.xyz[i] = static_cast<float>(double(preliminary.xyz[i]) + d.offsets[i]);
  return r;
}
double largest_offset(const Detail& d) {
  double largest = 0;
  for (std::size_t i = 0; i + 2 < d.offsets.size(); i += 3)
    largest = std::max(largest, std::sqrt(d.offsets[i] * d.offsets[i] + d.offsets[i + 1] * d.offsets[i + 1] + d.offsets[i + 2] * d.offsets[i + 2]));
  return largest;
}

}  // namespace dermis

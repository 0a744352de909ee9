// The records of a skin coded through Draco (skin 2.1, formats/skin_mesh.hpp): the chunk holds
// the scan's vertices on the tolerance's grid and the control the scan was captured on; each
// vertex is mapped onto that control (eq. 4.3, exact direction) by a walk from the previous
// vertex's triangle, unless the chunk gives it an escape. The encoder runs the same code on the
// same data, so the records it checked are the ones a decoder gets.
#pragma once

#include <string>
#include <vector>

#include "engine/skin/control.hpp"
#include "formats/skin.hpp"
#include "formats/skin_mesh.hpp"
#include "kernels/mapping.hpp"

namespace dermis {

// The control a MESH chunk's vertices are mapped on: `xyz`, the capture control's positions in
// order of first use in its face list, on the structure of `control` (a control of the skin's
// fingerprint, in any numbering), subdivided `levels` times. InputError when the counts differ.
Control capture_control(Span<const float> xyz, const TriangleMesh& control, int levels, NormalWeighting weighting,
                        const std::string& name);
// A control's positions in order of first use in its face list (what the chunk stores).
std::vector<float> first_use_positions(const TriangleMesh& control);

class MeshRecordResolver {
 public:
  // `exact` (skin 2.2: the capture's heuristics): the walk's triangle and those sharing a corner
  // with it go through the sequential heuristics (4.3.1) in triangle order, as the capture's
  // candidates did, and the record is polished as the capture polished it (polished_record), so
  // that a vertex's record mostly comes back bit for bit; null (2.1): the walk's, as map_point gives it.
  // `polish` (2.2 lossless) needs `exact`. With `exact` the vertices resolve in blocks of
  // kResolveBlock (in parallel): a walk starts from a neighbour in its own block only, the first
  // vertex of a block from no triangle (an escape).
  MeshRecordResolver(const Control& capture, double alpha, const HeuristicSettings* exact = nullptr, bool polish = false);
  // The block the vertices resolve in (the chunk's vertex count for 2.1).
  std::size_t block(std::size_t n) const { return exact_ ? kResolveBlock : std::max<std::size_t>(n, 1); }
  static constexpr std::size_t kResolveBlock = std::size_t(1) << 15;
  // V mapped by a walk from `start`: false when the walk finds no triangle whose barycentric
  // coordinates all reach `alpha`.
  bool walk(const float* V, TriangleIndex start, MappingRecord* out) const;
  // With `exact`: where a walk starts that has no neighbour before it in its block: a triangle
  // whose centroid shares V's cell of a uniform grid over the centroids (or a nearby cell's).
  TriangleIndex seed(const float* V) const;
  // V mapped on triangle t (an escape's): false when t cannot map it.
  bool map(const float* V, TriangleIndex t, MappingRecord* out) const;
  // Every record of a decoded MESH chunk, in its vertex order. InputError (naming `name`) when
  // a vertex's walk or escape does not map it.
  std::vector<MappingRecord> resolve(const SkinChunk& chunk, const std::string& name) const;
  const Control& control() const { return capture_; }

 private:
  MappingRecord record_of(const Candidate& c, const float* V) const;
  const Control& capture_;
  std::vector<MappingTriangle> tris_;
  std::vector<TriangleIndex> across_;
  double alpha_;
  bool exact_, polish_;
  HeuristicSettings heuristics_;
  std::vector<std::uint32_t> vt_offset_, vt_;  // exact: each subdivided vertex's triangles
  double seed_lo_[3] = {0, 0, 0}, seed_inv_ = 1;  // exact: the seed grid
  int seed_dims_[3] = {1, 1, 1};
  std::vector<TriangleIndex> seed_cell_;
};

constexpr int kMeshWalkSteps = 64;
// The grid's corner error as a share of the tolerance; the rest is room for the float rounding
// of the records (each checked; one that would pass the tolerance is an escape).
constexpr double kMeshGridShare = 0.995;

}  // namespace dermis

namespace dermis {

struct MeshSkinEncoding {
  EncodedChunk chunk;
  std::uint64_t escapes_triangle = 0, escapes_exact = 0, unmapped = 0, links = 0;
  double max_error = 0;  // the largest distance of a vertex rebuilt on the capture control to the scan's
  std::string fallback;  // why not, when encode_mesh_skin returns false
};
// A `--tolerance --reorder` skin's one MESH chunk: the scan (`xyz`, `triangles`, in the file's
// numbering, with its capture `records`) through Draco on the grid whose corner error is kMeshGridShare x
// `tolerance` (absolute) from `origin`, every record resolved as a decoder will and checked to
// rebuild within `tolerance` on the capture control (`base` subdivided `levels` times with
// `weighting`). False when Draco cannot code the mesh or give it back whole (the caller then
// writes the grid's chunks), or when more than a tenth of the vertices would be escapes (a
// tolerance so fine that the grid does better). *new_of_old receives each file vertex's number in the skin's order.
// A lossless skin's one MESH chunk (skin 2.2, record encoding 5): the scan's exact positions
// (`xyz`, `triangles` in the file's numbering, with its capture `records`), every record resolved
// as a decoder will and stored as an escape unless the decoder's comes back bit for bit.
// `capture` must be the control the records were captured on and capture_control(`control_xyz`,
// ...) build it (control_xyz = first_use_positions of the control as given), so that a decoder
// has it bit for bit. `reorder`: the vertices and triangles in the order of Draco's Edgebreaker
// (*new_of_old: each file vertex's number in the skin), else the file's. False with out->fallback
// when Draco cannot code the connectivity or more than a tenth of the vertices would be escapes.
// `tolerance` > 0 (absolute): the positions on the cube grid of step 2 kMeshGridShare tolerance
// / sqrt(3) from `origin`, and a record stands where it rebuilds within the tolerance on the
// capture control (as 2.1's: the walk's when bound alike to the capture's).
// `control_reference` (both encoders): the chunk refers to the capture control by its hash
// (skin 2.4) instead of carrying its positions.
struct PositionSkinEncoding {
  EncodedChunk chunk;
  std::uint64_t escapes_triangle = 0, escapes_exact = 0, unmapped = 0, links = 0;
  double step = 0;       // the grid (0: exact positions)
  PositionCoding coded;  // coordinates as near values and as lattice values
  double max_error = 0;  // the largest distance of a vertex rebuilt on the capture control to the scan's
  std::string fallback;
};
bool encode_position_skin(const Control& capture, Span<const float> control_xyz, const HeuristicSettings& heuristics, Span<const float> xyz,
                          Span<const VertexIndex> triangles, Span<const MappingRecord> records, bool reorder, double tolerance,
                          const float origin[3], int zstd_level, PositionSkinEncoding* out, std::vector<std::uint32_t>* new_of_old,
                          bool control_reference = false);

bool encode_mesh_skin(const TriangleMesh& base, int levels, NormalWeighting weighting, double alpha, Span<const float> xyz,
                      Span<const VertexIndex> triangles, Span<const MappingRecord> records, double tolerance, const float origin[3],
                      int zstd_level, MeshSkinEncoding* out, std::vector<std::uint32_t>* new_of_old, bool control_reference = false);

}  // namespace dermis

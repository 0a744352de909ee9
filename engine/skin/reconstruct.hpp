// `dermis reconstruct`: rebuild a scan from its 3D skin on the present state of a control
// (section 4.4), streamed chunk by chunk. The scan's vertex order and connectivity are kept;
// unmapped vertices and their adjacent triangles are removed (4.4, first course) and the
// remaining vertices renumbered in their original order.
#pragma once

#include <functional>
#include <optional>
#include <string>

#include "engine/skin/control.hpp"

namespace dermis {

struct ReconstructSettings {
  std::string skin_path, control_path, output_path;
  // A skin of the scan's positions resolves its records on the control it was captured on. A
  // 2.4 skin holds that control by reference: it is `control_path` itself, or this file (the
  // capture control beside an edited `control_path`). For a skin that carries it, this file
  // must be the same.
  std::string capture_control_path;
  std::optional<int> subdivide_levels;  // default: the skin's
  std::optional<Direction> direction;   // default: the skin's
  // How d follows the control. kNone: d is a length, as in eq. 4.2 and 4.5 (the thesis; skin
  // detail keeps its size on a scaled control). kControlSize: d is multiplied by the ratio of the
  // control's present size (sqrt of its area) to its size at capture, so uniformly scaling the
  // control scales the reconstruction.
  enum class OffsetScale { kNone, kControlSize } offset_scale = OffsetScale::kNone;
  // What becomes of the vertices the capture left unmapped: kRemove, thesis 4.4's first course
  // (they and their triangles are dropped); kRbf, its second course (each filled by RBF networks
  // over its mapped neighbours in the scan, from the skin's HOLE chunk; those with no neighbour
  // in reach are dropped).
  enum class Unmapped { kRemove, kRbf } unmapped = Unmapped::kRemove;
  std::function<void(double)> progress;
};

struct ReconstructReport {
  SkinHeader header;
  Direction direction = Direction::kThesis;
  int subdivide_levels = 0;
  std::uint64_t output_vertices = 0, output_triangles = 0;
  std::uint64_t unreferenced_vertices = 0;  // mapped, but in no kept triangle: left out
  std::uint64_t scan_vertices_in_no_triangle = 0;  // of those, in no triangle of the scan at all (the scan's own unreferenced vertices)
  double seconds_read_control = 0, seconds_subdivide = 0, seconds_stream = 0, seconds_total = 0;
  double compute_seconds = 0;  // reconstruction arithmetic only
  // The subdivided control's triangles, and how many were evaluated: all, or on a control far
  // denser than the scan only those the records name (a sparse control, prepare_control).
  std::uint64_t control_triangles = 0, control_triangles_evaluated = 0;
  // A 2.2 skin (positions) on the control it was captured on, exact direction: its positions as
  // stored, no mapping (the records would rebuild them within float precision).
  bool positions_as_stored = false;
  double offset_factor = 1;    // applied to every d
  // Unmapped::kRbf: the skin's recorded holes, how many were filled (and of those by the
  // inverse-distance fallback), how many had no neighbour within the radius.
  bool holes_recorded = false;
  double fill_radius = 0;
  std::uint64_t holes_filled = 0, holes_unfilled = 0, holes_inverse_distance = 0;
};

ReconstructReport reconstruct(const ReconstructSettings& s);

// In-memory reconstruction of every record (unmapped left at the origin), in parallel.
void reconstruct_all(const Control& control, Span<const MappingRecord> records, Direction direction, Span<float> out,
                     double offset_factor = 1.0, const std::string& source = "the skin");

}  // namespace dermis

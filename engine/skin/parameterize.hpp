// `dermis parameterize`: capture a scan as a 3D skin on a control model (section 4.3), streamed.
#pragma once

#include <functional>
#include <string>

#include "engine/spatial/surface_query.hpp"
#include "engine/skin/mapping.hpp"
#include "formats/skin.hpp"
#include "formats/skin_mesh.hpp"

namespace dermis {

// How candidates are found; both give the literal search's result (engine/skin/sweep.hpp).
enum class SearchMode : std::uint8_t { kAuto = 0, kGrid = 1, kSweep = 2 };
const char* to_string(SearchMode m);

struct ParameterizeSettings {
  std::string scan_path, control_path, output_path;
  int subdivide_levels = 0;
  NormalWeighting normals = NormalWeighting::kEqual;
  Direction direction = Direction::kExact;  // the exact inverse of the mapping; kThesis: eq. 4.5
  double expansion = 0;           // absolute e; <= 0: expansion_edges * mean control edge length
  // e relative to the mean edge length of the control as given (before subdivision): the scale
  // of how far a scan strays from a coarse control, which subdivision does not reduce.
  double expansion_edges = 0.25;
  int expansion_retries = 4;  // searches with 2e, 4e, 8e, 16e for vertices the search with e leaves out
  bool nearest_fallback = true;   // MappingSettings::nearest_fallback (false: the thesis's holes)
  int fallback_after = 4;         // MappingSettings::fallback_after
  double alpha = -0.1, beta = 1.1;
  double max_abs_d = std::numeric_limits<double>::infinity();  // absolute; infinity = no |d| threshold
  double max_error_relative = 0.01;  // relative to the control's bbox diagonal (Table 4.2)
  // Vertices left unmapped (only with nearest_fallback off) are recorded in the skin with their
  // nearest `fill_neighbours` mapped vertices within fill_radius (relative to the scan's bbox
  // diagonal), so that a rebuild can fill them by RBF (thesis 4.4, second course).
  double fill_radius = 0.01;  // 0: none recorded; else within [1e-6, 0.1]
  int fill_neighbours = 16;
  // Vertices per streamed tile and skin chunk; 0: 65,536 for the grid search, and for the sweep
  // (which visits the whole control once per tile) the scan in equal tiles of at most 2^21.
  std::size_t tile_vertices = 0;
  // kAuto: the sweep when the control (after subdivision) has more triangles than the scan has
  // vertices, else the grid.
  SearchMode search = SearchMode::kAuto;
  int zstd_level = 1;
  // 0: lossless (the records bit for bit). Else u, v, d on a grid such that every vertex rebuilt
  // on this control (along `direction`) lies within tolerance * the scan's bbox diagonal of its
  // position in the scan; a record the grid would move further is stored exactly.
  double tolerance = 0;
  // Let the codec choose the vertex and triangle order for the smallest skin: meshoptimizer's
  // vertex cache and fetch orders, or the file's when that encodes smaller (both are encoded to
  // know); the rebuild comes out in the order the header records. Holds the scan's triangles and
  // the records in memory (about 60 bytes per vertex).
  bool reorder = false;
  // How the skin stores the records. kRecords: each record (triangle id, u, v, d, on the
  // tolerance's grid with one), in tiles (skin 2.0; a rebuild reads them and rebuilds).
  // kPositions: the scan's positions (exact, or on a cube grid within the tolerance) and the
  // capture control in one MESH chunk, the records found again by the decoder and checked here
  // (skin 2.2, lossless: bit for bit; a rebuild on another control maps every vertex first, on
  // the capture control it gives the positions). Taken when the direction is exact, the scan has at most 2^21 vertices
  // and triangles, every vertex lies in a triangle and no HOLE table is needed; else kRecords
  // (the report says why). kAuto: kRecords lossless, kPositions with a tolerance; with
  // --tolerance --reorder both kPositions and kDraco, the smaller skin written. kDraco (with
  // --tolerance --reorder only): the scan through Draco on the tolerance's grid and the capture
  // control (skin 2.1).
  enum class Codec { kAuto, kRecords, kPositions, kDraco } codec = Codec::kAuto;
  // A MESH chunk's capture control (kPositions, kDraco) by reference (skin 2.4): its count and
  // a hash instead of its positions, so that a rebuild needs the control it was captured on
  // (as --control, or beside an edited one as --capture-control). No effect on the records.
  bool capture_control_reference = false;
  // Bytes the capture may hold for scan vertices waiting in their tiles and for the records
  // before they are encoded in vertex order (the control and its search structures are apart);
  // past it, tiles are mapped before they fill and the records spill to a folder beside the
  // output (OUT.spill-PID). 0: default_memory_limit().
  std::uint64_t memory_limit = 0;
  std::function<void(double)> progress;  // fraction of the scan file read
  // A pipeline that has the control in memory: used instead of reading control_path (which
  // still names it in errors), with a closest-point query over it for the nearest fallback
  // (may be null). Both must outlive the call.
  const TriangleMesh* control_mesh = nullptr;
  const SurfaceQuery* control_query = nullptr;
  // The same for the scan (validated; scan_path still names it): its tiles are cut from memory
  // instead of streamed from the file.
  const TriangleMesh* scan_mesh = nullptr;
};

struct ParameterizeReport {
  SkinHeader header;
  MappingStats stats;
  std::uint64_t skin_bytes = 0;
  std::size_t control_base_vertices = 0, control_base_triangles = 0;
  std::size_t mapper_bytes = 0;
  double seconds_read_control = 0, seconds_open_scan = 0, seconds_subdivide = 0, seconds_build = 0, seconds_stream = 0, seconds_total = 0;
  double map_cpu_seconds = 0, read_cpu_seconds = 0, write_seconds = 0;
  std::uint64_t scan_repeated_index_triangles = 0;  // degenerate by index (valid input, kept)
  SearchMode search = SearchMode::kGrid;  // the one used
  std::size_t tile_vertices = 0;           // the one used
  bool streamed = true;  // false when the scan was given in memory or loaded whole (STL, DRC, an OBJ with a vertex after a face)
  std::uint64_t memory_limit = 0;     // the one used
  std::size_t tiles = 0;              // spatial tiles mapped (a tile flushed before it filled counts each time)
  std::size_t tiles_flushed_early = 0;  // of those, mapped before they filled, to stay within the limit
  std::size_t tiles_flushed_idle = 0;   // mapped before they filled, no vertex having reached them in two batches
  std::uint64_t spill_bytes = 0;      // records written to the spill folder (0: kept in memory)
  double seconds_tiles = 0;           // the vertices read, bucketed and mapped (within seconds_stream)
  double seconds_encode = 0;          // the records encoded in vertex order and written
  double seconds_triangles = 0;       // the triangles read, encoded and written
  std::uint64_t hole_vertices = 0;     // unmapped vertices recorded in the HOLE chunk
  std::uint64_t holes_without_neighbours = 0;  // of those, with no mapped vertex within the fill radius
  std::uint64_t hole_table_too_large = 0;      // unmapped vertices not recorded: their table would pass a chunk's 64 MiB
  // With a tolerance: records stored exactly (the grid would have moved them too far), the bound
  // on every vertex's distance to its scan position (grid error + exact_rebuild_max), and the
  // largest distance of an exact record's rebuild to its scan position.
  std::uint64_t grid_escapes = 0;
  // With --reorder: the skin's bytes in the file's order and in the codec's (the smaller written).
  std::uint64_t reorder_file_bytes = 0, reorder_codec_bytes = 0;
  double grid_max_error = 0, exact_rebuild_max = 0;
  // --tolerance --reorder, exact direction: the scan through Draco (skin 2.1, one MESH chunk);
  // its vertices that the decoder's walk does not map (given their triangle, or their record),
  // and the points Draco split off a vertex.
  bool mesh_coded = false;
  std::string mesh_fallback;  // --tolerance --reorder not through Draco: why
  std::uint64_t mesh_escapes_triangle = 0, mesh_escapes_exact = 0, mesh_links = 0;
  std::vector<std::uint32_t> skin_vertex_of_scan;  // mesh_coded, reordered: each scan vertex's number in the skin (and its rebuild)
  // --codec positions: whether the skin holds the positions (2.2), or why not.
  bool positions_coded = false;
  PositionCoding position_coding;  // with positions_coded: coordinates as near values, as lattice values
  bool capture_control_referenced = false;  // a MESH chunk written with the capture control by reference (2.4)
  bool capture_control_unused = false;      // --capture-control reference asked, a skin of records written
  std::string positions_fallback;
};

// A thirty-second of the machine's physical memory (at least 64 MB).
std::uint64_t default_memory_limit();

ParameterizeReport parameterize(const ParameterizeSettings& s);

// The mapping settings a skin's header records, for a prepared control.
MappingSettings mapping_settings(const ParameterizeSettings& s, const Control& c);

}  // namespace dermis

// The capture: control, scan tiles through a TBB pipeline, the skin written as it maps.
#include "engine/skin/parameterize.hpp"

#include "engine/skin/mesh_records.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <unordered_map>

#include <meshoptimizer.h>

#include "engine/pipeline.hpp"
#include "engine/skin/hole_support.hpp"
#include "engine/skin/record_store.hpp"

#include "formats/interrupt.hpp"
#include "engine/skin/grid_search.hpp"
#include "engine/skin/sweep.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/mesh_stream.hpp"
#include "formats/ply.hpp"

namespace dermis {

namespace {


// Scan vertices of one spatial tile (their indices ascending) and their records.
struct Tile {
  std::vector<std::uint32_t> ids;
  std::vector<float> xyz;
  std::vector<MappingRecord> records;
  MappingStats stats;
  double map_seconds = 0;
  double rebuild_error = 0;  // with a tolerance: the largest |exact record rebuilt - scan position|
};

// Spatial tiles: the cells of a grid over the control's box (a vertex outside it goes to the
// nearest cell), about `tile_vertices` scan vertices per cell on a scan as dense as its control's
// area suggests. Vertices are appended to their cell's tile as the file streams; a full tile is
// handed on at once, the rest at the end of the vertices in cell order, and when the vertices
// waiting exceed `pending_limit` the largest tile is handed on before it fills. Which tile a
// vertex lands in changes no mapping (each vertex is mapped on its own): only the cost.
class TileBuilder {
 public:
  TileBuilder(const Box3& box, double area, std::uint64_t scan_vertices, std::size_t tile_vertices, std::uint64_t pending_limit)
      : tile_vertices_(tile_vertices), pending_limit_(std::max<std::uint64_t>(pending_limit, tile_vertices)) {
    const double tiles = std::max(1.0, std::ceil(double(scan_vertices) / double(tile_vertices)));
    double cell = std::max(std::sqrt(std::max(area, 0.0) / tiles), 1e-30);
    double extent[3];
    for (int k = 0; k < 3; ++k) {
      origin_[k] = box.valid() ? box.lo[k] : 0;
      extent[k] = box.valid() ? std::max(double(box.hi[k]) - box.lo[k], 0.0) : 0;
    }
    for (;;) {
      double cells = 1;
      for (int k = 0; k < 3; ++k) cells *= std::floor(extent[k] / cell) + 1;
      if (cells <= double(kMaxCells)) break;
      cell *= 1.25;
    }
    for (int k = 0; k < 3; ++k) dims_[k] = static_cast<int>(std::floor(extent[k] / cell)) + 1;
    inv_cell_ = 1.0 / cell;
    slot_.assign(std::size_t(dims_[0]) * dims_[1] * dims_[2], kNone);
  }
  std::size_t cells() const { return slot_.size(); }

  // Appends a batch of vertices (indices first, first + 1, ...); full tiles go to `ready`.
  void add(std::uint64_t first, const float* xyz, std::size_t n, std::deque<std::unique_ptr<Tile>>* ready) {
    ++batch_;
    for (std::size_t i = 0; i < n; ++i) {
      const float* p = xyz + 3 * i;
      const std::size_t c = cell_of(p);
      if (slot_[c] == kNone) {
        slot_[c] = static_cast<std::uint32_t>(open_.size());
        open_.push_back({c, std::make_unique<Tile>(), batch_});
        open_.back().tile->ids.reserve(std::min<std::size_t>(tile_vertices_, 4096));
      }
      open_[slot_[c]].last = batch_;
      Tile& t = *open_[slot_[c]].tile;
      t.ids.push_back(static_cast<std::uint32_t>(first + i));
      t.xyz.insert(t.xyz.end(), p, p + 3);
      ++pending_;
      if (t.ids.size() >= tile_vertices_) hand_on(slot_[c], ready);
    }
    // A tile no vertex reached in the last two batches is likely complete (a file in scanner or
    // row order has moved on): handed on, so that such files keep few vertices waiting. A small
    // one waits longer: in a shuffled file the cells the surface barely crosses miss a batch now
    // and then, and handing each of them on in slivers would build its search again and again.
    for (std::uint32_t k = 0; k < open_.size();) {
      const std::uint64_t idle = open_[k].tile->ids.size() >= tile_vertices_ / 16 ? 2 : 64;
      if (open_[k].last + idle <= batch_) {
        hand_on(k, ready);  // moves the last open tile to k
        ++flushed_idle_;
      } else {
        ++k;
      }
    }
    while (pending_ > pending_limit_) {
      std::uint32_t largest = 0;
      for (std::uint32_t k = 1; k < open_.size(); ++k)
        if (open_[k].tile->ids.size() > open_[largest].tile->ids.size()) largest = k;
      hand_on(largest, ready);
      ++flushed_early_;
    }
  }
  // The tiles not yet handed on, in cell order.
  void finish(std::deque<std::unique_ptr<Tile>>* ready) {
    std::sort(open_.begin(), open_.end(), [](const Open& a, const Open& b) { return a.cell < b.cell; });
    for (Open& o : open_) {
      pending_ -= o.tile->ids.size();
      ready->push_back(std::move(o.tile));
    }
    open_.clear();
    std::fill(slot_.begin(), slot_.end(), kNone);
  }
  std::size_t flushed_early() const { return flushed_early_; }
  std::size_t flushed_idle() const { return flushed_idle_; }

 private:
  static constexpr std::uint32_t kNone = 0xffffffffu;
  static constexpr std::size_t kMaxCells = std::size_t(1) << 21;
  struct Open {
    std::size_t cell;
    std::unique_ptr<Tile> tile;
    std::uint64_t last = 0;  // the last batch that added to it
  };
  std::size_t cell_of(const float* p) const {
    std::size_t c[3];
    for (int k = 0; k < 3; ++k) {
      const double x = (double(p[k]) - origin_[k]) * inv_cell_;
      c[k] = !(x > 0) ? 0 : x >= dims_[k] - 1 ? std::size_t(dims_[k] - 1) : static_cast<std::size_t>(x);
    }
    return (c[2] * std::size_t(dims_[1]) + c[1]) * std::size_t(dims_[0]) + c[0];
  }
  void hand_on(std::uint32_t k, std::deque<std::unique_ptr<Tile>>* ready) {
    pending_ -= open_[k].tile->ids.size();
    slot_[open_[k].cell] = kNone;
    ready->push_back(std::move(open_[k].tile));
    if (k + 1 != open_.size()) {
      open_[k] = std::move(open_.back());
      slot_[open_[k].cell] = k;
    }
    open_.pop_back();
  }
  std::size_t tile_vertices_;
  std::uint64_t pending_limit_, pending_ = 0;
  double origin_[3] = {0, 0, 0}, inv_cell_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> slot_;  // per cell: its open tile, or kNone
  std::vector<Open> open_;
  std::size_t flushed_early_ = 0, flushed_idle_ = 0;
  std::uint64_t batch_ = 0;
};

}  // namespace

const char* to_string(SearchMode m) {
  switch (m) {
    case SearchMode::kGrid: return "grid";
    case SearchMode::kSweep: return "sweep";
    default: return "auto";
  }
}

std::uint64_t default_memory_limit() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
  const std::uint64_t ram = pages > 0 && page > 0 ? std::uint64_t(pages) * std::uint64_t(page) : std::uint64_t(8) << 30;
  return std::max<std::uint64_t>(ram / 32, std::uint64_t(64) << 20);
}

MappingSettings mapping_settings(const ParameterizeSettings& s, const Control& c) {
  MappingSettings m;
  m.expansion = s.expansion > 0 ? s.expansion : s.expansion_edges * c.base_mean_edge;
  m.direction = s.direction;
  m.expansion_retries = s.expansion_retries;
  m.nearest_fallback = s.nearest_fallback;
  m.fallback_after = s.fallback_after;
  m.heuristics.alpha = s.alpha;
  m.heuristics.beta = s.beta;
  m.heuristics.max_abs_d = s.max_abs_d;
  m.heuristics.max_error = s.max_error_relative * c.diagonal;
  return m;
}

// --search auto. The grid builds, per tile, search data for every control triangle that reaches
// it (its heuristic-2 slices and their grid cells); the sweep tests each triangle's expanded box
// against the tile's points instead and builds nothing. The sweep pays where few points share
// a box: the points one expanded box holds, about (scan vertices / control triangles) x
// ((L + 2e) / L)^2 for a mean control edge L. Measured (`--search grid|sweep`, least user
// seconds of 3, 2 threads; x2: Loop x2 by --subdivide-control, e = L; "as a file": the same
// control given subdivided, e = L / 4):
//   points per box   2.8 (the 2.2M blob, its 55K control x2 as a file)  grid 1.17  sweep 0.87
//                    3.6 (the dragon, 2 % x2 as a file)                       0.58        0.49
//                    5.6 (the blob, 30K x2 as a file)                         0.86        0.77
//                    7.1 (the dragon, 4 % x2)                                 0.90        0.79
//                    8.8 (the blob, 70K x2)                                   1.36        1.44
//                   11.4 (the dragon, 2.5 % x2)                               0.70        0.69
//                   14.2 (the dragon, 2 % x2)                                 0.62        0.66
//                   45   (the blob on its 55K control)                        0.56        1.38
// so the sweep below 8 points per box, and whenever the control has more triangles than the
// scan has vertices (as before: a high level subdivided twice).
static SearchMode auto_search(const Control& c, double expansion, std::uint64_t scan_vertices) {
  const double nt = double(c.mesh.triangle_count()), L = c.mean_edge;
  if (nt > double(scan_vertices)) return SearchMode::kSweep;
  if (!(L > 0) || nt == 0) return SearchMode::kGrid;
  const double reach = (L + 2 * expansion) / L;
  return double(scan_vertices) / nt * reach * reach < 8 ? SearchMode::kSweep : SearchMode::kGrid;
}

// The grid's steps as shares of the error budget: u, v step longest_edge / (kUvShare * budget),
// d step kDStepShare * budget. The worst case (an error of half a step in each, on the longest
// edge) passes the budget, but few records come near it: each is checked and one that would
// pass is stored exactly. Measured (--tolerance 1e-5 --reorder, controls 2 % / 1 % Loop x2):
// against shares 0.6 / 0.5, which need no check, skins 7-16 % smaller with 0.002-0.15 % of
// the records stored exactly (dragon 7.39 -> 6.76 B/vertex, igea 7.33 -> 6.77, ict 000
// 8.15 -> 7.61, generated 2M 5.44 -> 4.58).
constexpr double kUvShare = 2.0, kDStepShare = 1.2;

static double distance3(const float* a, const float* b) {
  const double x = double(a[0]) - b[0], y = double(a[1]) - b[1], z = double(a[2]) - b[2];
  return std::sqrt(x * x + y * y + z * z);
}

// The records snapped to the grid where the rebuild moves by at most `budget` (checked: the
// snapped record rebuilt against the exact one, on this control, along `direction`); the others
// stay exact and are counted. The largest move of a snapped record goes to *max_error.
static void snap_records(const Control& control, Direction direction, const RecordGrid& grid, double budget, std::vector<MappingRecord>* records,
                  std::atomic<std::uint64_t>* escapes, std::mutex* mutex, double* max_error) {
  const std::size_t n = records->size();
  std::vector<MappingRecord> snapped(*records);
  for (MappingRecord& r : snapped)
    if (r.triangle != kNoTriangle && !snap_to_grid(grid, r, &r)) r.triangle = kNoTriangle;  // out of the grid's range: kept exact
  std::vector<float> exact(3 * n), moved(3 * n);
  reconstruct_points(control.mesh.xyz, control.normals, control.mesh.triangles, *records, direction, exact);
  reconstruct_points(control.mesh.xyz, control.normals, control.mesh.triangles, snapped, direction, moved);
  std::uint64_t kept = 0;
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if ((*records)[i].triangle == kNoTriangle) continue;
    const double e = snapped[i].triangle == kNoTriangle ? HUGE_VAL : distance3(&exact[3 * i], &moved[3 * i]);
    if (e <= budget) {
      (*records)[i] = snapped[i];
      worst = std::max(worst, e);
    } else {
      ++kept;
    }
  }
  escapes->fetch_add(kept);
  std::lock_guard<std::mutex> lock(*mutex);
  *max_error = std::max(*max_error, worst);
}

ParameterizeReport parameterize(const ParameterizeSettings& s) {
  const auto t_start = Clock::now();
  ParameterizeReport rep;
  auto t = Clock::now();
  TriangleMesh read;
  if (!s.control_mesh) read = read_mesh(s.control_path);
  const TriangleMesh& base = s.control_mesh ? *s.control_mesh : read;
  validate_mesh(base, s.control_path);
  if (base.triangle_count() == 0) throw InputError(s.control_path, "", "control has no triangles");
  rep.control_base_vertices = base.vertex_count();
  rep.control_base_triangles = base.triangle_count();
  rep.seconds_read_control = since(t);
  throw_if_interrupted();

  t = Clock::now();
  // --codec positions: the capture on the control a decoder builds from the positions the skin
  // carries (first-use order), so that the records it finds again are these bit for bit.
  // --codec draco (--tolerance --reorder): the scan through Draco (2.1), below; --codec auto
  // tries it beside the positions and keeps the smaller.
  const bool draco_asked = (s.codec == ParameterizeSettings::Codec::kDraco || s.codec == ParameterizeSettings::Codec::kAuto) && s.tolerance > 0 && s.reorder;
  const bool positions_asked = s.codec == ParameterizeSettings::Codec::kPositions ||
                               (s.codec == ParameterizeSettings::Codec::kAuto && s.tolerance > 0);
  if (s.codec == ParameterizeSettings::Codec::kDraco && !draco_asked)
    rep.mesh_fallback = "--codec draco needs --tolerance and --reorder (Draco codes the grid's positions in its own order)";
  const bool want_positions = positions_asked && s.direction == Direction::kExact && !s.control_query;
  if (positions_asked && !want_positions)
    rep.positions_fallback = s.direction != Direction::kExact ? "--direction thesis (the decoder maps along the exact direction)"
                                                              : "a control with its own closest-point query";
  const std::vector<float> capture_xyz = want_positions ? first_use_positions(base) : std::vector<float>();
  Control control = want_positions ? capture_control(capture_xyz, base, s.subdivide_levels, s.normals, s.control_path)
                                   : prepare_control(base, s.subdivide_levels, s.normals);
  control.base_query = s.control_query;
  rep.seconds_subdivide = since(t);
  throw_if_interrupted();

  t = Clock::now();
  const std::unique_ptr<MeshStream> scan_stream = MeshStream::open(s.scan_path, s.scan_mesh);
  MeshStream& scan = *scan_stream;
  rep.streamed = scan.streamed();
  rep.seconds_open_scan = since(t);
  const std::uint64_t nv = scan.vertex_count();
  const MappingSettings ms = mapping_settings(s, control);
  rep.search = s.search != SearchMode::kAuto ? s.search : auto_search(control, ms.expansion, nv);
  std::size_t tile_n = s.tile_vertices;
  if (tile_n == 0) tile_n = rep.search == SearchMode::kGrid ? std::size_t(1) << 16 : std::size_t(1) << 17;
  rep.tile_vertices = tile_n;

  t = Clock::now();
  std::unique_ptr<Mapper> grid_mapper;
  std::unique_ptr<SweepMapper> sweep_mapper;
  if (rep.search == SearchMode::kGrid) {
    grid_mapper = std::make_unique<Mapper>(control, ms);
    rep.mapper_bytes = grid_mapper->memory_bytes();
  } else {
    sweep_mapper = std::make_unique<SweepMapper>(control, ms);
  }
  rep.seconds_build = since(t);
  throw_if_interrupted();

  t = Clock::now();
  SkinHeader h;
  h.params.subdivide_levels = static_cast<std::uint32_t>(s.subdivide_levels);
  h.params.normals = s.normals;
  h.params.direction = s.direction;
  h.params.unmapped = UnmappedPolicy::kRemove;
  h.params.fallback = ms.nearest_fallback ? FallbackPolicy::kNearest : FallbackPolicy::kNone;
  h.params.fallback_after = static_cast<std::uint8_t>(ms.nearest_fallback ? ms.fallback_after : 0);
  h.params.expansion = ms.expansion;
  h.params.expansion_retries = static_cast<std::uint32_t>(ms.expansion_retries);
  h.params.alpha = s.alpha;
  h.params.beta = s.beta;
  h.params.max_abs_d = s.max_abs_d;
  h.params.max_error = ms.heuristics.max_error;
  h.params.max_error_relative = s.max_error_relative;
  h.control = control.fingerprint;
  h.control_diagonal = control.diagonal;
  h.control_size = control.size;
  h.scan_vertices = scan.vertex_count();
  h.chunk_vertices = static_cast<std::uint32_t>(tile_n);
  SkinWriter writer(s.output_path, h);

  // 1. The vertices, into spatial tiles, mapped as the tiles fill; records stored by index.
  rep.memory_limit = s.memory_limit ? s.memory_limit : default_memory_limit();
  SpillFolder spill(s.output_path);
  RecordStore store(nv, rep.memory_limit / 2, &spill, tile_n);
  HoleCollector holes;
  // A third of the budget for vertices waiting in their tiles: in a shuffled file every tile
  // fills at once, and a tile handed on early maps its vertices sparser than a full one (the
  // same candidate lists for fewer vertices in a row). Measured on the shuffled 100M scan, x2
  // control: an eighth handed on 3,340 of 4,460 tiles early, 19.5 s of mapping CPU against
  // 14.0 s for the file in order; a third 926 of 2,046, 15.2 s.
  TileBuilder tiles(bounding_box(control.mesh.xyz), control.size * control.size, nv, tile_n,
                    rep.memory_limit / 3 / (sizeof(std::uint32_t) + 3 * sizeof(float)));
  Box3 scan_box;
  std::uint64_t triangles = 0, kept = 0, vertices_read = 0;
  double map_cpu = 0, write_s = 0;
  // --tolerance --reorder along the exact direction: the scan's positions, for its Draco coding
  // (one MESH chunk holds at most 2^21 vertices and triangles).
  const bool try_mesh = draco_asked && s.direction == Direction::kExact && nv <= (std::uint64_t(1) << 21);
  const bool try_positions = want_positions && nv <= (std::uint64_t(1) << 21);
  if (want_positions && !try_positions) rep.positions_fallback = "more than 2^21 vertices (one MESH chunk holds at most 2^21)";
  std::vector<float> scan_xyz(try_mesh || try_positions ? 3 * static_cast<std::size_t>(nv) : 0);
  const std::size_t tokens = 2 * static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()) + 2;
  const int level = s.zstd_level;
  std::deque<std::unique_ptr<Tile>> ready;
  PlyReader::Batch batch;
  bool vertices_done = false, have_held = false;
  const std::size_t read_n = std::max<std::size_t>(tile_n, std::size_t(1) << 16);
  // Triangles per TRIS chunk: 4 reads' worth (at most 2^20), so that the order-keeping codec
  // restarts rarely (each chunk codes its first uses afresh; formats/skin_connectivity.hpp).
  const std::size_t chunk_triangles = std::min<std::size_t>(4 * read_n, std::size_t(1) << 20);
  run_in_order<Tile>(
      tokens,
      [&](Tile& tile) {
        while (ready.empty() && !vertices_done) {
          if (interrupt_requested()) throw Interrupted();
          if (!scan.next(&batch, read_n) || batch.kind != PlyReader::Batch::Kind::kVertices) {
            have_held = batch.kind == PlyReader::Batch::Kind::kTriangles && !batch.triangles.empty();
            vertices_done = true;
            tiles.finish(&ready);
            break;
          }
          const std::size_t n = batch.xyz.size() / 3;
          if (batch.first != vertices_read) throw InputError(s.scan_path, "", "vertex batches out of order");
          for (std::size_t i = 0; i < n; ++i) scan_box.extend(batch.xyz.data() + 3 * i);
          tiles.add(batch.first, batch.xyz.data(), n, &ready);
          vertices_read += n;
          if (s.progress) s.progress(scan.fraction());
        }
        if (ready.empty()) return false;
        tile = std::move(*ready.front());
        ready.pop_front();
        return true;
      },
      [&](Tile& tile) {
        const auto t0 = Clock::now();
        const std::size_t n = tile.ids.size();
        tile.records.resize(n);
        if (grid_mapper)
          grid_mapper->map(tile.xyz.data(), n, tile.records.data(), &tile.stats);
        else
          sweep_mapper->map(tile.xyz.data(), n, tile.records.data(), &tile.stats);
        if (s.tolerance > 0) {
          std::vector<float> back(3 * n);
          reconstruct_points(control.mesh.xyz, control.normals, control.mesh.triangles, tile.records, s.direction, back);
          for (std::size_t i = 0; i < n; ++i)
            if (tile.records[i].triangle != kNoTriangle) tile.rebuild_error = std::max(tile.rebuild_error, distance3(&back[3 * i], &tile.xyz[3 * i]));
        }
        store.put(tile.ids.data(), tile.records.data(), n);
        if (try_mesh || try_positions)
          for (std::size_t i = 0; i < n; ++i) std::copy_n(tile.xyz.data() + 3 * i, 3, scan_xyz.data() + 3 * std::size_t(tile.ids[i]));
        for (std::size_t i = 0; i < n; ++i)
          if (tile.records[i].triangle == kNoTriangle) holes.add(tile.ids[i], tile.xyz.data() + 3 * i);
        tile.map_seconds = since(t0);
        std::vector<float>().swap(tile.xyz);  // freed before the tile waits for its turn
        std::vector<MappingRecord>().swap(tile.records);
      },
      [&](Tile& tile) {
        rep.stats.merge(tile.stats);
        rep.exact_rebuild_max = std::max(rep.exact_rebuild_max, tile.rebuild_error);
        map_cpu += tile.map_seconds;
        ++rep.tiles;
      });
  throw_if_interrupted();
  rep.tiles_flushed_early = tiles.flushed_early();
  rep.tiles_flushed_idle = tiles.flushed_idle();
  if (vertices_read != nv) throw InputError(s.scan_path, "", "the scan holds " + std::to_string(vertices_read) + " vertices, its header " + std::to_string(nv));

  rep.seconds_tiles = since(t);
  // 2. The records in vertex order, encoded in parallel, written in order.
  const auto t_enc = Clock::now();
  // --reorder: every triangle read now, the vertices renumbered in the order meshoptimizer's
  // vertex cache and fetch optimizations give (vertices no triangle uses after them, in file
  // order), the records taken in that order.
  const bool record_holes = holes.size() > 0 && s.fill_radius > 0 && scan_box.diagonal() > 0;
  std::vector<VertexIndex> reordered_triangles, file_triangles;
  std::vector<MappingRecord> reordered_records, file_records;
  std::vector<std::uint32_t> new_of_old;
  const bool triangles_in_memory = s.reorder || try_positions;
  if (triangles_in_memory) {
    std::vector<VertexIndex> tris;
    while (have_held || scan.next(&batch, read_n)) {
      if (batch.kind != PlyReader::Batch::Kind::kTriangles) throw InputError(s.scan_path, "", "vertices after the faces");
      have_held = false;
      tris.insert(tris.end(), batch.triangles.begin(), batch.triangles.end());
      throw_if_interrupted();
    }
    file_triangles.swap(tris);
    file_records.resize(static_cast<std::size_t>(nv));
    for (std::uint64_t first = 0; first < nv; first += tile_n) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(tile_n, nv - first));
      store.get(first, n, file_records.data() + first);
    }
    if (s.reorder) h.order = VertexOrder::kReordered;
  }
  // meshoptimizer's order (not needed when the scan goes through Draco, which finds its own).
  const auto codec_order = [&] {
    std::vector<VertexIndex> optimized(file_triangles.size());
    meshopt_optimizeVertexCache(optimized.data(), file_triangles.data(), file_triangles.size(), static_cast<std::size_t>(nv));
    new_of_old.resize(static_cast<std::size_t>(nv));
    std::uint32_t used = static_cast<std::uint32_t>(meshopt_optimizeVertexFetchRemap(new_of_old.data(), optimized.data(), optimized.size(), static_cast<std::size_t>(nv)));
    for (std::uint32_t& v : new_of_old)
      if (v == ~0u) v = used++;
    for (VertexIndex& v : optimized) v = new_of_old[v];
    reordered_triangles.swap(optimized);
    reordered_records.resize(static_cast<std::size_t>(nv));
    for (std::size_t i = 0; i < static_cast<std::size_t>(nv); ++i) reordered_records[new_of_old[i]] = file_records[i];
    if (record_holes) holes.renumber(new_of_old);  // the codec's order then (below)
  };
  const bool mesh_possible = try_mesh && !record_holes && file_triangles.size() <= 3 * (std::size_t(1) << 21);
  if (draco_asked && !mesh_possible)
    rep.mesh_fallback = s.direction != Direction::kExact ? "--direction thesis (the walks map along the exact direction)"
                        : record_holes                   ? "unmapped vertices recorded for --unmapped rbf (a HOLE table)"
                                                         : "more than 2^21 vertices or triangles (one MESH chunk holds at most 2^21)";
  if (s.reorder && !mesh_possible && !try_positions) codec_order();
  std::vector<std::uint64_t> mapped((nv + 63) / 64, 0);  // one bit per vertex
  if (record_holes)
    holes.prepare(s.fill_radius * scan_box.diagonal(),
                  static_cast<std::size_t>(std::clamp<int>(s.fill_neighbours, 1, static_cast<int>(kMaxFillNeighbours))));
  // --tolerance: the grid, from the budget the exact records leave (their rebuilds lie within
  // exact_rebuild_max of the scan) and the control's longest edge.
  RecordGrid grid;
  double budget = 0;
  if (s.tolerance > 0) {
    h.record_encoding = kSkinEncodingGrid;
    h.tolerance_relative = s.tolerance;
    h.tolerance = s.tolerance * scan_box.diagonal();
    budget = h.tolerance - rep.exact_rebuild_max;
    if (!(budget > 0))
      throw SettingsError("--tolerance", [&] {
        char why[400];
        std::snprintf(why, sizeof why,
                      "%.3g (%.3g here) leaves no room for a grid: the exact records themselves rebuild up to %.3g from the scan along --direction %s "
                      "(--direction exact rebuilds within float precision; or give a larger --tolerance)",
                      s.tolerance, h.tolerance, rep.exact_rebuild_max, s.direction == Direction::kThesis ? "thesis" : "exact");
        return std::string(why);
      }());
    double longest = 0;
    const auto& xyz = control.mesh.xyz;
    const auto& tri = control.mesh.triangles;
    for (std::size_t f = 0; f + 2 < tri.size(); f += 3)
      for (int k = 0; k < 3; ++k) longest = std::max(longest, distance3(&xyz[3 * tri[f + k]], &xyz[3 * tri[f + (k + 1) % 3]]));
    if (budget > 0 && longest > 0) {
      grid.uv_steps = static_cast<std::uint32_t>(std::min(std::ceil(longest / (kUvShare * budget)), double(std::uint32_t(1) << 24)));
      grid.d_step = kDStepShare * budget;
    } else {
      grid.uv_steps = 1;  // no budget left: every record is stored exactly
      grid.d_step = std::max(h.tolerance, 1e-300);
    }
    h.grid = grid;
  }
  std::atomic<std::uint64_t> grid_escapes{0}, encoded_escapes{0};
  std::mutex grid_mutex;
  double grid_error = 0;
  // The header rewritten with the final counts, the file committed, the report completed.
  const auto finish_skin = [&] {
    const auto t_fin = Clock::now();
    writer.finish(h);
    write_s += since(t_fin);
    rep.skin_bytes = writer.bytes_written();
    rep.seconds_stream = since(t);
    rep.map_cpu_seconds = map_cpu;
    rep.write_seconds = write_s;
    rep.header = h;
    rep.capture_control_unused = s.capture_control_reference && !mesh_encoding(h.record_encoding);
    rep.seconds_total = since(t_start);
    return rep;
  };
  // A skin of one MESH chunk (2.1 or 2.2): the header's counts from the file's triangles and
  // records, the chunk written, the file committed.
  const auto write_mesh_chunk = [&](const EncodedChunk& chunk, std::uint64_t escapes_triangle, std::uint64_t escapes_exact, std::uint64_t links,
                                    double max_error, std::vector<std::uint32_t>* order) {
    h.chunk_vertices = static_cast<std::uint32_t>(nv);
    h.scan_triangles = file_triangles.size() / 3;
    h.mapped_vertices = rep.stats.mapped;
    for (std::size_t i = 0; i < file_triangles.size(); i += 3) {
      const VertexIndex x = file_triangles[i], y = file_triangles[i + 1], z = file_triangles[i + 2];
      kept += file_records[x].triangle != kNoTriangle && file_records[y].triangle != kNoTriangle && file_records[z].triangle != kNoTriangle;
      rep.scan_repeated_index_triangles += x == y || y == z || x == z;
    }
    h.kept_triangles = kept;
    h.scan_diagonal = scan_box.diagonal();
    rep.mesh_escapes_triangle = escapes_triangle;
    rep.mesh_escapes_exact = escapes_exact;
    rep.mesh_links = links;
    rep.skin_vertex_of_scan = std::move(*order);
    rep.grid_escapes = escapes_triangle + escapes_exact;
    rep.grid_max_error = max_error;
    rep.seconds_encode = since(t_enc);
    const auto t_write = Clock::now();
    writer.write(chunk);
    write_s += since(t_write);
    return finish_skin();
  };
  // --tolerance --reorder with --codec auto: the positions' own coder and Draco both tried, the
  // smaller skin written (Draco's predictor wins on some smooth scans, the match classes and the
  // parallelograms on lattice and grid-like ones; measured in the README).
  PositionSkinEncoding pos;
  std::vector<std::uint32_t> pos_order;
  bool pos_ok = false;
  const auto write_positions = [&] {
    h.record_encoding = kSkinEncodingPositions;
    h.minor = 4;  // 2.4: lattice tables in the positions, the capture control carried or by reference
    h.grid = RecordGrid{0, pos.step};  // the positions' cube grid (0: exact)
    rep.positions_coded = true;
    rep.position_coding = pos.coded;
    rep.capture_control_referenced = s.capture_control_reference;
    return write_mesh_chunk(pos.chunk, pos.escapes_triangle, pos.escapes_exact, pos.links, pos.max_error, &pos_order);
  };
  if (try_positions) {
    std::vector<char> used(static_cast<std::size_t>(nv), 0);
    for (VertexIndex v : file_triangles) used[v] = 1;
    const std::size_t lone = static_cast<std::size_t>(std::count(used.begin(), used.end(), 0));
    if (record_holes) rep.positions_fallback = "unmapped vertices recorded for --unmapped rbf (a HOLE table)";
    else if (file_triangles.empty()) rep.positions_fallback = "the scan has no triangles";
    else if (file_triangles.size() > 3 * (std::size_t(1) << 21)) rep.positions_fallback = "more than 2^21 triangles (one MESH chunk holds at most 2^21)";
    else if (lone) rep.positions_fallback = std::to_string(lone) + (lone == 1 ? " vertex" : " vertices") + " in no triangle";
    const float origin[3] = {scan_box.lo[0], scan_box.lo[1], scan_box.lo[2]};
    pos_ok = rep.positions_fallback.empty() && encode_position_skin(control, capture_xyz, ms.heuristics, scan_xyz, file_triangles, file_records,
                                                                     s.reorder, h.tolerance, origin, level, &pos, &pos_order, s.capture_control_reference);
    if (pos_ok && !mesh_possible) return write_positions();
    if (!pos_ok) {
      if (rep.positions_fallback.empty()) rep.positions_fallback = pos.fallback;
      if (!mesh_possible) {  // (else Draco reads the file's triangles, and the codec's order follows if it fails too)
        if (s.reorder) codec_order();
        else reordered_triangles.swap(file_triangles);  // the TRIS chunks below read them from memory
      }
    }
  }
  if (mesh_possible) {
    // Every vertex must lie in a triangle for Draco to give it back.
    std::vector<char> used(static_cast<std::size_t>(nv), 0);
    for (VertexIndex v : file_triangles) used[v] = 1;
    MeshSkinEncoding enc;
    std::vector<std::uint32_t> order;
    const float origin[3] = {scan_box.lo[0], scan_box.lo[1], scan_box.lo[2]};
    const std::size_t lone = static_cast<std::size_t>(std::count(used.begin(), used.end(), 0));
    if (file_triangles.empty()) rep.mesh_fallback = "the scan has no triangles";
    else if (lone) rep.mesh_fallback = std::to_string(lone) + (lone == 1 ? " vertex" : " vertices") + " in no triangle (Draco keeps only the vertices of faces)";
    if (rep.mesh_fallback.empty() &&
        encode_mesh_skin(base, s.subdivide_levels, s.normals, s.alpha, scan_xyz, file_triangles, file_records, h.tolerance, origin, level,
                         &enc, &order, s.capture_control_reference)) {
      if (pos_ok && pos.chunk.bytes.size() <= enc.chunk.bytes.size()) {
        rep.mesh_fallback = "the positions' own coder is smaller (" + std::to_string(pos.chunk.bytes.size()) + " against " +
                            std::to_string(enc.chunk.bytes.size()) + " bytes through Draco)";
        return write_positions();
      }
      if (pos_ok)
        rep.positions_fallback = "the scan through Draco is smaller (" + std::to_string(enc.chunk.bytes.size()) + " against " +
                                 std::to_string(pos.chunk.bytes.size()) + " bytes)";
      h.record_encoding = kSkinEncodingMesh;
      h.minor = s.capture_control_reference ? 4 : 1;  // 2.4 for MESH 4: its capture control by reference
      rep.capture_control_referenced = s.capture_control_reference;
      h.order = VertexOrder::kReordered;
      rep.mesh_coded = true;
      return write_mesh_chunk(enc.chunk, enc.escapes_triangle, enc.escapes_exact, enc.links, enc.max_error, &order);
    }
    if (rep.mesh_fallback.empty()) rep.mesh_fallback = enc.fallback;
    if (pos_ok) return write_positions();
  }
  // Records from here on. In --codec auto, a Draco candidate was captured on the control in
  // first-use order, as the positions need (the same records to the last bits or so: 2.1's walks
  // bind loosely), so it may differ by a few escapes from a --codec draco skin.
  std::vector<float>().swap(scan_xyz);
  if (mesh_possible) codec_order();
  if (s.reorder) {
    // The codec's order is not always the smaller (a generated grid's own order beats it): both
    // are encoded (their bytes counted, not kept) and the smaller one written. With unmapped
    // vertices to record for a fill, the codec's order.
    if (!record_holes) {
      const auto skin_bytes = [&](const std::vector<MappingRecord>& recs, const std::vector<VertexIndex>& tris, bool keep_corners) {
        std::atomic<std::uint64_t> bytes{0};
        const std::size_t tri_n = 3 * chunk_triangles;
        const std::size_t vchunks = static_cast<std::size_t>((nv + tile_n - 1) / tile_n), tchunks = (tris.size() + tri_n - 1) / tri_n;
        tbb::parallel_for(std::size_t(0), vchunks + tchunks, [&](std::size_t k) {
          if (k < vchunks) {
            const std::size_t b = k * tile_n, e = std::min<std::size_t>(b + tile_n, recs.size());
            std::vector<MappingRecord> c(recs.begin() + std::ptrdiff_t(b), recs.begin() + std::ptrdiff_t(e));
            std::atomic<std::uint64_t> unused{0};
            std::mutex mu;
            double err = 0;
            if (s.tolerance > 0) snap_records(control, s.direction, grid, budget, &c, &unused, &mu, &err);
            bytes += encode_vertex_chunk(b, c, level, grid).bytes.size();
          } else {
            const std::size_t b = (k - vchunks) * tri_n, e = std::min(b + tri_n, tris.size());
            bytes += encode_triangle_chunk(b / 3, Span<const VertexIndex>(tris.data() + b, e - b), level, keep_corners).bytes.size();
          }
        });
        return bytes.load();
      };
      rep.reorder_file_bytes = skin_bytes(file_records, file_triangles, true);
      rep.reorder_codec_bytes = skin_bytes(reordered_records, reordered_triangles, false);
      if (rep.reorder_file_bytes <= rep.reorder_codec_bytes) {
        reordered_records.swap(file_records);
        reordered_triangles.swap(file_triangles);
        h.order = VertexOrder::kFile;
      }
    }
    std::vector<MappingRecord>().swap(file_records);
    std::vector<VertexIndex>().swap(file_triangles);
    std::vector<std::uint32_t>().swap(new_of_old);
  }
  {
    std::uint64_t next = 0;
    struct Chunk {
      std::uint64_t first = 0;
      std::vector<MappingRecord> records;
      EncodedChunk encoded;
      std::vector<HoleCollector::Candidate> neighbours;
    };
    run_in_order<Chunk>(
        tokens,
        [&](Chunk& c) {
          if (next >= nv) return false;
          c.first = next;
          c.records.resize(static_cast<std::size_t>(std::min<std::uint64_t>(tile_n, nv - next)));
          if (s.reorder)
            std::copy_n(reordered_records.begin() + std::ptrdiff_t(next), c.records.size(), c.records.begin());
          else if (triangles_in_memory)  // the store was read out for the positions' coding
            std::copy_n(file_records.begin() + std::ptrdiff_t(next), c.records.size(), c.records.begin());
          else
            store.get(next, c.records.size(), c.records.data());
          next += c.records.size();
          return true;
        },
        [&](Chunk& c) {
          if (record_holes) {
            // Each mapped record rebuilt on this control: its position in the scan.
            std::vector<float> xyz(3 * c.records.size());
            reconstruct_points(control.mesh.xyz, control.normals, control.mesh.triangles, c.records, Direction::kExact, xyz);
            holes.candidates(c.first, c.records.data(), xyz.data(), c.records.size(), &c.neighbours);
          }
          if (s.tolerance > 0) snap_records(control, s.direction, grid, budget, &c.records, &grid_escapes, &grid_mutex, &grid_error);
          std::uint64_t off_grid = 0;
          c.encoded = encode_vertex_chunk(c.first, c.records, level, grid, &off_grid);
          encoded_escapes += off_grid;
        },
        [&](Chunk& c) {
          const auto t0 = Clock::now();
          for (std::size_t i = 0; i < c.records.size(); ++i)
            if (c.records[i].triangle != kNoTriangle) {
              const std::uint64_t v = c.first + i;
              mapped[v >> 6] |= std::uint64_t(1) << (v & 63);
            }
          writer.write(c.encoded);
          if (record_holes) holes.merge(c.neighbours);
          write_s += since(t0);
        });
  }
  if (record_holes) {
    const HoleTable table = holes.table();
    if (hole_chunk_raw_size(table) <= kMaxHoleChunkRaw) {
      rep.hole_vertices = table.holes.size();
      for (std::size_t k = 0; k < table.holes.size(); ++k) rep.holes_without_neighbours += table.offsets[k + 1] == table.offsets[k];
      writer.write(encode_hole_chunk(table, level));
    } else {
      rep.hole_table_too_large = table.holes.size();  // a rebuild removes them (4.4, first course)
    }
  }
  throw_if_interrupted();
  rep.grid_escapes = encoded_escapes.load();  // those the check kept exact and any off the grid's range
  rep.grid_max_error = s.tolerance > 0 ? grid_error + rep.exact_rebuild_max : 0;
  rep.seconds_encode = since(t_enc);
  rep.spill_bytes = store.file_bytes();
  const auto is_mapped = [&](VertexIndex v) { return (mapped[v >> 6] >> (v & 63)) & 1; };

  // 3. The scan's triangles, streamed as they are read.
  const auto t_tris = Clock::now();
  struct Tris {
    std::uint64_t first = 0;
    std::vector<VertexIndex> triangles;
    EncodedChunk encoded;
    std::uint64_t kept = 0, repeated = 0;
  };
  // Every vertex mapped (the default): every triangle kept, no lookup (in a shuffled file each is
  // a cache miss: 3 per triangle).
  const bool all_mapped = rep.stats.mapped == nv;
  bool triangles_read = false;
  run_in_order<Tris>(
      tokens,
      [&](Tris& c) {
        if (triangles_in_memory) {
          const std::size_t at = static_cast<std::size_t>(3 * triangles);
          if (at >= reordered_triangles.size()) return false;
          const std::size_t k = std::min<std::size_t>(3 * chunk_triangles, reordered_triangles.size() - at);
          c.first = triangles;
          c.triangles.assign(reordered_triangles.begin() + std::ptrdiff_t(at), reordered_triangles.begin() + std::ptrdiff_t(at + k));
          triangles += k / 3;
          return true;
        }
        if (triangles_read) return false;
        if (!have_held) {
          if (!scan.next(&batch, read_n)) return false;
          if (batch.kind != PlyReader::Batch::Kind::kTriangles) throw InputError(s.scan_path, "", "vertices after the faces");
        }
        have_held = false;
        c.first = triangles;
        c.triangles.swap(batch.triangles);
        while (c.triangles.size() < 3 * chunk_triangles) {
          if (!scan.next(&batch, std::min(read_n, chunk_triangles - c.triangles.size() / 3))) {
            triangles_read = true;
            break;
          }
          if (batch.kind != PlyReader::Batch::Kind::kTriangles) throw InputError(s.scan_path, "", "vertices after the faces");
          c.triangles.insert(c.triangles.end(), batch.triangles.begin(), batch.triangles.end());
        }
        triangles += c.triangles.size() / 3;
        if (s.progress) s.progress(scan.fraction());
        return true;
      },
      [&](Tris& c) {
        if (!c.triangles.empty()) c.encoded = encode_triangle_chunk(c.first, c.triangles, level, h.order == VertexOrder::kFile);
        const std::vector<VertexIndex>& tr = c.triangles;
        for (std::size_t i = 0; i < tr.size(); i += 3) {
          const VertexIndex x = tr[i], y = tr[i + 1], z = tr[i + 2];
          c.kept += all_mapped || (is_mapped(x) && is_mapped(y) && is_mapped(z));
          c.repeated += x == y || y == z || x == z;
        }
      },
      [&](Tris& c) {
        const auto t0 = Clock::now();
        kept += c.kept;
        rep.scan_repeated_index_triangles += c.repeated;
        if (!c.encoded.bytes.empty()) writer.write(c.encoded);
        write_s += since(t0);
      });
  throw_if_interrupted();
  // A point set (vertices, no faces) has no surface to rebuild: its skin would rebuild nothing.
  if (triangles == 0)
    throw InputError(s.scan_path, "", "the scan has " + std::to_string(nv) + " vertices and no triangles (a point set): a 3D skin captures a surface");
  rep.seconds_triangles = since(t_tris);
  h.scan_triangles = triangles;
  h.mapped_vertices = rep.stats.mapped;
  h.kept_triangles = kept;
  h.scan_diagonal = scan_box.diagonal();
  return finish_skin();
}

}  // namespace dermis

// The capture: control, scan tiles through a TBB pipeline, the skin written as it maps.
#include "engine/skin/parameterize.hpp"

#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <memory>
#include <mutex>

#include "formats/interrupt.hpp"
#include "engine/skin/grid_search.hpp"
#include "engine/skin/sweep.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"

namespace dermis {

namespace {


// Batches of the scan in file order: streamed from a PLY, or cut from a mesh in memory.
class ScanSource {
 public:
  // `given`: the scan already in memory (not copied; it must outlive the source).
  ScanSource(const std::string& path, const TriangleMesh* given) {
    if (given) {
      mem_ = given;
      vertices_ = given->vertex_count();
      return;
    }
    if (detect_mesh_format(path) == MeshFormat::kPly) {
      ply_ = std::make_unique<PlyReader>(ByteSource::open_file(path));
      if (ply_->vertices_before_faces()) {
        vertices_ = ply_->vertex_count();
        return;
      }
      ply_.reset();
    }
    mesh_ = read_mesh(path);
    validate_mesh(mesh_, path);
    mem_ = &mesh_;
    vertices_ = mesh_.vertex_count();
  }
  ScanSource(const ScanSource&) = delete;
  ScanSource& operator=(const ScanSource&) = delete;
  bool streamed() const { return ply_ != nullptr; }
  std::uint64_t vertices() const { return vertices_; }
  double fraction() const {
    if (ply_) return double(ply_->bytes_read()) / double(std::max<std::uint64_t>(1, ply_->file_size()));
    return double(pos_v_ + pos_t_) / double(std::max<std::size_t>(1, mem_->vertex_count() + mem_->triangle_count()));
  }
  bool next(PlyReader::Batch* b, std::size_t max) {
    if (ply_) return ply_->next(b, max);
    if (pos_v_ < mem_->vertex_count()) {
      const std::size_t n = std::min(max, mem_->vertex_count() - pos_v_);
      b->kind = PlyReader::Batch::Kind::kVertices;
      b->first = pos_v_;
      b->xyz.assign(mem_->xyz.begin() + 3 * pos_v_, mem_->xyz.begin() + 3 * (pos_v_ + n));
      pos_v_ += n;
      return true;
    }
    if (pos_t_ < mem_->triangle_count()) {
      const std::size_t n = std::min(max, mem_->triangle_count() - pos_t_);
      b->kind = PlyReader::Batch::Kind::kTriangles;
      b->first = pos_t_;
      b->triangles.assign(mem_->triangles.begin() + 3 * pos_t_, mem_->triangles.begin() + 3 * (pos_t_ + n));
      pos_t_ += n;
      return true;
    }
    return false;
  }

 private:
  std::unique_ptr<PlyReader> ply_;
  TriangleMesh mesh_;                  // read whole (not a PLY with vertices first)
  const TriangleMesh* mem_ = nullptr;  // the scan in memory: mesh_ or the caller's
  std::uint64_t vertices_ = 0;
  std::size_t pos_v_ = 0, pos_t_ = 0;
};

struct Tile {
  PlyReader::Batch batch;
  std::vector<MappingRecord> records;
  EncodedChunk chunk;
  MappingStats stats;
  std::uint64_t first_triangle = 0;
  double map_seconds = 0;
};

}  // namespace

const char* to_string(SearchMode m) {
  switch (m) {
    case SearchMode::kGrid: return "grid";
    case SearchMode::kSweep: return "sweep";
    default: return "auto";
  }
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
  Control control = prepare_control(base, s.subdivide_levels, s.normals);
  control.base_query = s.control_query;
  rep.seconds_subdivide = since(t);
  throw_if_interrupted();

  t = Clock::now();
  ScanSource scan(s.scan_path, s.scan_mesh);
  rep.streamed = scan.streamed();
  rep.seconds_open_scan = since(t);
  const std::uint64_t nv = scan.vertices();
  rep.search = s.search != SearchMode::kAuto ? s.search
               : control.mesh.triangle_count() > nv ? SearchMode::kSweep : SearchMode::kGrid;
  std::size_t tile_n = s.tile_vertices;
  if (tile_n == 0 && rep.search == SearchMode::kGrid) tile_n = std::size_t(1) << 16;
  if (tile_n == 0) {
    constexpr std::uint64_t kMaxSweepTile = std::uint64_t(1) << 21;
    const std::uint64_t tiles = std::max<std::uint64_t>(1, (nv + kMaxSweepTile - 1) / kMaxSweepTile);
    tile_n = static_cast<std::size_t>(std::max<std::uint64_t>(4096, ((nv + tiles - 1) / tiles + 4095) / 4096 * 4096));
  }
  rep.tile_vertices = tile_n;

  t = Clock::now();
  const MappingSettings ms = mapping_settings(s, control);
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
  h.scan_vertices = scan.vertices();
  h.chunk_vertices = static_cast<std::uint32_t>(tile_n);
  SkinWriter writer(s.output_path, h);

  std::vector<std::uint8_t> mapped(scan.vertices(), 0);
  Box3 scan_box;
  std::uint64_t triangles = 0, kept = 0;
  double map_cpu = 0, write_s = 0;
  const std::size_t tokens = 2 * static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()) + 2;
  const int level = s.zstd_level;
  tbb::parallel_pipeline(
      tokens,
      tbb::make_filter<void, std::shared_ptr<Tile>>(
          tbb::filter_mode::serial_in_order,
          [&](tbb::flow_control& fc) -> std::shared_ptr<Tile> {
            if (interrupt_requested()) throw Interrupted();
            auto tile = std::make_shared<Tile>();
            if (!scan.next(&tile->batch, rep.tile_vertices)) {
              fc.stop();
              return nullptr;
            }
            if (tile->batch.kind == PlyReader::Batch::Kind::kTriangles) {
              tile->first_triangle = triangles;
              triangles += tile->batch.triangles.size() / 3;
            }
            if (s.progress) s.progress(scan.fraction());
            return tile;
          }) &
          tbb::make_filter<std::shared_ptr<Tile>, std::shared_ptr<Tile>>(
              tbb::filter_mode::parallel,
              [&](std::shared_ptr<Tile> tile) {
                const auto t0 = Clock::now();
                PlyReader::Batch& b = tile->batch;
                if (b.kind == PlyReader::Batch::Kind::kVertices) {
                  const std::size_t n = b.xyz.size() / 3;
                  tile->records.resize(n);
                  if (grid_mapper)
                    grid_mapper->map(b.xyz.data(), n, tile->records.data(), &tile->stats);
                  else
                    sweep_mapper->map(b.xyz.data(), n, tile->records.data(), &tile->stats);
                  tile->map_seconds = since(t0);
                  tile->chunk = encode_vertex_chunk(b.first, tile->records, level);
                } else if (!b.triangles.empty()) {
                  tile->chunk = encode_triangle_chunk(tile->first_triangle, b.triangles, level);
                }
                return tile;
              }) &
          tbb::make_filter<std::shared_ptr<Tile>, void>(
              tbb::filter_mode::serial_in_order, [&](std::shared_ptr<Tile> tile) {
                const auto t0 = Clock::now();
                const PlyReader::Batch& b = tile->batch;
                if (b.kind == PlyReader::Batch::Kind::kVertices) {
                  for (std::size_t i = 0; i < tile->records.size(); ++i) {
                    mapped[b.first + i] = tile->records[i].triangle != kNoTriangle;
                    scan_box.extend(b.xyz.data() + 3 * i);
                  }
                  rep.stats.merge(tile->stats);
                  map_cpu += tile->map_seconds;
                } else {
                  for (std::size_t i = 0; i < b.triangles.size(); i += 3) {
                    const VertexIndex x = b.triangles[i], y = b.triangles[i + 1], z = b.triangles[i + 2];
                    kept += mapped[x] && mapped[y] && mapped[z];
                    rep.scan_repeated_index_triangles += x == y || y == z || x == z;
                  }
                }
                if (!tile->chunk.bytes.empty()) writer.write(tile->chunk);
                write_s += since(t0);
              }));
  throw_if_interrupted();
  h.scan_triangles = triangles;
  h.mapped_vertices = rep.stats.mapped;
  h.kept_triangles = kept;
  h.scan_diagonal = scan_box.diagonal();
  const auto t_fin = Clock::now();
  writer.finish(h);
  write_s += since(t_fin);
  rep.skin_bytes = writer.bytes_written();
  rep.seconds_stream = since(t);
  rep.map_cpu_seconds = map_cpu;
  rep.write_seconds = write_s;
  rep.header = h;
  rep.seconds_total = since(t_start);
  return rep;
}

}  // namespace dermis

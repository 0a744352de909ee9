// The rebuild: the skin streamed, every record rebuilt on the control, a PLY written.
#include "engine/skin/reconstruct.hpp"


#include <chrono>
#include <exception>
#include <cstring>
#include <filesystem>
#include <memory>

#include <tbb/task_arena.h>

#include <atomic>

#include "engine/parallel.hpp"
#include "engine/pipeline.hpp"
#include "formats/interrupt.hpp"
#include "engine/timing.hpp"
#include "formats/text.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "engine/skin/hole_fill.hpp"
#include "engine/skin/mesh_records.hpp"

namespace dermis {

void reconstruct_all(const Control& control, Span<const MappingRecord> records, Direction direction, Span<float> out,
                     double offset_factor, const std::string& source) {
  parallel_for(records.size(), 8192, [&](const IndexRange& r) {
    reconstruct_records(control, records.subspan(r.begin(), r.size()), direction, out.subspan(3 * r.begin(), 3 * r.size()),
                        offset_factor, source);
  });
}

namespace {

// Which scan vertices a rebuild keeps: the mapped ones that lie in at least one kept triangle
// (all three corners mapped). A first pass over the skin, so the output has no unreferenced
// vertex (thesis 4.4's first course removes an unmapped vertex with its triangles; a mapped
// vertex whose triangles all went with them is removed too).
// `in_scan_triangles`: how many scan vertices lie in any of the scan's triangles at all.
// `holes` (may be null): the unmapped vertices that the RBF fill will rebuild count as mapped;
// the skin's HOLE table is copied there (empty if it has none).
std::vector<bool> referenced_vertices(const std::string& skin_path, std::uint64_t* in_scan_triangles, std::uint64_t* kept_triangles,
                                      HoleTable* holes = nullptr) {
  SkinReader skin = SkinReader::open(skin_path);
  std::vector<bool> mapped, kept, used;
  SkinChunk c;
  while (skin.next(&c)) {
    throw_if_interrupted();
    if (c.type == SkinChunk::Type::kVertices) {
      for (const MappingRecord& r : c.records) mapped.push_back(r.triangle != kNoTriangle);
      continue;
    }
    if (kept.empty() && holes && skin.holes()) {
      *holes = *skin.holes();
      for (std::size_t k = 0; k < holes->holes.size(); ++k)
        if (fillable(*holes, k)) mapped[holes->holes[k]] = true;
    }
    if (kept.empty()) kept.assign(mapped.size(), false);
    if (used.empty()) used.assign(mapped.size(), false);
    for (std::size_t i = 0; i + 2 < c.triangles.size(); i += 3) {
      const VertexIndex* t = c.triangles.data() + i;
      used[t[0]] = used[t[1]] = used[t[2]] = true;
      if (mapped[t[0]] && mapped[t[1]] && mapped[t[2]]) {
        kept[t[0]] = kept[t[1]] = kept[t[2]] = true;
        ++*kept_triangles;
      }
    }
  }
  if (kept.empty()) kept.assign(mapped.size(), false);
  *in_scan_triangles = 0;
  for (bool u : used) *in_scan_triangles += u;
  return kept;
}

// The output: a PLY streamed, any other mesh format gathered and written at the end.
class MeshSink {
 public:
  MeshSink(const std::string& path, std::uint64_t vertices, std::uint64_t triangles, const std::string& comment)
      : path_(path), comment_(comment) {
    check_mesh_output(path);
    const std::string e = std::filesystem::path(path).extension().string();
    if (e == ".ply" || e == ".PLY") ply_ = std::make_unique<PlyWriter>(path, vertices, triangles, comment);
  }
  void write_vertices(const float* xyz, std::size_t n) {
    if (ply_) return ply_->write_vertices(xyz, n);
    mesh_.xyz.insert(mesh_.xyz.end(), xyz, xyz + 3 * n);
  }
  void write_triangles(const VertexIndex* t, std::size_t n) {
    if (ply_) return ply_->write_triangles(t, n);
    mesh_.triangles.insert(mesh_.triangles.end(), t, t + 3 * n);
  }
  bool streams() const { return ply_ != nullptr; }
  // `encoded`: the same triangles through encode_ply_faces (when streams()).
  void write_triangles(const VertexIndex* t, std::size_t n, const std::vector<unsigned char>& encoded) {
    if (ply_) return ply_->write_encoded_triangles(encoded, n);
    write_triangles(t, n);
  }
  void commit() {
    if (ply_) return ply_->commit();
    write_mesh(path_, mesh_, comment_);
  }

 private:
  std::string path_, comment_;
  std::unique_ptr<PlyWriter> ply_;
  TriangleMesh mesh_;
};

// The rebuild in one pass over the skin, chunks decoded, rebuilt and encoded in parallel and
// written in order, on the assumption that every mapped vertex lies in a kept triangle (so the
// output's vertices are the mapped ones, known from the header). Returns false, leaving no
// output, when a mapped vertex turns out to lie in no kept triangle: the caller then runs the two
// passes of referenced_vertices.
bool reconstruct_in_one_pass(const ReconstructSettings& s, const Control& control, ReconstructReport* rep) {
  SkinReader skin = SkinReader::open(s.skin_path);
  const SkinHeader& h = skin.header();
  const std::uint64_t nv = h.scan_vertices;
  // Every vertex mapped: every triangle is kept and the output numbering is the scan's.
  const bool all_mapped = h.mapped_vertices == nv;
  auto out = std::make_unique<MeshSink>(s.output_path, h.mapped_vertices, h.kept_triangles,
                                        std::string("dermis reconstruct, direction ") + to_string(rep->direction));
  const bool encode = out->streams();
  // Per scan vertex: bit 0 in a scan triangle, bit 1 in a kept one (relaxed stores from the
  // workers when every vertex is mapped; the in-order stage otherwise). Allocated once every
  // vertex chunk has been framed, so its size is one the file has shown it holds.
  std::unique_ptr<std::atomic<std::uint8_t>[]> used;
  const auto allocate_used = [&] {
    if (used) return;
    used.reset(new std::atomic<std::uint8_t>[nv]);
    parallel_for(nv, 1 << 20, [&](const IndexRange& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) used[i].store(0, std::memory_order_relaxed);
    });
  };
  std::vector<OutputVertex> remap;  // scan vertex -> output vertex, unless all are mapped
  if (!all_mapped) remap.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(nv, skin.file_size())));
  struct Item {
    StoredChunk stored;
    SkinChunk chunk;
    std::vector<float> xyz;               // the chunk's mapped vertices, rebuilt
    std::vector<VertexIndex> kept;        // its kept triangles, renumbered (not all mapped)
    std::vector<unsigned char> encoded;   // its faces as the PLY stores them
    double compute_seconds = 0;
  };
  VertexIndex next_out = 0;
  std::uint64_t done_vertices = 0;
  const std::size_t tokens = 2 * static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()) + 2;
  // A chunk header that fails is reported after the chunks before it have decoded: one of them
  // may hold an earlier error, and the first in the file is the one to report (as `info` does).
  std::exception_ptr framing_error;
  run_in_order<Item>(
      tokens,
      [&](Item& it) {
        if (framing_error) return false;
        try {
          if (!skin.next_stored(&it.stored)) return false;
        } catch (const InputError&) {
          framing_error = std::current_exception();
          return false;
        }
        if (!it.stored.vertices) allocate_used();
        return true;
      },
      [&](Item& it) {
        skin.decode(it.stored, &it.chunk);
        std::vector<unsigned char>().swap(it.stored.payload);
        if (it.chunk.type == SkinChunk::Type::kVertices) {
          const std::vector<MappingRecord>& rec = it.chunk.records;
          const auto t0 = Clock::now();
          std::vector<MappingRecord> mapped;
          const std::vector<MappingRecord>* src = &rec;
          if (!all_mapped) {
            mapped.reserve(rec.size());
            for (const MappingRecord& r : rec)
              if (r.triangle != kNoTriangle) mapped.push_back(r);
            src = &mapped;
          }
          it.xyz.resize(3 * src->size());
          reconstruct_records(control, *src, rep->direction, it.xyz, rep->offset_factor, s.skin_path);
          it.compute_seconds = since(t0);
        } else if (all_mapped) {
          const std::vector<VertexIndex>& t = it.chunk.triangles;
          for (VertexIndex v : t) used[v].store(3, std::memory_order_relaxed);
          if (encode) encode_ply_faces(t.data(), t.size() / 3, &it.encoded);
        }
      },
      [&](Item& it) {
        skin.account(it.chunk);
        if (it.chunk.type == SkinChunk::Type::kVertices) {
          const std::vector<MappingRecord>& rec = it.chunk.records;
          if (!all_mapped)
            for (const MappingRecord& r : rec) remap.push_back(r.triangle != kNoTriangle ? OutputVertex(next_out++) : kRemovedVertex);
          out->write_vertices(it.xyz.data(), it.xyz.size() / 3);
          rep->compute_seconds += it.compute_seconds;
          done_vertices += rec.size();
        } else {
          const std::vector<VertexIndex>& t = it.chunk.triangles;
          if (all_mapped) {
            out->write_triangles(t.data(), t.size() / 3, it.encoded);
            rep->output_triangles += t.size() / 3;
          } else {
            it.kept.clear();
            for (std::size_t i = 0; i + 2 < t.size(); i += 3) {
              const OutputVertex a = remap[t[i]], b = remap[t[i + 1]], d = remap[t[i + 2]];
              const bool keep = a != kRemovedVertex && b != kRemovedVertex && d != kRemovedVertex;
              const std::uint8_t mark = keep ? 3 : 1;
              for (int k = 0; k < 3; ++k) used[t[i + k]].fetch_or(mark, std::memory_order_relaxed);
              if (keep) it.kept.insert(it.kept.end(), {a.value(), b.value(), d.value()});
            }
            if (encode) encode_ply_faces(it.kept.data(), it.kept.size() / 3, &it.encoded);
            out->write_triangles(it.kept.data(), it.kept.size() / 3, it.encoded);
            rep->output_triangles += it.kept.size() / 3;
          }
        }
        if (s.progress) s.progress(double(done_vertices) / double(std::max<std::uint64_t>(1, nv)));
      });
  if (framing_error) std::rethrow_exception(framing_error);
  throw_if_interrupted();
  skin.finish();
  allocate_used();
  // Every mapped vertex in a kept triangle, or the assumption fails.
  std::uint64_t unreferenced = 0, in_no_triangle = 0;
  for (std::uint64_t v = 0; v < nv; ++v) {
    const std::uint8_t u = used[v].load(std::memory_order_relaxed);
    in_no_triangle += (u & 1) == 0;
    unreferenced += (u & 2) == 0 && (all_mapped || remap[v] != kRemovedVertex);
  }
  if (unreferenced != 0) return false;  // `out` goes without a trace
  rep->scan_vertices_in_no_triangle = in_no_triangle;
  rep->unreferenced_vertices = 0;
  rep->output_vertices = h.mapped_vertices;
  out->commit();
  return true;
}

void write_mesh_skin_output(const ReconstructSettings& s, const SkinChunk& c, const std::vector<MappingRecord>& records,
                            const std::vector<float>& xyz, ReconstructReport* rep);

// The capture control's positions in order of first use: those the chunk carries, or (2.4, by
// reference) those of the control given or of --capture-control, whichever the chunk's hash
// names. `given`: first_use_positions of the control given. InputError when neither is it.
std::vector<float> capture_positions(const ReconstructSettings& s, const TriangleMesh& base, const SkinChunk& c, const std::vector<float>& given) {
  const auto hash_line = [&](Span<const float> xyz) {
    return std::to_string(xyz.size() / 3) + " vertices, positions hash " + hex64(capture_control_hash(xyz));
  };
  const std::string held = c.capture_control_referenced
                               ? std::to_string(c.capture_control_vertices) + " vertices, positions hash " + hex64(c.capture_control_hash)
                               : hash_line(c.capture_control_xyz);
  const auto is_it = [&](const std::vector<float>& xyz) {
    return c.capture_control_referenced
               ? xyz.size() == 3 * std::size_t(c.capture_control_vertices) && capture_control_hash(xyz) == c.capture_control_hash
               : xyz.size() == c.capture_control_xyz.size() && std::memcmp(xyz.data(), c.capture_control_xyz.data(), xyz.size() * sizeof(float)) == 0;
  };
  if (!s.capture_control_path.empty()) {
    const TriangleMesh cap = read_valid_mesh(s.capture_control_path);
    const ControlFingerprint a = fingerprint_of(cap), b = fingerprint_of(base);
    if (!(a == b))
      throw InputError(s.capture_control_path, "", "--capture-control has other triangles than --control " + s.control_path + " (" +
                                                       std::to_string(a.vertices) + " vertices, " + std::to_string(a.triangles) + " triangles, face hash " +
                                                       hex64(a.face_hash) + " against " + std::to_string(b.vertices) + ", " + std::to_string(b.triangles) +
                                                       ", " + hex64(b.face_hash) + "): a capture control and its edit share their triangles, in the same order "
                                                       "and each from the same corner (the vertices may be numbered otherwise)");
    std::vector<float> xyz = first_use_positions(cap);
    if (!is_it(xyz))
      throw InputError(s.capture_control_path, "", "is not the control " + s.skin_path + " was captured on (" + hash_line(xyz) + "; the skin's: " + held + ")");
    return xyz;
  }
  if (!c.capture_control_referenced) return c.capture_control_xyz;
  if (is_it(given)) return given;
  throw InputError(s.control_path, "", "is not the control " + s.skin_path + " was captured on, which that skin (2.4) holds by reference (" + held +
                                           "; this control: " + hash_line(given) + "): give the capture control as --capture-control FILE beside this one, or as --control");
}

// A skin of one MESH chunk (2.1 through Draco, 2.2 its positions): decoded, its records resolved on the
// capture control it carries, rebuilt on this control. Unmapped vertices go with their
// triangles, and a vertex left in no kept triangle goes too (thesis 4.4, first course).
void reconstruct_mesh_skin(const ReconstructSettings& s, const TriangleMesh& base, const Control& control, ReconstructReport* rep) {
  SkinReader skin = SkinReader::open(s.skin_path);
  const SkinHeader& h = skin.header();
  SkinChunk c;
  if (!skin.next(&c) || c.type != SkinChunk::Type::kMesh) throw InputError(s.skin_path, "", "a skin of one MESH chunk without it");
  SkinChunk end;
  if (skin.next(&end)) throw InputError(s.skin_path, "", "a second chunk after the MESH chunk");
  // 2.2 on the control it was captured on, along the exact direction, offsets unscaled: the
  // rebuild is the scan's own positions (which the records rebuild to within float precision).
  const std::vector<float> given = first_use_positions(base);
  const std::vector<float> capture_xyz = capture_positions(s, base, c, given);
  if (h.record_encoding == kSkinEncodingPositions && rep->direction == Direction::kExact && rep->offset_factor == 1 &&
      rep->subdivide_levels == static_cast<int>(h.params.subdivide_levels)) {
    if (given.size() == capture_xyz.size() && std::memcmp(given.data(), capture_xyz.data(), given.size() * sizeof(float)) == 0) {
      std::vector<MappingRecord> records(c.mesh_xyz.size() / 3, MappingRecord{0, 0, 0, 0});
      for (const MeshEscape& e : c.mesh_escapes)
        if (e.kind == MeshEscape::kUnmapped) records[e.vertex].triangle = kNoTriangle;
      rep->positions_as_stored = true;
      write_mesh_skin_output(s, c, records, c.mesh_xyz, rep);
      return;
    }
  }
  const Control capture = capture_control(capture_xyz, base, static_cast<int>(h.params.subdivide_levels), h.params.normals, s.skin_path);
  HeuristicSettings heuristics;
  heuristics.alpha = h.params.alpha;
  heuristics.beta = h.params.beta;
  heuristics.max_abs_d = h.params.max_abs_d;
  heuristics.max_error = h.params.max_error;
  const std::vector<MappingRecord> records =
      MeshRecordResolver(capture, h.params.alpha, h.record_encoding == kSkinEncodingPositions ? &heuristics : nullptr, h.tolerance == 0)
          .resolve(c, s.skin_path);
  const auto t0 = Clock::now();
  std::vector<float> xyz(3 * records.size());
  reconstruct_all(control, records, rep->direction, xyz, rep->offset_factor);
  rep->compute_seconds = since(t0);
  write_mesh_skin_output(s, c, records, xyz, rep);
}

// The rebuilt vertices of a MESH chunk's skin and its triangles, the unmapped vertices going with
// their triangles and a vertex left in no kept triangle too (thesis 4.4, first course).
void write_mesh_skin_output(const ReconstructSettings& s, const SkinChunk& c, const std::vector<MappingRecord>& records,
                            const std::vector<float>& xyz, ReconstructReport* rep) {
  const std::size_t n = records.size();
  std::vector<char> kept(n, 0);
  std::vector<VertexIndex> tris;
  tris.reserve(c.triangles.size());
  for (std::size_t i = 0; i < c.triangles.size(); i += 3) {
    const VertexIndex* t = c.triangles.data() + i;
    if (records[t[0]].triangle == kNoTriangle || records[t[1]].triangle == kNoTriangle || records[t[2]].triangle == kNoTriangle) continue;
    kept[t[0]] = kept[t[1]] = kept[t[2]] = 1;
    tris.insert(tris.end(), t, t + 3);
  }
  std::vector<VertexIndex> remap(n, kNoTriangle);
  std::vector<float> out_xyz;
  out_xyz.reserve(xyz.size());
  VertexIndex next = 0;
  std::uint64_t unreferenced = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!kept[i]) {
      unreferenced += records[i].triangle != kNoTriangle;
      continue;
    }
    remap[i] = next++;
    out_xyz.insert(out_xyz.end(), xyz.begin() + 3 * i, xyz.begin() + 3 * i + 3);
  }
  for (VertexIndex& v : tris) v = remap[v];
  MeshSink out(s.output_path, next, tris.size() / 3, std::string("dermis reconstruct, direction ") + to_string(rep->direction));
  out.write_vertices(out_xyz.data(), next);
  out.write_triangles(tris.data(), tris.size() / 3);
  out.commit();
  rep->output_vertices = next;
  rep->output_triangles = tris.size() / 3;
  rep->unreferenced_vertices = unreferenced;
  rep->scan_vertices_in_no_triangle = 0;  // a MESH chunk holds only vertices of triangles
}

// The subdivided control's triangles that a records skin names, ascending, when that control has
// far more triangles than the scan has vertices (a hierarchy's high level subdivided twice has 33
// per scan vertex on the bench face): the control is then evaluated at those triangles only
// (prepare_control). Empty when that does not pay. A first pass over the skin's vertex chunks.
std::vector<std::uint32_t> named_triangles(const std::string& skin_path, const SkinHeader& h, std::uint64_t fine_triangles) {
  if (mesh_encoding(h.record_encoding) || !h.since(1, 1) || fine_triangles <= 8 * std::max<std::uint64_t>(h.scan_vertices, 1) ||
      fine_triangles >= 0xffffffffu)
    return {};
  RankedBits bits(static_cast<std::size_t>(fine_triangles));
  SkinReader skin = SkinReader::open(skin_path);
  StoredChunk stored;
  SkinChunk c;
  while (skin.next_stored(&stored)) {
    throw_if_interrupted();
    if (!stored.vertices) continue;
    skin.decode(stored, &c);
    for (const MappingRecord& r : c.records)
      if (r.triangle < fine_triangles) bits.add(r.triangle);
  }
  std::vector<std::uint32_t> named;
  bits.for_each(0, bits.words.size(), [&](std::size_t t) { named.push_back(static_cast<std::uint32_t>(t)); });
  return named;
}

}  // namespace

ReconstructReport reconstruct(const ReconstructSettings& s) {
  const auto t_start = Clock::now();
  ReconstructReport rep;
  SkinReader skin = SkinReader::open(s.skin_path);
  const SkinHeader& h = skin.header();
  rep.header = h;
  rep.direction = s.direction.value_or(h.params.direction);
  rep.subdivide_levels = s.subdivide_levels.value_or(static_cast<int>(h.params.subdivide_levels));
  if (h.scan_triangles == 0)
    throw InputError(s.skin_path, "", "the skin holds no triangles (its scan was a point set): nothing to rebuild");
  if (!s.capture_control_path.empty() && !mesh_encoding(h.record_encoding))
    throw SettingsError("--capture-control", s.skin_path + " is a skin of records, which rebuild on the control given: it has no capture control to find");

  auto t = Clock::now();
  const TriangleMesh base = read_valid_mesh(s.control_path);
  rep.seconds_read_control = since(t);
  t = Clock::now();
  // The control's size only scales offsets (--offset-scale control-size).
  const std::uint64_t fine_triangles =
      rep.subdivide_levels >= 0 && rep.subdivide_levels < 16 ? std::uint64_t(base.triangle_count()) << (2 * rep.subdivide_levels) : 0;
  // The control's statistics (its size) need the whole subdivision; so does a control not subdivided.
  const bool statistics = s.offset_scale == ReconstructSettings::OffsetScale::kControlSize;
  const std::vector<std::uint32_t> named =
      statistics || rep.subdivide_levels <= 0 ? std::vector<std::uint32_t>() : named_triangles(s.skin_path, h, fine_triangles);
  const Control control = prepare_control(base, rep.subdivide_levels, h.params.normals, statistics, named);
  rep.seconds_subdivide = since(t);
  rep.control_triangles = control.fingerprint.triangles;
  rep.control_triangles_evaluated = control.sparse() ? named.size() : control.fingerprint.triangles;
  if (!same_structure(h.control, h.since(1, 1) ? 1 : 0, control.mesh, control.fingerprint))
    throw InputError(s.control_path, "",
                     "control does not match the skin: after " + std::to_string(rep.subdivide_levels) + " subdivision level(s) it has " +
                         std::to_string(control.fingerprint.vertices) + " vertices, " + std::to_string(control.fingerprint.triangles) +
                         " triangles, face hash " + hex64(control.fingerprint.face_hash) + "; the skin was captured on " +
                         std::to_string(h.control.vertices) + " vertices, " + std::to_string(h.control.triangles) +
                         " triangles, face hash " + hex64(h.control.face_hash));
  if (s.offset_scale == ReconstructSettings::OffsetScale::kControlSize) {
    if (!(h.control_size > 0)) throw InputError(s.skin_path, "", "the skin records no control size to scale offsets by");
    rep.offset_factor = control.size / h.control_size;
  }
  throw_if_interrupted();

  t = Clock::now();
  if (mesh_encoding(h.record_encoding)) {
    reconstruct_mesh_skin(s, base, control, &rep);
    rep.seconds_stream = since(t);
    rep.seconds_total = since(t_start);
    return rep;
  }
  const bool fill = s.unmapped == ReconstructSettings::Unmapped::kRbf && h.mapped_vertices != h.scan_vertices;
  if (!fill && reconstruct_in_one_pass(s, control, &rep)) {
    rep.seconds_stream = since(t);
    rep.seconds_total = since(t_start);
    return rep;
  }
  rep.compute_seconds = 0;
  rep.output_triangles = 0;
  std::uint64_t in_scan_triangles = 0;
  HoleTable holes;
  std::uint64_t kept_triangles = 0;
  const std::vector<bool> kept = referenced_vertices(s.skin_path, &in_scan_triangles, &kept_triangles, fill ? &holes : nullptr);
  rep.scan_vertices_in_no_triangle = h.scan_vertices - in_scan_triangles;
  HoleFill filled;
  if (fill && !holes.empty()) {
    // The neighbours rebuilt on this control, then the holes filled from them.
    rep.holes_recorded = true;
    rep.fill_radius = holes.radius;
    std::vector<float> support(3 * holes.support.size());
    SkinReader pass = SkinReader::open(s.skin_path);
    SkinChunk sc;
    while (pass.next(&sc)) {
      throw_if_interrupted();
      if (sc.type != SkinChunk::Type::kVertices) continue;
      const auto lo = std::lower_bound(holes.support.begin(), holes.support.end(), static_cast<std::uint32_t>(sc.first));
      const auto hi = std::lower_bound(lo, holes.support.end(), static_cast<std::uint64_t>(sc.first + sc.records.size()));
      std::vector<MappingRecord> rec;
      for (auto it = lo; it != hi; ++it) rec.push_back(sc.records[*it - sc.first]);
      const std::size_t at = static_cast<std::size_t>(lo - holes.support.begin());
      reconstruct_records(control, rec, rep.direction, Span<float>(support.data() + 3 * at, 3 * rec.size()), rep.offset_factor,
                          s.skin_path);
    }
    filled = fill_holes(holes, support);
    rep.holes_filled = filled.vertices.size();
    rep.holes_unfilled = filled.unfilled;
    rep.holes_inverse_distance = filled.inverse_distance;
  }
  std::size_t next_fill = 0;
  std::uint64_t kept_vertices = 0;
  for (bool k : kept) kept_vertices += k;
  rep.unreferenced_vertices = h.mapped_vertices + filled.vertices.size() - kept_vertices;
  MeshSink out(s.output_path, kept_vertices, kept_triangles, std::string("dermis reconstruct, direction ") + to_string(rep.direction));
  std::vector<OutputVertex> remap;  // scan vertex -> output vertex (kRemovedVertex: unmapped or in no kept triangle)
  remap.reserve(std::min<std::uint64_t>(h.scan_vertices, kept.size()));
  std::vector<float> xyz, compact;
  std::vector<VertexIndex> tris;
  VertexIndex next_out = 0;
  SkinChunk c;
  while (skin.next(&c)) {
    throw_if_interrupted();
    if (c.type == SkinChunk::Type::kVertices) {
      xyz.resize(3 * c.records.size());
      const auto t0 = Clock::now();
      reconstruct_all(control, c.records, rep.direction, xyz, rep.offset_factor, s.skin_path);
      rep.compute_seconds += since(t0);
      compact.clear();
      for (std::size_t i = 0; i < c.records.size(); ++i) {
        if (!kept[c.first + i]) {
          remap.push_back(kRemovedVertex);
          continue;
        }
        remap.push_back(OutputVertex(next_out++));
        if (c.records[i].triangle == kNoTriangle) {  // a filled hole (kept only when filled)
          while (next_fill < filled.vertices.size() && filled.vertices[next_fill] < c.first + i) ++next_fill;
          if (next_fill >= filled.vertices.size() || filled.vertices[next_fill] != c.first + i)
            throw InputError(s.skin_path, "", "internal: vertex " + std::to_string(c.first + i) + " is kept but neither mapped nor filled");
          compact.insert(compact.end(), filled.xyz.begin() + 3 * next_fill, filled.xyz.begin() + 3 * next_fill + 3);
          continue;
        }
        compact.insert(compact.end(), xyz.begin() + 3 * i, xyz.begin() + 3 * i + 3);
      }
      out.write_vertices(compact.data(), compact.size() / 3);
    } else {
      tris.clear();
      for (std::size_t i = 0; i < c.triangles.size(); i += 3) {
        const OutputVertex a = remap[c.triangles[i]], b = remap[c.triangles[i + 1]], d = remap[c.triangles[i + 2]];
        if (a == kRemovedVertex || b == kRemovedVertex || d == kRemovedVertex) continue;
        tris.insert(tris.end(), {a.value(), b.value(), d.value()});
      }
      out.write_triangles(tris.data(), tris.size() / 3);
      rep.output_triangles += tris.size() / 3;
    }
    if (s.progress) s.progress(double(skin.header().scan_vertices ? remap.size() : 0) / double(std::max<std::uint64_t>(1, h.scan_vertices)));
  }
  rep.output_vertices = next_out;
  out.commit();
  rep.seconds_stream = since(t);
  rep.seconds_total = since(t_start);
  return rep;
}

}  // namespace dermis

// The rebuild: the skin streamed, every record rebuilt on the control, a PLY written.
#include "engine/skin/reconstruct.hpp"


#include <chrono>
#include <filesystem>
#include <memory>

#include "engine/parallel.hpp"
#include "formats/interrupt.hpp"
#include "engine/timing.hpp"
#include "formats/text.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"

namespace dermis {

void reconstruct_all(const Control& control, Span<const MappingRecord> records, Direction direction, Span<float> out,
                     double offset_factor) {
  parallel_for(records.size(), 8192, [&](const IndexRange& r) {
    reconstruct_points(control.mesh.xyz, control.normals, control.mesh.triangles, records.subspan(r.begin(), r.size()),
                       direction, out.subspan(3 * r.begin(), 3 * r.size()), offset_factor);
  });
}

namespace {

// Which scan vertices a rebuild keeps: the mapped ones that lie in at least one kept triangle
// (all three corners mapped). A first pass over the skin, so the output has no unreferenced
// vertex (thesis 4.4's first course removes an unmapped vertex with its triangles; a mapped
// vertex whose triangles all went with them is removed too).
// `in_scan_triangles`: how many scan vertices lie in any of the scan's triangles at all.
std::vector<bool> referenced_vertices(const std::string& skin_path, std::uint64_t* in_scan_triangles) {
  SkinReader skin = SkinReader::open(skin_path);
  std::vector<bool> mapped, kept, used;
  SkinChunk c;
  while (skin.next(&c)) {
    throw_if_interrupted();
    if (c.type == SkinChunk::Type::kVertices) {
      for (const MappingRecord& r : c.records) mapped.push_back(r.triangle != kNoTriangle);
      continue;
    }
    if (kept.empty()) kept.assign(mapped.size(), false);
    if (used.empty()) used.assign(mapped.size(), false);
    for (std::size_t i = 0; i + 2 < c.triangles.size(); i += 3) {
      const VertexIndex* t = c.triangles.data() + i;
      used[t[0]] = used[t[1]] = used[t[2]] = true;
      if (mapped[t[0]] && mapped[t[1]] && mapped[t[2]]) kept[t[0]] = kept[t[1]] = kept[t[2]] = true;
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
  void commit() {
    if (ply_) return ply_->commit();
    write_mesh(path_, mesh_, comment_);
  }

 private:
  std::string path_, comment_;
  std::unique_ptr<PlyWriter> ply_;
  TriangleMesh mesh_;
};

}  // namespace

ReconstructReport reconstruct(const ReconstructSettings& s) {
  const auto t_start = Clock::now();
  ReconstructReport rep;
  SkinReader skin = SkinReader::open(s.skin_path);
  const SkinHeader& h = skin.header();
  rep.header = h;
  rep.direction = s.direction.value_or(h.params.direction);
  rep.subdivide_levels = s.subdivide_levels.value_or(static_cast<int>(h.params.subdivide_levels));

  auto t = Clock::now();
  const TriangleMesh base = read_valid_mesh(s.control_path);
  rep.seconds_read_control = since(t);
  t = Clock::now();
  const Control control = prepare_control(base, rep.subdivide_levels, h.params.normals);
  rep.seconds_subdivide = since(t);
  if (!same_structure(h.control, h.minor, control.mesh, control.fingerprint))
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
  std::uint64_t in_scan_triangles = 0;
  const std::vector<bool> kept = referenced_vertices(s.skin_path, &in_scan_triangles);
  rep.scan_vertices_in_no_triangle = h.scan_vertices - in_scan_triangles;
  std::uint64_t kept_vertices = 0;
  for (bool k : kept) kept_vertices += k;
  rep.unreferenced_vertices = h.mapped_vertices - kept_vertices;
  MeshSink out(s.output_path, kept_vertices, h.kept_triangles, std::string("dermis reconstruct, direction ") + to_string(rep.direction));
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
      reconstruct_all(control, c.records, rep.direction, xyz, rep.offset_factor);
      rep.compute_seconds += since(t0);
      compact.clear();
      for (std::size_t i = 0; i < c.records.size(); ++i) {
        if (!kept[c.first + i]) {
          remap.push_back(kRemovedVertex);
          continue;
        }
        remap.push_back(OutputVertex(next_out++));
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

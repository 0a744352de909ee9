// dermis info: a .skin described with every chunk verified, or a mesh's soundness counts.
#include <filesystem>
#include <functional>
#include <string>

#include "engine/cli/verbs.hpp"
#include "engine/timing.hpp"
#include "formats/byte_source.hpp"
#include "formats/mesh_io.hpp"
#include "formats/text.hpp"
#include "kernels/mesh_stats.hpp"

namespace dermis::cli {

namespace {
// The header as "key: value" lines (nested objects as dotted keys), for the text output; the
// JSON keeps its structure.
std::string settings_lines(const json& header) {
  std::string out = "capture settings (the skin's header):\n";
  const std::function<void(const json&, const std::string&)> walk = [&](const json& j, const std::string& prefix) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
      if (it->is_object()) {
        walk(*it, key);
      } else {
        std::string value;
        if (it->is_string()) {
          value = it->get<std::string>();
        } else if (it->is_null()) {
          value = "none";
        } else if (it->is_number_float()) {
          value = format_number("%.6g", it->get<double>());  // --json keeps every digit
        } else {
          value = it->dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace);
        }
        out += "  " + key + ": " + value + "\n";
      }
    }
  };
  walk(header, "");
  return out;
}

json skin_info(const std::string& path, ByteSource probe, Clock::time_point t0, std::string* human) {
  SkinReader reader(std::move(probe));
  const SkinHeader h = reader.header();
  SkinChunk c;
  std::uint64_t vchunks = 0, tchunks = 0, mchunks = 0;
  json capture = nullptr;  // a MESH chunk's capture control: carried, or by reference (2.4)
  std::string capture_line;
  while (reader.next(&c)) {
    (c.type == SkinChunk::Type::kVertices ? vchunks : c.type == SkinChunk::Type::kMesh ? mchunks : tchunks)++;
    if (c.type != SkinChunk::Type::kMesh) continue;
    const std::uint64_t n = c.capture_control_referenced ? c.capture_control_vertices : c.capture_control_xyz.size() / 3;
    const std::string hash = hex64(c.capture_control_referenced ? c.capture_control_hash : capture_control_hash(c.capture_control_xyz));
    capture = {{"stored", c.capture_control_referenced ? "reference" : "embedded"}, {"vertices", n}, {"positions_hash", hash}};
    capture_line = c.capture_control_referenced
                       ? "on the capture control it names by reference (" + std::to_string(n) + " vertices, positions hash " + hash +
                             "): a rebuild needs that control, as --control or beside an edit as --capture-control"
                       : "on the capture control it carries (" + std::to_string(n) + " vertices, positions hash " + hash + ")";
  }
  json holes = nullptr;
  std::string hole_line;
  if (const HoleTable* t = reader.holes()) {
    std::uint64_t without = 0;
    for (std::size_t k = 0; k < t->holes.size(); ++k) without += t->offsets[k + 1] == t->offsets[k];
    holes = {{"unmapped_vertices", t->holes.size()}, {"neighbours", t->support.size()}, {"radius", t->radius}, {"without_neighbours", without}};
    hole_line = "HOLE chunk (4.4, second course): " + std::to_string(t->holes.size()) + " unmapped vertices with " + std::to_string(t->support.size()) +
                " mapped neighbours within " + std::to_string(t->radius) + (without ? ", " + std::to_string(without) + " with none" : std::string()) + "\n";
  }
  // What each section costs, in bytes per scan vertex (framing: the file header, chunk and
  // section headers, the trailer).
  const std::uint64_t* sb = reader.section_bytes();
  std::uint64_t counted = 0;
  for (int k = 0; k < kSectionCount; ++k) counted += sb[k];
  json sections = json::array();
  std::string cost_lines = "bytes per vertex by section:\n";
  const double nv = double(std::max<std::uint64_t>(1, h.scan_vertices));
  for (int k = 0; k < kSectionCount; ++k) {
    const std::uint64_t b = k == kSectionFraming ? sb[k] + (reader.file_size() - counted) : sb[k];
    if (b == 0) continue;
    sections.push_back({{"section", section_name(k)}, {"bytes", b}, {"bytes_per_vertex", double(b) / nv}});
    char line[128];
    std::snprintf(line, sizeof line, "  %-22s %12llu  %7.3f\n", section_name(k), static_cast<unsigned long long>(b), double(b) / nv);
    cost_lines += line;
  }
  char total[128];
  std::snprintf(total, sizeof total, "  %-22s %12llu  %7.3f\n", "total", static_cast<unsigned long long>(reader.file_size()), double(reader.file_size()) / nv);
  cost_lines += total;
  if (h.record_encoding == kSkinEncodingGrid)
    cost_lines += "  (" + std::to_string(reader.escapes()) + " mapped records off the grid, stored as binary32)\n";
  // The triangles' codec, chunk by chunk (in a shuffled file, mode 3's vertex tables are part of
  // the triangle indices above).
  const std::uint64_t* tm = reader.triangle_modes();
  static const char* const kModeNames[SkinReader::kTriangleModes] = {"sequence codec", "triangle codec", "triangle codec, reordered", "by first use with a vertex table", "order-keeping codec", "order-keeping codec by first use with a vertex table", "sequence codec by first use with a vertex table"};
  static const char* const kModeKeys[SkinReader::kTriangleModes] = {"sequence", "triangle", "triangle_reordered", "first_use", "order_kept", "order_kept_first_use", "first_use_sequence"};
  json modes = json::object();
  std::string mode_line;
  for (int k = 0; k < SkinReader::kTriangleModes; ++k) {
    if (!tm[k]) continue;
    modes[kModeKeys[k]] = tm[k];
    mode_line += (mode_line.empty() ? "" : ", ") + std::to_string(tm[k]) + " " + kModeNames[k];
  }
  if (!mode_line.empty()) cost_lines += "  (triangle sections: " + mode_line + ")\n";
  if (mesh_encoding(h.record_encoding))
    cost_lines += "  (" + std::to_string(reader.escapes()) + " vertices whose record is not the decoder's walk's: their triangle or record stored)\n";
  char mapped_line[256];
  std::snprintf(mapped_line, sizeof mapped_line, "scan: %llu vertices, %llu mapped (%.4g %%), %llu unmapped; %llu of its %llu triangles kept\n",
                static_cast<unsigned long long>(h.scan_vertices), static_cast<unsigned long long>(h.mapped_vertices),
                h.scan_vertices ? 100.0 * double(h.mapped_vertices) / double(h.scan_vertices) : 100.0,
                static_cast<unsigned long long>(h.scan_vertices - h.mapped_vertices), static_cast<unsigned long long>(h.kept_triangles),
                static_cast<unsigned long long>(h.scan_triangles));
  *human = "dermis skin " + std::to_string(h.major) + "." + std::to_string(h.minor) + ", " + std::to_string(reader.file_size()) +
           " bytes, " + (vchunks + tchunks + mchunks + (holes.is_null() ? 0 : 1) == 1 ? std::string("its one chunk verified")
                                                                                          : "all " + std::to_string(vchunks + tchunks + mchunks + (holes.is_null() ? 0 : 1)) + " chunks verified") +
           (mchunks ? " (one MESH chunk: the scan's positions and triangles; its records are found again " + capture_line + ")" : "") +
           "\n" + mapped_line + hole_line +
           cost_lines + settings_lines(header_json(h));
  return {{"schema", "dermis.info/1"}, {"file", path}, {"kind", "skin"}, {"bytes", reader.file_size()},
          {"subject_vertices", h.scan_vertices}, {"subject_triangles", h.scan_triangles},
          {"mapped_vertices", h.mapped_vertices}, {"unmapped_vertices", h.scan_vertices - h.mapped_vertices},
          {"output_triangles", h.kept_triangles}, {"vertex_chunks", vchunks}, {"triangle_chunks", tchunks}, {"mesh_chunks", mchunks}, {"capture_control", capture}, {"triangle_modes", modes}, {"holes", holes},
          {"sections", sections}, {"bytes_per_vertex", double(reader.file_size()) / nv},
          {"escapes", h.record_encoding == kSkinEncodingGrid || mesh_encoding(h.record_encoding) ? json(reader.escapes()) : json(nullptr)},
          {"verified", true}, {"header", header_json(h)}, {"seconds", {{"total", since(t0)}}}, {"threads", thread_count()}};
}

// A mesh's soundness counts, one a line, as a reader would say them.
std::string mesh_summary(const std::string& path, const MeshStats& s) {
  const auto count = [](std::size_t n, const char* one, const char* many) {
    return std::to_string(n) + " " + (n == 1 ? one : many);
  };
  std::string out = path + ": " + count(s.vertices, "vertex", "vertices") + ", " + count(s.triangles, "triangle", "triangles") + "\n";
  char line[160];
  const auto row = [&](const char* name, std::size_t n, const char* note) {
    std::snprintf(line, sizeof line, "  %-22s %12zu%s\n", name, n, n ? note : "");
    out += line;
  };
  row("degenerate triangles", s.degenerate_triangles, "  (a repeated corner or zero area)");
  row("duplicate vertices", s.duplicate_vertices, "  (at the position of an earlier one)");
  row("unreferenced vertices", s.unreferenced_vertices, "  (in no triangle)");
  row("boundary edges", s.boundary_edges, "  (in one triangle only: the surface is open)");
  row("non-manifold edges", s.non_manifold_edges, "  (three or more faces)");
  std::snprintf(line, sizeof line, "  %-22s %12.6g\n  %-22s %12.6g\n", "bbox diagonal", s.bbox_diagonal, "mean edge length", s.mean_edge_length);
  out += line;
  return out;
}

}  // namespace

Run attach_info(CLI::App* app, Common& common) {
  auto path = std::make_shared<std::string>();
  app->add_option("file", *path, "A .skin or a mesh")->required();
  add_common(app, common);
  return [path, &common] {
    const auto t0 = Clock::now();
    const std::string& in = *path;
    const auto is_skin = [&](std::string_view head) { return head.size() >= 7 && head.substr(0, 7) == "DRMSKIN"; };
    const bool skin_name = std::filesystem::path(in).extension() == ".skin";
    TriangleMesh m;
    if (is_stream_path(in)) {  // stdin ("-") or a pipe: read once, then told apart by its bytes
      const std::string name = in == "-" ? "<stdin>" : in;
      const std::string bytes = read_stream(in);
      if (is_skin(bytes) || skin_name) {
        std::string human;
        const json j = skin_info(name, ByteSource::from_bytes(name, bytes), t0, &human);
        emit(common, j, human);
        return 0;
      }
      m = read_mesh_bytes(name, bytes);
    } else {
      ByteSource probe = ByteSource::open_file(in);
      // A .skin too short to hold its magic is a truncated skin, not an unknown mesh.
      if (is_skin(probe.peek(8)) || skin_name) {
        std::string human;
        const json j = skin_info(in, std::move(probe), t0, &human);
        emit(common, j, human);
        return 0;
      }
      m = read_mesh(in);
    }
    validate_mesh(m, in);
    const MeshStats s = mesh_stats(m.xyz, m.triangles);
    json j = {{"schema", "dermis.info/1"}, {"file", in}, {"kind", "mesh"}, {"subject_vertices", s.vertices},
              {"subject_triangles", s.triangles}, {"stats", mesh_stats_json(s)}, {"seconds", {{"total", since(t0)}}},
              {"threads", thread_count()}};
    emit(common, j, mesh_summary(in == "-" ? std::string("<stdin>") : in, s));
    return 0;
  };
}

}  // namespace dermis::cli

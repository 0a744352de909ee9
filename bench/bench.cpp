// dermis benchmark harness: parameterize and reconstruct on real scans and on derived
// multi-million-triangle cases, with 1 and 2 threads. One row per (dataset, control, threads):
// seconds per stage (read, build, map, write; reconstruct compute), vertices per second, peak RSS,
// coverage and the round-trip error. Every figure is the median of --repeat runs, each in a fresh
// child process (so peak RSS is that run's own).
//
// Memory per row: the parameterize command's peak RSS; that minus the peak of a child that only
// prepares the control and its mapper (what the streamed scan adds: per-tile buffers, threads,
// the file window, a byte or so per vertex); and the marginal cost per scan vertex, from two
// more parameterize children on the scan repeated k and 2k times in one file (k * vertices >=
// 1M), (peak 2k - peak k) / (k * vertices). The JSON states each definition.
// Schema dermis.bench/2; /1 had one "rss_bytes_per_vertex_beyond_control", the difference of
// the first two peaks divided by the vertex count (a per-tile cost spread over the scan), and
// the hierarchy's and the render's peak RSS among their "seconds" (now "peak_rss_mb").
//
//   dermis_bench [--quick] [--repeat N] [--json FILE] [--cache DIR] [--datasets a,b,...]
//   --datasets takes scan names, "hierarchy" and "render", "applications" and "codec" (only when named), and "large" (only when named: the
//   100M-triangle scan on two controls, coherent and shuffled, and the blob on a dense control)
//   and "batch" (only when named: 200 derived scans through dermis batch, locally and on Slurm).
#include <nlohmann/json.hpp>
#include <sys/resource.h>
#include <sys/wait.h>
#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "engine/parallel.hpp"
#include "engine/skin/grid_search.hpp"
#include "engine/timing.hpp"
#include "engine/mesh/generate.hpp"
#include "engine/face/applications.hpp"
#include "engine/face/hierarchy.hpp"
#include "engine/process/huge_pages.hpp"
#include "engine/pictures/render.hpp"
#include "engine/skin/parameterize.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/mesh/simplify.hpp"
#include "engine/spatial/compare.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "kernels/normals.hpp"

using json = nlohmann::ordered_json;
using namespace dermis;

namespace {

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;  // KiB -> MiB
}

struct Dataset {
  std::string name, path, origin;  // origin: "real" or how it was derived
};

struct ControlSpec {
  std::string label;
  std::size_t base_triangles;  // simplify target
  int levels;                  // --subdivide-control
};

// Child: the stages in memory (read, build, map, write), then reconstruct compute.
json child_stages(const std::string& scan_path, const std::string& control_path, int levels, const std::string& skin_path) {
  json j;
  auto t = Clock::now();
  const TriangleMesh scan = read_mesh(scan_path);
  j["read"] = since(t);
  t = Clock::now();
  const TriangleMesh base = read_mesh(control_path);
  const Control control = prepare_control(base, levels, NormalWeighting::kEqual);
  ParameterizeSettings ps;
  const MappingSettings ms = mapping_settings(ps, control);
  const Mapper mapper(control, ms);
  j["build"] = since(t);
  const std::size_t nv = scan.vertex_count();
  std::vector<MappingRecord> rec(nv);
  const std::size_t tile = 1 << 14;
  std::vector<MappingStats> st((nv + tile - 1) / tile);
  t = Clock::now();
  parallel_each(st.size(), [&](std::size_t k) {
    const std::size_t b = k * tile, n = std::min(tile, nv - b);
    mapper.map(scan.xyz.data() + 3 * b, n, rec.data() + b, &st[k]);
  });
  j["map"] = since(t);
  MappingStats all;
  for (const auto& s : st) all.merge(s);
  t = Clock::now();
  {
    SkinHeader h;
    h.control = control.fingerprint;
    h.scan_vertices = nv;
    h.scan_triangles = scan.triangle_count();
    h.mapped_vertices = all.mapped;
    std::vector<EncodedChunk> chunks((nv + tile - 1) / tile);
    parallel_each(chunks.size(), [&](std::size_t k) {
      const std::size_t b = k * tile, n = std::min(tile, nv - b);
      chunks[k] = encode_vertex_chunk(b, Span<const MappingRecord>(rec.data() + b, n));
    });
    SkinWriter w(skin_path, h);
    for (const auto& c : chunks) w.write(c);
    std::uint64_t kept = 0;
    for (std::size_t f = 0; f < scan.triangle_count(); ++f) {
      const VertexIndex* v = &scan.triangles[3 * f];
      kept += rec[v[0]].triangle != kNoTriangle && rec[v[1]].triangle != kNoTriangle && rec[v[2]].triangle != kNoTriangle;
    }
    for (std::size_t b = 0; b < scan.triangle_count(); b += tile) {
      const std::size_t n = std::min(tile, scan.triangle_count() - b);
      w.write(encode_triangle_chunk(b, Span<const VertexIndex>(scan.triangles.data() + 3 * b, 3 * n)));
    }
    h.kept_triangles = kept;
    w.finish(h);
  }
  j["write"] = since(t);
  std::vector<float> out(3 * nv);
  t = Clock::now();
  reconstruct_all(control, rec, Direction::kThesis, out);
  j["reconstruct_compute"] = since(t);
  double worst = 0;
  for (std::size_t i = 0; i < nv; ++i)
    if (rec[i].triangle != kNoTriangle) worst = std::max(worst, norm(load3(out.data(), i) - load3(scan.xyz.data(), i)));
  const double diag = bounding_box(scan.xyz).diagonal();
  j["coverage"] = double(all.mapped) / double(nv);
  j["unmapped"] = nv - all.mapped;
  j["roundtrip_max_rel"] = worst / diag;
  j["exact_max_rel"] = all.max_error_exact / diag;
  j["candidates_per_vertex"] = double(all.candidates) / double(nv);
  j["vertices"] = nv;
  j["triangles"] = scan.triangle_count();
  j["control_triangles"] = control.mesh.triangle_count();
  j["mapper_mb"] = double(mapper.memory_bytes()) / 1048576.0;
  return j;
}

// Child: the streaming commands, as `dermis parameterize` / `dermis reconstruct` run them.
// `search` and `tile` ("auto" and 0: the command's own choice) pin parameterize's search and
// tile size.
json child_command(const std::string& what, const std::string& scan_path, const std::string& control_path, int levels,
                   const std::string& skin_path, const std::string& out_path, const std::string& search = "auto",
                   std::size_t tile = 0) {
  json j;
  const auto t = Clock::now();
  if (what == "parameterize") {
    ParameterizeSettings ps;
    ps.scan_path = scan_path;
    ps.control_path = control_path;
    ps.output_path = skin_path;
    ps.subdivide_levels = levels;
    ps.search = search == "grid" ? SearchMode::kGrid : search == "sweep" ? SearchMode::kSweep : SearchMode::kAuto;
    ps.tile_vertices = tile;
    const ParameterizeReport r = parameterize(ps);
    j["seconds"] = since(t);
    j["stream"] = r.seconds_stream;
    j["map_cpu"] = r.map_cpu_seconds;
    j["skin_mb"] = double(r.skin_bytes) / 1048576.0;
    j["search"] = to_string(r.search);
    j["tile_vertices"] = r.tile_vertices;
    j["stages"] = {{"read_control", r.seconds_read_control}, {"subdivide", r.seconds_subdivide}, {"build", r.seconds_build},
                   {"stream", r.seconds_stream}, {"encode", r.seconds_encode}};
    j["tiles"] = r.tiles;
    j["spill_bytes"] = r.spill_bytes;
    j["memory_limit"] = r.memory_limit;
    j["vertices"] = r.header.scan_vertices;
    j["mapped"] = r.header.mapped_vertices;
    j["control_triangles"] = r.header.control.triangles;
  } else if (what == "reconstruct") {
    ReconstructSettings rs;
    rs.skin_path = skin_path;
    rs.control_path = control_path;
    rs.output_path = out_path;
    const ReconstructReport r = reconstruct(rs);
    j["seconds"] = since(t);
    j["compute"] = r.compute_seconds;
    j["output_bytes"] = std::filesystem::file_size(out_path);
  } else if (what == "durable") {  // a durable write of as many bytes as `out_path` holds
    const std::uint64_t bytes = std::filesystem::file_size(out_path);
    const std::string path = skin_path + ".durable";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    std::vector<char> buf(std::size_t(8) << 20, 1);
    for (std::uint64_t w = 0; w < bytes; w += buf.size()) std::fwrite(buf.data(), 1, static_cast<std::size_t>(std::min<std::uint64_t>(buf.size(), bytes - w)), f);
    std::fflush(f);
    ::fsync(::fileno(f));
    std::fclose(f);
    std::filesystem::remove(path);
    j["seconds"] = since(t);
    j["bytes"] = bytes;
  } else {  // the control alone: the RSS baseline
    const Control control = prepare_control(read_mesh(control_path), levels, NormalWeighting::kEqual);
    ParameterizeSettings ps;
    const Mapper mapper(control, mapping_settings(ps, control));
    j["seconds"] = since(t);
  }
  j["rss_mb"] = peak_rss_mb();
  return j;
}

// Child: the whole face hierarchy on a derived face scan; the manifest's step times.
json child_hierarchy(const std::string& scan, const std::string& data, const std::string& out_dir, const std::string& landmarks) {
  HierarchySettings s;
  s.scan_path = scan;
  s.landmarks_path = landmarks;
  s.generic_path = data + "/generic/mediapipe_canonical_face.ply";
  s.features_path = data + "/generic/mediapipe_canonical_face.features.csv";
  s.out_dir = out_dir;
  const HierarchyReport r = build_hierarchy(s);
  std::ifstream in(r.manifest_path);
  json m = json::parse(in);
  return {{"seconds", m["seconds"]}, {"rss_mb", peak_rss_mb()}, {"skins", m["skins"]}};
}

// Child: render a large mesh at 1200x800 (issue 4's bound: 14M triangles in under 20 s),
// reading included, as `dermis preview` does.
json child_render(const std::string& mesh_path, const std::string& out_png) {
  const auto t0 = Clock::now();
  const TriangleMesh m = read_mesh(mesh_path);
  const double t_read = since(t0);
  Picture pic;
  pic.layers = {{&m, nullptr, 1, "large"}};
  pic.views = {parse_view("iso")};
  const Image img = render_picture(pic);
  write_png(out_png, img);
  const double total = since(t0);
  return {{"seconds", {{"read", t_read}, {"render", total - t_read}, {"total", total}}}, {"rss_mb", peak_rss_mb()},
          {"triangles", m.triangle_count()}};
}

// Runs this program as a child with the given arguments; returns the JSON it prints last.
json run_child(const std::string& self, const std::vector<std::string>& args) {
  std::string cmd = "'" + self + "'";
  for (const auto& a : args) cmd += " '" + a + "'";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) throw std::runtime_error("cannot run " + cmd);
  std::string out;
  char buf[4096];
  while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int rc = ::pclose(p);
  if (rc != 0) throw std::runtime_error("child failed: " + cmd);
  const std::size_t end = out.find_last_not_of('\n');
  const std::size_t start = out.rfind('\n', end);
  return json::parse(out.substr(start == std::string::npos ? 0 : start + 1));
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : (v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]));
}

std::string shared_data() {
  const std::filesystem::path here = std::filesystem::canonical("/proc/self/exe").parent_path();
  for (std::filesystem::path p = here; !p.empty() && p != p.root_path(); p = p.parent_path())
    if (std::filesystem::exists(p / ".." / "shared" / "data" / "scans")) return (p / ".." / "shared" / "data").lexically_normal().string();
  return "../shared/data";
}

struct Options {
  bool quick = false;
  int repeat = 3;
  std::string json_path, cache = "out/bench", only;  // only: ",a,b," or empty for all
  bool wants(const std::string& name) const { return only.empty() || named(name); }
  bool named(const std::string& name) const { return only.find("," + name + ",") != std::string::npos; }  // opt-in sets
};

// False on a usage error.
bool parse_options(const std::vector<std::string>& a, Options* o) {
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i] == "--quick") o->quick = true;
    else if (a[i] == "--repeat" && i + 1 < a.size()) o->repeat = std::stoi(a[++i]);
    else if (a[i] == "--json" && i + 1 < a.size()) o->json_path = a[++i];
    else if (a[i] == "--cache" && i + 1 < a.size()) o->cache = a[++i];
    else if (a[i] == "--datasets" && i + 1 < a.size()) o->only = "," + a[++i] + ",";
    else return false;
  }
  return true;
}

// The real scans, and (without --quick) the derived ones, written to the cache once.
std::vector<Dataset> scan_datasets(const std::string& data, const Options& o) {
  std::vector<Dataset> sets = {
      {"igea", data + "/scans/igea.ply", "real"},
      {"stanford_dragon_vrip", data + "/scans/stanford_dragon_vrip.ply", "real"},
      {"facefuns_hires_avg_f18", data + "/scans/facefuns_hires_avg_f18.ply", "real"},
      {"ict_face_identity000", data + "/scans/ict_face_identity000.ply", "real"},
      {"rvcg_humface", data + "/scans/rvcg_humface.ply", "real"},
  };
  if (o.quick) return sets;
  // Derived: the dragon Loop-subdivided once (3.5M triangles); a generated scan-like surface of
  // 1.1M vertices / 2.2M triangles (the thesis's Person B size).
  const std::string dragon2 = o.cache + "/dragon_loop1.ply", gen = o.cache + "/generated_2m.ply";
  if (o.wants("dragon_loop1") && !std::filesystem::exists(dragon2))
    write_ply(dragon2, loop_subdivide(read_mesh(data + "/scans/stanford_dragon_vrip.ply")), false, "derived: dragon, Loop x1");
  if (o.wants("generated_2m") && !std::filesystem::exists(gen)) write_ply(gen, generate_scan_like(2200000, 1), false, "derived: dermis generate 2.2M");
  sets.push_back({"dragon_loop1", dragon2, "derived: stanford_dragon_vrip Loop-subdivided once"});
  sets.push_back({"generated_2m", gen, "derived: dermis generate --triangles 2200000 (procedural scan-like)"});
  return sets;
}

// The per-vertex memory figure compares two larger scans on the same control: the scan itself
// repeated in one file (the copies coincide, so each maps exactly as the original, and nothing
// but the vertex and triangle counts changes), k times with k * vertices >= 1M, and 2k times.
// Both have many more tiles than the pipeline keeps in flight (a scan of a few tiles does not
// fill it, and the difference would be per-tile buffers), and the second adds >= 1M vertices,
// so that a cost of 1 byte per vertex moves the peak by 1 MB, above the noise of a peak RSS.
struct Repeats {
  int base, more;
};
Repeats per_vertex_repeats(std::size_t vertices) {
  const int k = std::max(1, static_cast<int>(std::ceil(1e6 / double(std::max<std::size_t>(1, vertices)))));
  return {k, 2 * k};
}
std::string repeated_scan(const Dataset& d, const TriangleMesh& scan, int copies, const std::string& cache) {
  if (copies == 1) return d.path;
  const std::string path = cache + "/" + d.name + "_x" + std::to_string(copies) + ".ply";
  if (std::filesystem::exists(path)) return path;
  TriangleMesh r;
  r.xyz.resize(scan.xyz.size() * copies);
  r.triangles.resize(scan.triangles.size() * copies);
  const std::size_t nv = scan.vertex_count();
  for (int c = 0; c < copies; ++c) {
    std::copy(scan.xyz.begin(), scan.xyz.end(), r.xyz.begin() + c * scan.xyz.size());
    for (std::size_t i = 0; i < scan.triangles.size(); ++i)
      r.triangles[c * scan.triangles.size() + i] = static_cast<VertexIndex>(scan.triangles[i] + c * nv);
  }
  write_ply(path, r, false, "derived: " + d.name + " repeated " + std::to_string(copies) + " times (bench: per-vertex memory)");
  return path;
}

void print_row_legend() {
  std::printf("# rss_MB: peak RSS of the parameterize command (a fresh child). +ctl_MB: that minus the peak of a child that only\n"
              "# prepares the control and its mapper (per-tile buffers, threads, the file window: not proportional to the scan).\n"
              "# B/addV: marginal peak RSS per scan vertex: (peak on the scan repeated 2k times - peak on it repeated k times)\n"
              "# / (k * vertices), k * vertices >= 1M; same control, threads, search and tile size as the scan's own run.\n");
  std::printf("# +-: the range of the repeats of those two peaks, in bytes per added vertex (the figure's resolution).\n");
  std::printf("%-22s %-16s %3s %9s %7s %7s %7s %7s %8s %9s %8s %8s %7s %7s %6s %9s %9s\n", "dataset", "control", "thr", "vertices",
              "read", "build", "map", "write", "Mvert/s", "param_cmd", "recon_ms", "rss_MB", "+ctl_MB", "B/addV", "+-", "coverage", "max_err");
}

// One row: every figure the median of `repeat` runs, each child a fresh process.
json measure_row(const std::string& self, const Dataset& d, const ControlSpec& cs, const std::string& control,
                 const Repeats& k, const std::string (&repeated)[2], int threads, const Options& o) {
  const std::string skin = o.cache + "/bench.skin", out = o.cache + "/bench_rebuilt.ply";
  const std::string th = std::to_string(threads), lv = std::to_string(cs.levels);
  std::map<std::string, std::vector<double>> m;
  json last, last_param;
  for (int r = 0; r < o.repeat; ++r) {
    last = run_child(self, {"--child", "stages", th, d.path, control, lv, skin, out});
    for (const char* stage : {"read", "build", "map", "write", "reconstruct_compute"}) m[stage].push_back(last[stage]);
    const json p = run_child(self, {"--child", "parameterize", th, d.path, control, lv, skin, out});
    m["param_cmd"].push_back(p["seconds"]);
    m["param_rss"].push_back(p["rss_mb"]);
    last_param = p;
    // The repeated scans with the scan's own search and tile size (left to itself, a larger scan
    // may get the other search or larger tiles, whose memory is not per vertex).
    for (int i = 0; i < 2; ++i) {
      const json pr = run_child(self, {"--child", "parameterize", th, repeated[i], control, lv, skin, out, p["search"],
                                       std::to_string(p["tile_vertices"].get<std::size_t>())});
      m[i == 0 ? "param_base_rss" : "param_more_rss"].push_back(pr["rss_mb"]);
    }
    const json rc = run_child(self, {"--child", "reconstruct", th, d.path, control, lv, skin, out});
    m["recon_cmd"].push_back(rc["seconds"]);
    m["recon_rss"].push_back(rc["rss_mb"]);
    const json c = run_child(self, {"--child", "control", th, d.path, control, lv, skin, out});
    m["control_rss"].push_back(c["rss_mb"]);
  }
  const double nv = last["vertices"];
  const double added = double(k.more - k.base) * nv;
  const double beyond_control_mb = median(m["param_rss"]) - median(m["control_rss"]);
  const double per_vertex = (median(m["param_more_rss"]) - median(m["param_base_rss"])) * 1048576.0 / added;
  // How far the repeats of the two peaks spread, in the same unit: the figure's resolution.
  const auto range = [](const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()) - *std::min_element(v.begin(), v.end()); };
  const double spread = (range(m["param_more_rss"]) + range(m["param_base_rss"])) * 1048576.0 / added;
  json row = {{"dataset", d.name}, {"origin", d.origin}, {"control", cs.label},
              {"control_triangles", last["control_triangles"]}, {"threads", threads},
              {"vertices", last["vertices"]}, {"triangles", last["triangles"]},
              {"seconds", {{"read", median(m["read"])}, {"build", median(m["build"])}, {"map", median(m["map"])},
                           {"write", median(m["write"])}, {"parameterize_command", median(m["param_cmd"])},
                           {"reconstruct_compute", median(m["reconstruct_compute"])},
                           {"reconstruct_command", median(m["recon_cmd"])}}},
              {"map_vertices_per_second", nv / median(m["map"])},
              {"peak_rss_mb", {{"parameterize", median(m["param_rss"])}, {"reconstruct", median(m["recon_rss"])},
                               {"control_only", median(m["control_rss"])},
                               {"parameterize_scan_repeated_base", median(m["param_base_rss"])},
                               {"parameterize_scan_repeated_more", median(m["param_more_rss"])}}},
              {"peak_rss_mb_beyond_control",
               {{"definition", "peak RSS of the parameterize command minus that of a child that only prepares the control and its "
                               "mapper (MB; per-tile buffers, threads and the file window, not proportional to the scan)"},
                {"value", beyond_control_mb}}},
              {"rss_bytes_per_scan_vertex",
               {{"definition", "marginal peak RSS of the parameterize command per scan vertex: (peak on the scan repeated "
                               "`copies_more` times in one file - peak on it repeated `copies_base` times) / added_vertices; same "
                               "control, threads, search and tile size as the scan's own run, fresh children"},
                {"copies_base", k.base}, {"copies_more", k.more}, {"added_vertices", added}, {"search", last_param["search"]},
                {"tile_vertices", last_param["tile_vertices"]}, {"value", per_vertex},
                {"repeat_spread", spread}}},
              {"coverage", last["coverage"]}, {"unmapped", last["unmapped"]},
              {"roundtrip_max_rel", last["roundtrip_max_rel"]}, {"exact_max_rel", last["exact_max_rel"]},
              {"candidates_per_vertex", last["candidates_per_vertex"]}, {"repeat", o.repeat}};
  std::printf("%-22s %-16s %3d %9.0f %7.3f %7.3f %7.3f %7.3f %8.2f %9.3f %8.1f %8.0f %7.1f %7.2f %6.2f %8.4f%% %9.2e\n", d.name.c_str(),
              cs.label.c_str(), threads, nv, median(m["read"]), median(m["build"]), median(m["map"]), median(m["write"]),
              nv / median(m["map"]) / 1e6, median(m["param_cmd"]), 1000 * median(m["reconstruct_compute"]),
              median(m["param_rss"]), beyond_control_mb, per_vertex, spread, 100 * double(last["coverage"]),
              double(last["roundtrip_max_rel"]));
  std::fflush(stdout);
  return row;
}

// Parameterize and reconstruct: one row per (dataset, control, threads).
json scan_rows(const std::string& self, const std::string& data, const Options& o) {
  json rows = json::array();
  bool legend = false;
  for (const Dataset& d : scan_datasets(data, o)) {
    if (!o.wants(d.name)) continue;
    if (!legend) print_row_legend();
    legend = true;
    const TriangleMesh scan = read_mesh(d.path);
    const Repeats k = per_vertex_repeats(scan.vertex_count());
    const std::string repeated[2] = {repeated_scan(d, scan, k.base, o.cache), repeated_scan(d, scan, k.more, o.cache)};
    std::vector<ControlSpec> controls = {{"2%x4^2", std::max<std::size_t>(64, scan.triangle_count() / 50), 2}};
    if (d.name == "generated_2m") controls = {{"3.45K x16=55K", 3452, 2}, {"55K x16=880K", 55232, 2}, {"880K as is", 883712, 0}};
    for (const ControlSpec& cs : controls) {
      const std::string control = o.cache + "/" + d.name + "_" + std::to_string(cs.base_triangles) + "_control.ply";
      if (!std::filesystem::exists(control)) {
        SimplifySettings ss;
        ss.target_triangles = cs.base_triangles;
        write_ply(control, simplify_mesh(scan, ss));
      }
      for (int threads : {1, 2}) rows.push_back(measure_row(self, d, cs, control, k, repeated, threads, o));
    }
  }
  return rows;
}

// A derived face scan for the hierarchy: a real face Loop-subdivided, with synthetic skin
// detail (two sine octaves along the normals), written to the cache once.
struct Face {
  std::string name, source, landmarks;
  int levels;
  double detail_scale;  // lengths of the ICT face per unit of this one
  std::string origin() const { return "derived: " + source + " Loop x" + std::to_string(levels) + " + synthetic detail"; }
};
std::string derived_face(const Face& f, const std::string& data, const std::string& cache) {
  const std::string face = cache + "/" + f.name + ".ply";
  if (std::filesystem::exists(face)) return face;
  TriangleMesh m = loop_subdivide(read_mesh(data + "/scans/" + f.source + ".ply"), f.levels);
  std::vector<float> n(m.xyz.size());
  vertex_normals(m.xyz, m.triangles, NormalWeighting::kEqual, n);
  const double k = f.detail_scale;
  for (std::size_t i = 0; i < m.vertex_count(); ++i) {
    const Vec3 p = load3(m.xyz.data(), i);
    const double h = k == 1.0 ? 0.01 * std::sin(9.0 * p.x) * std::sin(11.0 * p.y) + 0.004 * std::sin(37.0 * p.x + 29.0 * p.y)
                              : (0.01 * std::sin(9.0 * k * p.x) * std::sin(11.0 * k * p.y) + 0.004 * std::sin(37.0 * k * p.x + 29.0 * k * p.y)) / k;
    store3(m.xyz.data() + 3 * i, p + load3(n.data(), i) * h);
  }
  write_ply(face, m, false, f.origin());
  return face;
}

// The face hierarchy (issue 3) on derived face scans with synthetic skin detail:
// ict_face_identity000 Loop-subdivided three times (1.18M triangles), and facefuns_hires_avg_m36
// twice (1.91M, "about 2M"), its landmarks the derived ones of tests/data/landmarks. The detail
// is the ICT face's, scaled to each face's size.
json hierarchy_rows(const std::string& self, const std::string& data, const Options& o) {
  json rows = json::array();
  const std::vector<Face> faces = {
      {"ict000_loop3_detail", "ict_face_identity000", data + "/landmarks/ict_face_identity000.csv", 3, 1.0},
      {"facefuns_m36_loop2_detail", "facefuns_hires_avg_m36", std::string(DERMIS_SOURCE_DIR) + "/tests/data/landmarks/facefuns_hires_avg_m36.csv", 2,
       36.109 / 304.336}};
  for (const Face& f : faces) {
    const std::string face = derived_face(f, data, o.cache);
    const std::size_t triangles = read_mesh(face).triangle_count();
    const int threads = 2;
    std::map<std::string, std::vector<double>> m;
    json last;
    for (int r = 0; r < o.repeat; ++r) {
      last = run_child(self, {"--child", "hierarchy", std::to_string(threads), face, data, "0", o.cache + "/hierarchy_" + f.name, f.landmarks});
      for (auto it = last["seconds"].begin(); it != last["seconds"].end(); ++it) m[it.key()].push_back(it.value());
      m["rss_mb"].push_back(last["rss_mb"]);
    }
    json row = {{"dataset", f.name}, {"origin", f.origin()}, {"triangles", triangles}, {"threads", threads}, {"skins", last["skins"]}};
    std::printf("\nhierarchy on %s (derived, %.2fM triangles), %d threads, median of %d:\n", f.name.c_str(), double(triangles) / 1e6, threads, o.repeat);
    for (auto& [k, v] : m) {
      if (k == "rss_mb") row["peak_rss_mb"] = median(v);
      else row["seconds"][k] = median(v);
      std::printf("  %-20s %9.3f\n", k.c_str(), median(v));
    }
    rows.push_back(row);
  }
  return rows;
}

// Child: the applications of chapter 5 timed on hierarchies already built: A's high-level skin
// transferred onto B (5.1; and A's low- and medium-level skins), the center of A and B, A's low level exaggerated by 0.6 against it
// and the scan rebuilt (5.2), and the center of the ten hierarchies listed in `ten` (one folder
// a line).
json child_applications(const std::string& a, const std::string& b, const std::string& ten, const std::string& out) {
  std::filesystem::remove_all(out);
  std::filesystem::create_directories(out);
  json j;
  auto t = Clock::now();
  TransferSettings ts;
  ts.skin_path = a + "/D_O-H.skin";
  ts.onto_dir = b;
  ts.output_path = out + "/AB.ply";
  const TransferReport tr = transfer_skin(ts);
  j["seconds"]["transfer_high"] = since(t);
  j["seconds"]["transfer_high_read_control"] = tr.rebuild.seconds_read_control;
  j["seconds"]["transfer_high_subdivide"] = tr.rebuild.seconds_subdivide;
  j["seconds"]["transfer_high_compute"] = tr.rebuild.compute_seconds;
  j["seconds"]["transfer_high_stream"] = tr.rebuild.seconds_stream;
  j["vertices"] = tr.rebuild.output_vertices;
  j["transfer_high_control_triangles"] = tr.rebuild.control_triangles;
  j["transfer_high_control_triangles_evaluated"] = tr.rebuild.control_triangles_evaluated;
  // The thesis's own transfer (5.1, eqs. 5.1-5.2) is on the low level, its D_O-L on the low model
  // subdivided twice; and the medium level's.
  for (const char* level : {"L", "M"}) {
    TransferSettings tl = ts;
    tl.skin_path = a + "/D_O-" + level + ".skin";
    tl.output_path = out + "/AB_" + level + ".ply";
    t = Clock::now();
    transfer_skin(tl);
    j["seconds"][std::string("transfer_") + (level[0] == 'L' ? "low" : "medium")] = since(t);
  }
  t = Clock::now();
  center_faces({a, b}, out + "/C");
  j["seconds"]["average_2"] = since(t);
  t = Clock::now();
  ExaggerateSettings es;
  es.person_dir = a;
  es.center_dir = out + "/C";
  es.level = "low";
  es.factor = 0.6;
  es.out_dir = out + "/X";
  const ExaggerateReport er = exaggerate_and_rebuild(es);
  j["seconds"]["exaggerate_and_rebuild"] = since(t);
  j["seconds"]["exaggerate_rebuild_compute"] = er.rebuild.compute_seconds;
  std::vector<std::string> dirs;
  std::ifstream in(ten);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) dirs.push_back(line);
  t = Clock::now();
  const CenterReport c10 = center_faces(dirs, out + "/C10");
  j["seconds"]["average_10"] = since(t);
  j["seconds"]["average_10_high_level"] = c10.level_seconds.at("high");
  j["rss_mb"] = peak_rss_mb();
  return j;
}

// Chapter 5 (issue 13's bench): transfer and exaggerate-then-rebuild on the derived 1.18M-triangle
// face (ict000 and ict001 Loop x3 with synthetic detail, their hierarchies built once into the
// cache), and the center of the ten ICT identities' hierarchies.
json applications_rows(const std::string& self, const std::string& data, const Options& o) {
  const std::vector<Face> faces = {{"ict000_loop3_detail", "ict_face_identity000", data + "/landmarks/ict_face_identity000.csv", 3, 1.0},
                                   {"ict001_loop3_detail", "ict_face_identity001", data + "/landmarks/ict_face_identity001.csv", 3, 1.0}};
  std::vector<std::string> dirs;
  for (const Face& f : faces) {
    const std::string dir = o.cache + "/hierarchy_" + f.name;
    if (!std::filesystem::exists(dir + "/manifest.json")) run_child(self, {"--child", "hierarchy", "2", derived_face(f, data, o.cache), data, "0", dir, f.landmarks});
    dirs.push_back(dir);
  }
  const std::string ten = o.cache + "/ict_ten.txt";
  {
    std::ofstream list(ten);
    for (int i = 0; i < 10; ++i) {
      const std::string id = "ict_face_identity00" + std::to_string(i), dir = o.cache + "/hierarchy_" + id;
      if (!std::filesystem::exists(dir + "/manifest.json"))
        run_child(self, {"--child", "hierarchy", "2", data + "/scans/" + id + ".ply", data, "0", dir, data + "/landmarks/" + id + ".csv"});
      list << dir << "\n";
    }
  }
  std::map<std::string, std::vector<double>> m;
  json last;
  for (int r = 0; r < o.repeat; ++r) {
    last = run_child(self, {"--child", "applications", "2", dirs[0], dirs[1], "0", o.cache + "/applications", ten});
    for (auto it = last["seconds"].begin(); it != last["seconds"].end(); ++it) m[it.key()].push_back(it.value());
    m["rss_mb"].push_back(last["rss_mb"]);
  }
  json row = {{"dataset", "ict000_loop3_detail onto ict001_loop3_detail; ten ICT identities"},
              {"threads", 2},
              {"vertices", last["vertices"]},
              {"transfer_high_control_triangles", last["transfer_high_control_triangles"]},
              {"transfer_high_control_triangles_evaluated", last["transfer_high_control_triangles_evaluated"]}};
  std::printf("\napplications (chapter 5) on the derived 1.18M-triangle ICT faces, 2 threads, median of %d:\n", o.repeat);
  for (auto& [k, v] : m) {
    if (k == "rss_mb") row["peak_rss_mb"] = median(v);
    else row["seconds"][k] = median(v);
    std::printf("  %-28s %9.3f\n", k.c_str(), median(v));
  }
  std::printf("  transfer_high's control: %llu triangles (the high level x2), %llu of them evaluated\n",
              static_cast<unsigned long long>(last.value("transfer_high_control_triangles", 0ull)),
              static_cast<unsigned long long>(last.value("transfer_high_control_triangles_evaluated", 0ull)));
  return json::array({row});
}

// Rendering a 14M-triangle mesh at 1200x800 (issue 4), generated and labelled as such.
json render_rows(const std::string& self, const Options& o) {
  const std::string big = o.cache + "/generated_14m.ply";
  if (!std::filesystem::exists(big)) write_ply(big, generate_scan_like(14000000, 3), false, "derived: dermis generate, 14M triangles");
  std::map<std::string, std::vector<double>> m;
  json last;
  for (int r = 0; r < o.repeat; ++r) {
    last = run_child(self, {"--child", "render", "2", big, "", "0", o.cache + "/render_14m.png", ""});
    for (auto it = last["seconds"].begin(); it != last["seconds"].end(); ++it) m[it.key()].push_back(it.value());
    m["rss_mb"].push_back(last["rss_mb"]);
  }
  json row = {{"dataset", "generated_14m"}, {"origin", "derived: dermis generate --triangles 14000000"}, {"threads", 2},
              {"size", "1200x800"}, {"triangles", last["triangles"]}};
  std::printf("\nrender of generated_14m (%s triangles) at 1200x800, 2 threads, median of %d:\n", last["triangles"].dump().c_str(), o.repeat);
  for (auto& [k, v] : m) {
    if (k == "rss_mb") row["peak_rss_mb"] = median(v);
    else row["seconds"][k] = median(v);
    std::printf("  %-20s %9.3f\n", k.c_str(), median(v));
  }
  return json::array({row});
}

// The mesh with its vertices in a fixed pseudo-random order (faces renumbered): the same
// surface in a hashed order.
TriangleMesh shuffle_vertices(TriangleMesh m) {
  std::vector<VertexIndex> perm(m.vertex_count());
  for (std::size_t i = 0; i < perm.size(); ++i) perm[i] = static_cast<VertexIndex>(i);
  std::uint64_t x = 88172645463325252ull;  // xorshift64: a fixed shuffle
  for (std::size_t i = perm.size(); i > 1; --i) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    std::swap(perm[i - 1], perm[x % i]);
  }
  Buffer<float> xyz(m.xyz.size());
  for (std::size_t i = 0; i < perm.size(); ++i) std::copy_n(&m.xyz[3 * i], 3, &xyz[3 * std::size_t(perm[i])]);
  m.xyz.swap(xyz);
  for (VertexIndex& v : m.triangles) v = perm[v];
  return m;
}

// Issue 11's large cases (only with --datasets large; minutes, and ~6 GB of cache files):
//  * the generated scan of 100M triangles (dermis generate, streamed) and a vertex-shuffled copy
//    of it, on a control of 20,600 triangles simplified from the same surface generated at 2.2M
//    triangles (the surface is one function at every size), Loop x2 (330K) and x4 (5.3M);
//  * reconstruct of the x2 skin against a durable write (fsync) of as many bytes;
//  * the 2.2M blob (generated_2m) on its 55K simplification and on that Loop x2 given as a file
//    (881K triangles, so e is a quarter of the dense control's edge), beside Blender's Surface
//    Deform binding the same pairs (7.5 s and 8.9 s, measured in issue 11).
json large_rows(const std::string& self, const Options& o) {
  namespace fs = std::filesystem;
  const std::string big = o.cache + "/generated_100m.ply", shuffled = o.cache + "/generated_100m_shuffled.ply";
  const std::string control = o.cache + "/generated_100m_control.ply";
  if (!fs::exists(big)) write_scan_like_ply(big, scan_like_grid(100000000, 1), "derived: dermis generate --triangles 100000000");
  if (!fs::exists(control)) {
    SimplifySettings ss;
    ss.target_triangles = 20600;
    write_ply(control, simplify_mesh(generate_scan_like(2200000, 1), ss), false, "derived: generated 2.2M simplified to 20.6K");
  }
  if (!fs::exists(shuffled)) {
    const TriangleMesh m = shuffle_vertices(read_mesh(big));
    write_ply(shuffled, m, false, "derived: generated_100m with its vertices shuffled (faces renumbered)");
  }
  json rows = json::array();
  std::printf("\nlarge: parameterize on 2 threads, median of %d (seconds; peak RSS MB; skin bytes per vertex)\n", o.repeat);
  std::printf("%-28s %-14s %8s %8s %8s %8s %8s %9s %8s %7s %6s\n", "scan", "control", "build", "stream", "encode", "command", "rss_MB",
              "B/vertex", "tiles", "spillMB", "map%");
  const std::string skin = o.cache + "/large.skin", out = o.cache + "/large_rebuilt.ply";
  for (const auto& [name, path] : {std::pair<std::string, std::string>{"generated_100m", big}, {"generated_100m_shuffled", shuffled}}) {
    for (int levels : {2, 4}) {  // 330K and 5.3M triangles
      std::map<std::string, std::vector<double>> m;
      json last;
      for (int r = 0; r < o.repeat; ++r) {
        last = run_child(self, {"--child", "parameterize", "2", path, control, std::to_string(levels), skin, out});
        m["command"].push_back(last["seconds"]);
        m["rss"].push_back(last["rss_mb"]);
        for (const char* k : {"build", "stream", "encode"}) m[k].push_back(last["stages"][k]);
      }
      const double bpv = last["skin_mb"].get<double>() * 1048576.0 / last["vertices"].get<double>();
      const std::string label = "20.6K x" + std::to_string(1 << (2 * levels)) + "=" + std::to_string(last["control_triangles"].get<std::uint64_t>() / 1000) + "K";
      std::printf("%-28s %-14s %8.2f %8.2f %8.2f %8.2f %8.0f %9.2f %8zu %7.0f %5.1f%%\n", name.c_str(), label.c_str(), median(m["build"]),
                  median(m["stream"]), median(m["encode"]), median(m["command"]), median(m["rss"]), bpv, last["tiles"].get<std::size_t>(),
                  last["spill_bytes"].get<double>() / 1048576.0, 100.0 * last["mapped"].get<double>() / last["vertices"].get<double>());
      std::fflush(stdout);
      rows.push_back({{"dataset", name}, {"control", label}, {"control_triangles", last["control_triangles"]}, {"threads", 2},
                      {"vertices", last["vertices"]}, {"mapped", last["mapped"]},
                      {"seconds", {{"build", median(m["build"])}, {"stream", median(m["stream"])}, {"encode", median(m["encode"])},
                                   {"parameterize_command", median(m["command"])}}},
                      {"peak_rss_mb", median(m["rss"])}, {"skin_bytes_per_vertex", bpv}, {"tiles", last["tiles"]},
                      {"spill_bytes", last["spill_bytes"]}, {"memory_limit", last["memory_limit"]}, {"repeat", o.repeat}});
      if (name == "generated_100m" && levels == 2) {
        std::vector<double> rc, rr, dw;
        for (int r = 0; r < o.repeat; ++r) {
          const json c = run_child(self, {"--child", "reconstruct", "2", path, control, "2", skin, out});
          rc.push_back(c["seconds"]);
          rr.push_back(c["rss_mb"]);
          dw.push_back(run_child(self, {"--child", "durable", "2", path, control, "2", skin, out})["seconds"]);
        }
        std::printf("%-28s %-14s reconstruct %.2f s, %.0f MB; a durable write of its %.0f MB output %.2f s: ratio %.2f\n", name.c_str(),
                    label.c_str(), median(rc), median(rr), double(fs::file_size(out)) / 1048576.0, median(dw), median(rc) / median(dw));
        rows.push_back({{"dataset", name}, {"control", label}, {"reconstruct_seconds", median(rc)}, {"reconstruct_peak_rss_mb", median(rr)},
                        {"durable_write_seconds", median(dw)}, {"output_bytes", fs::file_size(out)}, {"ratio", median(rc) / median(dw)}});
      }
    }
  }
  // The blob on a dense control.
  const std::string blob = o.cache + "/generated_2m.ply", c55 = o.cache + "/generated_2m_55k_blob_control.ply",
                    c881 = o.cache + "/generated_2m_55k_x2_as_is.ply";
  if (!fs::exists(blob)) write_ply(blob, generate_scan_like(2200000, 1), false, "derived: dermis generate 2.2M");
  if (!fs::exists(c55) || !fs::exists(c881)) {
    SimplifySettings ss;
    ss.target_triangles = 55232;
    const TriangleMesh c = simplify_mesh(read_mesh(blob), ss);
    write_ply(c55, c);
    write_ply(c881, loop_subdivide(loop_subdivide(c)), false, "derived: the 55K control Loop x2, given as is");
  }
  std::printf("\nblob (generated_2m) whole parameterize command, 2 threads, median of %d; Blender Surface Deform binds the same pairs in 8.9 s (881K) and 7.5 s (55K)\n", o.repeat);
  for (const auto& [label, path] : {std::pair<std::string, std::string>{"55K x4^2 as is (881K)", c881}, {"55K", c55}}) {
    std::vector<double> t, rss;
    json last;
    for (int r = 0; r < o.repeat; ++r) {
      last = run_child(self, {"--child", "parameterize", "2", blob, path, "0", skin, out});
      t.push_back(last["seconds"]);
      rss.push_back(last["rss_mb"]);
    }
    std::printf("  %-24s %6.3f s  %5.0f MB  build %.3f s  coverage %.4f %%\n", label.c_str(), median(t), median(rss),
                last["stages"]["build"].get<double>(), 100.0 * last["mapped"].get<double>() / last["vertices"].get<double>());
    rows.push_back({{"dataset", "generated_2m"}, {"control", label}, {"control_triangles", last["control_triangles"]},
                    {"parameterize_command_seconds", median(t)}, {"peak_rss_mb", median(rss)}, {"build_seconds", last["stages"]["build"]},
                    {"mapped", last["mapped"]}, {"vertices", last["vertices"]}});
  }
  return rows;
}

// Issue 14's batch case (only with --datasets batch): 200 scans derived from ../shared/data
// (every real scan below 140K vertices, each in up to 7 rigid variants: rotated about y by
// 7 k degrees and scaled by 1 + k / 50, so the files differ) and one .tar.zst of them.
// `dermis capture` on each, one after another, against `dermis batch capture` of the folder
// with --jobs 1 (the per-item overhead: (batch - sum) / items), with the default jobs (2), of
// the archive, an unchanged rerun, and the same folder through a Slurm job array on
// ../shared/tools/slurm-local (submit to the merge job's end).
json batch_rows(const std::string& self, const Options& o) {
  namespace fs = std::filesystem;
  const std::string dermis = (fs::path(self).parent_path() / "dermis").string();
  const std::string data = shared_data();
  const fs::path dir = fs::absolute(o.cache) / "batch200", scans = dir / "scans";
  std::vector<std::string> names;
  if (!fs::exists(scans / "0199.ply")) {
    fs::create_directories(scans);
    std::vector<fs::path> base;
    for (const auto& e : fs::directory_iterator(fs::path(data) / "scans"))
      if (e.path().extension() == ".ply" && read_mesh(e.path().string()).vertex_count() < 140000) base.push_back(e.path());
    std::sort(base.begin(), base.end());
    for (int i = 0; i < 200; ++i) {
      const fs::path& src = base[std::size_t(i) % base.size()];
      const int k = i / int(base.size());
      TriangleMesh m = read_mesh(src.string());
      const double a = 7.0 * k * 3.14159265358979 / 180, c = std::cos(a), sn = std::sin(a), sc = 1 + k / 50.0;
      for (std::size_t v = 0; v < m.vertex_count(); ++v) {
        const double x = m.xyz[3 * v], z = m.xyz[3 * v + 2];
        m.xyz[3 * v] = float(sc * (c * x + sn * z));
        m.xyz[3 * v + 1] = float(sc * m.xyz[3 * v + 1]);
        m.xyz[3 * v + 2] = float(sc * (-sn * x + c * z));
      }
      char name[16];
      std::snprintf(name, sizeof name, "%04d.ply", i);
      write_ply((scans / name).string(), m, false, "derived: " + src.filename().string() + " rotated " + std::to_string(7 * k) + " degrees about y, scaled " + std::to_string(sc));
    }
  }
  const std::string archive = (dir / "scans.tar.zst").string();
  if (!fs::exists(archive)) {
    const std::string cmd = "tar -C '" + scans.string() + "' --zstd -cf '" + archive + "' .";
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("cannot write " + archive + " (tar --zstd)");
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(scans)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  const auto sh = [](const std::string& cmd) {
    const auto t0 = Clock::now();
    const int rc = std::system(cmd.c_str());
    if (rc != 0 && WEXITSTATUS(rc) != 5) throw std::runtime_error("failed: " + cmd);
    return since(t0);
  };
  const std::string flags = " --fraction 0.02 -q";
  std::map<std::string, std::vector<double>> m;
  for (int r = 0; r < o.repeat; ++r) {
    std::error_code ec;
    fs::remove_all(dir / "single", ec);
    double sum = 0;
    for (const fs::path& f : files) sum += sh("'" + dermis + "' capture '" + f.string() + "' -o '" + (dir / "single" / f.stem()).string() + "'" + flags);
    m["single_sum"].push_back(sum);
    for (const char* out : {"b1", "b2", "ba"}) fs::remove_all(dir / out, ec);
    m["batch_jobs1"].push_back(sh("'" + dermis + "' batch capture '" + scans.string() + "' -o '" + (dir / "b1").string() + "' --jobs 1" + flags));
    m["batch_jobs2"].push_back(sh("'" + dermis + "' batch capture '" + scans.string() + "' -o '" + (dir / "b2").string() + "'" + flags));
    m["batch_archive"].push_back(sh("'" + dermis + "' batch capture '" + archive + "' -o '" + (dir / "ba").string() + "'" + flags));
    m["rerun"].push_back(sh("'" + dermis + "' batch capture '" + scans.string() + "' -o '" + (dir / "b2").string() + "'" + flags));
  }
  // Slurm, once (the scheduler's cycle, not the work, dominates its variance).
  double slurm_seconds = -1;
  const std::string local = (fs::path(DERMIS_SOURCE_DIR) / ".." / "shared" / "tools" / "slurm-local").lexically_normal().string();
  const std::string sdir = "/tmp/dermis-bench-slurm-" + std::to_string(::getpid());
  if (fs::exists(local + "/start.sh") && std::system(("'" + local + "/start.sh' '" + sdir + "' >/dev/null 2>&1").c_str()) == 0) {
    ::setenv("SLURM_CONF", (sdir + "/slurm.conf").c_str(), 1);
    std::error_code ec;
    fs::remove_all(dir / "bs", ec);
    const auto t0 = Clock::now();
    sh("'" + dermis + "' batch capture '" + scans.string() + "' -o '" + (dir / "bs").string() + "' --slurm --array-limit 2" + flags);
    for (int i = 0; i < 6000; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      FILE* p = ::popen("squeue -h 2>/dev/null", "r");
      char buf[256];
      const bool any = p && std::fgets(buf, sizeof buf, p) != nullptr;
      if (p) ::pclose(p);
      if (!any) break;
    }
    slurm_seconds = since(t0);
    (void)!std::system(("'" + local + "/stop.sh' '" + sdir + "' >/dev/null 2>&1").c_str());
    fs::remove_all(sdir, ec);
  }
  const double n = double(files.size());
  const double sum = median(m["single_sum"]), b1 = median(m["batch_jobs1"]), b2 = median(m["batch_jobs2"]), ba = median(m["batch_archive"]);
  std::printf("\nbatch: %zu derived scans (%s), dermis capture --fraction 0.02 each; median of %d; 2 threads per single command\n", files.size(),
              scans.string().c_str(), o.repeat);
  std::printf("  %-44s %8.2f s  %6.1f items/min\n", "single commands, one after another (sum)", sum, 60 * n / sum);
  std::printf("  %-44s %8.2f s  %6.1f items/min  overhead %+.1f ms/item\n", "batch capture folder --jobs 1", b1, 60 * n / b1, 1000 * (b1 - sum) / n);
  std::printf("  %-44s %8.2f s  %6.1f items/min  (%.2fx the singles)\n", "batch capture folder (2 jobs x 1 thread)", b2, 60 * n / b2, sum / b2);
  std::printf("  %-44s %8.2f s  %6.1f items/min\n", "batch capture scans.tar.zst (2 jobs)", ba, 60 * n / ba);
  std::printf("  %-44s %8.3f s\n", "unchanged rerun (200 items skipped)", median(m["rerun"]));
  if (slurm_seconds > 0) std::printf("  %-44s %8.2f s  %6.1f items/min (submit to the merge job's end)\n", "--slurm --array-limit 2 (slurm-local)", slurm_seconds, 60 * n / slurm_seconds);
  else std::printf("  --slurm: slurm-local did not start (root and the slurm-wlm packages are needed)\n");
  return json::array({{{"dataset", "batch200"}, {"items", files.size()}, {"repeat", o.repeat},
                       {"seconds", {{"single_sum", sum}, {"batch_jobs1", b1}, {"batch_jobs2", b2}, {"batch_archive", ba}, {"rerun", median(m["rerun"])}, {"slurm", slurm_seconds}}},
                       {"overhead_ms_per_item", 1000 * (b1 - sum) / n}, {"items_per_minute", {{"single", 60 * n / sum}, {"batch_jobs2", 60 * n / b2}, {"archive", 60 * n / ba}, {"slurm", slurm_seconds > 0 ? 60 * n / slurm_seconds : 0}}}}});
}

// --child MODE THREADS SCAN CONTROL LEVELS SKIN OUT [SEARCH TILE]
int child_main(const std::vector<std::string>& a) {
  if (a.size() < 8) {
    std::cerr << "usage: dermis_bench --child MODE THREADS SCAN CONTROL LEVELS SKIN OUT [SEARCH TILE]\n";
    return 2;
  }
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, std::stoi(a[2]));
  const json j = a[1] == "stages"      ? child_stages(a[3], a[4], std::stoi(a[5]), a[6])
                 : a[1] == "hierarchy" ? child_hierarchy(a[3], a[4], a[6], a[7])
                 : a[1] == "render"    ? child_render(a[3], a[6])
                 : a[1] == "applications" ? child_applications(a[3], a[4], a[7], a[6])
                                       : a.size() >= 10 ? child_command(a[1], a[3], a[4], std::stoi(a[5]), a[6], a[7], a[8], std::stoul(a[9]))
                                                        : child_command(a[1], a[3], a[4], std::stoi(a[5]), a[6], a[7]);
  std::cout << j.dump() << std::endl;
  return 0;
}

}  // namespace

// Issue 12's codec rows (only with --datasets codec): skin sizes and errors beside Draco's
// `draco_encoder -qp 16 -cl 10` of the same scan, measured in the same run: the dragon on a 2 %
// control and the generated 2M scan (coherent and vertex-shuffled) on a 1 % control, Loop x2.
json codec_rows(const std::string& data, const Options& o) {
  namespace fs = std::filesystem;
  struct Case { std::string name, scan; double fraction; };
  const std::string gen = o.cache + "/generated_2m_codec.ply", gen_sh = o.cache + "/generated_2m_codec_shuffled.ply";
  if (!fs::exists(gen)) write_ply(gen, generate_scan_like(2000000, 1), false, "derived: dermis generate --triangles 2000000");
  if (!fs::exists(gen_sh)) write_ply(gen_sh, shuffle_vertices(read_mesh(gen)), false, "derived: generated_2m_codec with its vertices shuffled");
  const std::vector<Case> cases = {{"stanford_dragon_vrip", data + "/scans/stanford_dragon_vrip.ply", 0.02},
                                   {"generated_2m", gen, 0.01}, {"generated_2m_shuffled", gen_sh, 0.01}};
  json rows = json::array();
  std::printf("\ncodec: skin bytes per vertex (all-in) and max vertex error (of the bbox diagonal), median seconds of %d, 2 threads\n", o.repeat);
  std::printf("%-24s %-60s %9s %11s %9s %9s %9s\n", "dataset", "encoding", "B/vertex", "max_err", "encode_s", "decode_s", "edited_s");
  for (const Case& c : cases) {
    const TriangleMesh scan = read_mesh(c.scan);
    const double diag = bounding_box(scan.xyz).diagonal();
    const std::string control = o.cache + "/codec_control_" + c.name + ".ply";
    if (!fs::exists(control)) {
      SimplifySettings ss;
      ss.target_triangles = static_cast<std::size_t>(c.fraction * double(scan.triangle_count()));
      // The shuffled copy's control is the coherent one's (the same surface).
      write_ply(control, simplify_mesh(c.name == "generated_2m_shuffled" ? read_mesh(gen) : scan, ss));
    }
    // The control edited (sheared: y += 0.02 x), for rebuilds that cannot take the stored positions.
    const std::string edited = o.cache + "/codec_control_" + c.name + "_edited.ply";
    if (!fs::exists(edited)) {
      TriangleMesh e = read_mesh(control);
      for (std::size_t i = 0; i < e.xyz.size(); i += 3) e.xyz[i + 1] += 0.02f * e.xyz[i];
      write_ply(edited, e);
    }
    const auto row = [&](const std::string& encoding, double bytes, double max_err, const std::vector<double>& enc, const std::vector<double>& dec,
                         const std::vector<double>& ed) {
      const double e = median(enc), d = dec.empty() ? 0 : median(dec), x = ed.empty() ? 0 : median(ed);
      std::printf("%-24s %-60s %9.3f %11.3e %9.3f %9.3f %9.3f\n", c.name.c_str(), encoding.c_str(), bytes / double(scan.vertex_count()), max_err, e, d, x);
      rows.push_back({{"dataset", c.name}, {"encoding", encoding}, {"vertices", scan.vertex_count()}, {"bytes", bytes},
                      {"bytes_per_vertex", bytes / double(scan.vertex_count())}, {"max_error_rel", max_err}, {"encode_seconds", e}, {"decode_seconds", d},
                      {"rebuild_edited_seconds", ed.empty() ? json(nullptr) : json(x)}});
    };
    using Codec = ParameterizeSettings::Codec;
    // `reference`: --capture-control reference (skin 2.4), the edited control's rebuild given the
    // capture control beside it.
    struct Variant { const char* name; double tolerance; bool reorder; Codec codec; bool reference = false; };
    for (const Variant& v : {Variant{"lossless", 0, false, Codec::kRecords}, Variant{"lossless --reorder", 0, true, Codec::kRecords},
                             Variant{"lossless --codec positions", 0, false, Codec::kPositions},
                             Variant{"lossless --codec positions, control by reference", 0, false, Codec::kPositions, true},
                             Variant{"lossless --codec positions --reorder", 0, true, Codec::kPositions},
                             Variant{"--tolerance 1e-5 --codec records", 1e-5, false, Codec::kRecords},
                             Variant{"--tolerance 1e-5", 1e-5, false, Codec::kAuto},
                             Variant{"--tolerance 1e-5, control by reference", 1e-5, false, Codec::kAuto, true},
                             Variant{"--tolerance 1e-5 --reorder", 1e-5, true, Codec::kAuto},
                             Variant{"--tolerance 1e-5 --reorder, control by reference", 1e-5, true, Codec::kAuto, true},
                             Variant{"--tolerance 1e-5 --reorder --codec draco", 1e-5, true, Codec::kDraco}}) {
      const std::string skin = o.cache + "/codec.skin", out = o.cache + "/codec_rebuilt.ply";
      std::vector<double> enc, dec, ed;
      ParameterizeReport pr;
      double worst = 0;
      for (int r = 0; r < o.repeat; ++r) {
        ParameterizeSettings ps;
        ps.scan_path = c.scan;
        ps.control_path = control;
        ps.output_path = skin;
        ps.subdivide_levels = 2;
        ps.tolerance = v.tolerance;
        ps.reorder = v.reorder;
        ps.codec = v.codec;
        ps.capture_control_reference = v.reference;
        pr = parameterize(ps);
        enc.push_back(pr.seconds_total);
        ReconstructSettings rs;
        rs.skin_path = skin;
        rs.control_path = edited;
        if (v.reference) rs.capture_control_path = control;
        rs.output_path = out;
        auto t0 = std::chrono::steady_clock::now();
        reconstruct(rs);
        ed.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        rs.control_path = control;
        t0 = std::chrono::steady_clock::now();
        reconstruct(rs);
        dec.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      const TriangleMesh back = read_mesh(out);
      if (SkinReader::open(skin).header().order == VertexOrder::kFile) {
        for (std::size_t i = 0; i < scan.vertex_count(); ++i) worst = std::max(worst, norm(load3(back.xyz.data(), i) - load3(scan.xyz.data(), i)));
      } else if (pr.skin_vertex_of_scan.size() == scan.vertex_count()) {  // Draco's order, each vertex's number known
        for (std::size_t i = 0; i < scan.vertex_count(); ++i)
          worst = std::max(worst, norm(load3(back.xyz.data(), pr.skin_vertex_of_scan[i]) - load3(scan.xyz.data(), i)));
      } else {
        worst = compare_meshes(back, scan).hausdorff();  // another order: surface to surface
      }
      row("skin " + std::to_string(pr.header.major) + "." + std::to_string(pr.header.minor) + " " + v.name, double(pr.skin_bytes), worst / diag, enc, dec, ed);
    }
    // Draco at 16 bits, compression level 10; its error surface to surface (it welds duplicates).
    const std::string drc = o.cache + "/codec.drc";
    std::vector<double> enc, dec;
    for (int r = 0; r < o.repeat; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      const std::string cmd = "draco_encoder -i '" + c.scan + "' -o '" + drc + "' -qp 16 -cl 10 >/dev/null 2>&1";
      if (std::system(cmd.c_str()) != 0) {
        std::printf("%-24s %-28s (draco_encoder not found or failed: install Debian's draco)\n", c.name.c_str(), "draco -qp 16 -cl 10");
        enc.clear();
        break;
      }
      enc.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      const auto t1 = std::chrono::steady_clock::now();
      read_mesh(drc);
      dec.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count());
    }
    if (!enc.empty()) {
      const TriangleMesh d = read_mesh(drc);
      row("draco -qp 16 -cl 10", double(fs::file_size(drc)), compare_meshes(d, scan).hausdorff() / diag, enc, dec, {});
      std::printf("%-24s %-28s %zu vertices, %zu triangles kept of %zu, %zu\n", "", "  (draco)", d.vertex_count(), d.triangle_count(),
                  scan.vertex_count(), scan.triangle_count());
    }
  }
  return rows;
}

int main(int argc, char** argv) {
  reexec_with_huge_pages(argv);  // as the dermis CLI does, so children measure what users get
  const std::vector<std::string> a(argv + 1, argv + argc);
  if (!a.empty() && a[0] == "--child") return child_main(a);
  Options o;
  if (!parse_options(a, &o)) {
    std::cerr << "usage: dermis_bench [--quick] [--repeat N] [--json FILE] [--cache DIR] [--datasets a,b]\n";
    return 2;
  }
  const std::string self = std::filesystem::canonical("/proc/self/exe").string();
  const std::string data = shared_data();
  std::filesystem::create_directories(o.cache);
  const json rows = scan_rows(self, data, o);
  const json hierarchy = !o.quick && o.wants("hierarchy") ? hierarchy_rows(self, data, o) : json::array();
  const json render = !o.quick && o.wants("render") ? render_rows(self, o) : json::array();
  const json large = o.named("large") ? large_rows(self, o) : json::array();
  const json batch = o.named("batch") ? batch_rows(self, o) : json::array();
  const json applications = o.named("applications") ? applications_rows(self, data, o) : json::array();
  const json codec = o.named("codec") ? codec_rows(data, o) : json::array();
  char host[256] = {};
  gethostname(host, sizeof host);
  json result = {{"schema", "dermis.bench/2"}, {"machine", {{"cores", std::thread::hardware_concurrency()}, {"host", host}}},
                 {"rows", rows}, {"hierarchy", hierarchy}, {"render", render}, {"large", large}, {"batch", batch}, {"applications", applications}, {"codec", codec}};
  if (!o.json_path.empty()) {
    std::ofstream f(o.json_path);
    f << result.dump(2) << "\n";
  }
  std::cout << result.dump() << std::endl;
  return 0;
}

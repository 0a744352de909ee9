// The self-contained HTML report of a hierarchy folder or a folder of meshes.
#include "engine/pictures/report.hpp"

#include <nlohmann/json.hpp>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "engine/spatial/surface_query.hpp"
#include "engine/spatial/compare.hpp"
#include "engine/skin/control.hpp"
#include "engine/skin/reconstruct.hpp"
#include "engine/pictures/manifest.hpp"
#include "engine/pictures/render.hpp"
#include "formats/atomic_file.hpp"
#include "engine/timing.hpp"
#include "formats/error.hpp"
#include "formats/skin.hpp"
#include "formats/text.hpp"
#include "formats/mesh_io.hpp"

namespace dermis {

namespace {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

std::string base64(const std::vector<std::uint8_t>& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < in.size(); i += 3) {
    const std::uint32_t b = std::uint32_t(in[i]) << 16 | (i + 1 < in.size() ? std::uint32_t(in[i + 1]) << 8 : 0) |
                            (i + 2 < in.size() ? std::uint32_t(in[i + 2]) : 0);
    out += k[b >> 18 & 63];
    out += k[b >> 12 & 63];
    out += i + 1 < in.size() ? k[b >> 6 & 63] : '=';
    out += i + 2 < in.size() ? k[b & 63] : '=';
  }
  return out;
}

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '&': o += "&amp;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string num(double v, const char* f = "%.4g") { return format_number(f, v); }

std::string cell(const json& v) {
  if (v.is_number_float()) return num(v.get<double>());
  if (v.is_string()) return esc(v.get<std::string>());
  return esc(v.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace));
}

class Page {
 public:
  void h2(const std::string& t) { body_ += "<h2>" + esc(t) + "</h2>\n"; }
  void p(const std::string& t) { body_ += "<p>" + esc(t) + "</p>\n"; }
  void image(const Image& img, const std::string& alt) {
    std::vector<std::uint8_t> png = encode_png(img);
    body_ += "<figure><img alt=\"" + esc(alt) + "\" width=\"" + std::to_string(img.width) + "\" height=\"" +
             std::to_string(img.height) + "\" src=\"data:image/png;base64," + base64(png) + "\"><figcaption>" +
             esc(alt) + "</figcaption></figure>\n";
    ++images_;
    if (keep_pngs_) pngs_.emplace_back(alt, std::move(png));
  }
  void keep_pngs() { keep_pngs_ = true; }
  const std::vector<std::pair<std::string, std::vector<std::uint8_t>>>& pngs() const { return pngs_; }
  void table(const std::vector<std::string>& head, const std::vector<std::vector<std::string>>& rows) {
    body_ += "<table><tr>";
    for (const auto& h : head) body_ += "<th>" + esc(h) + "</th>";
    body_ += "</tr>\n";
    for (const auto& r : rows) {
      body_ += "<tr>";
      for (const auto& c : r) body_ += "<td>" + c + "</td>";
      body_ += "</tr>\n";
    }
    body_ += "</table>\n";
  }
  std::string html(const std::string& title) const {
    return "<!DOCTYPE html>\n<html lang=\"en\" data-errors=\"0\"><head><meta charset=\"utf-8\"><title>" + esc(title) +
           "</title>\n<script>var dermisErrors=0;window.addEventListener('error',function(){dermisErrors++;"
           "document.documentElement.setAttribute('data-errors',String(dermisErrors));},true);</script>\n<style>body{font-family:sans-serif;margin:2em;color:#222;max-width:1600px}"
           "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}"
           "th{background:#eee}figure{margin:1em 0}img{max-width:100%;height:auto;border:1px solid #ddd}"
           "figcaption{font-size:90%;color:#555}</style></head>\n<body data-images=\"pending\">\n<h1>" + esc(title) + "</h1>\n" +
           body_ +
           "<script>window.addEventListener('load',function(){var im=document.images,ok=0;"
           "for(var i=0;i<im.length;i++){if(im[i].complete&&im[i].naturalWidth>0)ok++;}"
           "document.body.setAttribute('data-images',ok+'/'+im.length);});</script>\n</body></html>\n";
  }
  int images() const { return images_; }

 private:
  std::string body_;
  int images_ = 0;
  bool keep_pngs_ = false;
  std::vector<std::pair<std::string, std::vector<std::uint8_t>>> pngs_;
};

// A file name from a caption: letters and digits kept (lower case), runs of anything else one '_'.
std::string slug(const std::string& caption) {
  std::string r;
  for (char c : caption) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (std::isalnum(u)) r += static_cast<char>(std::tolower(u));
    else if (!r.empty() && r.back() != '_') r += '_';
    if (r.size() >= 80) break;
  }
  while (!r.empty() && r.back() == '_') r.pop_back();
  return r.empty() ? "image" : r;
}

TriangleMesh load(const std::string& path) {
  TriangleMesh m = read_valid_mesh(path);
  return m;
}

// A path from a manifest: as written, or relative to the folder.
std::string locate(const std::string& folder, const std::string& p, const std::string& manifest) {
  std::error_code ec;
  if (fs::exists(p, ec)) return p;
  const fs::path alt = fs::path(folder) / fs::path(p).filename();
  if (fs::exists(alt, ec)) return alt.string();
  throw InputError(manifest, "", "names '" + p + "', which is neither there nor in " + folder);
}

// A path from another folder's manifest: as written, or relative to that folder; empty if neither.
std::string locate_or_empty(const std::string& folder, const std::string& p) {
  std::error_code ec;
  if (fs::exists(p, ec)) return p;
  const fs::path alt = fs::path(folder) / fs::path(p).filename();
  return fs::exists(alt, ec) ? alt.string() : std::string();
}

void hierarchy_report(const std::string& folder, const json& m, const std::string& manifest_path, Page* page) {
  const std::string scan_path = locate(folder, m["scan"]["file"].get<std::string>(), manifest_path);
  const TriangleMesh scan = load(scan_path);
  const double diag = m["scan"]["bbox_diagonal"].get<double>();
  page->p("Scan " + scan_path + ": " + std::to_string(scan.vertex_count()) + " vertices, " + std::to_string(scan.triangle_count()) +
          " triangles. Folder " + folder + ".");

  page->h2("Levels");
  std::vector<TriangleMesh> levels;
  const char* names[] = {"feature_based", "low", "medium", "high"};
  for (const char* n : names) levels.push_back(load((fs::path(folder) / (std::string(n) + ".ply")).string()));
  {
    Picture pic;
    pic.width = 1600;
    pic.height = 900;
    pic.views = {parse_view("front"), parse_view("iso")};
    for (int k = 0; k < 4; ++k) pic.layers.push_back({&levels[k], nullptr, 1, names[k]});
    page->image(render_picture(pic), "feature-based, low, medium and high models");
  }
  std::vector<std::vector<std::string>> rows;
  for (const char* n : names) {
    const json& l = m["levels"][n];
    std::vector<std::string> r = {n, cell(l["vertices"]), cell(l["triangles"]), cell(l["face_hash"])};
    if (m["distances"].contains(n)) {
      const json& d = m["distances"][n];
      r.push_back(num(100 * d["scan_to_level_rms_rel"].get<double>()) + " %");
      r.push_back(num(100 * d["scan_to_level_max_rel"].get<double>()) + " %");
      r.push_back(num(100 * d["level_to_scan_rms_rel"].get<double>()) + " %");
      r.push_back(num(100 * d["level_to_scan_max_rel"].get<double>()) + " %");
      // Folds and creases beside the generic model's carried through as many subdivisions.
      const auto against = [&](const char* key, const char* generic) {
        return d.contains(key) ? cell(d[key]) + (d.contains(generic) ? " (" + cell(d[generic]) + ")" : std::string()) : std::string();
      };
      r.push_back(against("folds", "generic_folds_subdivided"));
      r.push_back(against("creases_60", "generic_creases_60_subdivided"));
    } else {  // the feature-based model: the RBF fit, measured only through the levels built on it
      r.insert(r.end(), {"not measured", "-", "-", "-", "-", "-"});
    }
    if (m["refine"].contains(n)) {
      const json& f = m["refine"][n];
      r.insert(r.end(), {cell(f["moved"]), cell(f["missed"]), cell(f["over_threshold"])});
    } else {
      r.insert(r.end(), {"not refined (RBF fit)", "-", "-"});
    }
    rows.push_back(r);
  }
  page->table({"level", "vertices", "triangles", "structure hash", "scan to level RMS", "scan to level max", "level to scan RMS",
               "level to scan max", "folds (generic)", "creases 60° (generic)", "refined: moved", "missed", "over threshold"},
              rows);

  if (m.contains("skins") && !m["skins"].empty()) {
    page->h2("3D skins, rebuilt on the unmodified levels");
    std::vector<std::vector<std::string>> srows;
    for (auto it = m["skins"].begin(); it != m["skins"].end(); ++it) {
      const std::string name = it.key();
      const json& k = it.value();
      ReconstructSettings r;
      r.skin_path = (fs::path(folder) / k["file"].get<std::string>()).string();
      r.control_path = (fs::path(folder) / k["control"].get<std::string>()).string();
      r.output_path = (fs::temp_directory_path() / ("dermis-report-" + std::to_string(::getpid()) + "-" + name + ".ply")).string();
      reconstruct(r);
      const TriangleMesh rebuilt = load(r.output_path);
      std::remove(r.output_path.c_str());
      const SurfaceQuery q(scan);
      std::vector<double> d(rebuilt.vertex_count());
      q.distances(rebuilt.xyz.data(), d.size(), d.data());
      const std::vector<float> values(d.begin(), d.end());
      const CompareReport c = compare_meshes(rebuilt, scan);
      Picture pic;
      pic.width = 1600;
      pic.height = 620;
      pic.views = {parse_view("front")};
      pic.relative_to = diag;
      const double range = std::max(auto_range(values), 1e-9 * diag);
      pic.layers = {{&scan, nullptr, 1, "scan"}, {&rebuilt, nullptr, 1, name + " rebuilt"}, {&rebuilt, &values, range, "distance"}};
      pic.footer = {"rebuilt -> scan: mean " + num(100 * c.a_to_b.mean() / diag) + " %, RMS " + num(100 * c.a_to_b.rms() / diag) +
                        " %, max " + num(100 * c.a_to_b.max / diag) + " % of the diagonal",
                    "scan -> rebuilt: mean " + num(100 * c.b_to_a.mean() / diag) + " %, RMS " + num(100 * c.b_to_a.rms() / diag) +
                        " %, max " + num(100 * c.b_to_a.max / diag) + " % of the diagonal"};
      page->image(render_picture(pic), name + ": scan, rebuild on " + k["control"].get<std::string>() + " (Loop x" +
                                           std::to_string(k["subdivide_control"].get<int>()) + "), distance to the scan");
      srows.push_back({esc(name), cell(k["control"]), cell(k["control_triangles"]), num(100 * k["coverage"].get<double>(), "%.3f") + " %",
                       cell(k["unmapped_vertices"]), cell(k["bytes"]), num(100 * c.a_to_b.max / diag) + " %",
                       num(100 * c.hausdorff() / diag) + " %"});
    }
    page->table({"skin", "level", "control triangles", "coverage", "unmapped", "bytes", "rebuild max", "Hausdorff"}, srows);
  }
  page->h2("Time of each step");
  std::vector<std::vector<std::string>> trows;
  for (auto it = m["seconds"].begin(); it != m["seconds"].end(); ++it) trows.push_back({esc(it.key()), num(it.value().get<double>(), "%.3f")});
  page->table({"step", "seconds"}, trows);
  page->h2("Settings");
  std::vector<std::vector<std::string>> st;
  for (auto it = m["settings"].begin(); it != m["settings"].end(); ++it) st.push_back({esc(it.key()), cell(it.value())});
  page->table({"setting", "value"}, st);
}

// The change from `before` to `after`, per vertex of `after`: the displacement when both have one
// structure (a level exaggerated, a scan rebuilt with every vertex), else the distance to the
// surface of `before`.
std::vector<float> change(const TriangleMesh& before, const TriangleMesh& after, bool* per_vertex) {
  std::vector<float> v(after.vertex_count());
  *per_vertex = before.vertex_count() == after.vertex_count() && before.triangles == after.triangles;
  if (*per_vertex) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      const double dx = double(after.xyz[3 * i]) - before.xyz[3 * i], dy = double(after.xyz[3 * i + 1]) - before.xyz[3 * i + 1],
                   dz = double(after.xyz[3 * i + 2]) - before.xyz[3 * i + 2];
      v[i] = static_cast<float>(std::sqrt(dx * dx + dy * dy + dz * dz));
    }
  } else {
    const SurfaceQuery q(before);
    std::vector<double> d(v.size());
    q.distances(after.xyz.data(), d.size(), d.data());
    std::copy(d.begin(), d.end(), v.begin());
  }
  return v;
}

// before | after | the change as a heat map, front and three-quarter, with the change's mean,
// RMS and max in % of `diag` under it.
void change_picture(Page* page, const TriangleMesh& before, const std::string& before_label, const TriangleMesh& after,
                    const std::string& after_label, double diag, const std::string& caption, const std::string& moved = "move of each vertex") {
  bool per_vertex = false;
  const std::vector<float> values = change(before, after, &per_vertex);
  double sum = 0, sum2 = 0, mx = 0;
  for (float x : values) sum += x, sum2 += double(x) * x, mx = std::max(mx, double(x));
  const double n = std::max<double>(1, double(values.size()));
  Picture pic;
  pic.width = 1600;
  pic.height = 1000;
  pic.views = {parse_view("front"), parse_view("iso")};
  pic.relative_to = diag;
  const double range = std::max(auto_range(values), 1e-9 * diag);
  const std::string what = per_vertex ? moved : "distance to the first";
  pic.layers = {{&before, nullptr, 1, before_label}, {&after, nullptr, 1, after_label}, {&after, &values, range, what}};
  pic.footer = {what + ": mean " + num(100 * sum / n / diag) + " %, RMS " + num(100 * std::sqrt(sum2 / n) / diag) + " %, max " +
                num(100 * mx / diag) + " % of the diagonal (" + num(diag) + ")"};
  page->image(render_picture(pic), caption);
}

// A folder a chapter-5 manifest names (absolute when written), or an InputError naming the entry.
std::string named_folder(const json& m, const char* key, const std::string& manifest) {
  const std::string d = m[key].get<std::string>();
  std::error_code ec;
  if (!fs::is_directory(d, ec)) throw InputError(manifest, "entry " + std::string(key), "names the folder " + d + ", which is not there");
  return d;
}

std::string level_path(const std::string& dir, const std::string& level) { return (fs::path(dir) / (level + ".ply")).string(); }

// A folder's own name, "x" for "a/x/" too.
std::string folder_name(const std::string& dir) {
  fs::path p = fs::path(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

// The scan's diagonal from a hierarchy folder's manifest, or 0 when it has none.
double hierarchy_diagonal(const std::string& dir, std::string* scan_file) {
  std::ifstream in(fs::path(dir) / "manifest.json", std::ios::binary);
  const json h = json::parse(in, nullptr, false);
  if (h.is_discarded() || !h.is_object() || !h.contains("scan") || !h["scan"].is_object()) return 0;
  const json& sc = h["scan"];
  if (scan_file && sc.contains("file") && sc["file"].is_string()) *scan_file = sc["file"].get<std::string>();
  return sc.contains("bbox_diagonal") && sc["bbox_diagonal"].is_number() ? sc["bbox_diagonal"].get<double>() : 0;
}

void settings_table(Page* page, const json& m, std::initializer_list<const char*> keys) {
  std::vector<std::vector<std::string>> rows;
  for (const char* k : keys)
    if (m.contains(k)) rows.push_back({esc(k), cell(m[k])});
  page->table({"entry", "value"}, rows);
}

// dermis exaggerate (5.2): the person's level | exaggerated | its moves; the scan | rebuilt on it | the change.
void exaggerate_report(const std::string& folder, const json& m, const std::string& manifest, Page* page) {
  const std::string person = named_folder(m, "person", manifest), level = m["level"].get<std::string>();
  std::string scan_file;
  const TriangleMesh before = load(level_path(person, level));
  const TriangleMesh after = load(locate(folder, m["files"]["level"].get<std::string>(), manifest));
  double diag = hierarchy_diagonal(person, &scan_file);
  if (!(diag > 0)) diag = bounding_box(before.xyz).diagonal();
  if (!(diag > 0)) throw InputError(level_path(person, level), "", "has no extent (all its vertices at one point)");
  const std::string factor = num(m["factor"].get<double>());
  page->p("Shape exaggeration (5.2): v_center + (1 + ef)(v_person - v_center) with ef = " + factor + " at the " + level + " level of " + person +
          " against the center " + m["center"].get<std::string>() + ". Folder " + folder + ".");
  page->h2("The " + level + " level");
  change_picture(page, before, level + " (person)", after, level + " exaggerated " + factor, diag,
                 level + " level: the person's, exaggerated by " + factor + ", and the move of each vertex");
  if (m["files"].contains("scan")) {
    page->h2("The scan rebuilt from the person's 3D skin on the exaggerated level (5.9, 5.10)");
    const TriangleMesh rebuilt = load(locate(folder, m["files"]["scan"].get<std::string>(), manifest));
    if (!scan_file.empty() && fs::exists(locate_or_empty(person, scan_file)))
      change_picture(page, load(locate_or_empty(person, scan_file)), "scan", rebuilt, "scan rebuilt", diag,
                     "the scan, rebuilt on the exaggerated level, and the change");
    else
      change_picture(page, before, level + " (person)", rebuilt, "scan rebuilt", diag,
                     "the person's level (the scan is not where its manifest says), the scan rebuilt, its distance to that level");
  }
  page->h2("Manifest");
  settings_table(page, m, {"person", "center", "level", "factor", "equation", "max_move", "scan_vertices", "scan_triangles", "seconds"});
}

// dermis exaggerate-detail (5.3): the person's model | recomposed with the exaggerated detail | the change.
void detail_report(const std::string& folder, const json& m, const std::string& manifest, Page* page) {
  const std::string person = named_folder(m, "person", manifest), detail = m["detail"].get<std::string>();
  const std::string level = detail == "D_M-L" ? "medium" : "high";
  const TriangleMesh before = load(level_path(person, level));
  const TriangleMesh after = load(locate(folder, m["files"]["model"].get<std::string>(), manifest));
  double diag = hierarchy_diagonal(person, nullptr);
  if (!(diag > 0)) diag = bounding_box(before.xyz).diagonal();
  if (!(diag > 0)) throw InputError(level_path(person, level), "", "has no extent (all its vertices at one point)");
  const std::string factor = num(m["factor"].get<double>());
  page->p("Detail exaggeration (5.3): D + ef (|D| - D_center) D / |D| with ef = " + factor + " on " + detail + " of " + person +
          ", recomposed on the lower level subdivided. Folder " + folder + ".");
  page->h2("The " + level + " model");
  change_picture(page, before, level + " (person)", after, level + " with " + detail + " exaggerated " + factor, diag,
                 level + " model: the person's, with " + detail + " exaggerated by " + factor + ", and the move of each vertex");
  page->h2("Manifest");
  settings_table(page, m, {"person", "center", "detail", "factor", "equation", "vertices", "seconds"});
}

// dermis average (5.2.1, 5.3.1): the center's levels; each member's high level | the center's | the difference.
void center_report(const std::string& folder, const json& m, const std::string& manifest, Page* page) {
  std::vector<TriangleMesh> levels;
  const char* names[] = {"feature_based", "low", "medium", "high"};
  for (const char* n : names) levels.push_back(load(locate(folder, m["levels"][n]["file"].get<std::string>(), manifest)));
  const double diag = bounding_box(levels[3].xyz).diagonal();
  if (!(diag > 0)) throw InputError(manifest, "entry levels.high", "the center's high level has no extent (all its vertices at one point)");
  const json& members = m["members"];
  page->p("Center face (eq. 5.3) of " + std::to_string(members.size()) + " hierarchies, level by level; center details: the per-vertex "
          "mean magnitude (eq. 5.12). Folder " + folder + ".");
  page->h2("The center's levels");
  {
    Picture pic;
    pic.width = 1600;
    pic.height = 900;
    pic.views = {parse_view("front"), parse_view("iso")};
    for (int k = 0; k < 4; ++k) pic.layers.push_back({&levels[std::size_t(k)], nullptr, 1, names[k]});
    page->image(render_picture(pic), "the center's feature-based, low, medium and high models");
  }
  page->h2("Each member against the center (high level)");
  std::vector<std::vector<std::string>> rows;
  for (std::size_t i = 0; i < members.size(); ++i) {
    const std::string dir = members[i].get<std::string>();
    std::error_code ec;
    if (!fs::exists(level_path(dir, "high"), ec)) {
      rows.push_back({esc(dir), "not there", "-", "-"});
      continue;
    }
    const TriangleMesh high = load(level_path(dir, "high"));
    bool per_vertex = false;
    const std::vector<float> d = change(levels[3], high, &per_vertex);
    double sum2 = 0, mx = 0;
    for (float x : d) sum2 += double(x) * x, mx = std::max(mx, double(x));
    rows.push_back({esc(dir), std::to_string(high.vertex_count()), num(100 * std::sqrt(sum2 / std::max<double>(1, double(d.size()))) / diag) + " %",
                    num(100 * mx / diag) + " %"});
    if (i < 6) change_picture(page, levels[3], "center", high, folder_name(dir), diag,
                              folder_name(dir) + ": the center's high level, the member's, and how far each vertex lies apart",
                              "each vertex from the center's");
  }
  page->table({"member", "vertices", "apart from the center: RMS", "max"}, rows);
  if (members.size() > 6) page->p("Pictures of the first 6 members; the table has all " + std::to_string(members.size()) + ".");
}

bool is_mesh(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ".ply" || e == ".obj" || e == ".stl" || e == ".drc";
}

// The files a `dermis hierarchy` folder holds besides its manifest.
bool is_hierarchy_file(const fs::path& p) {
  const std::string n = p.filename().string();
  return n == "feature_based.ply" || n.rfind("preliminary_", 0) == 0 || p.extension() == ".detail" || n.rfind("D_O-", 0) == 0;
}

// Any other folder: a preview of every mesh (a mesh that cannot be read is listed with the
// reason, the others go on) and the header of every 3D skin.
void folder_report(const std::string& folder, Page* page, ReportSummary* s) {
  std::vector<fs::path> meshes, skins;
  std::vector<std::string> hierarchy_files;
  for (const auto& e : fs::directory_iterator(folder)) {
    if (!e.is_regular_file()) continue;
    if (is_mesh(e.path())) meshes.push_back(e.path());
    if (e.path().extension() == ".skin") skins.push_back(e.path());
    if (is_hierarchy_file(e.path())) hierarchy_files.push_back(e.path().filename().string());
  }
  if (hierarchy_files.size() >= 2) {
    std::sort(hierarchy_files.begin(), hierarchy_files.end());
    throw InputError(folder, "", "holds files of a face hierarchy (" + hierarchy_files[0] + ", " + hierarchy_files[1] +
                                     ", ...) but no manifest.json: that hierarchy did not finish; run `dermis hierarchy` again");
  }
  std::sort(meshes.begin(), meshes.end());
  std::sort(skins.begin(), skins.end());
  if (meshes.empty() && skins.empty()) throw InputError(folder, "", "has neither a manifest.json nor meshes or skins to report");
  std::vector<std::vector<std::string>> rows, bad;
  for (const fs::path& p : meshes) {
    TriangleMesh m;
    try {
      m = load(p.string());
    } catch (const InputError& e) {
      bad.push_back({esc(p.filename().string()), esc(e.what())});
      continue;
    }
    rows.push_back({esc(p.filename().string()), std::to_string(m.vertex_count()), std::to_string(m.triangle_count())});
    if (m.triangle_count() == 0) continue;
    const Layer layer{&m, nullptr, 1, p.filename().string()};
    const Image a = render_view(layer, parse_view("front"), Camera{}, 590, 480).image;
    const Image b = render_view(layer, parse_view("iso"), Camera{}, 590, 480).image;
    Image both(1200, 500);
    blit(&both, a, 5, 10);
    blit(&both, b, 605, 10);
    page->image(both, p.filename().string() + ": front and three-quarter");
  }
  if (!rows.empty()) {
    page->h2("Meshes");
    page->table({"file", "vertices", "triangles"}, rows);
  }
  std::vector<std::vector<std::string>> skin_rows;
  for (const fs::path& p : skins) {
    try {
      const SkinReader r = SkinReader::open(p.string());
      const SkinHeader& h = r.header();
      const double cov = h.scan_vertices ? double(h.mapped_vertices) / double(h.scan_vertices) : 0;
      skin_rows.push_back({esc(p.filename().string()), std::to_string(h.major) + "." + std::to_string(h.minor),
                           std::to_string(h.scan_vertices), std::to_string(h.mapped_vertices), num(100 * cov, "%.4f") + " %",
                           std::to_string(h.params.subdivide_levels), std::to_string(h.control.triangles), std::to_string(r.file_size())});
    } catch (const InputError& e) {
      bad.push_back({esc(p.filename().string()), esc(e.what())});
    }
  }
  if (!skin_rows.empty()) {
    page->h2("3D skins");
    page->table({"file", "version", "scan vertices", "mapped", "coverage", "control subdivided", "control triangles", "bytes"}, skin_rows);
  }
  if (!bad.empty()) {
    page->h2("Files that could not be read");
    page->table({"file", "reason"}, bad);
  }
  s->kind = "meshes";
}
}  // namespace

ReportSummary write_report(const std::string& folder, const std::string& output_html, const std::string& images_dir) {
  const auto t0 = Clock::now();
  if (!fs::is_directory(folder)) throw InputError(folder, "", "is not a folder");
  ReportSummary s;
  Page page;
  if (!images_dir.empty()) page.keep_pngs();
  const fs::path manifest = fs::path(folder) / "manifest.json";
  std::string title;
  if (fs::exists(manifest)) {
    std::ifstream in(manifest, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const json m = parse_report_manifest(bytes, manifest.string());
    const std::string schema = m["schema"].get<std::string>();
    try {
      if (schema == "dermis.hierarchy/1") {
        hierarchy_report(folder, m, manifest.string(), &page);
        s.kind = "hierarchy";
        title = "dermis hierarchy: " + fs::path(m["scan"]["file"].get<std::string>()).filename().string();
      } else if (schema == "dermis.center/1") {
        center_report(folder, m, manifest.string(), &page);
        s.kind = "center";
        title = "dermis average: center of " + std::to_string(m["members"].size()) + " faces";
      } else if (schema == "dermis.exaggerate/1") {
        exaggerate_report(folder, m, manifest.string(), &page);
        s.kind = "exaggerate";
        title = "dermis exaggerate: " + folder_name(m["person"].get<std::string>()) + ", " + m["level"].get<std::string>() +
                " by " + num(m["factor"].get<double>());
      } else {
        detail_report(folder, m, manifest.string(), &page);
        s.kind = "exaggerate-detail";
        title = "dermis exaggerate-detail: " + folder_name(m["person"].get<std::string>()) + ", " +
                m["detail"].get<std::string>() + " by " + num(m["factor"].get<double>());
      }
    } catch (const json::exception& e) {
      throw InputError(manifest.string(), "", std::string("malformed entry: ") + e.what());
    } catch (const fs::filesystem_error& e) {
      throw InputError(manifest.string(), "", std::string("names a path that cannot be used: ") + e.what());
    }
  } else {
    folder_report(folder, &page, &s);
    title = "dermis: " + folder;
  }
  s.images = page.images();
  if (!images_dir.empty()) {
    std::error_code ec;
    fs::create_directories(images_dir, ec);
    if (!fs::is_directory(images_dir)) throw WriteError("cannot create the images folder " + images_dir);
    int k = 0;
    for (const auto& [caption, png] : page.pngs()) {
      char prefix[16];
      std::snprintf(prefix, sizeof prefix, "%02d_", ++k);
      const std::string path = (fs::path(images_dir) / (prefix + slug(caption) + ".png")).string();
      write_file_atomic(path, std::string(png.begin(), png.end()));
      s.image_files.push_back(path);
    }
  }
  write_file_atomic(output_html, page.html(title));
  s.seconds = since(t0);
  return s;
}

}  // namespace dermis

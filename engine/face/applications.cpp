#include "engine/face/applications.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>

#include "engine/face/detail.hpp"
#include "engine/parallel.hpp"
#include "engine/skin/control.hpp"
#include "engine/timing.hpp"
#include "formats/atomic_file.hpp"
#include "formats/error.hpp"
#include "formats/mesh_io.hpp"
#include "formats/ply.hpp"
#include "formats/text.hpp"

namespace dermis {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace {

std::string hex(std::uint64_t v) {
  char b[20];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

std::string describe(const ControlFingerprint& f) {
  return std::to_string(f.vertices) + " vertices, " + std::to_string(f.triangles) + " triangles, face hash " + hex(f.face_hash);
}

// Throws InputError when b's structure is not a's.
void same_structure_or_throw(const TriangleMesh& a, const std::string& a_name, const TriangleMesh& b, const std::string& b_name) {
  const ControlFingerprint fa = fingerprint_of(a), fb = fingerprint_of(b);
  if (fa != fb)
    throw InputError(b_name, "", "not the structure of " + a_name + ": " + describe(fb) + " against " + describe(fa) +
                                     " (another generic model, other border rings, or another level)");
}

std::string dump(const json& j) { return j.dump(2, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n"; }

std::string detail_file(const std::string& d) { return "D_" + d + ".detail"; }

// A folder as a manifest records it: absolute, normal, without a trailing '/'.
std::string folder_entry(const std::string& dir) {
  fs::path p = fs::absolute(dir).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.string();
}

}  // namespace

std::string parse_level(const std::string& s) {
  if (s == "low" || s == "L") return "low";
  if (s == "medium" || s == "M") return "medium";
  if (s == "high" || s == "H") return "high";
  throw SettingsError("--level", "'" + s + "' is not a level (low, medium or high)");
}

TriangleMesh read_level(const std::string& dir, const std::string& level) {
  const std::string p = (fs::path(dir) / (level + ".ply")).string();
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw InputError(dir, "", "not a hierarchy folder (dermis hierarchy writes one)");
  if (!fs::exists(p, ec)) throw InputError(p, "", "missing: " + dir + " has no " + level + " level (is it a hierarchy folder?)");
  return read_valid_mesh(p);
}

TransferReport transfer_skin(const TransferSettings& s) {
  TransferReport r;
  r.level = s.level;
  if (r.level.empty()) {
    const std::string name = fs::path(s.skin_path).stem().string();
    if (name == "D_O-L") r.level = "low";
    else if (name == "D_O-M") r.level = "medium";
    else if (name == "D_O-H") r.level = "high";
    else throw SettingsError("--level", s.skin_path + " is not named D_O-L, D_O-M or D_O-H: give the level it was captured on");
  }
  r.control_path = (fs::path(s.onto_dir) / (r.level + ".ply")).string();
  std::error_code ec;
  if (!fs::is_directory(s.onto_dir, ec)) throw InputError(s.onto_dir, "", "not a hierarchy folder (dermis hierarchy writes one)");
  if (!fs::exists(r.control_path, ec)) throw InputError(r.control_path, "", "missing: " + s.onto_dir + " has no " + r.level + " level");

  ReconstructSettings rs;
  rs.skin_path = s.skin_path;
  rs.control_path = r.control_path;
  rs.output_path = s.output_path;
  rs.unmapped = s.unmapped;
  try {
    r.rebuild = reconstruct(rs);
  } catch (const InputError& e) {
    // Structures that differ: named by the donor's level beside its skin, when there, in the
    // manifests' terms (each level's face hash) rather than the subdivided controls'.
    const std::string donor_level = (fs::path(s.skin_path).parent_path() / (r.level + ".ply")).string();
    if (std::string(e.what()).find("control does not match the skin") != std::string::npos && fs::exists(donor_level, ec) &&
        !fs::equivalent(donor_level, r.control_path, ec))
      try {
        same_structure_or_throw(read_valid_mesh(donor_level), donor_level, read_valid_mesh(r.control_path), r.control_path);
      } catch (const InputError& named) {
        if (std::string(named.what()).find("not the structure of") != std::string::npos) throw;
      }  // a donor level that cannot be read: the rebuild's own message
    throw;
  }
  return r;
}

CenterReport center_faces(const std::vector<std::string>& dirs, const std::string& out_dir) {
  const auto t0 = Clock::now();
  if (dirs.size() < 2)
    throw SettingsError("average", dirs.empty() ? "give the hierarchy folders to average (two or more)"
                                                : "a center face needs two or more hierarchy folders; " + dirs[0] + " alone is its own");
  for (std::size_t i = 0; i < dirs.size(); ++i)
    for (std::size_t k = 0; k < i; ++k) {
      std::error_code ec;
      if (fs::equivalent(dirs[i], dirs[k], ec))
        throw SettingsError("average", dirs[i] + " is given twice" + (dirs[i] == dirs[k] ? std::string() : " (as " + dirs[k] + ")") +
                                           ": each face counts once in a center");
    }
  CenterReport rep;
  rep.faces = dirs.size();
  StagingFolder folder(out_dir);
  json levels = json::object(), details = json::object();
  for (const char* level : kLevels) {
    const auto tl = Clock::now();
    // The F models read in parallel (each file's parse is serial), then summed in double.
    std::vector<TriangleMesh> models(dirs.size());
    parallel_each(dirs.size(), [&](std::size_t f) { models[f] = read_level(dirs[f], level); });
    if (std::string(level) == "high") {
      double lo = 0, hi = 0;
      for (const TriangleMesh& mm : models) {
        const double d = bounding_box(mm.xyz).diagonal();
        lo = lo > 0 ? std::min(lo, d) : d;
        hi = std::max(hi, d);
      }
      rep.diagonal_spread = lo > 0 ? hi / lo : 1;
    }
    TriangleMesh& sum_mesh = models[0];
    std::vector<double> sum(sum_mesh.xyz.begin(), sum_mesh.xyz.end());
    const std::string first = (fs::path(dirs[0]) / (std::string(level) + ".ply")).string();
    for (std::size_t f = 1; f < dirs.size(); ++f)
      same_structure_or_throw(sum_mesh, first, models[f], (fs::path(dirs[f]) / (std::string(level) + ".ply")).string());
    parallel_for(sum.size(), 1 << 16, [&](const IndexRange& r) {
      for (std::size_t f = 1; f < dirs.size(); ++f)
        for (std::size_t i = r.begin(); i < r.end(); ++i) sum[i] += models[f].xyz[i];
      for (std::size_t i = r.begin(); i < r.end(); ++i) sum_mesh.xyz[i] = static_cast<float>(sum[i] / double(dirs.size()));
    });
    write_ply(folder.path(std::string(level) + ".ply"), sum_mesh, false, "dermis average: center face of " + std::to_string(dirs.size()) + " (eq. 5.3)");
    const ControlFingerprint fp = fingerprint_of(sum_mesh);
    levels[level] = {{"file", std::string(level) + ".ply"}, {"vertices", fp.vertices}, {"triangles", fp.triangles}, {"face_hash", hex(fp.face_hash)}};
    rep.levels.push_back(level);
    rep.vertices[level] = fp.vertices;
    rep.triangles[level] = fp.triangles;
    rep.level_seconds[level] = since(tl);
  }
  for (const char* d : {"M-L", "H-M", "H-L"}) {
    const std::string first = (fs::path(dirs[0]) / detail_file(d)).string();
    std::error_code ec;
    if (!fs::exists(first, ec)) continue;
    const auto td = Clock::now();
    std::vector<Detail> all(dirs.size());
    parallel_each(dirs.size(), [&](std::size_t f) { all[f] = read_detail((fs::path(dirs[f]) / detail_file(d)).string()); });
    Detail center = all[0];
    std::vector<double> mag(center.offsets.size() / 3, 0.0);
    for (std::size_t f = 0; f < dirs.size(); ++f) {
      const std::string name = (fs::path(dirs[f]) / detail_file(d)).string();
      const Detail& k = all[f];
      if (k.structure != center.structure || k.offsets.size() != center.offsets.size())
        throw InputError(name, "", "not the structure of " + first + ": " + describe(k.structure) + " against " + describe(center.structure));
      for (std::size_t i = 0; i < mag.size(); ++i)
        mag[i] += std::sqrt(k.offsets[3 * i] * k.offsets[3 * i] + k.offsets[3 * i + 1] * k.offsets[3 * i + 1] + k.offsets[3 * i + 2] * k.offsets[3 * i + 2]);
    }
    for (std::size_t i = 0; i < mag.size(); ++i) {
      center.offsets[3 * i] = mag[i] / double(dirs.size());
      center.offsets[3 * i + 1] = center.offsets[3 * i + 2] = 0;
    }
    write_detail(folder.path("center_" + detail_file(d)), center);
    details[std::string("D_") + d] = {{"file", "center_" + detail_file(d)}, {"vertices", mag.size()}, {"holds", "mean magnitude (eq. 5.12) in x"}};
    rep.details.push_back(std::string("D_") + d);
    rep.level_seconds[std::string("D_") + d] = since(td);
  }
  json members = json::array();
  for (const std::string& d : dirs) members.push_back(folder_entry(d));
  write_file_atomic(folder.path("manifest.json"), dump({{"schema", "dermis.center/1"}, {"faces", dirs.size()}, {"members", members},
                                                        {"levels", levels}, {"details", details}}));
  folder.commit();
  rep.seconds = since(t0);
  return rep;
}

TriangleMesh exaggerate_shape(const TriangleMesh& person, const TriangleMesh& center, double factor, const std::string& person_name,
                              const std::string& center_name) {
  if (!std::isfinite(factor)) throw SettingsError("--factor", "not a finite number");
  same_structure_or_throw(person, person_name, center, center_name);
  TriangleMesh out = person;
  const double k = 1 + factor;
  parallel_each(out.xyz.size(), [&](std::size_t i) {
    out.xyz[i] = static_cast<float>(double(center.xyz[i]) + k * (double(person.xyz[i]) - double(center.xyz[i])));
  });
  return out;
}

ExaggerateReport exaggerate_and_rebuild(const ExaggerateSettings& s) {
  const auto t0 = Clock::now();
  ExaggerateReport rep;
  rep.level = parse_level(s.level);
  const TriangleMesh person = read_level(s.person_dir, rep.level), center = read_level(s.center_dir, rep.level);
  const TriangleMesh ex = exaggerate_shape(person, center, s.factor, (fs::path(s.person_dir) / (rep.level + ".ply")).string(),
                                           (fs::path(s.center_dir) / (rep.level + ".ply")).string());
  for (std::size_t v = 0; v < ex.vertex_count(); ++v) {
    const double dx = ex.xyz[3 * v] - person.xyz[3 * v], dy = ex.xyz[3 * v + 1] - person.xyz[3 * v + 1], dz = ex.xyz[3 * v + 2] - person.xyz[3 * v + 2];
    rep.max_move = std::max(rep.max_move, std::sqrt(dx * dx + dy * dy + dz * dz));
  }
  StagingFolder folder(s.out_dir);
  const std::string level_file = rep.level + "_exaggerated.ply";
  write_ply(folder.path(level_file), ex, false, "dermis exaggerate: " + rep.level + " by " + format_number("%g", s.factor) + " (eq. 5.5)");
  const char* skin = rep.level == "low" ? "D_O-L.skin" : rep.level == "medium" ? "D_O-M.skin" : "D_O-H.skin";
  const std::string skin_path = (fs::path(s.person_dir) / skin).string();
  json files = {{"level", level_file}};
  std::error_code ec;
  if (fs::exists(skin_path, ec)) {
    ReconstructSettings rs;
    rs.skin_path = skin_path;
    rs.control_path = folder.path(level_file);
    rs.output_path = folder.path("scan_exaggerated.ply");
    rs.unmapped = s.unmapped;
    const ReconstructReport rr = reconstruct(rs);
    rep.rebuild = rr;
    rep.rebuilt = true;
    rep.scan_vertices = rr.output_vertices;
    rep.scan_triangles = rr.output_triangles;
    files["scan"] = "scan_exaggerated.ply";
  }
  rep.seconds = since(t0);
  write_file_atomic(folder.path("manifest.json"),
                    dump({{"schema", "dermis.exaggerate/1"}, {"person", folder_entry(s.person_dir)},
                          {"center", folder_entry(s.center_dir)}, {"level", rep.level}, {"factor", s.factor},
                          {"equation", "v_center + (1 + ef)(v_person - v_center) (5.5), then the scan rebuilt from " + std::string(skin) + " (5.9, 5.10)"},
                          {"files", files}, {"max_move", rep.max_move}, {"scan_vertices", rep.scan_vertices}, {"scan_triangles", rep.scan_triangles},
                          {"seconds", rep.seconds}}));
  folder.commit();
  return rep;
}

Detail exaggerate_detail(const Detail& person, const Detail& center, double factor, const std::string& person_name,
                         const std::string& center_name) {
  if (!std::isfinite(factor)) throw SettingsError("--factor", "not a finite number");
  if (person.structure != center.structure || person.offsets.size() != center.offsets.size())
    throw InputError(center_name, "", "not the structure of " + person_name + ": " + describe(center.structure) + " against " + describe(person.structure));
  Detail out = person;
  parallel_each(person.offsets.size() / 3, [&](std::size_t i) {
    const double* d = &person.offsets[3 * i];
    const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(len > 0)) return;
    const double k = 1 + factor * (len - center.offsets[3 * i]) / len;  // D + ef (|D| - Dc) D / |D|
    for (int c = 0; c < 3; ++c) out.offsets[3 * i + std::size_t(c)] = k * d[c];
  });
  return out;
}

DetailExaggerateReport exaggerate_detail_and_recompose(const DetailExaggerateSettings& s) {
  const auto t0 = Clock::now();
  DetailExaggerateReport rep;
  rep.detail = s.detail;
  if (s.detail == "H-L") rep.base_level = "low", rep.output_level = "high", rep.subdivisions = 4;
  else if (s.detail == "H-M") rep.base_level = "medium", rep.output_level = "high", rep.subdivisions = 2;
  else if (s.detail == "M-L") rep.base_level = "low", rep.output_level = "medium", rep.subdivisions = 2;
  else throw SettingsError("--detail", "'" + s.detail + "' is not a detail (H-L, H-M or M-L)");
  const std::string person_path = (fs::path(s.person_dir) / detail_file(s.detail)).string();
  const std::string center_path = (fs::path(s.center_dir) / ("center_" + detail_file(s.detail))).string();
  std::error_code ec;
  if (!fs::exists(person_path, ec)) throw InputError(person_path, "", "missing: " + s.person_dir + " has no D_" + s.detail + " detail");
  if (!fs::exists(center_path, ec)) throw InputError(center_path, "", "missing: " + s.center_dir + " has no center detail (dermis average writes it)");
  const Detail person = read_detail(person_path), center = read_detail(center_path);
  const Detail ex = exaggerate_detail(person, center, s.factor, person_path, center_path);
  const TriangleMesh base = read_level(s.person_dir, rep.base_level);
  const TriangleMesh pre = loop_subdivide(base, rep.subdivisions, tbb_for);
  const TriangleMesh out = recompose(pre, fingerprint_of(pre), ex, person_path);
  rep.vertices = out.vertex_count();
  rep.triangles = out.triangle_count();
  StagingFolder folder(s.out_dir);
  const std::string file = rep.output_level + "_exaggerated.ply";
  write_ply(folder.path(file), out, false, "dermis exaggerate-detail: D_" + s.detail + " by " + format_number("%g", s.factor) + " (eq. 5.13, 5.14)");
  rep.seconds = since(t0);
  write_file_atomic(folder.path("manifest.json"),
                    dump({{"schema", "dermis.exaggerate-detail/1"}, {"person", folder_entry(s.person_dir)},
                          {"center", folder_entry(s.center_dir)}, {"detail", "D_" + s.detail}, {"factor", s.factor},
                          {"equation", "D + ef (|D| - D_center) D / |D| (5.13), recomposed on " + rep.base_level + " subdivided " +
                                           std::to_string(rep.subdivisions) + " times (5.14)"},
                          {"files", {{"model", file}}}, {"vertices", rep.vertices}, {"seconds", rep.seconds}}));
  folder.commit();
  return rep;
}

}  // namespace dermis

#include "engine/pictures/manifest.hpp"

#include <cmath>

#include "formats/error.hpp"

namespace dermis {

namespace {

using json = nlohmann::ordered_json;

struct Checker {
  const std::string& name;

  [[noreturn]] void fail(const std::string& where, const std::string& why) const { throw InputError(name, "entry " + where, why); }

  const json& object(const json& parent, const char* key, const std::string& where) const {
    if (!parent.contains(key)) fail(where + key, "missing");
    const json& v = parent[key];
    if (!v.is_object()) fail(where + key, "not an object");
    return v;
  }
  void string(const json& parent, const char* key, const std::string& where) const {
    if (!parent.contains(key) || !parent[key].is_string()) fail(where + key, "missing or not a string");
  }
  void number(const json& parent, const char* key, const std::string& where) const {
    if (!parent.contains(key) || !parent[key].is_number()) fail(where + key, "missing or not a number");
    if (!std::isfinite(parent[key].get<double>())) fail(where + key, "not finite");
  }
  void present(const json& parent, const char* key, const std::string& where) const {
    if (!parent.contains(key)) fail(where + key, "missing");
  }
};

}  // namespace

void check_hierarchy_manifest(const json& m, const std::string& name) {
  const Checker c{name};
  if (!m.is_object()) c.fail("(top)", "not a JSON object");
  if (!m.contains("schema") || !m["schema"].is_string() || m["schema"] != "dermis.hierarchy/1")
    throw InputError(name, "", "schema '" + (m.contains("schema") && m["schema"].is_string() ? m["schema"].get<std::string>() : std::string("?")) +
                                   "' is not one this report knows (dermis.hierarchy/1)");
  const json& scan = c.object(m, "scan", "");
  c.string(scan, "file", "scan.");
  c.number(scan, "bbox_diagonal", "scan.");
  if (!(scan["bbox_diagonal"].get<double>() > 0)) c.fail("scan.bbox_diagonal", "not positive");
  const json& levels = c.object(m, "levels", "");
  const json& distances = c.object(m, "distances", "");
  const json& refine = c.object(m, "refine", "");
  for (const char* n : {"feature_based", "low", "medium", "high"}) {
    const json& l = c.object(levels, n, "levels.");
    for (const char* k : {"vertices", "triangles", "face_hash"}) c.present(l, k, std::string("levels.") + n + ".");
    if (distances.contains(n)) {
      const json& d = c.object(distances, n, "distances.");
      for (const char* k : {"scan_to_level_rms_rel", "scan_to_level_max_rel", "level_to_scan_rms_rel"}) c.number(d, k, std::string("distances.") + n + ".");
    }
    if (refine.contains(n)) {
      const json& f = c.object(refine, n, "refine.");
      for (const char* k : {"moved", "missed", "over_threshold"}) c.present(f, k, std::string("refine.") + n + ".");
    }
  }
  if (m.contains("skins")) {
    const json& skins = c.object(m, "skins", "");
    for (auto it = skins.begin(); it != skins.end(); ++it) {
      const std::string where = "skins." + it.key() + ".";
      if (!it.value().is_object()) c.fail("skins." + it.key(), "not an object");
      const json& k = it.value();
      c.string(k, "file", where);
      c.string(k, "control", where);
      if (!k.contains("subdivide_control") || !k["subdivide_control"].is_number_integer()) c.fail(where + "subdivide_control", "missing or not an integer");
      c.number(k, "coverage", where);
      for (const char* f : {"control_triangles", "unmapped_vertices", "bytes"}) c.present(k, f, where);
    }
  }
  const json& seconds = c.object(m, "seconds", "");
  for (auto it = seconds.begin(); it != seconds.end(); ++it)
    if (!it.value().is_number()) c.fail("seconds." + it.key(), "not a number");
  c.object(m, "settings", "");
}

void check_application_manifest(const json& m, const std::string& name) {
  const Checker c{name};
  if (!m.is_object()) c.fail("(top)", "not a JSON object");
  const std::string schema = m.contains("schema") && m["schema"].is_string() ? m["schema"].get<std::string>() : std::string("?");
  if (schema == "dermis.center/1") {
    if (!m.contains("members") || !m["members"].is_array() || m["members"].empty()) c.fail("members", "missing, not a list, or empty");
    for (std::size_t i = 0; i < m["members"].size(); ++i)
      if (!m["members"][i].is_string()) c.fail("members[" + std::to_string(i) + "]", "not a string");
    const json& levels = c.object(m, "levels", "");
    for (const char* n : {"feature_based", "low", "medium", "high"}) c.string(c.object(levels, n, "levels."), "file", std::string("levels.") + n + ".");
    return;
  }
  if (schema == "dermis.exaggerate/1" || schema == "dermis.exaggerate-detail/1") {
    const bool shape = schema == "dermis.exaggerate/1";
    for (const char* k : {"person", "center"}) c.string(m, k, "");
    c.number(m, "factor", "");
    const json& files = c.object(m, "files", "");
    if (shape) {
      c.string(m, "level", "");
      const std::string level = m["level"].get<std::string>();
      if (level != "low" && level != "medium" && level != "high") c.fail("level", "'" + level + "' is not low, medium or high");
      c.string(files, "level", "files.");
      if (files.contains("scan")) c.string(files, "scan", "files.");
      c.number(m, "max_move", "");
    } else {
      c.string(m, "detail", "");
      const std::string d = m["detail"].get<std::string>();
      if (d != "D_H-L" && d != "D_H-M" && d != "D_M-L") c.fail("detail", "'" + d + "' is not D_H-L, D_H-M or D_M-L");
      c.string(files, "model", "files.");
    }
    return;
  }
  throw InputError(name, "", "schema '" + schema +
                                 "' is not one this report knows (dermis.hierarchy/1, dermis.center/1, dermis.exaggerate/1, "
                                 "dermis.exaggerate-detail/1)");
}

json parse_report_manifest(std::string_view bytes, const std::string& name) {
  json m = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (m.is_discarded()) throw InputError(name, "", "not valid JSON");
  if (m.is_object() && m.contains("schema") && m["schema"] == "dermis.hierarchy/1") check_hierarchy_manifest(m, name);
  else check_application_manifest(m, name);
  return m;
}

json parse_hierarchy_manifest(std::string_view bytes, const std::string& name) {
  json m = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (m.is_discarded()) throw InputError(name, "", "not valid JSON");
  check_hierarchy_manifest(m, name);
  return m;
}

}  // namespace dermis

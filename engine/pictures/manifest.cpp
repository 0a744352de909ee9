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

json parse_hierarchy_manifest(std::string_view bytes, const std::string& name) {
  json m = json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (m.is_discarded()) throw InputError(name, "", "not valid JSON");
  check_hierarchy_manifest(m, name);
  return m;
}

}  // namespace dermis

// The hierarchy manifest (OUT/manifest.json, schema dermis.hierarchy/1), and those of chapter 5's
// folders, as `dermis report` reads
// it: every entry the report uses checked for presence and type before any is used, so a damaged
// or hand-edited manifest is an InputError naming the entry, never an exception from inside the
// JSON library. Shared by the report and the fuzz target tests/fuzz/fuzz_manifest.cpp.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>

namespace dermis {

// Throws InputError naming `name` and the first entry that is missing or of the wrong type.
void check_hierarchy_manifest(const nlohmann::ordered_json& m, const std::string& name);
// Parses and checks; throws InputError.
nlohmann::ordered_json parse_hierarchy_manifest(std::string_view bytes, const std::string& name);
// The manifests of chapter 5's folders (dermis average: dermis.center/1; exaggerate:
// dermis.exaggerate/1; exaggerate-detail: dermis.exaggerate-detail/1), checked as above.
void check_application_manifest(const nlohmann::ordered_json& m, const std::string& name);
// Any manifest `dermis report` shows: a hierarchy's or one of chapter 5's; throws InputError.
nlohmann::ordered_json parse_report_manifest(std::string_view bytes, const std::string& name);

}  // namespace dermis

// The readers each fuzz target drives, by target name, on bytes: shared by the fuzz_* programs
// and by the test suite's replay of tests/data/fuzz/<target>/ (tests/test_fuzz_replay.cpp).
// Each throws InputError on bad bytes and nothing else.
#pragma once

#include <string>
#include <string_view>

#include "engine/batch/batch.hpp"
#include "engine/pictures/manifest.hpp"
#include "formats/detail.hpp"
#include "formats/drc.hpp"
#include "formats/landmarks.hpp"
#include "formats/obj.hpp"
#include "formats/ply.hpp"
#include "formats/skin.hpp"
#include "formats/stl.hpp"

namespace dermis::fuzz {

inline const char* const kTargets[] = {"ply", "obj", "stl", "drc", "skin", "detail", "landmarks", "manifest", "ledger"};

// PLY: read whole, then streamed batch by batch as the capture reads it. OBJ: the first pass that
// decides whether it streams, then the whole-file reader. Landmarks: the first byte picks CSV,
// .pp XML or feature points (against a mesh of 1000 vertices) for the rest. Manifest: what
// `dermis report` checks before it reads a hierarchy folder. Ledger: a batch's ledger parsed,
// then every item it names put through the states and the status JSON, as `batch status` does.
inline void read_as(const std::string& target, std::string_view bytes) {
  const auto src = [&](const char* name) { return ByteSource::from_bytes(name, bytes); };
  if (target == "ply") {
    try {
      (void)read_ply(src("fuzz.ply"));
    } catch (const InputError&) {
    }
    PlyReader r(src("fuzz.ply"));
    PlyReader::Batch batch;
    while (r.next(&batch, 1000)) {
    }
  } else if (target == "obj") {
    try {
      (void)scan_obj_layout(src("fuzz.obj"));
    } catch (const InputError&) {
    }
    (void)read_obj(src("fuzz.obj"));
  } else if (target == "stl") {
    (void)read_stl(src("fuzz.stl"));
  } else if (target == "drc") {
    (void)read_drc_bytes("fuzz.drc", bytes);
  } else if (target == "skin") {
    SkinReader r(src("fuzz.skin"));
    SkinChunk c;
    while (r.next(&c)) {
    }
  } else if (target == "detail") {
    (void)read_detail(src("fuzz.detail"));
  } else if (target == "landmarks") {
    if (bytes.empty()) return;
    const std::string_view rest = bytes.substr(1);
    switch (static_cast<unsigned char>(bytes[0]) % 3) {
      case 0: (void)read_landmarks(ByteSource::from_bytes("fuzz.csv", rest)); break;
      case 1: (void)read_landmarks(ByteSource::from_bytes("fuzz.pp", rest)); break;
      default: (void)read_features(ByteSource::from_bytes("fuzz.features.csv", rest), 1000); break;
    }
  } else if (target == "manifest") {
    (void)parse_report_manifest(bytes, "fuzz/manifest.json");
  } else if (target == "ledger") {
    const std::vector<batch::json> records = batch::parse_ledger(bytes, "fuzz/ledger.jsonl");
    std::vector<batch::Item> items;
    for (const batch::json& r : records) {
      if (items.size() >= 16) break;
      batch::Item it;
      it.source = r["source"].get<std::string>();
      it.name = "item";
      it.path = "/nonexistent/dermis-fuzz";
      it.member = it.source.size() % 2 ? "member.ply" : "";
      items.push_back(it);
    }
    for (bool live : {false, true}) (void)batch::status_json(batch::item_states(items, records, "0123", live, ""), "out");
  }
}

}  // namespace dermis::fuzz

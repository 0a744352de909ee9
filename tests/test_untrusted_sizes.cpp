// Sizes from headers are never trusted before the bytes are seen (formats/README.md): files
// whose counts claim billions of records, with every checksum right, are refused with exit 3
// and the process stays under 100 MB.
#include <catch2/catch.hpp>

#include <cstring>
#include <zstd.h>

#include "formats/checksum.hpp"
#include "fuzz/skin_checksums.hpp"
#include "support.hpp"

using namespace dermis;
using namespace dermis::test;

namespace {

// An AddressSanitizer build carries its own shadow memory and quarantine: more room for it (the
// Release run is the one that tells a believed claim from a refused one).
#ifdef __SANITIZE_ADDRESS__
constexpr long kSlackKb = 96 * 1024;
#else
constexpr long kSlackKb = 0;
#endif

std::string small_skin() { return read_file(test_data("fuzz/skin/seed_v12.skin")); }

template <class T>
void put(std::string* s, std::size_t at, T v) {
  REQUIRE(at + sizeof(T) <= s->size());
  std::memcpy(&(*s)[at], &v, sizeof(T));
}

void fix(std::string* s) { fuzz::fix_skin_checksums(reinterpret_cast<std::uint8_t*>(&(*s)[0]), s->size()); }

// Runs `dermis info` (which decodes every chunk) and `reconstruct` on the file.
void refused_in_bounded_memory(const std::string& path, const std::string& reason_part, long limit_kb = 100 * 1024) {
  const RunResult info = run_dermis_measured({"info", path});
  CHECK(info.exit_code == 3);
  CHECK(info.err.find(path) != std::string::npos);
  CHECK(info.err.find(reason_part) != std::string::npos);
  CHECK(info.peak_rss_kb < limit_kb + kSlackKb);
  TempDir t;
  const RunResult rec = run_dermis_measured({"reconstruct", path, "--control", test_data("golden/small_control.ply"), "-o", t.path("r.ply")});
  CHECK(rec.exit_code == 3);
  CHECK(rec.peak_rss_kb < limit_kb + kSlackKb);
  CHECK_FALSE(exists(t.path("r.ply")));
}

}  // namespace

TEST_CASE("untrusted sizes: a skin whose header claims 4 billion scan vertices, checksums right", "[untrusted][skin]") {
  TempDir t;
  std::string s = small_skin();
  put<std::uint64_t>(&s, 120, 4000000000ull);  // SkinHeader::scan_vertices (skin.cpp: encode_header)
  fix(&s);
  write_file(t.path("huge_count.skin"), s);
  refused_in_bounded_memory(t.path("huge_count.skin"), "triangle chunk before all vertex chunks");
}

TEST_CASE("untrusted sizes: a vertex chunk claiming 64 MiB of records for a payload of a few KB", "[untrusted][skin]") {
  TempDir t;
  std::string s = small_skin();
  std::uint32_t header;
  std::memcpy(&header, &s[12], 4);
  // The first chunk: count and raw size as large as a chunk may be (raw 17 bytes per record).
  const std::uint32_t count = (std::uint32_t(64) << 20) / 17;
  put<std::uint64_t>(&s, 120, std::uint64_t(count));  // so that the count is in range
  put<std::uint32_t>(&s, header + 16, count);
  put<std::uint32_t>(&s, header + 20, count * 17);  // raw size, the u32 after the count
  fix(&s);
  write_file(t.path("chunk_bomb.skin"), s);
  // Under 48 MB: the 64 MiB the chunk claims are never allocated (about 15 MB measured; a reader
  // that believed the claim would pass 64 MiB).
  refused_in_bounded_memory(t.path("chunk_bomb.skin"), "expected", 48 * 1024);
}

TEST_CASE("untrusted sizes: a .detail claiming 2^32 vertices with a zstd frame claiming 96 GB", "[untrusted][detail]") {
  TempDir t;
  std::string d = read_file(test_data("fuzz/detail/seed.detail"));
  // Header: magic 8, major 2, minor 2, vertices 8 at 12, triangles 8, face hash 8, CRC at 36.
  put<std::uint64_t>(&d, 12, std::uint64_t(1) << 32);
  put<std::uint32_t>(&d, 36, crc32(d.data(), 36));
  write_file(t.path("huge.detail"), d);
  // recompose reads the detail; info does not know .detail files.
  const RunResult r = run_dermis_measured({"recompose", test_data("golden/small_control.ply"), t.path("huge.detail"), "-o", t.path("out.ply")});
  CHECK(r.exit_code == 3);
  CHECK(r.err.find("huge.detail") != std::string::npos);
  CHECK(r.peak_rss_kb < 100 * 1024 + kSlackKb);
  CHECK_FALSE(exists(t.path("out.ply")));
}

// The order-keeping triangle codec (formats/skin_connectivity.hpp): exact round trips on every
// real scan and on awkward synthetic lists; damaged streams refused or decoded within range.
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <cstring>
#include <random>

#include "formats/mesh_io.hpp"
#include "formats/skin_connectivity.hpp"
#include "support.hpp"

using namespace dermis;
using dermis::test::shared_scan;

namespace {

std::vector<VertexIndex> round_trip(const std::vector<VertexIndex>& tris, std::size_t* bytes = nullptr) {
  std::vector<unsigned char> code;
  REQUIRE(encode_ordered_triangles(tris, &code));
  if (bytes) *bytes = code.size();
  std::vector<VertexIndex> back;
  std::string error;
  std::size_t at = 0;
  INFO(error);
  REQUIRE(decode_ordered_triangles(code.data(), code.size(), tris.size() / 3, &back, &error, &at));
  return back;
}

// Indices relative to their lowest, as the skin writer gives them.
std::vector<VertexIndex> relative(std::vector<VertexIndex> t) {
  if (t.empty()) return t;
  const VertexIndex low = *std::min_element(t.begin(), t.end());
  for (VertexIndex& v : t) v -= low;
  return t;
}

}  // namespace

TEST_CASE("order-keeping triangle codec: every real scan's triangles come back with their corners, whole and in chunks of 65536",
          "[formats][connectivity]") {
  namespace fs = std::filesystem;
  std::vector<fs::path> scans;
  for (const auto& e : fs::directory_iterator(fs::path(shared_scan("igea")).parent_path()))
    if (e.path().extension() == ".ply") scans.push_back(e.path());
  std::sort(scans.begin(), scans.end());
  REQUIRE(scans.size() >= 20);
  for (const fs::path& p : scans) {
    INFO(p.filename().string());
    const TriangleMesh m = read_mesh(p.string());
    const std::vector<VertexIndex> all(m.triangles.begin(), m.triangles.end());
    std::size_t bytes = 0;
    CHECK(round_trip(all, &bytes) == all);
    if (p.stem() == "stanford_dragon_vrip") {
      // Marching cubes' order: meshoptimizer's codecs take 6.18 bytes per vertex (chunks of 65536).
      CHECK(double(bytes) / double(m.vertex_count()) < 4.5);
    }
    for (std::size_t b = 0; b < all.size(); b += 3 * 65536) {
      const std::vector<VertexIndex> chunk = relative({all.begin() + std::ptrdiff_t(b), all.begin() + std::ptrdiff_t(std::min(all.size(), b + 3 * 65536))});
      CHECK(round_trip(chunk) == chunk);
    }
  }
}

TEST_CASE("order-keeping triangle codec: repeated corners, fans past the neighbour slots, edges of many triangles, both orientations, random lists",
          "[formats][connectivity]") {
  CHECK(round_trip({}).empty());
  for (const std::vector<VertexIndex>& t : std::vector<std::vector<VertexIndex>>{
           {0, 1, 2}, {5, 5, 5}, {1, 1, 2}, {2, 1, 1}, {0, 1, 2, 2, 1, 0, 0, 1, 2, 1, 2, 0}, {7, 3, 9, 9, 3, 7, 3, 3, 3, 100000, 0, 50000}}) {
    CHECK(round_trip(t) == t);
  }
  std::vector<VertexIndex> fan;  // 40 triangles around vertex 0, then the same edge (0, 1) in 6 more
  for (VertexIndex k = 1; k <= 40; ++k) fan.insert(fan.end(), {0, k, k % 40 + 1});
  for (VertexIndex k = 0; k < 6; ++k) fan.insert(fan.end(), {0, 1, 50 + k});
  for (VertexIndex k = 0; k < 6; ++k) fan.insert(fan.end(), {1, 0, 60 + k});
  CHECK(round_trip(fan) == fan);
  std::mt19937 rng(3);
  for (const VertexIndex range : {VertexIndex(4), VertexIndex(64), VertexIndex(5000), VertexIndex(400000)}) {
    std::uniform_int_distribution<VertexIndex> pick(0, range - 1);
    std::vector<VertexIndex> t(3 * 7000);
    for (VertexIndex& v : t) v = pick(rng);
    INFO("range " << range);
    CHECK(round_trip(t) == t);
  }
  // What the stream cannot hold: an index of 2^31 or more, a range far past the triangles.
  std::vector<unsigned char> code;
  CHECK_FALSE(encode_ordered_triangles(std::vector<VertexIndex>{0, 1, VertexIndex(1) << 31}, &code));
  CHECK_FALSE(encode_ordered_triangles(std::vector<VertexIndex>{0, 1, VertexIndex(3) << 19}, &code));
}

TEST_CASE("order-keeping triangle codec: cut, damaged and random streams are refused or decode inside their range, never a crash",
          "[formats][connectivity][bad]") {
  const TriangleMesh m = read_mesh(shared_scan("stanford_dragon_vrip"));
  const std::vector<VertexIndex> tris = relative({m.triangles.begin(), m.triangles.begin() + 3 * 20000});
  std::vector<unsigned char> code;
  REQUIRE(encode_ordered_triangles(tris, &code));
  std::vector<VertexIndex> back;
  std::string error;
  std::size_t at = 0;
  // Every cut is refused: the decoder needs every byte the encoder wrote.
  for (std::size_t len = 0; len < code.size(); len += 1 + len / 7) {
    INFO("cut to " << len << " of " << code.size());
    CHECK_FALSE(decode_ordered_triangles(code.data(), len, 20000, &back, &error, &at));
    CHECK(at <= len + 8);
  }
  // Bytes after the stream's triangles (a reader that accepted them would take any padding).
  {
    std::vector<unsigned char> b = code;
    b.push_back(0);
    CHECK_FALSE(decode_ordered_triangles(b.data(), b.size(), 20000, &back, &error, &at));
    CHECK_THAT(error, Catch::Contains("bytes after the chunk's triangles (1)"));
    CHECK(decode_ordered_triangles(code.data(), code.size(), 20000, &back, &error, &at));
    CHECK(back == tris);
  }
  // A range past the limit, and 0 for triangles that need vertices.
  {
    std::vector<unsigned char> b = code;
    const std::uint32_t big = 8 * 20000 + (1u << 20) + 1;
    std::memcpy(b.data(), &big, 4);
    CHECK_FALSE(decode_ordered_triangles(b.data(), b.size(), 20000, &back, &error, &at));
    CHECK_THAT(error, Catch::Contains("a range of"));
    std::memset(b.data(), 0, 4);
    CHECK_FALSE(decode_ordered_triangles(b.data(), b.size(), 20000, &back, &error, &at));
  }
  // Damage anywhere after the range (inside a chunk whose checksum was made right, as a skin
  // reader would meet it): refused, or triangles whose every index lies in the range.
  std::mt19937 rng(11);
  std::uint32_t range = 0;
  std::memcpy(&range, code.data(), 4);
  int refused = 0;
  for (int k = 0; k < 300; ++k) {
    std::vector<unsigned char> b = code;
    const std::size_t pos = 4 + rng() % (b.size() - 4);
    b[pos] = static_cast<unsigned char>(b[pos] ^ (1u << (rng() % 8)));
    if (!decode_ordered_triangles(b.data(), b.size(), 20000, &back, &error, &at)) {
      ++refused;
      CHECK(at <= b.size() + 8);
      continue;
    }
    CHECK(std::all_of(back.begin(), back.end(), [&](VertexIndex v) { return v < range; }));
  }
  CHECK(refused > 200);  // a flipped bit derails the coder: most streams end up invalid
  // Random bytes behind a plausible range.
  for (int k = 0; k < 300; ++k) {
    std::vector<unsigned char> b(4 + rng() % 4000);
    for (unsigned char& c : b) c = static_cast<unsigned char>(rng());
    const auto r = static_cast<std::uint32_t>(1 + rng() % 70000);
    std::memcpy(b.data(), &r, 4);
    if (decode_ordered_triangles(b.data(), b.size(), 1 + rng() % 3000, &back, &error, &at))
      CHECK(std::all_of(back.begin(), back.end(), [&](VertexIndex v) { return v < r; }));
  }
}

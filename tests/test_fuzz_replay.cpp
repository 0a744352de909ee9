// Every input the fuzzers ever stopped on, kept in tests/data/fuzz/<target>/ with its fix, read
// again by the same readers (tests/fuzz/readers.hpp): each must end in a mesh or an InputError.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "formats/error.hpp"
#include "fuzz/readers.hpp"
#include "support.hpp"

using namespace dermis;

TEST_CASE("fuzz regressions: every saved input is read or refused with an input error", "[fuzz]") {
  namespace fs = std::filesystem;
  std::size_t replayed = 0;
  for (const char* target : fuzz::kTargets) {
    const fs::path dir = fs::path(test::test_data("fuzz")) / target;
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir)) {
      if (!e.is_regular_file()) continue;
      std::ifstream in(e.path(), std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      const std::string bytes = ss.str();
      INFO(std::string(target) << ": " << e.path().filename().string());
      try {
        fuzz::read_as(target, bytes);
      } catch (const InputError& err) {
        CHECK(std::string(err.what()).find("fuzz.") != std::string::npos);  // names the input
      }
      ++replayed;
    }
  }
  // The seeds below tests/data/fuzz (a .detail and a 1.2 skin) are there whatever was found.
  CHECK(replayed >= 2);
}

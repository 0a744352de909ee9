// libFuzzer target: the ledger reader (tests/fuzz/readers.hpp) on arbitrary bytes.
#include "fuzz_target.hpp"
#include "readers.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return dermis::fuzz::refuse_or_read([&] { dermis::fuzz::read_as("ledger", dermis::fuzz::view(data, size)); });
}

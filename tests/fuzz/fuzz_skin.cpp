// The .skin reader, every chunk decoded. Mutations are followed, most of the time, by fixing
// the header's CRC and every chunk's payload and header CRCs, so that the fuzzer reaches the
// checks behind the checksums (counts that claim billions of vertices, chunks that claim more
// records than they hold, indices out of range) instead of stopping at a checksum mismatch.
#include "fuzz_target.hpp"
#include "readers.hpp"
#include "skin_checksums.hpp"

using namespace dermis;


extern "C" std::size_t LLVMFuzzerMutate(std::uint8_t* data, std::size_t size, std::size_t max_size);

extern "C" std::size_t LLVMFuzzerCustomMutator(std::uint8_t* data, std::size_t size, std::size_t max_size, unsigned int seed) {
  size = LLVMFuzzerMutate(data, size, max_size);
  if (seed % 8 != 0) fuzz::fix_skin_checksums(data, size);  // one in eight keeps its broken checksums
  return size;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return fuzz::refuse_or_read([&] { fuzz::read_as("skin", fuzz::view(data, size)); });
}

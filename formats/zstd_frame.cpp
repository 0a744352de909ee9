// Bounded zstd decompression: a stream whose output buffer doubles as it fills.
#include "formats/zstd_frame.hpp"

#include <zstd.h>

#include <algorithm>
#include <memory>

namespace dermis {

std::string zstd_decompress_exact(const void* data, std::size_t size, std::size_t expected, std::vector<unsigned char>* out) {
  struct Free {
    void operator()(ZSTD_DStream* s) const { ZSTD_freeDStream(s); }
  };
  std::unique_ptr<ZSTD_DStream, Free> ds(ZSTD_createDStream());
  if (!ds) return "zstd: cannot create a decompression stream";
  out->clear();
  ZSTD_inBuffer in{data, size, 0};
  std::size_t produced = 0;
  std::size_t ret = 1;
  // Room for one byte more than expected, so that a frame holding more is caught.
  const std::size_t limit = expected + 1;
  // The first allocation is the expected size or 16 bytes per input byte and 1 MiB, whichever is
  // smaller (one allocation for any skin or detail frame measured: they compress 2-8 times); a
  // frame that expands more grows the buffer only as its bytes really come.
  const double first = 16.0 * double(size) + double(std::size_t(1) << 20);
  out->resize(static_cast<std::size_t>(std::min(double(limit), first)));
  while (ret != 0) {
    if (produced == out->size()) {
      if (out->size() >= limit) return "frame holds more than the " + std::to_string(expected) + " bytes expected";
      out->resize(std::min(limit, 2 * out->size()));
    }
    ZSTD_outBuffer ob{out->data(), out->size(), produced};
    ret = ZSTD_decompressStream(ds.get(), &ob, &in);
    if (ZSTD_isError(ret)) return std::string("zstd: ") + ZSTD_getErrorName(ret);
    produced = ob.pos;
    if (ret != 0 && in.pos == in.size && ob.pos < ob.size) return "zstd frame truncated";
  }
  if (produced != expected)
    return "frame holds " + std::to_string(produced) + " bytes, " + std::to_string(expected) + " expected";
  if (in.pos != in.size) return std::to_string(in.size - in.pos) + " bytes after the zstd frame";
  out->resize(produced);
  return "";
}

}  // namespace dermis

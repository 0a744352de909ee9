// zstd frames read without trusting their sizes: a frame header (or a chunk header beside it)
// may claim any content size, so the output grows only as the frame really produces bytes, and
// never past what the caller expects (formats/README.md: sizes are never trusted before the
// bytes are seen).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace dermis {

// Decompresses the single zstd frame in [data, data + size) into *out. Returns "" when it
// produced exactly `expected` bytes and consumed the whole input; otherwise the reason (a zstd
// error, more or fewer bytes than expected, bytes after the frame). *out holds at most
// `expected` bytes, allocated as they are produced.
std::string zstd_decompress_exact(const void* data, std::size_t size, std::size_t expected, std::vector<unsigned char>* out);

}  // namespace dermis

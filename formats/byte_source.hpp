// A forward-only window over the bytes of a file or of a memory buffer. Parsers read through
// it so that a file need not fit in memory and so that tests can feed them bytes directly.
#pragma once

#include <cstdio>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace dermis {

class ByteSource {
 public:
  // Opens a file; throws InputError when it cannot be opened.
  static ByteSource open_file(const std::string& path, std::size_t window = std::size_t(4) << 20);
  // Reads from caller-owned bytes, which must outlive the source. `name` is used in errors.
  static ByteSource from_bytes(std::string name, std::string_view bytes);

  ByteSource(ByteSource&&) noexcept;
  ByteSource& operator=(ByteSource&&) noexcept;
  ~ByteSource();

  const std::string& name() const { return name_; }
  std::uint64_t size() const { return size_; }             // total bytes
  std::uint64_t offset() const { return offset_; }         // offset of the next unread byte
  std::uint64_t remaining() const { return size_ - offset_; }

  // Makes at least n bytes available and returns a pointer to them; throws InputError naming
  // `what` when fewer than n bytes are left (a truncated file). n must be <= the window size.
  const unsigned char* need(std::size_t n, const char* what);
  // Up to `max` bytes available now (at least one unless at the end).
  std::string_view peek(std::size_t max);
  void consume(std::size_t n) { pos_ += n; offset_ += n; }
  // Reads the next line without its terminator ("\n" or "\r\n"). Returns false at the end.
  // A line longer than the window is an InputError.
  bool read_line(std::string_view* line);
  std::size_t window() const { return window_; }

 private:
  ByteSource() = default;
  void refill(std::size_t want);

  std::string name_;
  std::FILE* file_ = nullptr;
  std::vector<unsigned char> buffer_;
  const unsigned char* data_ = nullptr;  // start of the current window
  std::size_t pos_ = 0;                  // position in the window
  std::size_t len_ = 0;                  // bytes in the window
  std::size_t window_ = 0;
  std::uint64_t size_ = 0, offset_ = 0;
};

}  // namespace dermis

// Byte sources over files and memory, read in windows.
#include "formats/byte_source.hpp"

#include <cerrno>
#include <cstring>
#include <sys/stat.h>

#include "formats/error.hpp"

namespace dermis {

ByteSource ByteSource::open_file(const std::string& path, std::size_t window) {
  ByteSource s;
  s.name_ = path;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw InputError(path, "", std::string("cannot open: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw InputError(path, "", "is a directory, not a file");
  s.file_ = std::fopen(path.c_str(), "rb");
  if (!s.file_) throw InputError(path, "", std::string("cannot open: ") + std::strerror(errno));
  s.size_ = static_cast<std::uint64_t>(st.st_size);
  s.window_ = window;
  s.buffer_.resize(window);
  s.data_ = s.buffer_.data();
  return s;
}

ByteSource ByteSource::from_bytes(std::string name, std::string_view bytes) {
  ByteSource s;
  s.name_ = std::move(name);
  s.data_ = reinterpret_cast<const unsigned char*>(bytes.data());
  s.len_ = bytes.size();
  s.size_ = bytes.size();
  s.window_ = bytes.size() + 1;
  return s;
}

ByteSource::ByteSource(ByteSource&& o) noexcept { *this = std::move(o); }
ByteSource& ByteSource::operator=(ByteSource&& o) noexcept {
  if (this != &o) {
    if (file_) std::fclose(file_);
    name_ = std::move(o.name_);
    file_ = o.file_;
    o.file_ = nullptr;
    const bool owned = o.data_ == o.buffer_.data() && !o.buffer_.empty();
    buffer_ = std::move(o.buffer_);
    data_ = owned ? buffer_.data() : o.data_;
    pos_ = o.pos_; len_ = o.len_; window_ = o.window_; size_ = o.size_; offset_ = o.offset_;
  }
  return *this;
}
ByteSource::~ByteSource() {
  if (file_) std::fclose(file_);
}

void ByteSource::refill(std::size_t want) {
  if (!file_) return;
  if (want > window_) {
    window_ = want;
  }
  const std::size_t keep = len_ - pos_;
  if (buffer_.size() < window_) {
    std::vector<unsigned char> bigger(window_);
    std::memcpy(bigger.data(), buffer_.data() + pos_, keep);
    buffer_.swap(bigger);
  } else {
    std::memmove(buffer_.data(), buffer_.data() + pos_, keep);
  }
  data_ = buffer_.data();
  pos_ = 0;
  len_ = keep;
  while (len_ < buffer_.size()) {
    const std::size_t got = std::fread(buffer_.data() + len_, 1, buffer_.size() - len_, file_);
    if (got == 0) break;
    len_ += got;
  }
}

const unsigned char* ByteSource::need(std::size_t n, const char* what) {
  if (len_ - pos_ < n) refill(n);
  if (len_ - pos_ < n)
    throw InputError(name_, at_byte(offset_),
                     std::string("file ends early (truncated) while reading ") + what + ": needed " +
                         std::to_string(n) + " bytes, " + std::to_string(len_ - pos_) + " left");
  return data_ + pos_;
}

std::string_view ByteSource::peek(std::size_t max) {
  if (len_ == pos_) refill(1);
  const std::size_t n = std::min(max, len_ - pos_);
  return {reinterpret_cast<const char*>(data_ + pos_), n};
}

bool ByteSource::read_line(std::string_view* line) {
  for (int attempt = 0; attempt < 2; ++attempt) {
    const unsigned char* start = data_ + pos_;
    const std::size_t avail = len_ - pos_;
    const void* nl = avail ? std::memchr(start, '\n', avail) : nullptr;
    if (nl) {
      std::size_t n = static_cast<const unsigned char*>(nl) - start;
      consume(n + 1);
      if (n && start[n - 1] == '\r') --n;
      *line = std::string_view(reinterpret_cast<const char*>(start), n);
      return true;
    }
    if (offset_ + avail >= size_ || !file_) {  // last line without a terminator
      if (avail == 0) return false;
      consume(avail);
      std::size_t n = avail;
      if (start[n - 1] == '\r') --n;
      *line = std::string_view(reinterpret_cast<const char*>(start), n);
      return true;
    }
    if (attempt == 0) {
      refill(0);
      if (len_ == buffer_.size() && !std::memchr(data_, '\n', len_))
        throw InputError(name_, at_byte(offset_), "line longer than " + std::to_string(window_) + " bytes");
    }
  }
  throw InputError(name_, at_byte(offset_), "line longer than " + std::to_string(window_) + " bytes");
}

}  // namespace dermis

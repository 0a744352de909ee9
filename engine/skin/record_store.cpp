// The capture's record store: memory or a spill file written at each record's offset.
#include "engine/skin/record_store.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "formats/error.hpp"

namespace dermis {

SpillFolder::~SpillFolder() {
  if (path_.empty()) return;
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

const std::string& SpillFolder::path() {
  if (!path_.empty()) return path_;
  const std::string p = output_ + ".spill-" + std::to_string(::getpid());
  std::error_code ec;
  std::filesystem::remove_all(p, ec);
  if (!std::filesystem::create_directory(p, ec) || ec)
    throw WriteError(p + ": cannot create the spill folder beside the output (" + (ec ? ec.message() : std::string("exists")) + ")");
  path_ = p;
  return path_;
}

RecordStore::RecordStore(std::uint64_t n, std::uint64_t memory_bytes, SpillFolder* spill) : n_(n) {
  const std::uint64_t bytes = n * sizeof(MappingRecord);
  if (bytes <= memory_bytes || !spill) {
    memory_.assign(static_cast<std::size_t>(n), MappingRecord{kNoTriangle, 0, 0, 0});
    return;
  }
  file_ = spill->path() + "/records";
  fd_ = ::open(file_.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd_ < 0) throw WriteError(file_ + ": cannot create the spill file (" + std::strerror(errno) + ")");
  // Sized up front, so that a full disk fails here rather than half way (posix_fallocate
  // reserves the blocks; a file system without it gets a sparse file).
  const int rc = ::posix_fallocate(fd_, 0, static_cast<off_t>(bytes));
  if (rc != 0 && rc != EOPNOTSUPP && rc != EINVAL)
    throw WriteError(file_ + ": cannot reserve " + std::to_string(bytes) + " bytes for the spill file (" + std::strerror(rc) + ")");
  if (rc != 0 && ::ftruncate(fd_, static_cast<off_t>(bytes)) != 0)
    throw WriteError(file_ + ": cannot size the spill file (" + std::strerror(errno) + ")");
}

RecordStore::~RecordStore() {
  if (fd_ >= 0) ::close(fd_);
}

namespace {
void write_all(int fd, const std::string& name, const void* data, std::size_t n, std::uint64_t at) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, static_cast<off_t>(at));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) throw WriteError(name + ": spill write failed at byte " + std::to_string(at) + " (" + std::strerror(errno) + ")");
    p += w;
    n -= static_cast<std::size_t>(w);
    at += static_cast<std::uint64_t>(w);
  }
}
}  // namespace

void RecordStore::put(const std::uint32_t* ids, const MappingRecord* records, std::size_t n) {
  if (fd_ < 0) {
    for (std::size_t k = 0; k < n; ++k) memory_[ids[k]] = records[k];
    return;
  }
  // Runs of consecutive indices are written at once.
  for (std::size_t k = 0; k < n;) {
    std::size_t e = k + 1;
    while (e < n && ids[e] == ids[e - 1] + 1) ++e;
    write_all(fd_, file_, records + k, (e - k) * sizeof(MappingRecord), std::uint64_t(ids[k]) * sizeof(MappingRecord));
    k = e;
  }
}

void RecordStore::get(std::uint64_t first, std::size_t n, MappingRecord* out) const {
  if (fd_ < 0) {
    std::memcpy(out, memory_.data() + first, n * sizeof(MappingRecord));
    return;
  }
  char* p = reinterpret_cast<char*>(out);
  std::size_t left = n * sizeof(MappingRecord);
  std::uint64_t at = first * sizeof(MappingRecord);
  while (left > 0) {
    const ssize_t r = ::pread(fd_, p, left, static_cast<off_t>(at));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) throw WriteError(file_ + ": spill read failed at byte " + std::to_string(at) + " (" + std::strerror(errno) + ")");
    p += r;
    left -= static_cast<std::size_t>(r);
    at += static_cast<std::uint64_t>(r);
  }
}

}  // namespace dermis

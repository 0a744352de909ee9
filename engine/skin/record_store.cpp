// The capture's record store: memory or a spill file written at each record's offset.
#include "engine/skin/record_store.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>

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

struct RecordStore::Slice {
  std::string file;
  int fd = -1;
  std::mutex lock;
  std::vector<unsigned char> buffer;  // entries not yet written
  std::uint64_t written = 0;          // bytes in the file
  ~Slice() {
    if (fd >= 0) ::close(fd);
  }
};

namespace {
constexpr std::size_t kEntry = sizeof(std::uint32_t) + sizeof(MappingRecord);
constexpr std::size_t kSliceBuffer = std::size_t(256) << 10;

void write_all(int fd, const std::string& name, const void* data, std::size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) throw WriteError(name + ": spill write failed (" + std::string(w < 0 ? std::strerror(errno) : "no space written") + ")");
    p += w;
    n -= static_cast<std::size_t>(w);
  }
}
}  // namespace

RecordStore::RecordStore(std::uint64_t n, std::uint64_t memory_bytes, SpillFolder* spill, std::size_t align) : n_(n) {
  align = std::max<std::size_t>(align, 1);
  // Slices of about 2^18 records (4 MB once placed: scattering a slice's entries stays in cache
  // whatever the file's vertex order), a whole number of chunks.
  slice_len_ = std::max<std::uint64_t>(1, (std::uint64_t(1) << 18) / align) * align;
  const std::uint64_t count = std::max<std::uint64_t>(1, (n + slice_len_ - 1) / slice_len_);
  spilled_ = spill && n * kEntry > memory_bytes;
  for (std::uint64_t k = 0; k < count; ++k) {
    auto sl = std::make_unique<Slice>();
    if (spilled_) {
      sl->file = spill->path() + "/records." + std::to_string(k);
      sl->fd = ::open(sl->file.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
      if (sl->fd < 0) throw WriteError(sl->file + ": cannot create the spill file (" + std::strerror(errno) + ")");
    }
    slices_.push_back(std::move(sl));
  }
}

RecordStore::~RecordStore() = default;

std::uint64_t RecordStore::file_bytes() const {
  std::uint64_t b = 0;
  for (const auto& sl : slices_) b += sl->written;
  return b;
}

void RecordStore::flush(Slice& sl) {
  if (sl.buffer.empty() || sl.fd < 0) return;
  write_all(sl.fd, sl.file, sl.buffer.data(), sl.buffer.size());
  sl.written += sl.buffer.size();
  sl.buffer.clear();
}

void RecordStore::put(const std::uint32_t* ids, const MappingRecord* records, std::size_t n) {
  // Entries grouped by slice (ids ascending: each slice's run is contiguous).
  for (std::size_t k = 0; k < n;) {
    const std::uint64_t s = ids[k] / slice_len_;
    std::size_t e = k + 1;
    while (e < n && ids[e] / slice_len_ == s) ++e;
    Slice& sl = *slices_[s];
    std::lock_guard<std::mutex> g(sl.lock);
    for (std::size_t i = k; i < e; ++i) {
      unsigned char entry[kEntry];
      std::memcpy(entry, &ids[i], 4);
      std::memcpy(entry + 4, &records[i], sizeof(MappingRecord));
      sl.buffer.insert(sl.buffer.end(), entry, entry + kEntry);
    }
    if (spilled_ && sl.buffer.size() >= kSliceBuffer) flush(sl);
    k = e;
  }
}

void RecordStore::get(std::uint64_t first, std::size_t n, MappingRecord* out) {
  const std::uint64_t s = first / slice_len_;
  const std::uint64_t base = s * slice_len_;
  if (loaded_ != s) {
    Slice& sl = *slices_[s];
    const std::uint64_t len = std::min<std::uint64_t>(slice_len_, n_ - base);
    memory_.assign(static_cast<std::size_t>(len), MappingRecord{kNoTriangle, 0, 0, 0});
    const auto place = [&](const unsigned char* e, std::size_t bytes) {
      for (std::size_t k = 0; k < bytes; k += kEntry) {
        std::uint32_t id;
        std::memcpy(&id, e + k, 4);
        std::memcpy(&memory_[id - base], e + k + 4, sizeof(MappingRecord));
      }
    };
    place(sl.buffer.data(), sl.buffer.size());  // what is still in memory (all of it unless spilled)
    std::vector<unsigned char>().swap(sl.buffer);
    std::vector<unsigned char> buf(sl.written ? std::size_t(4) << 20 : 0);
    std::uint64_t at = 0;
    while (at < sl.written) {
      const std::size_t want = static_cast<std::size_t>(std::min<std::uint64_t>(buf.size() / kEntry * kEntry, sl.written - at));
      std::size_t got = 0;
      while (got < want) {
        const ssize_t r = ::pread(sl.fd, buf.data() + got, want - got, static_cast<off_t>(at + got));
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) throw WriteError(sl.file + ": spill read failed at byte " + std::to_string(at + got) + " (" + std::strerror(errno) + ")");
        got += static_cast<std::size_t>(r);
      }
      place(buf.data(), want);
      at += want;
    }
    // The slice's log is no longer needed.
    if (sl.fd >= 0) {
      ::close(sl.fd);
      sl.fd = -1;
      ::unlink(sl.file.c_str());
    }
    loaded_ = s;
  }
  std::memcpy(out, memory_.data() + (first - base), n * sizeof(MappingRecord));
}

}  // namespace dermis

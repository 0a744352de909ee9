// Outputs written to NAME.part-PID and renamed when complete.
#include "formats/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>

#include "formats/error.hpp"
#include "formats/interrupt.hpp"

namespace dermis {

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  temp_ = path_ + ".part-" + std::to_string(::getpid());
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) throw WriteError("cannot write " + path_ + ": " + std::strerror(errno));
  std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
}

AtomicFile::~AtomicFile() {
  if (file_) std::fclose(file_);
  if (!committed_) std::remove(temp_.c_str());
}

void AtomicFile::write(const void* data, std::size_t n) {
  // A long write stops at the next 16 MiB after an interrupt.
  const bool boundary = (written_ + n) >> 24 != written_ >> 24;
  if (boundary) throw_if_interrupted();
  if (n && std::fwrite(data, 1, n, file_) != n)
    throw WriteError("cannot write " + path_ + ": " + std::strerror(errno));
  written_ += n;
  if (boundary) start_writeback();
}

// The bytes written so far handed to the disk now, without waiting for them: the page cache
// would otherwise hold them all until commit()'s fsync (a file smaller than the kernel's
// background threshold, a tenth of RAM, is not written back before), so a rebuild of 1.8 GB
// waited 3.5 s after its last byte. Started every 16 MiB, the writeback runs beside the work and
// the fsync finds little left (Linux; elsewhere the fsync does it all).
void AtomicFile::start_writeback() {
#ifdef __linux__
  if (written_ < kicked_ + (std::uint64_t(16) << 20) || std::fflush(file_) != 0) return;
  // Advice only: a failure here changes nothing that commit()'s fsync does not check.
  (void)::sync_file_range(::fileno(file_), static_cast<off64_t>(kicked_), static_cast<off64_t>(written_ - kicked_), SYNC_FILE_RANGE_WRITE);
  kicked_ = written_;
#endif
}

void AtomicFile::write_at(std::uint64_t offset, const void* data, std::size_t n) {
  if (std::fflush(file_) != 0 || std::fseek(file_, static_cast<long>(offset), SEEK_SET) != 0 ||
      std::fwrite(data, 1, n, file_) != n || std::fseek(file_, 0, SEEK_END) != 0)
    throw WriteError("cannot write " + path_ + ": " + std::strerror(errno));
}

void AtomicFile::commit() {
  throw_if_interrupted();  // nothing appears under the output name once an interrupt was requested
  if (std::fflush(file_) != 0 || ::fsync(::fileno(file_)) != 0)
    throw WriteError("cannot write " + path_ + ": " + std::strerror(errno));
  if (std::fclose(file_) != 0) {
    file_ = nullptr;
    throw WriteError("cannot write " + path_ + ": " + std::strerror(errno));
  }
  file_ = nullptr;
  // Again after the fsync, which may take a second: an interrupt during it leaves no output.
  // (One after the rename finds the output complete: the program says so.)
  throw_if_interrupted();
  if (std::rename(temp_.c_str(), path_.c_str()) != 0)
    throw WriteError("cannot rename " + temp_ + " to " + path_ + ": " + std::strerror(errno));
  committed_ = true;
}

void write_file_atomic(const std::string& path, const std::string& bytes) {
  AtomicFile f(path);
  f.write(bytes.data(), bytes.size());
  f.commit();
}

StagingFolder::StagingFolder(const std::string& out) : out_(std::filesystem::path(out).lexically_normal()) {
  namespace fs = std::filesystem;
  if (out_.filename().empty()) out_ = out_.parent_path();
  work_ = out_;
  work_ += ".part-" + std::to_string(::getpid());
  std::error_code ec;
  // OUT is replaced whole: only an empty folder or one a dermis verb wrote (its manifest.json or
  // summary.json), never a folder of the user's own files (`-o ~/Documents`).
  if (fs::exists(out_, ec)) {
    if (!fs::is_directory(out_, ec)) throw WriteError("cannot write the folder " + out_.string() + ": it is a file");
    const bool ours = fs::exists(out_ / "manifest.json", ec) || fs::exists(out_ / "summary.json", ec);
    if (!ours && !fs::is_empty(out_, ec))
      throw WriteError("will not replace " + out_.string() + ": it holds files no dermis verb wrote (no manifest.json or summary.json), "
                       "and an output folder is replaced whole; give a new or empty folder");
  }
  fs::remove_all(work_, ec);
  if (!out_.parent_path().empty()) fs::create_directories(out_.parent_path(), ec);
  if (!fs::create_directory(work_, ec) || ec) throw WriteError("cannot create " + work_.string() + ": " + (ec ? ec.message() : "it exists"));
}

StagingFolder::~StagingFolder() {
  std::error_code ec;
  if (!committed_) std::filesystem::remove_all(work_, ec);
}

void StagingFolder::commit() {
  throw_if_interrupted();
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path old;
  if (fs::exists(out_, ec)) {
    if (!fs::is_directory(out_, ec)) throw WriteError("cannot write the folder " + out_.string() + ": it is a file");
    old = out_;
    old += ".old-" + std::to_string(::getpid());
    fs::rename(out_, old, ec);
    if (ec) throw WriteError("cannot replace " + out_.string() + ": " + ec.message());
  }
  fs::rename(work_, out_, ec);
  if (ec) {
    if (!old.empty()) fs::rename(old, out_, ec);
    throw WriteError("cannot rename " + work_.string() + " to " + out_.string() + ": " + ec.message());
  }
  committed_ = true;
  if (!old.empty()) fs::remove_all(old, ec);
}

}  // namespace dermis

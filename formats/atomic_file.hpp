// An output file that appears under its name only when complete.
//
// Bytes go to "<path>.part-<pid>" in the same directory; commit() flushes, fsyncs and renames it
// over <path>. Destroying an uncommitted AtomicFile (an error, an interruption) removes the
// temporary, so an interrupted run never leaves a partial file under the output name. An
// interrupt requested (formats/interrupt.hpp) before commit() makes it throw Interrupted.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>

namespace dermis {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path);  // throws WriteError
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();

  void write(const void* data, std::size_t n);                       // throws WriteError
  void write_at(std::uint64_t offset, const void* data, std::size_t n);  // overwrite earlier bytes
  std::uint64_t size() const { return written_; }
  void commit();  // throws WriteError
  const std::string& path() const { return path_; }

 private:
  std::string path_, temp_;
  std::FILE* file_ = nullptr;
  std::uint64_t written_ = 0, kicked_ = 0;  // kicked_: bytes whose writeback has been started
  bool committed_ = false;
  void start_writeback();
};

// A folder of outputs that appears under its name only when complete: files are written in
// OUT.part-PID beside OUT, removed unless committed; commit() puts it in OUT's place (an OUT from
// an earlier run is replaced whole), so OUT is either the previous complete folder or the new
// one, never a mix or a half. An existing OUT must be empty or hold a dermis verb's manifest.json
// or summary.json (refused at construction otherwise). Throws WriteError.
class StagingFolder {
 public:
  explicit StagingFolder(const std::string& out);
  ~StagingFolder();
  StagingFolder(const StagingFolder&) = delete;
  StagingFolder& operator=(const StagingFolder&) = delete;
  std::string path(const std::string& name) const { return (work_ / name).string(); }
  const std::filesystem::path& work() const { return work_; }
  void commit();  // throws Interrupted when one was requested, WriteError

 private:
  std::filesystem::path out_, work_;
  bool committed_ = false;
};

// Writes a whole buffer atomically.
void write_file_atomic(const std::string& path, const std::string& bytes);

}  // namespace dermis

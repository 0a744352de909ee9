// Where the capture keeps its records between mapping (tile by tile, in spatial order) and
// encoding (in the scan's vertex order): memory while they fit the memory budget, else a file
// in a spill folder beside the output (OUT.spill-PID), removed on success, error and interrupt.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels/mapping.hpp"

namespace dermis {

// A folder beside `output` named OUT.spill-PID, created on first use and removed (with all it
// holds) by the destructor. A process killed before that leaves it; the CLI's check_output
// removes it on the next run once that PID no longer runs.
class SpillFolder {
 public:
  explicit SpillFolder(std::string output) : output_(std::move(output)) {}
  SpillFolder(const SpillFolder&) = delete;
  SpillFolder& operator=(const SpillFolder&) = delete;
  ~SpillFolder();
  const std::string& path();  // creates it (throws WriteError)
  bool used() const { return !path_.empty(); }

 private:
  std::string output_, path_;
};

// n records, by vertex index: put() in any order (tiles arrive in spatial order), get() in
// index order (chunks of the skin). A distribution pass: the index range is cut into slices of
// about 2^18 records, each a log of (index, record) entries, appended as tiles arrive, so that
// writes stay sequential whatever the file's vertex order; get() places a slice's entries at
// their indices once (in cache: 4 MB). The logs stay in memory when n entries fit in the
// budget; else each is a file in the spill folder, written through a 256 KB buffer.
class RecordStore {
 public:
  // In memory when n entries (20 bytes each) take at most `memory_bytes`; else in `spill`.
  // Slices are a multiple of `align` records.
  RecordStore(std::uint64_t n, std::uint64_t memory_bytes, SpillFolder* spill, std::size_t align);
  RecordStore(const RecordStore&) = delete;
  RecordStore& operator=(const RecordStore&) = delete;
  ~RecordStore();
  // Stores records[k] at index ids[k]; concurrent calls are safe.
  void put(const std::uint32_t* ids, const MappingRecord* records, std::size_t n);
  // Reads records [first, first + n) into out; calls in ascending order of `first`, each range
  // inside one slice (n <= align and first a multiple of align do that). Not concurrent.
  void get(std::uint64_t first, std::size_t n, MappingRecord* out);
  bool spilled() const { return spilled_; }
  std::uint64_t file_bytes() const;  // bytes written to the spill

 private:
  struct Slice;
  void flush(Slice& s);
  std::uint64_t n_ = 0, slice_len_ = 0;
  std::vector<MappingRecord> memory_;
  std::vector<std::unique_ptr<Slice>> slices_;
  std::uint64_t loaded_ = ~std::uint64_t(0);  // the slice placed in memory_
  bool spilled_ = false;
};

}  // namespace dermis

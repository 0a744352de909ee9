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

// n records, by vertex index.
class RecordStore {
 public:
  // In memory when n records take at most `memory_bytes`; else a file in `spill`.
  RecordStore(std::uint64_t n, std::uint64_t memory_bytes, SpillFolder* spill);
  RecordStore(const RecordStore&) = delete;
  RecordStore& operator=(const RecordStore&) = delete;
  ~RecordStore();
  // Stores records[k] at index ids[k] (ids ascending; calls for disjoint ids may run concurrently).
  void put(const std::uint32_t* ids, const MappingRecord* records, std::size_t n);
  // Reads records [first, first + n) into out.
  void get(std::uint64_t first, std::size_t n, MappingRecord* out) const;
  bool spilled() const { return fd_ >= 0; }
  std::uint64_t file_bytes() const { return spilled() ? n_ * sizeof(MappingRecord) : 0; }

 private:
  std::uint64_t n_ = 0;
  std::vector<MappingRecord> memory_;
  int fd_ = -1;
  std::string file_;
};

}  // namespace dermis

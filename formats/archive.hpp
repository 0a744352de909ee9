// Archives read in place (libarchive): .zip, .tar, .tar.gz/.tgz, .tar.zst/.tzst, .tar.xz,
// .tar.bz2. Members are visited in the archive's order and their bytes streamed, never unpacked
// to disk; a damaged archive is an InputError naming the archive and the member.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

struct archive;  // libarchive's

namespace dermis {

// By the name's extension (case-insensitive).
bool is_archive_path(const std::string& path);

struct ArchiveMember {
  std::string name;          // the member's path inside the archive, "./" and "/" trimmed
  std::uint64_t size = 0;    // bytes, from the member's header
  std::int64_t mtime = 0;    // seconds, from the member's header
  bool regular = false;      // a regular file (folders, links and devices are not)
};

class ArchiveReader {
 public:
  explicit ArchiveReader(const std::string& path);  // throws InputError
  ~ArchiveReader();
  ArchiveReader(const ArchiveReader&) = delete;
  ArchiveReader& operator=(const ArchiveReader&) = delete;

  // The next member's header; false at the end. Throws InputError on a damaged archive. The
  // unread bytes of the previous member are skipped.
  bool next(ArchiveMember* member);
  // Up to n bytes of the current member; 0 at its end. Throws InputError (a truncated or
  // corrupt member), naming it.
  std::size_t read(void* data, std::size_t n);
  const std::string& path() const { return path_; }

 private:
  std::string path_, member_;
  ::archive* a_ = nullptr;
};

}  // namespace dermis

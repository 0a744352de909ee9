#include "formats/archive.hpp"

#include <archive.h>
#include <archive_entry.h>

#include <algorithm>
#include <cctype>

#include "formats/error.hpp"

namespace dermis {

namespace {

bool ends_with(const std::string& s, const char* suffix) {
  const std::size_t n = std::char_traits<char>::length(suffix);
  return s.size() >= n && s.compare(s.size() - n, n, suffix) == 0;
}

std::string trimmed_member_name(const char* raw) {
  std::string s = raw ? raw : "";
  while (s.rfind("./", 0) == 0) s.erase(0, 2);
  while (!s.empty() && s.front() == '/') s.erase(0, 1);
  while (!s.empty() && s.back() == '/') s.pop_back();
  return s;
}

}  // namespace

bool is_archive_path(const std::string& path) {
  std::string s = path;
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* e : {".zip", ".tar", ".tar.gz", ".tgz", ".tar.zst", ".tzst", ".tar.xz", ".txz", ".tar.bz2", ".tbz2"})
    if (ends_with(s, e)) return true;
  return false;
}

ArchiveReader::ArchiveReader(const std::string& path) : path_(path) {
  a_ = archive_read_new();
  if (!a_) throw InputError(path, "", "cannot start reading the archive (out of memory)");
  archive_read_support_filter_all(a_);
  archive_read_support_format_zip(a_);
  archive_read_support_format_tar(a_);
  archive_read_support_format_gnutar(a_);
  if (archive_read_open_filename(a_, path.c_str(), std::size_t(1) << 16) != ARCHIVE_OK) {
    const std::string why = archive_error_string(a_) ? archive_error_string(a_) : "not an archive";
    archive_read_free(a_);
    a_ = nullptr;
    throw InputError(path, "", "cannot read the archive: " + why);
  }
}

ArchiveReader::~ArchiveReader() {
  if (a_) archive_read_free(a_);
}

bool ArchiveReader::next(ArchiveMember* m) {
  archive_entry* e = nullptr;
  const int r = archive_read_next_header(a_, &e);
  if (r == ARCHIVE_EOF) return false;
  if (r < ARCHIVE_WARN || !e) {
    const char* why = archive_error_string(a_);
    throw InputError(path_, member_.empty() ? "" : "after member " + member_, std::string("damaged archive: ") + (why ? why : "unreadable header"));
  }
  m->name = trimmed_member_name(archive_entry_pathname(e));
  m->size = archive_entry_size_is_set(e) && archive_entry_size(e) > 0 ? std::uint64_t(archive_entry_size(e)) : 0;
  m->mtime = archive_entry_mtime_is_set(e) ? std::int64_t(archive_entry_mtime(e)) : 0;
  m->regular = archive_entry_filetype(e) == AE_IFREG;
  member_ = m->name;
  return true;
}

std::size_t ArchiveReader::read(void* data, std::size_t n) {
  const la_ssize_t got = archive_read_data(a_, data, n);
  if (got < 0) {
    const char* why = archive_error_string(a_);
    throw InputError(path_, "member " + member_, std::string("cannot read: ") + (why ? why : "damaged data"));
  }
  return std::size_t(got);
}

}  // namespace dermis

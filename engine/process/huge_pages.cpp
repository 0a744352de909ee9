// The re-exec with glibc's malloc tunables.
#include "engine/process/huge_pages.hpp"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace dermis {

namespace {
const char* const kOurs =
    "glibc.malloc.hugetlb=1:glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736:glibc.malloc.arena_max=1";
}  // namespace

bool heap_keeps_freed_pages() {
#if defined(__SANITIZE_ADDRESS__)
  return false;  // AddressSanitizer's allocator replaces glibc's: the tunables do not apply
#else
  const char* t = std::getenv("GLIBC_TUNABLES");
  return t && std::strstr(t, kOurs);
#endif
}

void reexec_with_huge_pages(char** argv) {
  const char* t = std::getenv("GLIBC_TUNABLES");
  if (std::getenv("DERMIS_NO_REEXEC") || (t && std::strstr(t, "glibc.malloc.hugetlb"))) return;
  const std::string ours = kOurs;
  const std::string v = t && *t ? std::string(t) + ":" + ours : ours;
  ::setenv("GLIBC_TUNABLES", v.c_str(), 1);
  ::setenv("DERMIS_NO_REEXEC", "1", 1);
  ::execv("/proc/self/exe", argv);  // returns only on failure
}

}  // namespace dermis

#include "engine/huge_pages.hpp"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace dermis {

void reexec_with_huge_pages(char** argv) {
  const char* t = std::getenv("GLIBC_TUNABLES");
  if (std::getenv("DERMIS_NO_REEXEC") || (t && std::strstr(t, "glibc.malloc.hugetlb"))) return;
  const std::string ours =
      "glibc.malloc.hugetlb=1:glibc.malloc.mmap_max=0:glibc.malloc.trim_threshold=68719476736:glibc.malloc.arena_max=1";
  const std::string v = t && *t ? std::string(t) + ":" + ours : ours;
  ::setenv("GLIBC_TUNABLES", v.c_str(), 1);
  ::setenv("DERMIS_NO_REEXEC", "1", 1);
  ::execv("/proc/self/exe", argv);  // returns only on failure
}

}  // namespace dermis

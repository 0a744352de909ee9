// Large arrays (a subdivided control, its search structures, tiles) are touched once each; with
// 4 KiB pages the kernel's page faults cost a third of a run on this kind of machine (a 3D skin
// on a 19M-triangle control: 6.4 s of subdivision against 3.9 s). glibc's tunable
// glibc.malloc.hugetlb=1 makes malloc advise transparent huge pages, and it is read only at
// start-up, so a program calls this first thing in main: it re-executes itself once with the
// tunable set. DERMIS_NO_REEXEC=1 disables it; on failure the program carries on without.
#pragma once

namespace dermis {

void reexec_with_huge_pages(char** argv);

}  // namespace dermis

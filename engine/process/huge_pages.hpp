// Large arrays (a subdivided control, its search structures, tiles) are touched once each; with
// 4 KiB pages the kernel's page faults cost a third of a run on this kind of machine (a 3D skin
// on a 19M-triangle control: 6.4 s of subdivision against 3.9 s), and every array glibc maps
// afresh is zeroed by the kernel again. glibc's tunables fix both: malloc advises transparent
// huge pages (glibc.malloc.hugetlb=1), and large blocks come from the heap, which is not trimmed,
// instead of fresh mappings (mmap_max=0, trim_threshold), so a freed array's pages serve the next
// one (the bench face's hierarchy: 14.5 s against 13.0 s, peak RSS 1.03 against 1.35 GB).
// One arena (glibc.malloc.arena_max=1): glibc's other arenas, those of worker threads, are
// heaps of at most 64 MB that map a larger block afresh and unmap it when freed, so an array a
// TBB task allocates would be faulted in anew each time (the bench face: 8.7-9.2 s against
// 8.0-8.2 s, peak RSS 1.10 against 0.98-1.04 GB). Small blocks still come from each thread's
// cache without a lock.
// Tunables are read only at start-up, so a program calls this first thing in main: it
// re-executes itself once with them set. DERMIS_NO_REEXEC=1 disables it; on failure the program
// carries on without.
#pragma once

namespace dermis {

void reexec_with_huge_pages(char** argv);

// Whether this process runs with the settings above (the heap keeps the pages it frees).
bool heap_keeps_freed_pages();

}  // namespace dermis

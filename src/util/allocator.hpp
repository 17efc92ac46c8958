// Allocator settings for batch commands (a run that reads, builds and writes, then exits).
//
// With glibc's defaults every allocation above 128 KiB (the growing event vectors of a 1 M-event
// `owl data fsl`, its write blocks) is its own mmap, and memory that is freed goes back to the OS at
// once, so the next allocation page-faults it in again: ~14 k extra page faults and ~20 % of the CPU
// time of that run on this VM. use_batch_allocator() keeps such memory in the heap for reuse until the
// process exits. It is the program's own setting (mallopt), so a user needs no MALLOC_* environment;
// explicit MALLOC_* / GLIBC_TUNABLES settings of the user still win. Peak memory is unchanged: only
// memory that was already in use is kept.
//
// It also advises the next `expected_heap_bytes` of the heap (at least 192 MiB, at most half the RAM;
// virtual memory, nothing is touched) for transparent huge pages: page faults on this VM cost ~13 us
// each, and a 1 M-event fsl run took ~25 k of them for its event vectors; with 2 MiB pages it takes
// ~2.5 k in all. Peak resident memory grows
// by up to one huge page per region touched (~20 MiB for that run). Call it first, before threads.
#pragma once

#include <cstdint>

namespace d2e {

void use_batch_allocator(uint64_t expected_heap_bytes = 0);

}  // namespace d2e

#pragma once

namespace sb::util {

// Tunes glibc malloc for a process that allocates and frees tensors of 0.1-30 MB at a high rate
// (a denoiser step allocates ~100 of them). glibc's defaults map allocations above a threshold
// (128 KiB, then adapted) with mmap and give freed heap tops back to the kernel, so the same
// memory is faulted in again on the next step; page faults cost ~10 us each on this VM, and a
// 50-step DDIM inversion in a fresh process took ~15 000 of them (~30 % of its time). This keeps
// allocations below 32 MiB on the heap and keeps up to 128 MiB of freed memory mapped for reuse.
// Call once at the start of main(), before any threads exist. Returns false if glibc refused a
// setting (the process then just runs with the defaults).
bool configure_heap_for_tensors();

}  // namespace sb::util

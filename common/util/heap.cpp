#include "common/util/heap.h"

#include <malloc.h>

namespace sb::util {

bool configure_heap_for_tensors() {
    // 32 MiB is glibc's largest mmap threshold on 64-bit (HEAP_MAX_SIZE / 2). Setting either
    // value also turns off glibc's own adaptation of both.
    constexpr int kMmapThreshold = 32 << 20;
    constexpr int kTrimThreshold = 128 << 20;
    const bool mmap_ok = ::mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1;
    const bool trim_ok = ::mallopt(M_TRIM_THRESHOLD, kTrimThreshold) == 1;
    return mmap_ok && trim_ok;
}

}  // namespace sb::util

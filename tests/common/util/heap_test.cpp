#include "common/util/heap.h"

#include <sys/resource.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <vector>

#include "tests/test_skip.h"

namespace {

long minor_faults() {
    rusage usage{};
    ::getrusage(RUSAGE_SELF, &usage);
    return usage.ru_minflt;
}

// Allocates `blocks` blocks of `bytes`, writes every page of each, frees them all: the pattern
// of a denoiser step (many tensors above glibc's default mmap threshold, freed together).
void allocate_touch_free(int blocks, size_t bytes) {
    std::vector<volatile char*> held;
    for (int b = 0; b < blocks; ++b) {
        auto* p = static_cast<volatile char*>(std::malloc(bytes));
        REQUIRE(p != nullptr);
        for (size_t i = 0; i < bytes; i += 4096) p[i] = 1;
        held.push_back(p);
    }
    for (volatile char* p : held) std::free(const_cast<char*>(p));
}

}  // namespace

TEST_CASE(
    "heap: after configure_heap_for_tensors, freed tensor-sized blocks are reused without "
    "page faults",
    "[util]") {
#if defined(__SANITIZE_ADDRESS__)
    // AddressSanitizer's allocator replaces glibc's malloc, so mallopt has nothing to tune.
    sb::test::skip("under AddressSanitizer (.ci/sanitize): glibc's malloc is not the allocator");
    return;
#endif
    REQUIRE(sb::util::configure_heap_for_tensors());
    constexpr int kBlocks = 16;
    constexpr size_t kBytes = 1 << 20;     // 16 x 1 MiB = 4096 pages per round
    allocate_touch_free(kBlocks, kBytes);  // first round: the heap grows, pages fault in once
    const long before = minor_faults();
    for (int round = 0; round < 4; ++round) allocate_touch_free(kBlocks, kBytes);
    // glibc's defaults trim the 16 MiB heap top after each round (its trim threshold adapts to
    // 2 MiB here), so every round faults its 4096 pages in again: ~16 000 faults.
    const long faults = minor_faults() - before;
    INFO("minor page faults in 4 rounds: " << faults);
    CHECK(faults < 400);
}

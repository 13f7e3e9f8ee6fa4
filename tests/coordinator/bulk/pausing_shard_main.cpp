// sb_test_pausing_shard N <coordinator transfer --batch arguments>: the bulk command of
// `coordinator transfer --batch`, stopping itself (SIGSTOP) once it has run N rows, their outputs
// and markers written. A test waits for the stop (waitpid WUNTRACED), so its SIGKILL or SIGTERM
// strikes after exactly N rows instead of wherever the shard got to. A test that continues it
// (SIGCONT) sends SIGTERM or SIGINT first: the shard waits until that is handled (on whichever
// thread received it) before it looks at the next row, so it stops there.
// Built for the tests only: the shipped `coordinator` reads no test switch.
#include <signal.h>

#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "common/util/heap.h"
#include "common/util/log.h"
#include "common/util/signals.h"
#include "coordinator/commands/bulk_transfer.h"

int main(int argc, char** argv) {
    int64_t pause_after = 0;
    const std::string count = argc > 1 ? argv[1] : "";
    const auto parsed = std::from_chars(count.data(), count.data() + count.size(), pause_after);
    if (argc < 3 || std::string(argv[2]) != "transfer" || parsed.ec != std::errc() ||
        parsed.ptr != count.data() + count.size() || pause_after < 1) {
        std::fprintf(stderr, "usage: sb_test_pausing_shard N transfer --batch ... (N >= 1)\n");
        return 2;
    }
    sb::util::configure_heap_for_tensors();
    sb::util::init_logging();
    // The words after "transfer", as `coordinator` hands them to the command.
    const std::vector<std::string> args(argv + 3, argv + argc);
    return sb::coord::bulk_transfer_command(args, [pause_after](int64_t rows_run) {
        if (rows_run != pause_after) return;
        ::raise(SIGSTOP);
        // Continued: the pending stop signal may be handled on another thread a moment later.
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
        while (!sb::util::stop_requested() && std::chrono::steady_clock::now() < deadline) {
            std::this_thread::sleep_for(std::chrono::milliseconds(1));
        }
    });
}

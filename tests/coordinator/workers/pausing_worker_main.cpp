// sb_test_pausing_worker CLAIM <coordinator worker arguments>: `coordinator worker`, except that
// the worker that accepts a job while the file CLAIM exists renames it away (so one worker of
// several claims it) and stops itself (SIGSTOP) before it fetches a model or transfers. A test
// waits for the stop and kills that worker: it holds the job and cannot have finished it.
// Built for the tests only: the shipped `coordinator` reads no test switch.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

#include "common/util/heap.h"
#include "common/util/log.h"
#include "coordinator/commands/commands.h"

int main(int argc, char** argv) {
    if (argc < 3 || std::string(argv[2]) != "worker") {
        std::fprintf(stderr, "usage: sb_test_pausing_worker CLAIM worker --connect ...\n");
        return 2;
    }
    sb::util::configure_heap_for_tensors();
    sb::util::init_logging();
    const std::string claim = argv[1];
    // The words after "worker", as `coordinator` hands them to the command.
    const std::vector<std::string> args(argv + 3, argv + argc);
    return sb::coord::worker_command_with(args, [claim] {
        const std::string claimed = claim + ".claimed." + std::to_string(::getpid());
        if (::rename(claim.c_str(), claimed.c_str()) == 0) ::raise(SIGSTOP);
    });
}

#include "common/util/signals.h"

#include <csignal>

namespace sb::util {

namespace {
std::atomic<bool> g_stop{false};

extern "C" void on_stop_signal(int sig) {
    if (g_stop.exchange(true)) std::signal(sig, SIG_DFL);
}
}  // namespace

void install_stop_handlers() {
    struct sigaction action {};
    action.sa_handler = on_stop_signal;
    sigemptyset(&action.sa_mask);
    action.sa_flags = 0;  // no SA_RESTART: blocking calls return EINTR and loops notice the flag
    sigaction(SIGINT, &action, nullptr);
    sigaction(SIGTERM, &action, nullptr);
}

bool stop_requested() { return g_stop.load(std::memory_order_relaxed); }
void request_stop() { g_stop.store(true); }
void clear_stop_request() { g_stop.store(false); }

}  // namespace sb::util

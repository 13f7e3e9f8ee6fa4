#pragma once

#include <atomic>

namespace sb::util {

// Installs SIGINT and SIGTERM handlers that set a flag instead of killing the process, so long
// work (training, the server loop) can checkpoint or shut down cleanly. A second signal of the
// same kind restores the default action (a second Ctrl-C kills).
void install_stop_handlers();
// True once SIGINT or SIGTERM arrived after install_stop_handlers().
bool stop_requested();
// For tests and for code that wants to stop itself through the same path.
void request_stop();
void clear_stop_request();

}  // namespace sb::util

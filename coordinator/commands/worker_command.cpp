#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <utility>

#include "common/net/identity.h"
#include "common/util/cli.h"
#include "common/util/signals.h"
#include "coordinator/commands/commands.h"
#include "coordinator/worker/worker.h"

namespace sb::coord {

Status WorkerCommandOptions::validate() const {
    WorkerOptions checked;
    checked.endpoint = endpoint;
    checked.cache = cache;
    checked.heartbeat_interval = heartbeat_interval;
    return checked.validate();
}

Status run_worker(const WorkerCommandOptions& options, const std::function<bool()>& should_stop) {
    SB_RETURN_IF_ERROR(options.validate());
    WorkerOptions worker;
    worker.endpoint = options.endpoint;
    worker.cache = options.cache;
    worker.heartbeat_interval = options.heartbeat_interval;
    SB_ASSIGN_OR_RETURN(worker.identity, net::read_secret_identity(options.key));
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                        net::read_public_identity(options.coordinator_key));
    worker.coordinator_curve_public = coordinator.curve_public;
    worker.on_job = options.on_job;
    at::set_num_threads(options.threads);
    return run_worker(worker, should_stop);
}

int worker_command(const std::vector<std::string>& args) { return worker_command_with(args, {}); }

int worker_command_with(const std::vector<std::string>& args, std::function<void()> on_job) {
    WorkerCommandOptions options;
    options.on_job = std::move(on_job);
    std::string key;
    std::string coordinator_key;
    std::string cache = options.cache.string();
    int heartbeat_ms = static_cast<int>(options.heartbeat_interval.count());
    cli::Command command(
        "coordinator worker --connect tcp://HOST:PORT --key FILE --coordinator-key FILE "
        "[--cache DIR] [--threads N] [--heartbeat-ms MS]",
        "Runs transfers for a coordinator (ZeroMQ Majordomo worker over its CURVE + allowlist "
        "socket; register the key with `coordinator sites add --role worker`). Fetches models by "
        "digest, verifies digest and site signature before caching them in --cache, keeps motions "
        "in memory only. Heartbeats while it works; reconnects with backoff when the coordinator "
        "goes silent. Stops on SIGINT/SIGTERM (the running job goes back to the coordinator).");
    command
        .add_string("--connect", "ENDPOINT", "the coordinator, tcp://HOST:PORT", &options.endpoint,
                    true)
        .add_string("--key", "FILE", "this worker's secret key (site_trainer keygen)", &key, true)
        .add_string("--coordinator-key", "FILE", "the coordinator's public key (pinned)",
                    &coordinator_key, true)
        .add_string("--cache", "DIR",
                    "verified models, by style and version (default "
                    "./worker-cache)",
                    &cache)
        .add_int("--threads", "N",
                 "LibTorch intra-op threads per transfer (default 1); the worker "
                 "runs one transfer at a time: start more workers for more",
                 &options.threads, 1, 64)
        .add_int("--heartbeat-ms", "MS",
                 "heartbeat interval; must match the coordinator's "
                 "(default 1000)",
                 &heartbeat_ms, 50, 60000);
    return cli::run(
        "coordinator", command, args,
        [&]() -> Status {
            options.cache = cache;
            options.heartbeat_interval = std::chrono::milliseconds(heartbeat_ms);
            return options.validate();
        },
        [&]() -> Status {
            options.key = key;
            options.coordinator_key = coordinator_key;
            util::install_stop_handlers();
            return run_worker(options, [] { return util::stop_requested(); });
        });
}

}  // namespace sb::coord

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <iostream>

#include "common/util/cli.h"
#include "common/util/signals.h"
#include "coordinator/commands/commands.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/server/server.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/store.h"

namespace sb::coord {

Status ServeOptions::validate() const {
    if (bind.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--bind must be tcp://HOST:PORT, got '" + bind + "'");
    }
    return {};
}

Status run_serve(const ServeOptions& serve, const std::function<bool()>& stop_requested,
                 const std::function<void(const std::string& endpoint)>& on_listening) {
    SB_RETURN_IF_ERROR(serve.validate());
    SB_ASSIGN_OR_RETURN(StorePaths paths, open_store(serve.store));
    ServerOptions options;
    SB_ASSIGN_OR_RETURN(options.config, read_config(paths));
    if (serve.workers > 0) options.config.workers = serve.workers;
    if (serve.model_cache > 0) options.config.model_cache = serve.model_cache;
    if (serve.transfer_queue >= 0) options.config.transfer_queue = serve.transfer_queue;
    if (serve.torch_threads > 0) options.config.torch_threads = serve.torch_threads;
    if (serve.transfer_batch > 0) options.config.transfer_batch = serve.transfer_batch;
    options.store = serve.store;
    options.bind = serve.bind;
    options.broker.heartbeat_interval = serve.heartbeat_interval;
    options.limits.worker_recheck_share = serve.worker_recheck_share;
    options.limits.worker_grace = serve.worker_grace;
    options.no_workers_for_styles = serve.no_workers_for_styles;
    options.no_workers_for_clients = serve.no_workers_for_clients;
    SB_RETURN_IF_ERROR(options.validate());
    at::set_num_threads(options.config.torch_threads);

    Registry registry(paths.models());
    std::optional<diffusion::BatchOptions> batching;
    if (options.config.transfer_batch > 1) {
        batching = diffusion::BatchOptions{
            .max_batch = options.config.transfer_batch,
            .queue_delay_ms = static_cast<double>(options.config.transfer_batch_delay_ms),
            .torch_threads = options.config.torch_threads};
        spdlog::info("transfers batched: up to {} windows per model call, {} ms delay",
                     batching->max_batch, options.config.transfer_batch_delay_ms);
    }
    TransferService transfers(registry, static_cast<size_t>(options.config.model_cache), batching);
    SB_ASSIGN_OR_RETURN(
        std::unique_ptr<Server> server,
        Server::open(options, make_bundle_validator(options.config.publish, options.store),
                     [&transfers](const net::TransferRequest& request, std::string_view bvh,
                                  const RegistryEntry& from, const RegistryEntry& to,
                                  const TransferControl& control) {
                         return transfers.run(request, bvh, from, to, control);
                     }));
    return server->run(stop_requested, on_listening);
}

int serve_command(const std::vector<std::string>& args) {
    std::string store;
    ServeOptions options;
    int heartbeat_ms = static_cast<int>(options.heartbeat_interval.count());
    int64_t worker_grace_s = options.worker_grace.count() / 1000;
    cli::Command command(
        "coordinator serve --store DIR [--bind tcp://127.0.0.1:5555] [--workers N] "
        "[--model-cache N] [--transfer-queue N] [--torch-threads T] [--heartbeat-ms MS] "
        "[--transfer-batch B] [--worker-recheck-share X] [--worker-grace-s S] "
        "[--no-workers-for-style S]... [--no-workers-for-client NAME]...",
        "Accepts model bundles from registered sites and transfer requests from registered "
        "clients over ZeroMQ (CURVE encryption, ZAP allowlist: unregistered or revoked keys never "
        "reach the application). Writes DIR/serve.endpoint once it accepts. Stops cleanly on "
        "SIGINT/SIGTERM (running work finishes; a second signal aborts it). Transfer workers "
        "(`coordinator worker`, keys of role worker) take the transfers while any is connected; "
        "without one, the coordinator's own threads run them.");
    command.add_string("--store", "DIR", "coordinator store (coordinator init)", &store, true)
        .add_string("--bind", "ENDPOINT",
                    "where to listen; port 0 picks a free one (default "
                    "tcp://127.0.0.1:5555)",
                    &options.bind)
        .add_int("--workers", "N", "transfer worker threads (default from coordinator.json: 2)",
                 &options.workers, 1, 64)
        .add_int("--model-cache", "N", "loaded models kept in memory (default 4)",
                 &options.model_cache, 1, 256)
        .add_int("--transfer-queue", "N",
                 "transfers waiting beyond the workers before 'busy' "
                 "(default 8)",
                 &options.transfer_queue, 0, 1024)
        .add_int("--torch-threads", "T",
                 "LibTorch intra-op threads (default 1: measured faster "
                 "than 2 on two cores)",
                 &options.torch_threads, 1, 64)
        .add_int("--heartbeat-ms", "MS",
                 "heartbeat interval with transfer workers; a worker "
                 "silent for 3 is dropped and its job re-queued (default "
                 "1000)",
                 &heartbeat_ms, 50, 60000)
        .add_int("--transfer-batch", "B",
                 "windows of concurrent transfers stacked into one model "
                 "call (default from coordinator.json: 1, off; batches "
                 "hold at most --workers transfers)",
                 &options.transfer_batch, 1, 256)
        .add_double("--worker-recheck-share", "X",
                    "share of transfer workers' results run again on the coordinator and "
                    "compared byte for byte; a worker whose bytes differ is revoked (default 0.1)",
                    &options.worker_recheck_share, 0.0, 1.0)
        .add_int("--worker-grace-s", "S",
                 "seconds a job taken back from a worker that holds it past its deadline gets "
                 "on the coordinator (default 30)",
                 &worker_grace_s, int64_t{1}, int64_t{3600})
        .add_string_list("--no-workers-for-style", "S",
                         "never send a transfer from, to or through style S to a transfer worker "
                         "(repeatable; the coordinator's own threads run it)",
                         &options.no_workers_for_styles)
        .add_string_list("--no-workers-for-client", "NAME",
                         "never send client NAME's transfers to a transfer worker (repeatable)",
                         &options.no_workers_for_clients);
    return cli::run(
        "coordinator", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.store = store;
            options.heartbeat_interval = std::chrono::milliseconds(heartbeat_ms);
            options.worker_grace = std::chrono::seconds(worker_grace_s);
            util::install_stop_handlers();
            return run_serve(
                options, [] { return util::stop_requested(); },
                [](const std::string& endpoint) {
                    std::cout << "listening on " << endpoint << std::endl;
                });
        });
}

}  // namespace sb::coord

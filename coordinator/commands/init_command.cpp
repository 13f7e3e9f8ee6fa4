#include <iostream>

#include "common/util/cli.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/store.h"

namespace sb::coord {

int init_command(const std::vector<std::string>& args) {
    std::string store;
    StoreConfig config;
    cli::Command command("coordinator init --store DIR",
                         "Creates a coordinator store: the coordinator's keys (CURVE for transport, "
                         "Ed25519 for receipts), an empty allowlist and registry, the audit log "
                         "and coordinator.json. Give peers DIR/keys/coordinator.pub and read them "
                         "its fingerprint.");
    command
        .add_string("--store", "DIR", "directory of the store (created if missing)", &store,
                    /*required=*/true)
        .add_double(
            "--max-epsilon", "E",
            "refuse bundles whose DP epsilon exceeds E, or that have no DP (default: no limit)",
            &config.publish.max_epsilon, 1e-6, 1e6)
        .add_flag("--require-dp", "refuse bundles trained without DP-SGD",
                  &config.publish.require_dp);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(net::PublicIdentity identity, init_store(store, config));
        StorePaths paths{store};
        std::cout << "created coordinator store " << store << "\n"
                  << "public key for peers: " << paths.public_key().string() << "\n"
                  << "fingerprint: " << net::fingerprint(identity) << "\n"
                  << "next: `coordinator sites add --store " << store
                  << " --name NAME --pub SITE.pub`, then `coordinator serve --store " << store
                  << "`\n";
        return {};
    });
}

}  // namespace sb::coord

#include <iostream>

#include "common/util/cli.h"
#include "coordinator/commands.h"
#include "coordinator/store.h"

namespace sb::coord {

int init_command(const std::vector<std::string>& args) {
    std::string store;
    cli::Command command("coordinator init --store DIR",
                         "Creates a coordinator store: the coordinator's keys (CURVE for transport, "
                         "Ed25519 for receipts), an empty allowlist and registry, the audit log "
                         "and coordinator.json. Give peers DIR/keys/coordinator.pub and read them "
                         "its fingerprint.");
    command.add_string("--store", "DIR", "directory of the store (created if missing)", &store,
                       /*required=*/true);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        SB_ASSIGN_OR_RETURN(net::PublicIdentity identity, init_store(store));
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

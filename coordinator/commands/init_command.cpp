#include <iostream>

#include "common/util/cli.h"
#include "coordinator/commands/commands.h"
#include "coordinator/store/store.h"

namespace sb::coord {

Result<InitReport> run_init(const InitOptions& options) {
    SB_ASSIGN_OR_RETURN(net::PublicIdentity identity, init_store(options.store, options.config));
    return InitReport{options.store, StorePaths{options.store}.public_key(),
                      net::fingerprint(identity)};
}

void print(const InitReport& report, std::ostream& out) {
    const std::string store = report.store.string();
    out << "created coordinator store " << store << "\n"
        << "public key for peers: " << report.public_key.string() << "\n"
        << "fingerprint: " << report.fingerprint << "\n"
        << "next: `coordinator sites add --store " << store
        << " --name NAME --pub SITE.pub`, then `coordinator serve --store " << store << "`\n";
}

int init_command(const std::vector<std::string>& args) {
    std::string store, base_sites;
    InitOptions options;
    cli::Command command(
        "coordinator init --store DIR",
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
            &options.config.publish.max_epsilon, 1e-6, 1e6)
        .add_flag("--require-dp", "refuse bundles trained without DP-SGD",
                  &options.config.publish.require_dp)
        .add_flag("--require-audit",
                  "refuse bundles without a passing signed audit summary (publish --audit)",
                  &options.config.publish.require_audit)
        .add_string("--base-sites", "A,B,...",
                    "sites whose base models (public data, no DP record) are accepted under "
                    "--require-dp, --max-epsilon or --require-audit",
                    &base_sites);
    return cli::run("coordinator", command, args, nullptr, [&]() -> Status {
        options.store = store;
        for (size_t begin = 0; begin < base_sites.size();) {
            size_t end = base_sites.find(',', begin);
            if (end == std::string::npos) end = base_sites.size();
            if (end > begin)
                options.config.publish.base_sites.push_back(base_sites.substr(begin, end - begin));
            begin = end + 1;
        }
        SB_ASSIGN_OR_RETURN(InitReport report, run_init(options));
        print(report);
        return {};
    });
}

}  // namespace sb::coord

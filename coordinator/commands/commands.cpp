#include "coordinator/commands/commands.h"

#include "common/util/cli.h"
#include "common/util/log.h"

namespace sb::coord {

int main(int argc, char** argv) {
    util::init_logging();
    std::vector<cli::Subcommand> subcommands = {
        {"init", "create a coordinator store (keys, allowlist, registry, audit log)", init_command},
        {"sites add", "register a site or client key", sites_add_command},
        {"sites list", "list registered sites and clients", sites_list_command},
        {"sites revoke", "revoke a site or client", sites_revoke_command},
        {"styles assign", "give a style to a site", styles_assign_command},
        {"models", "list the registry: styles, versions, sites, digests", models_command},
        {"models withdraw", "withdraw a model version (listings, transfers)",
         models_withdraw_command},
        {"audit verify", "check the audit log's hash chain", audit_verify_command},
        {"audit report", "summarise what crossed the boundary", audit_report_command},
        {"audit head", "save a running coordinator's signed audit head", audit_head_command},
        {"audit repair", "repair a torn last audit record, recording the repair",
         audit_repair_command},
        {"serve", "accept bundles and transfer requests (CURVE + allowlist)", serve_command},
        {"transfer", "transfer a BVH motion from one style to another", transfer_command},
        {"worker", "run transfers for a coordinator (Majordomo worker)", worker_command},
    };
    return cli::dispatch("coordinator",
                         "Stores verified style models and transfers motions between styles; "
                         "never receives raw motion.",
                         argc, argv, subcommands);
}

}  // namespace sb::coord

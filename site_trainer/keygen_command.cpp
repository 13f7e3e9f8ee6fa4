#include "site_trainer/keygen_command.h"

#include <iostream>

#include "common/net/identity.h"
#include "common/util/cli.h"
#include "site_trainer/commands.h"

namespace sb::site {

Status KeygenOptions::validate() const {
    if (name.empty() || name.find('/') != std::string::npos || name[0] == '.') {
        return Status::invalid_argument("--name must be a plain file name stem");
    }
    return {};
}

Result<KeygenReport> run_keygen(const KeygenOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::generate_identity());
    SB_RETURN_IF_ERROR(net::write_identity(options.out, options.name, identity));
    return KeygenReport{options.out / (options.name + ".key"),
                        options.out / (options.name + ".pub"),
                        net::fingerprint(identity.public_identity)};
}

void print(const KeygenReport& report, std::ostream& out) {
    out << "secret key: " << report.secret_key.string() << " (mode 0600; keep it on this machine)\n"
        << "public key: " << report.public_key.string() << "\n"
        << "fingerprint: " << report.fingerprint << "\n";
}

int keygen_command(const std::vector<std::string>& args) {
    std::string out;
    KeygenOptions options;
    cli::Command command(
        "site_trainer keygen --out DIR [--name STEM]",
        "Creates this site's identity: DIR/site.key (mode 0600: the Ed25519 key that signs "
        "bundles and the CURVE key that authenticates the connection) and DIR/site.pub (give it to "
        "the coordinator's operator). Read the printed fingerprint to the operator out of band; "
        "`coordinator sites add` prints the same one. Never overwrites a key.");
    command
        .add_string("--out", "DIR", "directory for the key files (created if missing)", &out, true)
        .add_string("--name", "STEM", "file name stem, default 'site' (site.key, site.pub)",
                    &options.name);
    return cli::run(
        "site_trainer", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            options.out = out;
            SB_ASSIGN_OR_RETURN(KeygenReport report, run_keygen(options));
            print(report);
            return {};
        });
}

}  // namespace sb::site

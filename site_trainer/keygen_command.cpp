#include <iostream>

#include "common/net/identity.h"
#include "common/util/cli.h"
#include "site_trainer/commands.h"

namespace sb::site {

int keygen_command(const std::vector<std::string>& args) {
    std::string out;
    std::string name = "site";
    cli::Command command(
        "site_trainer keygen --out DIR [--name STEM]",
        "Creates this site's identity: DIR/site.key (mode 0600: the Ed25519 key that signs "
        "bundles and the CURVE key that authenticates the connection) and DIR/site.pub (give it to "
        "the coordinator's operator). Read the printed fingerprint to the operator out of band; "
        "`coordinator sites add` prints the same one. Never overwrites a key.");
    command
        .add_string("--out", "DIR", "directory for the key files (created if missing)", &out, true)
        .add_string("--name", "STEM", "file name stem, default 'site' (site.key, site.pub)", &name);
    return cli::run(
        "site_trainer", command, args,
        [&]() -> Status {
            if (name.empty() || name.find('/') != std::string::npos || name[0] == '.') {
                return Status::invalid_argument("--name must be a plain file name stem");
            }
            return {};
        },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::generate_identity());
            SB_RETURN_IF_ERROR(net::write_identity(out, name, identity));
            std::filesystem::path dir(out);
            std::cout << "secret key: " << (dir / (name + ".key")).string()
                      << " (mode 0600; keep it on this machine)\n"
                      << "public key: " << (dir / (name + ".pub")).string() << "\n"
                      << "fingerprint: " << net::fingerprint(identity.public_identity) << "\n";
            return {};
        });
}

}  // namespace sb::site

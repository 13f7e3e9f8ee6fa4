#include "coordinator/client/remote_audit.h"

#include "common/net/identity.h"
#include "common/net/statements.h"
#include "common/net/transport.h"

namespace sb::coord {

Result<net::AuditHead> fetch_audit_head(const AuditHeadOptions& options) {
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::read_secret_identity(options.key));
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                        net::read_public_identity(options.coordinator_key));
    net::ClientOptions client_options;
    client_options.endpoint = options.endpoint;
    client_options.identity = identity;
    client_options.coordinator_curve_public = coordinator.curve_public;
    client_options.connect_timeout = options.timeout;
    net::Client client(client_options);
    SB_ASSIGN_OR_RETURN(net::ClientReply reply,
                        client.call(net::AuditHeadRequest{}, {}, options.timeout, /*resend=*/true));
    auto* answer = std::get_if<net::AuditHeadReply>(&reply.body);
    if (answer == nullptr) {
        return Status::invalid_argument("coordinator answered audit-head with " +
                                        std::string(net::reply_kind(reply.body)));
    }
    const net::AuditHead& head = answer->head;
    if (head.coordinator_key != net::signing_key_hex(coordinator.signing_key) ||
        !net::audit_head_signature_valid(head, coordinator.signing_key)) {
        return Status::corrupt(
            "the coordinator's audit head is not signed by the key in "
            "--coordinator-key; nothing was saved (check the key file)");
    }
    return head;
}

}  // namespace sb::coord

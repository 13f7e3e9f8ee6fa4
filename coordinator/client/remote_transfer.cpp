#include "coordinator/client/remote_transfer.h"

#include "common/net/identity.h"
#include "common/net/statements.h"
#include "common/net/transport.h"

namespace sb::coord {

Result<RemoteTransferResult> remote_transfer(const RemoteTransferOptions& options,
                                             std::string_view bvh) {
    if (bvh.size() > net::kMaxPayloadBytes) {
        return Status::invalid_argument("the motion is " + std::to_string(bvh.size()) +
                                        " bytes; a remote transfer takes at most " +
                                        std::to_string(net::kMaxPayloadBytes) +
                                        " (split it, or transfer locally with --store)");
    }
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::read_secret_identity(options.key));
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                        net::read_public_identity(options.coordinator_key));
    net::ClientOptions client_options;
    client_options.endpoint = options.endpoint;
    client_options.identity = identity;
    client_options.coordinator_curve_public = coordinator.curve_public;
    client_options.connect_timeout = options.connect_timeout;
    net::Client client(client_options);
    SB_ASSIGN_OR_RETURN(net::PongReply pong, client.ping());
    if (pong.role != "client") {
        return Status::permission_denied("the coordinator knows this key as " + pong.role + " '" +
                                         pong.peer +
                                         "'; transfers need a key registered with "
                                         "--role client");
    }
    net::TransferRequest request = options.request;
    request.want_receipt = true;
    SB_ASSIGN_OR_RETURN(net::ClientReply reply,
                        client.call(request, bvh, options.timeout, /*resend=*/false));
    auto* result = std::get_if<net::TransferReply>(&reply.body);
    if (result == nullptr) {
        return Status::invalid_argument("coordinator answered transfer with " +
                                        std::string(net::reply_kind(reply.body)));
    }
    if (!result->receipt) {
        return Status::corrupt(
            "the coordinator's transfer result carries no receipt; the output "
            "was not written (is the coordinator older than this client?)");
    }
    SB_RETURN_IF_ERROR(net::check_transfer_receipt(*result->receipt, coordinator.signing_key, bvh,
                                                   reply.payload, request, pong.peer));
    return RemoteTransferResult{std::move(reply.payload), result->from_version, result->to_version,
                                result->audit_seq, std::move(*result->receipt)};
}

}  // namespace sb::coord

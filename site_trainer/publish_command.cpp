#include "site_trainer/publish_command.h"

#include <chrono>
#include <iostream>

#include "common/bundle/bundle_check.h"
#include "common/net/identity.h"
#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/net/uploader.h"
#include "common/util/cli.h"
#include "common/util/clock.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "common/util/progress.h"
#include "site_trainer/audit.h"
#include "site_trainer/commands.h"

namespace sb::site {

namespace {}  // namespace

Status PublishOptions::validate() const {
    if (coordinator.rfind("tcp://", 0) != 0) {
        return Status::invalid_argument("--coordinator must be tcp://HOST:PORT, got '" +
                                        coordinator + "'");
    }
    return {};
}

Result<PublishReport> run_publish(const PublishOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::read_secret_identity(options.key));
    SB_ASSIGN_OR_RETURN(net::PublicIdentity coordinator,
                        net::read_public_identity(options.coordinator_key));
    std::filesystem::path dir(options.model_dir);
    SB_ASSIGN_OR_RETURN(std::string manifest, util::read_file(dir / bundle::kManifestFile,
                                                              bundle::kMaxBundleManifestBytes));
    SB_ASSIGN_OR_RETURN(std::string weights, util::read_file(dir / bundle::kWeightsFile,
                                                             bundle::kMaxBundleWeightsBytes));
    if (!options.audit.empty()) {
        SB_ASSIGN_OR_RETURN(std::string summary,
                            util::read_file(options.audit, kMaxAuditSummaryBytes));
        auto attached = attach_audit_summary(manifest, summary);
        if (!attached.ok()) return attached.status().with_prefix("--audit " + options.audit);
        manifest = std::move(*attached);
    }

    net::ClientOptions client_options;
    client_options.endpoint = options.coordinator;
    client_options.identity = identity;
    client_options.coordinator_curve_public = coordinator.curve_public;
    net::Client client(client_options);
    // The coordinator says which name it knows this key by; the manifest carries it.
    SB_ASSIGN_OR_RETURN(net::PongReply pong, client.ping());
    if (pong.role != "site") {
        return Status::permission_denied("the coordinator knows this key as " + pong.role + " '" +
                                         pong.peer +
                                         "'; publishing needs a key registered with "
                                         "--role site");
    }
    SB_ASSIGN_OR_RETURN(bundle::SignedBundle bundle,
                        bundle::sign_bundle(manifest, std::move(weights), identity.signing_secret,
                                            identity.public_identity.signing_key, pong.peer,
                                            util::unix_ms(util::Clock::real().wall_now())));
    const uint64_t total = bundle.manifest.size() + bundle.signature.size() + bundle.weights.size();
    util::ProgressMeter meter("publish " + bundle.style, static_cast<int64_t>(total), "bytes");
    net::UploadOptions upload;
    upload.request_timeout = std::chrono::seconds(options.timeout_s);
    upload.progress = [&](uint64_t received, uint64_t) {
        meter.update(static_cast<int64_t>(received));
    };
    SB_ASSIGN_OR_RETURN(net::UploadResult result,
                        net::upload_bundle(client, bundle.style, bundle.manifest, bundle.signature,
                                           bundle.weights, coordinator.signing_key, upload));
    return PublishReport{result.receipt, total, result.resumed_from, meter.elapsed_seconds()};
}

void print(const PublishReport& report, bool json, std::ostream& out) {
    const net::ReceiptReply& r = report.receipt;
    if (json) {
        json::Object o = net::publish_receipt_to_json(r);
        o["bytes"] = static_cast<int64_t>(report.bytes);
        o["resumed_from"] = static_cast<int64_t>(report.resumed_from);
        o["seconds"] = report.seconds;
        out << json::dump_pretty(o);
        return;
    }
    out << "published " << r.style << " version " << r.version << " as '" << r.site << "' ("
        << report.bytes << " bytes in " << report.seconds << " s"
        << (report.resumed_from > 0 ? ", resumed at byte " + std::to_string(report.resumed_from)
                                    : std::string())
        << ")\n"
        << "receipt: audit record " << r.audit_seq << ", hash " << r.audit_hash << "\n"
        << "         signed by the coordinator: " << r.signature << "\n"
        << "check it later with `coordinator audit verify --expect " << r.audit_seq << ":"
        << r.audit_hash << "`\n";
}

int publish_command(const std::vector<std::string>& args) {
    PublishOptions options;
    bool json = false;
    cli::Command command(
        "site_trainer publish --model MODEL_DIR --key DIR/site.key --coordinator tcp://HOST:PORT "
        "--coordinator-key FILE [--audit FILE] [--timeout S] [--json]",
        "Signs the model's bundle (manifest.json with this site's name and the time, manifest.sig, "
        "weights.safetensors) and uploads it in resumable chunks. Nothing else leaves the site. "
        "--audit attaches a passed `site_trainer audit --out` summary of these weights to the "
        "manifest, so it is signed with it. "
        "Prints the coordinator's signed receipt: keep its audit record number and hash.");
    command
        .add_string("--model", "MODEL_DIR", "model directory written by `site_trainer train`",
                    &options.model_dir, true)
        .add_string("--key", "FILE", "this site's secret key (site_trainer keygen)", &options.key,
                    true)
        .add_string("--coordinator", "ENDPOINT", "the coordinator, tcp://HOST:PORT",
                    &options.coordinator, true)
        .add_string("--coordinator-key", "FILE", "the coordinator's public key (coordinator.pub)",
                    &options.coordinator_key, true)
        .add_string("--audit", "FILE",
                    "attach this audit summary (site_trainer audit --out) to the signed manifest",
                    &options.audit)
        .add_int("--timeout", "S", "seconds to wait per request, reconnects included (default 60)",
                 &options.timeout_s, 1, 3600)
        .add_flag("--json", "print the receipt as JSON", &json);
    return cli::run(
        "site_trainer", command, args, [&]() { return options.validate(); },
        [&]() -> Status {
            SB_ASSIGN_OR_RETURN(PublishReport report, run_publish(options));
            print(report, json);
            return {};
        });
}

}  // namespace sb::site

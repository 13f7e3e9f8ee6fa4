#include "coordinator/server/publish_commit.h"

#include <spdlog/spdlog.h>

#include <vector>

#include "common/audit/audit_log.h"
#include "common/util/digest.h"
#include "coordinator/store/publication.h"

namespace sb::coord {

PublishCommitter::PublishCommitter(UploadArea& uploads, ReloadingFile<SiteList>& sites,
                                   RegistryIndex& index, Registry& registry, AuditRecorder& audit,
                                   const net::SecretIdentity& identity,
                                   BundleValidator validate_bundle,
                                   std::chrono::seconds max_clock_skew, const ServerLimits& limits,
                                   const util::Clock& clock)
    : uploads_(uploads),
      sites_(sites),
      index_(index),
      registry_(registry),
      audit_(audit),
      identity_(identity),
      validate_bundle_(std::move(validate_bundle)),
      max_clock_skew_(max_clock_skew),
      limits_(limits),
      clock_(clock) {}

Outgoing PublishCommitter::commit(const CommitJob& job) {
    json::Object detail;
    detail["upload"] = job.upload;
    auto refuse = [&](const Status& why) {
        (void)audit_.record(job.peer, "publish-commit", job.message_bytes, job.message_sha256,
                            "refused", why.message(), detail);
        return Outgoing{job.routing_id, error_frames(job.request_id, why)};
    };
    Result<StagedBundle> staged = uploads_.finish(job.peer, job.upload);
    if (!staged.ok()) return refuse(staged.status());
    // Nothing a site sends is kept unless it is accepted.
    auto discard_and_refuse = [&](const Status& why) {
        uploads_.discard(job.upload);
        return refuse(why);
    };
    detail["style"] = staged->plan.declared.style;
    Result<SiteList> list = sites_.get();
    if (!list.ok()) return discard_and_refuse(Status::internal("allowlist unreadable"));
    const SiteEntry* me = list->find_name(job.peer);
    if (me == nullptr || me->revoked) {
        return discard_and_refuse(Status::permission_denied("'" + job.peer + "' is revoked"));
    }
    // The quotas again: the limits may have changed since the upload began.
    if (Status quota = check_site_quota(job.peer, index_.site_usage(job.peer),
                                        staged->plan.declared.weights_bytes, limits_);
        !quota.ok()) {
        return discard_and_refuse(quota);
    }
    Result<BundleFacts> facts =
        validate_bundle_(staged->bundle_dir, job.peer, me->keys.signing_key);
    if (!facts.ok()) return discard_and_refuse(facts.status());
    detail["style"] = facts->style;
    detail["manifest_sha256"] = facts->manifest_sha256;
    detail["weights_sha256"] = facts->weights_sha256;
    detail["published_at"] = facts->published_at;
    detail["dp_epsilon"] = facts->privacy.empty() ? std::string("none") : facts->privacy;
    detail["audit"] = facts->audit.empty() ? std::string("none") : facts->audit;
    if (facts->kind != "style") {
        detail["kind"] = facts->kind;
        detail["base_sha256"] = facts->base_sha256;
        if (!facts->base.empty()) detail["base"] = facts->base;
    }
    PublicationCandidate candidate{
        job.peer,           staged->plan.declared.style, facts->style,
        facts->site,        facts->manifest_sha256,      facts->weights_sha256,
        facts->published_at};
    std::vector<RegistryEntry> accepted;
    PublicationContext context = index_.publication_context(staged->plan.declared.style, accepted);
    context.now_ms = util::unix_ms(clock_.wall_now());
    context.max_clock_skew_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(max_clock_skew_).count();
    Result<PublicationDecision> decided = decide_publication(candidate, context);
    if (!decided.ok()) return discard_and_refuse(decided.status());

    RegistryEntry entry;
    entry.style = facts->style;
    entry.version = decided->version;
    entry.site = job.peer;
    entry.manifest_sha256 = facts->manifest_sha256;
    entry.weights_sha256 = facts->weights_sha256;
    entry.weights_bytes = facts->weights_bytes;
    entry.published_at = facts->published_at;
    entry.accepted_at = audit::utc_now();
    entry.upload = job.upload;
    entry.kind = facts->kind;
    entry.base = facts->base;
    entry.base_sha256 = facts->base_sha256;
    detail["version"] = entry.version;
    detail["site"] = job.peer;
    // The record precedes visibility: a version the log does not show never appears. A crash
    // (or a failed rename) after this line leaves a record without a model; its version number
    // stays used.
    Result<audit::Receipt> receipt = audit_.record(job.peer, "publish-commit", job.message_bytes,
                                                   job.message_sha256, "accepted", "", detail);
    if (!receipt.ok()) {
        uploads_.discard(job.upload);
        return Outgoing{job.routing_id, error_frames(job.request_id, AuditRecorder::unavailable())};
    }
    index_.reserve_version(entry.style, entry.version);
    Result<RegistryEntry> published = registry_.publish(entry, staged->bundle_dir);
    if (!published.ok()) {
        spdlog::error("registry: {}", published.status().message());
        uploads_.discard(job.upload);
        (void)audit_.record(job.peer, "publish-commit", job.message_bytes, job.message_sha256,
                            "failed", "the accepted bundle could not be stored", detail);
        return Outgoing{
            job.routing_id,
            error_frames(job.request_id, Status::internal("cannot store the bundle: " +
                                                          published.status().message()))};
    }
    uploads_.discard(job.upload);
    index_.add(*published);
    net::ReceiptReply reply{published->style,
                            published->version,
                            job.peer,
                            published->manifest_sha256,
                            published->weights_sha256,
                            receipt->seq,
                            receipt->hash,
                            published->accepted_at,
                            ""};
    Result<bundle::Ed25519Signature> signature =
        bundle::ed25519_sign(identity_.signing_secret, net::receipt_signed_bytes(reply));
    if (signature.ok()) reply.signature = util::to_hex(*signature);
    spdlog::info("accepted {}/{} from {} (audit record {})", published->style, published->version,
                 job.peer, reply.audit_seq);
    return Outgoing{job.routing_id, reply_frames(job.request_id, reply)};
}

}  // namespace sb::coord

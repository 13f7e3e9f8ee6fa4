#include "coordinator/store/publication.h"

#include <algorithm>

#include "common/net/protocol.h"

namespace sb::coord {

std::optional<std::pair<std::string, std::string>> style_owner(
    const std::string& style, const std::vector<RegistryEntry>& registry,
    const std::optional<std::string>& assigned_owner) {
    if (assigned_owner)
        return std::make_pair(*assigned_owner, std::string("assigned by the operator"));
    const RegistryEntry* first = nullptr;
    for (const RegistryEntry& e : registry) {
        if (e.style == style && (first == nullptr || e.version < first->version)) first = &e;
    }
    if (first == nullptr) return std::nullopt;
    return std::make_pair(first->site, std::string("first published by it"));
}

Result<PublicationDecision> decide_publication(const PublicationCandidate& c,
                                               const PublicationContext& context) {
    static const std::vector<RegistryEntry> kEmpty;
    const std::vector<RegistryEntry>& registry = context.registry ? *context.registry : kEmpty;
    if (c.style != c.declared_style) {
        return Status::invalid_argument("the manifest's style " + net::quote_untrusted(c.style) +
                                        " is not the style '" + c.declared_style +
                                        "' declared in publish-begin");
    }
    if (c.manifest_site != c.sender) {
        return Status::permission_denied("the manifest names site " +
                                         net::quote_untrusted(c.manifest_site) +
                                         " but the sender is '" + c.sender + "'");
    }
    auto owner = style_owner(c.style, registry, context.assigned_owner);
    if (owner && owner->first != c.sender) {
        return Status::permission_denied("style '" + c.style + "' belongs to site '" +
                                         owner->first + "' (" + owner->second +
                                         "); a site may only publish its own styles");
    }
    int64_t last_published = -1;
    for (const RegistryEntry& e : registry) {
        if (e.manifest_sha256 == c.manifest_sha256 || e.weights_sha256 == c.weights_sha256) {
            return Status::permission_denied("replayed bundle: identical to " + e.style + "/" +
                                             std::to_string(e.version) +
                                             " already in the registry");
        }
        if (e.site == c.sender) last_published = std::max(last_published, e.published_at);
    }
    if (c.published_at <= last_published) {
        return Status::permission_denied(
            "stale bundle: signed at " + std::to_string(c.published_at) +
            " ms, not after this site's last accepted publication (" +
            std::to_string(last_published) + " ms): a replay of an old bundle?");
    }
    if (c.published_at > context.now_ms + context.max_clock_skew_ms) {
        return Status::invalid_argument(
            "bundle signed " + std::to_string((c.published_at - context.now_ms) / 1000) +
            " s in the future: the site's clock is wrong (fix it and publish again)");
    }
    int64_t last = context.last_version;
    for (const RegistryEntry& e : registry) {
        if (e.style == c.style) last = std::max(last, e.version);
    }
    return PublicationDecision{last + 1};
}

}  // namespace sb::coord

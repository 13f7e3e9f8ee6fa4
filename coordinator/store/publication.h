#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "common/util/status.h"
#include "coordinator/store/registry.h"

// The publication rules of the coordinator, as pure functions of what the registry holds: no
// sockets, files or clocks, so tests call them directly and the server (its registry thread)
// applies exactly these.
namespace sb::coord {

// A validated bundle a site asks to publish (the facts come from its signed manifest).
struct PublicationCandidate {
    std::string sender;          // the ZAP identity of the connection
    std::string declared_style;  // what publish-begin declared
    std::string style;           // the signed manifest's style
    std::string manifest_site;   // the signed manifest's site
    std::string manifest_sha256;
    std::string weights_sha256;
    int64_t published_at = 0;  // ms since the epoch, signed by the site
};

struct PublicationContext {
    const std::vector<RegistryEntry>* registry = nullptr;  // every version ever accepted
                                                           // (withdrawn ones included)
    std::optional<std::string> assigned_owner;  // the operator's assignment of the style, if any
    int64_t now_ms = 0;                         // the coordinator's clock
    int64_t max_clock_skew_ms = 600'000;        // how far in the future a signature may be
    int64_t last_version = 0;  // highest version of the style ever recorded (registry or audit)
};

// What the rules decide for an accepted candidate.
struct PublicationDecision {
    int64_t version = 0;  // the version it becomes: last_version + 1, never a reused number
};

// Checks, in this order, and refuses with the first that fails:
//  - the manifest's style is the one declared in publish-begin (kInvalidArgument);
//  - the manifest names the sender as its site (kPermissionDenied);
//  - ownership: the style is assigned to the sender, or not assigned and either new or first
//    published by the sender (kPermissionDenied);
//  - replay: no accepted version has the same manifest or weights digest (kPermissionDenied);
//  - stale: signed after the sender's last accepted publication (kPermissionDenied);
//  - clock: signed at most max_clock_skew_ms after now_ms (kInvalidArgument).
Result<PublicationDecision> decide_publication(const PublicationCandidate& candidate,
                                               const PublicationContext& context);

// The owner of `style` and why ("assigned by the operator", "first published by it"), or nothing
// when the style is free.
std::optional<std::pair<std::string, std::string>> style_owner(
    const std::string& style, const std::vector<RegistryEntry>& registry,
    const std::optional<std::string>& assigned_owner);

}  // namespace sb::coord

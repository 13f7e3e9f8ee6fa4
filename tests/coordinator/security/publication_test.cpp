// The publication rules (coordinator/publication.h) without sockets: ownership, replay, stale
// and future signatures, and version numbers that are never given twice.
#include "coordinator/store/publication.h"

#include <catch2/catch.hpp>

using namespace sb;

namespace {

coord::RegistryEntry accepted(const std::string& style, int64_t version, const std::string& site,
                              const std::string& digest, int64_t published_at) {
    coord::RegistryEntry e;
    e.style = style;
    e.version = version;
    e.site = site;
    e.manifest_sha256 = std::string(64, digest[0]);
    e.weights_sha256 = std::string(64, digest[1]);
    e.published_at = published_at;
    return e;
}

coord::PublicationCandidate candidate(const std::string& site, const std::string& style,
                                      const std::string& digest, int64_t published_at) {
    return coord::PublicationCandidate{
        site,        style, style, site, std::string(64, digest[0]), std::string(64, digest[1]),
        published_at};
}

}  // namespace

TEST_CASE("publication: a new style is claimed by its first publisher as version 1",
          "[coordinator][publication]") {
    std::vector<coord::RegistryEntry> registry;
    coord::PublicationContext context{&registry, std::nullopt, 10'000, 600'000, 0};
    auto decided = coord::decide_publication(candidate("clinic-a", "stomp", "ab", 5'000), context);
    REQUIRE(decided.ok());
    CHECK(decided->version == 1);
}

TEST_CASE("publication: the next version follows the registry and every recorded number",
          "[coordinator][publication]") {
    std::vector<coord::RegistryEntry> registry = {accepted("stomp", 1, "clinic-a", "ab", 1'000),
                                                  accepted("stomp", 2, "clinic-a", "cd", 2'000),
                                                  accepted("walk", 7, "clinic-a", "ef", 3'000)};
    coord::PublicationContext context{&registry, std::nullopt, 10'000, 600'000, 0};
    auto next = coord::decide_publication(candidate("clinic-a", "stomp", "gh", 4'000), context);
    REQUIRE(next.ok());
    CHECK(next->version == 3);
    // Version 5 was recorded (then withdrawn, or its rename failed): 3..5 are never given again.
    context.last_version = 5;
    next = coord::decide_publication(candidate("clinic-a", "stomp", "gh", 4'000), context);
    REQUIRE(next.ok());
    CHECK(next->version == 6);
}

TEST_CASE("publication: ownership, replay, stale and future bundles are refused with the reason",
          "[coordinator][publication][fault]") {
    std::vector<coord::RegistryEntry> registry = {accepted("stomp", 1, "clinic-a", "ab", 1'000),
                                                  accepted("march", 1, "clinic-b", "cd", 2'000)};
    coord::PublicationContext context{&registry, std::nullopt, 10'000, 600'000, 0};
    auto refused = [&](const coord::PublicationCandidate& c, StatusCode code,
                       const std::string& reason) {
        auto decided = coord::decide_publication(c, context);
        REQUIRE_FALSE(decided.ok());
        CHECK(decided.status().code() == code);
        CHECK_THAT(decided.status().message(), Catch::Contains(reason));
    };
    refused(candidate("clinic-b", "stomp", "xy", 5'000), StatusCode::kPermissionDenied,
            "belongs to site 'clinic-a' (first published by it)");
    refused(candidate("clinic-a", "stomp", "ay", 5'000), StatusCode::kPermissionDenied,
            "replayed bundle: identical to stomp/1");
    refused(candidate("clinic-a", "stomp", "xd", 5'000), StatusCode::kPermissionDenied,
            "replayed bundle: identical to march/1");
    refused(candidate("clinic-a", "stomp", "xy", 1'000), StatusCode::kPermissionDenied,
            "stale bundle");
    refused(candidate("clinic-a", "stomp", "xy", 10'000 + 600'001), StatusCode::kInvalidArgument,
            "in the future");

    auto other_site = candidate("clinic-a", "stomp", "xy", 5'000);
    other_site.manifest_site = "clinic-b";
    refused(other_site, StatusCode::kPermissionDenied, "the manifest names site \"clinic-b\"");
    auto other_style = candidate("clinic-a", "stomp", "xy", 5'000);
    other_style.declared_style = "march";
    refused(other_style, StatusCode::kInvalidArgument, "declared in publish-begin");

    // The operator's assignment overrides the first publisher.
    context.assigned_owner = "clinic-b";
    refused(candidate("clinic-a", "stomp", "xy", 5'000), StatusCode::kPermissionDenied,
            "belongs to site 'clinic-b' (assigned by the operator)");
    auto assigned = coord::decide_publication(candidate("clinic-b", "stomp", "xy", 5'000), context);
    REQUIRE(assigned.ok());
    CHECK(assigned->version == 2);
    // Up to the skew limit is accepted.
    context.assigned_owner.reset();
    CHECK(coord::decide_publication(candidate("clinic-a", "stomp", "xy", 10'000 + 600'000), context)
              .ok());
}

// Publishing through a real coordinator on 127.0.0.1: what is accepted, every way a bundle is
// refused (with the reason in the reply and in the audit log, nothing stored), and resuming an
// upload across a coordinator restart.
#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/audit/audit_log.h"
#include "common/bundle/bundle_check.h"
#include "common/net/uploader.h"
#include "common/util/clock.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "coordinator/server/bundle_validation.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/sites.h"
#include "coordinator/store/store.h"
#include "tests/common/bundle/bundle_fixtures.h"
#include "tests/coordinator/federation/server_fixture.h"
#include "tests/coordinator/federation/signed_bundles.h"

using namespace sb;
using namespace std::chrono_literals;

namespace {

// Re-signs a changed manifest with the peer's key (a site crafting a bundle by hand).
void resign(test::SignedBundle& b, const test::Peer& peer) {
    auto signature = bundle::ed25519_sign(peer.identity.signing_secret, b.manifest);
    REQUIRE(signature.ok());
    b.signature.assign(reinterpret_cast<const char*>(signature->data()), 64);
}

// Changes the manifest's fields and re-signs.
void edit_manifest(test::SignedBundle& b, const test::Peer& peer,
                   const std::function<void(model::Manifest&)>& edit) {
    auto manifest = model::parse_manifest(b.manifest);
    REQUIRE(manifest.ok());
    edit(*manifest);
    b.manifest = model::serialize_manifest(*manifest);
    resign(b, peer);
}

std::vector<audit::Record> records(const test::ServerFixture& server) {
    auto report = audit::verify_log(coord::StorePaths{server.store()}.audit_log(), true);
    REQUIRE(report.ok());
    REQUIRE(report->ok);
    return report->parsed;
}

// The last record of `kind`.
audit::Record last_of(const test::ServerFixture& server, const std::string& kind) {
    auto all = records(server);
    for (auto it = all.rbegin(); it != all.rend(); ++it) {
        if (it->entry.kind == kind) return *it;
    }
    FAIL("no audit record of kind " << kind);
    return {};
}

size_t model_count(const test::ServerFixture& server) {
    auto entries = coord::Registry(coord::StorePaths{server.store()}.models()).scan();
    REQUIRE(entries.ok());
    return entries->size();
}

bool no_uploads_left(const test::ServerFixture& server) {
    return std::filesystem::is_empty(coord::StorePaths{server.store()}.uploads());
}

// The refusal every fault case must produce: a reason in the reply and the same reason in the
// audit record of the refused message, nothing stored.
void require_refused(test::ServerFixture& server, const Result<net::UploadResult>& result,
                     const std::string& kind, const std::string& reason, size_t models_before) {
    REQUIRE_FALSE(result.ok());
    CHECK_THAT(result.status().message(), Catch::Contains(reason));
    auto record = last_of(server, kind);
    CHECK(record.entry.decision == "refused");
    CHECK_THAT(record.entry.reason, Catch::Contains(reason));
    CHECK(model_count(server) == models_before);
    CHECK(no_uploads_left(server));
}

}  // namespace

TEST_CASE("publish: a site's bundle is stored as the next version with a signed receipt",
          "[coordinator][federation][publish]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());

    auto first =
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1));
    REQUIRE(first.ok());
    CHECK(first->receipt.style == "stomp");
    CHECK(first->receipt.version == 1);
    CHECK(first->receipt.site == "clinic-a");
    CHECK(net::receipt_signature_valid(first->receipt, server.coordinator_key().signing_key));

    auto second =
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 2));
    REQUIRE(second.ok());
    CHECK(second->receipt.version == 2);

    // The receipt names the commit record.
    auto all = records(server);
    const auto& commit = all[static_cast<size_t>(second->receipt.audit_seq - 1)];
    CHECK(commit.hash == second->receipt.audit_hash);
    CHECK(commit.entry.kind == "publish-commit");
    CHECK(commit.entry.decision == "accepted");
    CHECK(commit.entry.detail.at("version").as_int() == 2);

    // The registry holds exactly what was signed, and listing shows it.
    auto dir2 = coord::StorePaths{server.store()}.models() / "stomp" / "2";
    auto weights = util::sha256_file_hex(dir2 / "weights.safetensors");
    REQUIRE(weights.ok());
    CHECK(*weights == second->receipt.weights_sha256);
    auto listed = server.client(site).call(net::ListModelsRequest{}, {}, 5s, true);
    REQUIRE(listed.ok());
    CHECK(std::get<net::ModelsReply>(listed->body).models.size() == 2);
    CHECK(no_uploads_left(server));
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: tampered bundles are refused with a reason, nothing stored",
          "[coordinator][federation][publish][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());
    const size_t before = model_count(server);

    SECTION("a flipped byte in the weights") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        b.weights[b.weights.size() / 3] ^= 0x04;
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "differs from the manifest's weights_sha256", before);
    }
    SECTION("a flipped byte in the manifest") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        b.manifest[b.manifest.size() / 2] ^= 0x01;
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "manifest.sig does not verify", before);
    }
    SECTION("a tensor added") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        auto manifest = model::parse_manifest(b.manifest);
        REQUIRE(manifest.ok());
        auto weights = test::random_weights(manifest->architecture, 2);
        weights["extra.hidden_data"] = torch::ones({128}, torch::kFloat32);
        b.weights = *bundle::serialize_tensors(weights);
        edit_manifest(b, site,
                      [&](model::Manifest& m) { m.weights_sha256 = util::sha256_hex(b.weights); });
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "unexpected tensor 'extra.hidden_data'", before);
    }
    SECTION("a tensor reshaped") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        auto manifest = model::parse_manifest(b.manifest);
        REQUIRE(manifest.ok());
        auto weights = test::random_weights(manifest->architecture, 2);
        auto& victim = weights.begin()->second;
        victim = torch::cat({victim.flatten(), torch::zeros({8})}).contiguous();
        b.weights = *bundle::serialize_tensors(weights);
        edit_manifest(b, site,
                      [&](model::Manifest& m) { m.weights_sha256 = util::sha256_hex(b.weights); });
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "has shape", before);
    }
    SECTION("a manifest with extra free-text payload") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        b.manifest.insert(b.manifest.find('{') + 1, "\n  \"comment\": \"gait of patient 0042\",");
        resign(b, site);
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit", "comment",
                        before);
    }
    SECTION("a manifest padded with whitespace") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        b.manifest += std::string(300, ' ');
        resign(b, site);
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "canonical", before);
    }
    SECTION("a manifest naming another site") {
        auto b = test::make_signed_bundle(dir, site, "stomp", 2);
        edit_manifest(b, site, [](model::Manifest& m) { m.site = "clinic-b"; });
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "names site 'clinic-b'", before);
    }
    SECTION("a style that differs from the declared one") {
        auto b = test::make_signed_bundle(dir, site, "other", 2);
        b.style = "stomp";
        require_refused(server, test::publish_bundle(server, site, b), "publish-commit",
                        "is not the style 'stomp' declared", before);
    }
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: a site cannot publish another site's style",
          "[coordinator][federation][publish][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto a = server.add_peer("clinic-a", coord::Role::kSite);
    auto b = server.add_peer("clinic-b", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    REQUIRE(test::publish_bundle(server, a, test::make_signed_bundle(dir, a, "stomp", 1)).ok());

    // First publisher owns the style.
    require_refused(server,
                    test::publish_bundle(server, b, test::make_signed_bundle(dir, b, "stomp", 2)),
                    "publish-begin", "belongs to site 'clinic-a' (first published by it)", 1);

    // An operator assignment wins over being first.
    coord::StorePaths paths{server.store()};
    auto styles = coord::read_style_assignments(paths.styles());
    REQUIRE(styles.ok());
    styles->assigned["limp"] = "clinic-b";
    REQUIRE(coord::write_style_assignments(paths.styles(), *styles).ok());
    require_refused(server,
                    test::publish_bundle(server, a, test::make_signed_bundle(dir, a, "limp", 3)),
                    "publish-begin", "belongs to site 'clinic-b' (assigned by the operator)", 1);
    auto assigned = test::publish_bundle(server, b, test::make_signed_bundle(dir, b, "limp", 4));
    REQUIRE(assigned.ok());
    CHECK(assigned->receipt.version == 1);
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: a replayed or old bundle is refused",
          "[coordinator][federation][publish][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    auto old_bundle = test::make_signed_bundle(dir, site, "stomp", 1);
    auto newer_bundle = test::make_signed_bundle(dir, site, "stomp", 2);
    REQUIRE(test::publish_bundle(server, site, old_bundle).ok());

    // The identical bundle again.
    require_refused(server, test::publish_bundle(server, site, old_bundle), "publish-commit",
                    "replayed bundle: identical to stomp/1", 1);

    REQUIRE(test::publish_bundle(server, site, newer_bundle).ok());
    // A bundle signed before the last accepted one (new weights, old time).
    auto stale = test::make_signed_bundle(dir, site, "stomp", 3);
    edit_manifest(stale, site, [&](model::Manifest& m) { m.published_at = 1600000000000; });
    require_refused(server, test::publish_bundle(server, site, stale), "publish-commit",
                    "stale bundle", 2);

    // A bundle "from the future" (a wrong clock) is refused rather than locking the site out.
    auto future = test::make_signed_bundle(dir, site, "stomp", 4);
    edit_manifest(future, site, [&](model::Manifest& m) { m.published_at = 4102444800000; });
    require_refused(server, test::publish_bundle(server, site, future), "publish-commit",
                    "in the future", 2);
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: a bundle's signing time is compared with the coordinator's clock",
          "[coordinator][federation][publish][fault]") {
    test::TempDir dir;
    // The coordinator's calendar at 2030-01-01, a bundle signed an hour later.
    const std::chrono::system_clock::time_point start(std::chrono::seconds(1893456000));
    util::ManualClock clock(start);
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start_options = [&clock](coord::ServerOptions& options) { options.clock = &clock; };
    server.start(coord::make_bundle_validator());
    auto bundle = test::make_signed_bundle(dir, site, "stomp", 1);
    edit_manifest(bundle, site, [&](model::Manifest& m) {
        m.published_at = util::unix_ms(start + std::chrono::hours(1));
    });
    auto early = test::publish_bundle(server, site, bundle);
    REQUIRE_FALSE(early.ok());
    CHECK_THAT(early.status().message(), Catch::Contains("in the future"));
    // Once the coordinator's clock has caught up, the same bundle is accepted.
    clock.advance(std::chrono::hours(1));
    auto caught_up = test::publish_bundle(server, site, bundle);
    INFO(caught_up.status().message());
    CHECK(caught_up.ok());
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: a revoked site's next publish is refused",
          "[coordinator][federation][publish][fault]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    REQUIRE(
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 1)).ok());
    REQUIRE(coord::revoke_site(coord::StorePaths{server.store()}.sites(), "clinic-a").ok());
    auto refused =
        test::publish_bundle(server, site, test::make_signed_bundle(dir, site, "stomp", 2));
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kPermissionDenied);
    CHECK(model_count(server) == 1);
    CHECK(no_uploads_left(server));
    REQUIRE(server.stop().ok());
}

TEST_CASE("publish: an upload resumes where the staged bytes end after a coordinator restart",
          "[coordinator][federation][publish]") {
    test::TempDir dir;
    test::ServerFixture server;
    auto site = server.add_peer("clinic-a", coord::Role::kSite);
    server.start(coord::make_bundle_validator());
    auto b = test::make_signed_bundle(dir, site, "stomp", 1);
    std::string stream = b.manifest + b.signature + b.weights;

    net::PublishBeginRequest begin;
    begin.style = b.style;
    begin.manifest_bytes = b.manifest.size();
    begin.weights_bytes = b.weights.size();
    begin.sha256 = util::sha256_hex(stream);
    const size_t chunk = 32 << 10;
    const size_t half = stream.size() / 2 / chunk * chunk;
    {
        auto client = server.client(site);
        auto started = client.call(begin, {}, 5s, true);
        REQUIRE(started.ok());
        auto upload = std::get<net::UploadReply>(started->body).upload;
        for (size_t offset = 0; offset < half; offset += chunk) {
            REQUIRE(client
                        .call(net::PublishChunkRequest{upload, offset},
                              std::string_view(stream).substr(offset, chunk), 5s, true)
                        .ok());
        }
    }
    REQUIRE(server.stop().ok());
    server.start(coord::make_bundle_validator());
    CHECK(model_count(server) == 0);

    std::vector<uint64_t> progress;
    auto resumed = test::publish_bundle(server, site, b, chunk, &progress);
    REQUIRE(resumed.ok());
    CHECK(resumed->resumed_from == half);
    // Progress starts at the resume point (a meter's rate counts only bytes sent now) and
    // rises chunk by chunk to the whole stream.
    REQUIRE(progress.size() == 1 + (stream.size() - half + chunk - 1) / chunk);
    CHECK(progress.front() == half);
    CHECK(progress.back() == stream.size());
    CHECK(resumed->receipt.version == 1);
    REQUIRE(server.stop().ok());
}

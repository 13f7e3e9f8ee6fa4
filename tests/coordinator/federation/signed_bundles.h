#pragma once

// Signed bundles of random models, as `site_trainer publish` makes them, and their upload to a
// test server: shared by the federation, security and privacy tests.

#include <catch2/catch.hpp>
#include <chrono>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/bundle/bundle_check.h"
#include "common/model/manifest.h"
#include "common/net/uploader.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "tests/common/bundle/bundle_fixtures.h"
#include "tests/coordinator/federation/server_fixture.h"

namespace sb::test {

struct SignedBundle {
    std::string style;
    std::string manifest;
    std::string signature;
    std::string weights;
};

// published_at of the next bundle: strictly increasing across every test of a program.
inline int64_t g_next_published_at = 1700000000000;

// A fresh random model of `style`, signed by `peer` as `site_trainer publish` would; `edit`
// (if given) changes its manifest before signing.
inline SignedBundle make_signed_bundle(const TempDir& dir, const Peer& peer,
                                       const std::string& style, uint64_t seed,
                                       const std::function<void(model::Manifest&)>& edit = {}) {
    auto model_dir = dir / (style + "-" + std::to_string(seed) + "-" + peer.name);
    write_random_model(model_dir, style, seed);
    auto manifest = util::read_file(model_dir / "manifest.json", 1 << 20);
    auto weights = util::read_file(model_dir / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    std::string manifest_text = *manifest;
    if (edit) {
        auto parsed = model::parse_manifest(manifest_text);
        REQUIRE(parsed.ok());
        edit(*parsed);
        manifest_text = model::serialize_manifest(*parsed);
    }
    auto signed_bundle = bundle::sign_bundle(manifest_text, *weights, peer.identity.signing_secret,
                                             peer.identity.public_identity.signing_key, peer.name,
                                             g_next_published_at += 1000);
    REQUIRE(signed_bundle.ok());
    return {style, signed_bundle->manifest, signed_bundle->signature, signed_bundle->weights};
}

// Uploads `b` as `peer` in chunks of `chunk_bytes`; `progress` (if given) collects the
// server's received-byte counts.
inline Result<net::UploadResult> publish_bundle(ServerFixture& server, const Peer& peer,
                                                const SignedBundle& b,
                                                size_t chunk_bytes = 64 << 10,
                                                std::vector<uint64_t>* progress = nullptr) {
    using namespace std::chrono_literals;
    auto client = server.client(peer);
    net::UploadOptions options;
    options.chunk_bytes = chunk_bytes;
    if (progress != nullptr) {
        options.progress = [progress](uint64_t received, uint64_t) {
            progress->push_back(received);
        };
    }
    options.request_timeout = 10s;
    options.commit_timeout = 60s;
    return net::upload_bundle(client, b.style, b.manifest, b.signature, b.weights,
                              server.coordinator_key().signing_key, options);
}

// Stages `b` completely as `site` (publish-begin and every chunk) without committing it; the
// upload's id, for a publish-commit the test sends itself.
inline std::string stage_upload(const ServerFixture& server, const Peer& site,
                                const SignedBundle& b) {
    using namespace std::chrono_literals;
    const std::string stream = b.manifest + b.signature + b.weights;
    auto uploader = server.client(site);
    net::PublishBeginRequest begin{b.style, b.manifest.size(), b.signature.size(), b.weights.size(),
                                   util::sha256_hex(stream)};
    auto began = uploader.call(begin, {}, 10s, true);
    REQUIRE(began.ok());
    const std::string upload = std::get<net::UploadReply>(began->body).upload;
    for (uint64_t offset = 0; offset < stream.size(); offset += net::kChunkBytes) {
        std::string_view chunk = std::string_view(stream).substr(offset, net::kChunkBytes);
        REQUIRE(uploader.call(net::PublishChunkRequest{upload, offset}, chunk, 10s, true).ok());
    }
    return upload;
}

}  // namespace sb::test

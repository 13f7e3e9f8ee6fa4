// The coordinator's acceptance rule for bundles (only a model crosses the boundary), one
// refusal per way a site could send more (or other) than its model.
#include "common/bundle/bundle_check.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/util/digest.h"
#include "common/util/fs.h"
#include "tests/common/bundle/bundle_fixtures.h"
#include "tests/test_support.h"

using namespace sb;

namespace {

struct Site {
    bundle::Ed25519KeyPair keys;
    std::string name = "clinic-a";
};

Site make_site() {
    auto keys = bundle::ed25519_generate();
    REQUIRE(keys.ok());
    return Site{*keys};
}

struct ModelFiles {
    std::string manifest;
    std::string weights;
};

ModelFiles model_files(const test::TempDir& dir, const std::string& style = "stomp") {
    test::write_random_model(dir / style, style);
    auto manifest = util::read_file(dir / style / "manifest.json", 1 << 20);
    auto weights = util::read_file(dir / style / "weights.safetensors", 1 << 30);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    return {*manifest, *weights};
}

Result<bundle::CheckedBundle> check(const bundle::SignedBundle& b, const Site& site) {
    return bundle::check_bundle(b.manifest, b.signature, b.weights, site.keys.public_key,
                                site.name);
}

// Re-signs `manifest` as the site would, bypassing sign_bundle's own check.
bundle::SignedBundle resign(const Site& site, std::string manifest, std::string weights) {
    auto signature = bundle::ed25519_sign(site.keys.secret, manifest);
    REQUIRE(signature.ok());
    return {std::move(manifest), std::string(reinterpret_cast<const char*>(signature->data()), 64),
            std::move(weights), "stomp"};
}

// A manifest with the site fields set and digest fixed for `weights`.
std::string manifest_for(const std::string& original, const std::string& weights,
                         const std::string& site = "clinic-a") {
    auto parsed = model::parse_manifest(original);
    REQUIRE(parsed.ok());
    parsed->site = site;
    parsed->published_at = 1700000000000;
    parsed->weights_sha256 = util::sha256_hex(weights);
    return model::serialize_manifest(*parsed);
}

}  // namespace

TEST_CASE("bundle: a signed bundle from a model directory is accepted", "[bundle][federation]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    auto signed_bundle = bundle::sign_bundle(files.manifest, files.weights, site.keys.secret,
                                             site.keys.public_key, site.name, 1700000000000);
    REQUIRE(signed_bundle.ok());
    auto checked = check(*signed_bundle, site);
    REQUIRE(checked.ok());
    CHECK(checked->site == "clinic-a");
    CHECK(checked->published_at == 1700000000000);
    CHECK(checked->manifest.style == "stomp");
    CHECK(checked->weights_sha256 == util::sha256_hex(files.weights));
    CHECK(checked->manifest_sha256 == util::sha256_hex(signed_bundle->manifest));
}

TEST_CASE("bundle: flipped bytes in the manifest or the weights are refused",
          "[bundle][federation][fault]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    auto good = bundle::sign_bundle(files.manifest, files.weights, site.keys.secret,
                                    site.keys.public_key, site.name, 1700000000000);
    REQUIRE(good.ok());

    auto manifest_flip = *good;
    manifest_flip.manifest[manifest_flip.manifest.size() / 2] ^= 0x01;
    auto refused = check(manifest_flip, site);
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kPermissionDenied);
    CHECK_THAT(refused.status().message(), Catch::Contains("manifest.sig does not verify"));

    for (size_t at : {size_t{3}, files.weights.size() / 2, files.weights.size() - 1}) {
        auto weights_flip = *good;
        weights_flip.weights[at] ^= 0x10;
        auto refused_weights = check(weights_flip, site);
        REQUIRE_FALSE(refused_weights.ok());
        CHECK_THAT(refused_weights.status().message(),
                   Catch::Contains("differs from the manifest"));
    }

    auto other = make_site();
    auto wrong_key = bundle::check_bundle(good->manifest, good->signature, good->weights,
                                          other.keys.public_key, site.name);
    REQUIRE_FALSE(wrong_key.ok());
    CHECK_THAT(wrong_key.status().message(), Catch::Contains("does not verify"));

    auto short_signature = bundle::check_bundle(good->manifest, good->signature.substr(0, 63),
                                                good->weights, site.keys.public_key, site.name);
    REQUIRE_FALSE(short_signature.ok());
    CHECK_THAT(short_signature.status().message(), Catch::Contains("exactly 64"));
}

TEST_CASE("bundle: a tensor added, removed or reshaped is refused even when signed",
          "[bundle][federation][fault]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    auto manifest = model::parse_manifest(files.manifest);
    REQUIRE(manifest.ok());
    auto weights = test::random_weights(manifest->architecture, 3);

    auto added = weights;
    added["smuggled.payload"] = torch::zeros({16}, torch::kFloat32);
    auto removed = weights;
    removed.erase(removed.begin());
    auto reshaped = weights;
    auto& first = reshaped.begin()->second;
    first = torch::zeros({first.numel()}, torch::kFloat32).reshape({-1, 1});
    auto wrong_dtype = weights;
    wrong_dtype.begin()->second = wrong_dtype.begin()->second.to(torch::kFloat64);

    struct Case {
        const char* what;
        bundle::TensorMap tensors;
        const char* reason;
    };
    for (const Case& c :
         {Case{"added", added, "unexpected tensor 'smuggled.payload'"},
          Case{"removed", removed, "missing tensor"}, Case{"reshaped", reshaped, "has shape"},
          Case{"dtype", wrong_dtype, "expected F32"}}) {
        INFO(c.what);
        auto bytes = bundle::serialize_tensors(c.tensors);
        REQUIRE(bytes.ok());
        auto b = resign(site, manifest_for(files.manifest, *bytes), *bytes);
        auto refused = check(b, site);
        REQUIRE_FALSE(refused.ok());
        CHECK_THAT(refused.status().message(), Catch::Contains(c.reason));
    }
}

TEST_CASE("bundle: free text in the manifest or the weights header is refused",
          "[bundle][federation][fault]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    std::string canonical = manifest_for(files.manifest, files.weights);

    // An extra field, signed.
    std::string extra = canonical;
    extra.insert(extra.find('{') + 1, "\n  \"notes\": \"patient 17, left knee\",");
    auto refused = check(resign(site, extra, files.weights), site);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("notes"));

    // The same content with whitespace carrying bits, signed.
    std::string padded = canonical;
    padded.insert(padded.find('\n') + 1, "   \t ");
    refused = check(resign(site, padded, files.weights), site);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("canonical"));

    // __metadata__ in the safetensors header, signed.
    auto manifest = model::parse_manifest(files.manifest);
    REQUIRE(manifest.ok());
    auto with_metadata = bundle::serialize_tensors(test::random_weights(manifest->architecture, 1),
                                                   {{"notes", "free text"}});
    REQUIRE(with_metadata.ok());
    refused =
        check(resign(site, manifest_for(files.manifest, *with_metadata), *with_metadata), site);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("__metadata__"));
}

TEST_CASE("bundle: the manifest must name the sender and be published",
          "[bundle][federation][fault]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    auto other_site = check(
        resign(site, manifest_for(files.manifest, files.weights, "clinic-b"), files.weights), site);
    REQUIRE_FALSE(other_site.ok());
    CHECK_THAT(other_site.status().message(), Catch::Contains("names site 'clinic-b'"));

    // The model directory's own manifest (no site, no published_at), signed as is.
    auto unpublished = check(resign(site, files.manifest, files.weights), site);
    REQUIRE_FALSE(unpublished.ok());
    CHECK_THAT(unpublished.status().message(), Catch::Contains("'site' and 'published_at'"));
}

TEST_CASE("bundle: non-finite weights are refused", "[bundle][federation][fault]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    auto manifest = model::parse_manifest(files.manifest);
    REQUIRE(manifest.ok());
    auto weights = test::random_weights(manifest->architecture, 5);
    weights.rbegin()->second.view({-1})[0] = std::numeric_limits<float>::quiet_NaN();
    auto bytes = bundle::serialize_tensors(weights);
    REQUIRE(bytes.ok());
    auto refused = check(resign(site, manifest_for(files.manifest, *bytes), *bytes), site);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("non-finite"));
}

TEST_CASE("bundle: sign_bundle refuses a model the coordinator would refuse",
          "[bundle][federation]") {
    test::TempDir dir;
    auto site = make_site();
    auto files = model_files(dir);
    std::string damaged = files.weights;
    damaged[damaged.size() - 2] ^= 1;
    auto signed_bundle = bundle::sign_bundle(files.manifest, damaged, site.keys.secret,
                                             site.keys.public_key, site.name, 1700000000000);
    REQUIRE_FALSE(signed_bundle.ok());
    CHECK_THAT(signed_bundle.status().message(), Catch::Contains("would be refused"));
}

namespace {

// A base (random weights of a style-conditioned tiny model) and an adapter of it, as model
// directories.
struct BaseAndAdapter {
    model::Manifest base;
    std::string adapter_manifest;
    std::string adapter_weights;
};

BaseAndAdapter base_and_adapter(const test::TempDir& dir) {
    model::Manifest base = test::legged_manifest();
    base.format_version = model::kManifestFormatVersionBaseAdapter;
    base.kind = model::ModelKind::kBase;
    base.style = "public-walks";
    base.base_styles = {"brisk", "stroll"};
    base.architecture.styles = 2;
    auto saved =
        model::save_model_dir(dir / "base", base, test::random_weights(base.architecture, 3));
    REQUIRE(saved.ok());
    auto base_bytes = util::read_file(dir / "base" / "manifest.json", 1 << 20);
    REQUIRE(base_bytes.ok());
    auto stored_base = model::parse_manifest(*base_bytes);
    REQUIRE(stored_base.ok());
    model::Manifest adapter = *stored_base;
    adapter.kind = model::ModelKind::kAdapter;
    adapter.style = "clinic-gait";
    adapter.base_styles.clear();
    adapter.adapter = model::AdapterRecord{"film", stored_base->style,
                                           model::base_digest(*stored_base), "stroll"};
    bundle::TensorMap tensors;
    for (const auto& [name, shape] :
         model::adapter_tensors(adapter.architecture, model::AdapterKind::kFilm)) {
        tensors[name] = torch::randn(shape) * 0.05;
    }
    REQUIRE(model::save_model_dir(dir / "adapter", adapter, tensors).ok());
    auto manifest = util::read_file(dir / "adapter" / "manifest.json", 1 << 20);
    auto weights = util::read_file(dir / "adapter" / "weights.safetensors", 1 << 20);
    REQUIRE(manifest.ok());
    REQUIRE(weights.ok());
    return {*stored_base, *manifest, *weights};
}

}  // namespace

TEST_CASE("bundle: an adapter carries only its own tensors and must fit its base",
          "[bundle][federation]") {
    test::TempDir dir;
    auto site = make_site();
    BaseAndAdapter made = base_and_adapter(dir);
    auto signed_bundle =
        bundle::sign_bundle(made.adapter_manifest, made.adapter_weights, site.keys.secret,
                            site.keys.public_key, site.name, 1700000000000);
    REQUIRE(signed_bundle.ok());
    auto checked = check(*signed_bundle, site);
    REQUIRE(checked.ok());
    CHECK(checked->manifest.kind == model::ModelKind::kAdapter);
    // A few KiB: the adapter, not the base's weights.
    CHECK(signed_bundle->weights.size() < 8 * 1024);
    CHECK(bundle::check_adapter_base(checked->manifest, made.base).ok());

    // The base's tensors in an adapter's bundle are refused: an adapter has exactly its own.
    const std::string base_weights =
        *util::read_file(dir / "base" / "weights.safetensors", 1 << 30);
    auto smuggled = resign(site, manifest_for(signed_bundle->manifest, base_weights), base_weights);
    auto refused = check(smuggled, site);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("unexpected tensor"));

    // Its own statistics (of the site's data) in place of the base's do not fit the base.
    model::Manifest own = checked->manifest;
    own.standardization.feature_mean[0] += 1.0f;
    auto mismatch = bundle::check_adapter_base(own, made.base);
    REQUIRE_FALSE(mismatch.ok());
    CHECK_THAT(mismatch.message(), Catch::Contains("standardization"));
    // Nor does another base of the same name.
    model::Manifest other_base = made.base;
    other_base.weights_sha256 = std::string(64, 'a');
    CHECK_FALSE(bundle::check_adapter_base(checked->manifest, other_base).ok());
}

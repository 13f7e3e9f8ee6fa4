#include "common/model/model_dir.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/util/digest.h"
#include "common/util/fs.h"
#include "tests/common/model/model_fixtures.h"
#include "tests/test_support.h"

namespace {

struct SavedModel {
    sb::model::Manifest manifest;
    sb::model::Denoiser model{nullptr};
};

SavedModel save_random_model(const std::filesystem::path& dir) {
    torch::manual_seed(11);
    SavedModel saved{sb::test::legged_manifest(), nullptr};
    saved.model = sb::model::Denoiser(saved.manifest.architecture);
    saved.model->eval();
    REQUIRE(
        sb::model::save_model_dir(dir, saved.manifest, sb::model::parameter_tensors(*saved.model))
            .ok());
    return saved;
}

// Rewrites the weights file with `tensors` and the manifest's digest to match, so that only
// the tensor check can refuse the directory.
void replace_weights(const std::filesystem::path& dir, const sb::bundle::TensorMap& tensors) {
    auto bytes = sb::bundle::serialize_tensors(tensors);
    REQUIRE(bytes.ok());
    REQUIRE(sb::util::write_file_atomic(dir / sb::model::kWeightsFileName, *bytes).ok());
    auto manifest_text = sb::util::read_file(dir / sb::model::kManifestFileName, 1 << 20);
    REQUIRE(manifest_text.ok());
    auto manifest = sb::model::parse_manifest(*manifest_text);
    REQUIRE(manifest.ok());
    manifest->weights_sha256 = sb::util::sha256_hex(*bytes);
    REQUIRE(sb::util::write_file_atomic(dir / sb::model::kManifestFileName,
                                        sb::model::serialize_manifest(*manifest))
                .ok());
}

}  // namespace

TEST_CASE("model dir: save then load gives identical outputs, in eval mode, frozen", "[model]") {
    sb::test::TempDir dir;
    auto saved = save_random_model(dir.path());
    auto loaded = sb::model::load_model_dir(dir.path());
    REQUIRE(loaded.ok());
    CHECK(loaded->manifest.style == "stomp");
    CHECK(loaded->layout == saved.manifest.layout);
    CHECK(loaded->standardization == saved.manifest.standardization);
    CHECK(loaded->manifest.weights_sha256.size() == 64);
    CHECK_FALSE(loaded->denoiser->is_training());
    for (const auto& p : loaded->denoiser->parameters()) REQUIRE_FALSE(p.requires_grad());

    const auto& config = saved.manifest.architecture;
    auto x = torch::randn({2, config.frames, config.feature_dim});
    auto cond = torch::randn({2, config.frames, config.condition_dim});
    auto t = torch::tensor({10, 900}, torch::kLong);
    torch::NoGradGuard no_grad;
    CHECK(torch::equal(loaded->denoiser(x, t, cond), saved.model(x, t, cond)));

    // Saving again gives the same bytes.
    sb::test::TempDir again;
    REQUIRE(sb::model::save_model_dir(again.path(), loaded->manifest,
                                      sb::model::parameter_tensors(*loaded->denoiser))
                .ok());
    CHECK(*sb::util::read_file(again / "weights.safetensors", 1 << 24) ==
          *sb::util::read_file(dir / "weights.safetensors", 1 << 24));
    CHECK(*sb::util::read_file(again / "manifest.json", 1 << 24) ==
          *sb::util::read_file(dir / "manifest.json", 1 << 24));
}

TEST_CASE("model dir: weights with an extra, missing or reshaped tensor are refused", "[model]") {
    sb::test::TempDir dir;
    auto saved = save_random_model(dir.path());
    auto good = sb::model::parameter_tensors(*saved.model);

    auto expect_refusal = [&](const sb::bundle::TensorMap& tensors, const std::string& words) {
        replace_weights(dir.path(), tensors);
        auto loaded = sb::model::load_model_dir(dir.path());
        REQUIRE_FALSE(loaded.ok());
        CHECK_THAT(loaded.status().message(), Catch::Contains(words));
        CHECK_THAT(loaded.status().message(), Catch::Contains("weights.safetensors"));
    };
    auto extra = good;
    extra["decoder.9.norm1.weight"] = torch::ones({64});
    expect_refusal(extra, "unexpected tensor 'decoder.9.norm1.weight'");
    auto missing = good;
    missing.erase("output_projection.bias");
    expect_refusal(missing, "missing tensor 'output_projection.bias'");
    auto reshaped = good;
    reshaped["time_mlp.weight"] = torch::zeros({256, 32});
    expect_refusal(reshaped, "'time_mlp.weight' has shape [256, 32]");
    auto retyped = good;
    retyped["time_mlp.bias"] = torch::zeros({256}, torch::kDouble);
    expect_refusal(retyped, "expected F32");

    replace_weights(dir.path(), good);
    CHECK(sb::model::load_model_dir(dir.path()).ok());
}

TEST_CASE("model dir: a weights file changed after training fails its digest", "[model]") {
    sb::test::TempDir dir;
    save_random_model(dir.path());
    auto bytes = sb::util::read_file(dir / "weights.safetensors", 1 << 24);
    REQUIRE(bytes.ok());
    std::string tampered = *bytes;
    tampered.back() = static_cast<char>(tampered.back() ^ 1);
    REQUIRE(sb::util::write_file_atomic(dir / "weights.safetensors", tampered).ok());
    auto loaded = sb::model::load_model_dir(dir.path());
    REQUIRE_FALSE(loaded.ok());
    CHECK(loaded.status().code() == sb::StatusCode::kCorrupt);
    CHECK_THAT(loaded.status().message(), Catch::Contains("does not match the manifest"));
}

TEST_CASE("model dir: a missing directory or manifest says what to do", "[model]") {
    sb::test::TempDir dir;
    auto loaded = sb::model::load_model_dir(dir / "nothing");
    REQUIRE_FALSE(loaded.ok());
    CHECK_THAT(loaded.status().message(), Catch::Contains("site_trainer train"));
}

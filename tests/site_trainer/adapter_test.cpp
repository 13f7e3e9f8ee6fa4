// A base model of several public styles (site_trainer pretrain) and a site's adapter of it
// (train --base), in process, on clips of the synthetic generator.
#include <sys/stat.h>
#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/model/model_dir.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/adapter_trainer.h"
#include "site_trainer/dp_statistics.h"
#include "site_trainer/pretrain_command.h"
#include "site_trainer/train_command.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

void write_synthetic(const std::filesystem::path& dir, const std::string& style, int clips,
                     int seed) {
    auto result = sb::test::run_process(
        {sb::test::executable("synth_motion").string(), "--out", dir.string(), "--style", style,
         "--clips", std::to_string(clips), "--seed", std::to_string(seed), "--frames", "150"});
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
}

// A base of two strongly different synthetic styles, trained briefly (shared by the tests of one
// run through a static, since it is the slow part).
const std::filesystem::path& shared_base() {
    static TempDir dir;
    static bool made = false;
    if (!made) {
        write_synthetic(dir / "public" / "proud", "proud", 3, 11);
        write_synthetic(dir / "public" / "sneaky", "sneaky", 3, 12);
        sb::site::PretrainOptions options;
        options.data_root = (dir / "public").string();
        options.out_dir = (dir / "base").string();
        options.name = "synthetic";
        options.steps = 250;
        options.checkpoint_every = 0;
        options.dropout = 0.0;  // --dropout 0 (the preset's is 0.1)
        options.trainer = sb::site::pretrain_defaults();
        options.trainer.batch = 16;
        options.trainer.seed = 5;
        auto report = sb::site::run_pretrain(options);
        INFO((report.ok() ? "" : report.status().message()));
        REQUIRE(report.ok());
        made = true;
    }
    static const std::filesystem::path base = dir / "base";
    return base;
}

sb::site::TrainOptions adapter_options(const std::filesystem::path& data,
                                       const std::filesystem::path& out, int64_t steps) {
    sb::site::TrainOptions options;
    options.data_dir = data.string();
    options.style = "clinic";
    options.out_dir = out.string();
    options.base_dir = shared_base().string();
    options.steps = steps;
    options.checkpoint_every = 0;
    options.trainer.batch = 8;
    options.trainer.seed = 2;
    return options;
}

std::string slurp(const std::filesystem::path& path) {
    auto bytes = sb::util::read_file(path, 1 << 26);
    REQUIRE(bytes.ok());
    return *bytes;
}

}  // namespace

TEST_CASE("pretrain: a base lists its public styles and holds their style table",
          "[site][adapter]") {
    auto base = sb::model::load_model_dir(shared_base());
    REQUIRE(base.ok());
    CHECK(base->manifest.kind == sb::model::ModelKind::kBase);
    CHECK(base->manifest.base_styles == std::vector<std::string>{"proud", "sneaky"});
    CHECK(base->manifest.architecture.styles == 2);
    CHECK(base->manifest.format_version == 4);
    CHECK(base->manifest.architecture.dropout == 0.0);
    // The table's rows moved apart from their common start: the styles are told apart.
    const at::Tensor rows = base->denoiser->style_embeddings;
    CHECK((rows[1] - rows[2]).norm().item<double>() > 0.05);
    // Its statistics are of the public data: every channel's mean over both styles.
    CHECK(base->manifest.standardization.feature_mean.size() ==
          static_cast<size_t>(base->layout.feature_dim()));
}

TEST_CASE("adapter: one backward pass gives each unit's own gradient", "[site][adapter]") {
    TempDir dir;
    write_synthetic(dir / "site", "proud", 3, 21);
    auto base = sb::model::load_model_dir(shared_base());
    REQUIRE(base.ok());
    auto set =
        sb::site::load_training_set_for_base(dir / "site", base->layout, base->standardization,
                                             base->manifest.architecture.frames, 8, true);
    REQUIRE(set.ok());
    sb::site::AdapterData data{set->features, set->condition, set->clip_files, set->clip_partners};
    sb::site::AdapterTrainerOptions options;
    options.kind = GENERATE(sb::model::AdapterKind::kFilm, sb::model::AdapterKind::kLowRank);
    INFO("adapter " << sb::model::adapter_kind_name(options.kind));
    options.position_weight = 0;  // no forward kinematics here: the loss is the feature loss
    sb::site::AdapterTrainer trainer(base->denoiser, base->denoiser->table_style(1), options, data,
                                     std::nullopt);
    // Move the FiLM offsets off zero so that every part of the gradient is exercised.
    {
        torch::NoGradGuard no_grad;
        for (at::Tensor& p : trainer.parameters()) p.add_(0.05 * torch::randn_like(p));
    }
    torch::manual_seed(9);
    const int64_t units = 3, per_unit = 4;
    const at::Tensor indices =
        torch::randint(0, set->features.size(0), {units * per_unit}, torch::kLong);
    const at::Tensor t = torch::randint(0, 1000, {units * per_unit}, torch::kLong);
    const at::Tensor noise =
        torch::randn({units * per_unit, set->features.size(1), set->features.size(2)});
    const at::Tensor keep = torch::rand({units * per_unit}) > 0.3;
    const at::Tensor batched = trainer.unit_gradients(indices, t, noise, keep, units);
    REQUIRE(batched.size(0) == units);
    for (int64_t u = 0; u < units; ++u) {
        auto slice = [&](const at::Tensor& x) { return x.narrow(0, u * per_unit, per_unit); };
        at::Tensor loss = trainer.mean_loss(slice(indices), slice(t), slice(noise), slice(keep));
        std::vector<at::Tensor> grads = torch::autograd::grad({loss}, trainer.parameters());
        std::vector<at::Tensor> flat;
        for (const at::Tensor& g : grads) flat.push_back(g.reshape({-1}));
        const at::Tensor alone = torch::cat(flat);
        INFO("unit " << u);
        CHECK(torch::allclose(batched[u], alone, /*rtol=*/1e-4, /*atol=*/1e-6));
    }
}

TEST_CASE("train --base: the adapter trains only its tensors, on the base's statistics",
          "[site][adapter]") {
    TempDir dir;
    // The public sneaky files themselves: their nearest public style is sneaky.
    write_synthetic(dir / "site", "sneaky", 3, 12);
    auto report = sb::site::run_train(adapter_options(dir / "site", dir / "model", 60));
    INFO((report.ok() ? "" : report.status().message()));
    REQUIRE(report.ok());
    // The nearest public style of a sneaky site is the base's sneaky style.
    CHECK(report->init_style == "sneaky");
    CHECK(report->base == "synthetic");
    CHECK(report->parameters == 64 + 2 * 2 * 3 * 64);

    auto adapter = sb::model::load_model_dir(dir / "model");
    REQUIRE(adapter.ok());
    auto base = sb::model::load_model_dir(shared_base());
    REQUIRE(base.ok());
    const sb::model::Manifest& m = adapter->manifest;
    CHECK(m.kind == sb::model::ModelKind::kAdapter);
    CHECK(m.adapter->base_sha256 == sb::model::base_digest(base->manifest));
    CHECK(m.adapter->init_style == "sneaky");
    CHECK(m.standardization == base->manifest.standardization);
    CHECK(m.layout == base->manifest.layout);
    CHECK_FALSE(m.privacy.has_value());
    // The weights file holds the adapter alone: a few KB, not the base's weights.
    const std::string weights = slurp(dir / "model" / "weights.safetensors");
    CHECK(weights.size() < 16 * 1024);
    auto header = sb::bundle::parse_safetensors(weights);
    REQUIRE(header.ok());
    CHECK(header->tensors.size() == 3);
    // base.json points at the base; the adapter's style is not the public one it started from.
    CHECK(adapter->base_dir == std::filesystem::absolute(shared_base()).lexically_normal());
    const at::Tensor start = base->denoiser->table_style(2).embedding;
    CHECK((adapter->denoiser->style().embedding - start).norm().item<double>() > 1e-3);
    // The base's own weights are untouched by the adapter's training.
    auto base_again = sb::model::load_model_dir(shared_base());
    REQUIRE(base_again.ok());
    CHECK(torch::equal(base_again->denoiser->output_projection->weight,
                       base->denoiser->output_projection->weight));

    // --adapter lowrank: the FiLM adapter's tensors and four low-rank factors, published and
    // loaded as one style; its updates have moved off their zero start.
    sb::site::TrainOptions low_rank = adapter_options(dir / "site", dir / "lowrank", 30);
    low_rank.adapter = "lowrank";
    auto low_rank_report = sb::site::run_train(low_rank);
    INFO((low_rank_report.ok() ? "" : low_rank_report.status().message()));
    REQUIRE(low_rank_report.ok());
    CHECK(low_rank_report->parameters ==
          sb::model::adapter_parameter_count(m.architecture, sb::model::AdapterKind::kLowRank));
    CHECK(low_rank_report->parameters > report->parameters + 2000);
    auto low_rank_header =
        sb::bundle::parse_safetensors(slurp(dir / "lowrank" / "weights.safetensors"));
    REQUIRE(low_rank_header.ok());
    CHECK(low_rank_header->tensors.size() == 7);
    auto loaded = sb::model::load_model_dir(dir / "lowrank");
    REQUIRE(loaded.ok());
    CHECK(loaded->manifest.adapter->kind == "lowrank");
    const sb::model::StyleCondition& style = loaded->denoiser->style();
    REQUIRE(style.ff_up.defined());
    CHECK(style.ff_up.abs().max().item<double>() > 1e-4);
    CHECK(style.out_up.abs().max().item<double>() > 1e-4);
}

TEST_CASE("train --base with DP: the record covers the vote and resume continues exactly",
          "[site][adapter][privacy]") {
    TempDir dir;
    write_synthetic(dir / "site", "proud", 4, 41);
    sb::site::TrainOptions options = adapter_options(dir / "site", dir / "straight", 6);
    options.dp_requested = true;
    options.dp_noise = 2.0;
    options.dp_delta = 1e-3;
    options.dp_noise_draws = 2;
    options.mirror = true;
    auto straight = sb::site::run_train(options);
    INFO((straight.ok() ? "" : straight.status().message()));
    REQUIRE(straight.ok());
    auto model = sb::model::load_model_dir(dir / "straight");
    REQUIRE(model.ok());
    const sb::model::PrivacyRecord& record = *model->manifest.privacy;
    REQUIRE(record.selection.has_value());
    CHECK(record.selection->noise_multiplier == options.dp_choice_noise);
    CHECK_FALSE(record.statistics.has_value());  // the base's statistics: nothing released
    CHECK(record.steps == 6);
    CHECK(record.noise_draws == 2);
    // The record's epsilon is the composition of the steps and the vote.
    const double steps_only =
        sb::privacy::epsilon_for(record.sample_rate, record.noise_multiplier, 6, record.delta);
    CHECK(record.epsilon > steps_only);
    CHECK(model->manifest.training.final_loss == 0);  // DP bundles withhold the losses

    // Interrupted after 3 steps and resumed: the same adapter, byte for byte (with the same
    // secret noise seed, which each model directory keeps for itself).
    sb::site::TrainOptions first = options;
    first.out_dir = (dir / "resumed").string();
    std::filesystem::create_directories(dir / "resumed");
    std::filesystem::copy_file(dir / "straight" / sb::site::kNoiseSeedFileName,
                               dir / "resumed" / sb::site::kNoiseSeedFileName);
    first.steps = 3;
    const mode_t old_mask = ::umask(022);
    const bool first_ok = sb::site::run_train(first).ok();
    ::umask(old_mask);
    REQUIRE(first_ok);
    // The checkpoint is the owner's under umask 022, and holds nothing of the secret seed: the
    // per-step generators are re-made from it, never saved.
    const std::filesystem::path checkpoint = dir / "resumed" / sb::site::kCheckpointFileName;
    struct stat st {};
    REQUIRE(::stat(checkpoint.c_str(), &st) == 0);
    CHECK((st.st_mode & 0777) == 0600);
    auto seed = sb::site::load_or_create_noise_seed(dir / "straight");
    REQUIRE(seed.ok());
    const std::string checkpoint_bytes = slurp(checkpoint);
    std::string little(8, '\0'), big(8, '\0');
    for (size_t i = 0; i < 8; ++i) {
        little[i] = static_cast<char>(*seed >> (8 * i));
        big[7 - i] = little[i];
    }
    CHECK(checkpoint_bytes.find(little) == std::string::npos);
    CHECK(checkpoint_bytes.find(big) == std::string::npos);
    CHECK(checkpoint_bytes.find(std::to_string(*seed)) == std::string::npos);
    std::filesystem::remove(dir / "resumed" / "manifest.json");
    sb::site::TrainOptions second = first;
    second.steps = 6;
    second.resume = true;
    auto resumed = sb::site::run_train(second);
    INFO((resumed.ok() ? "" : resumed.status().message()));
    REQUIRE(resumed.ok());
    CHECK(slurp(dir / "resumed" / "weights.safetensors") ==
          slurp(dir / "straight" / "weights.safetensors"));
}

TEST_CASE("train --base refuses what is not a base, and another skeleton", "[site][adapter]") {
    TempDir dir;
    write_synthetic(dir / "site", "proud", 2, 51);
    REQUIRE(sb::site::run_train(adapter_options(dir / "site", dir / "adapter", 2)).ok());
    sb::site::TrainOptions options = adapter_options(dir / "site", dir / "again", 2);
    options.base_dir = (dir / "adapter").string();
    auto refused = sb::site::run_train(options);
    REQUIRE_FALSE(refused.ok());
    CHECK_THAT(refused.status().message(), Catch::Contains("not a base"));
    // Another rig: the legged test skeleton.
    const std::filesystem::path other = sb::test::data_dir() / "bvh" / "real_like";
    sb::site::TrainOptions rig = adapter_options(other, dir / "rig", 2);
    auto mismatch = sb::site::run_train(rig);
    REQUIRE_FALSE(mismatch.ok());
    CHECK_THAT(mismatch.status().message(), Catch::Contains("skeleton"));
}

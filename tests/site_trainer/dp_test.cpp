#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/model/denoiser.h"
#include "site_trainer/dp_sgd.h"
#include "site_trainer/trainer.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

// Small enough for a per-example loop, wide enough that some layers take the ghost norm
// (tokens * (in + out) < in * out: qkv, kv, the feed-forward) and others the direct one.
sb::model::DenoiserConfig small_config() {
    sb::model::DenoiserConfig config;
    config.feature_dim = 10;
    config.condition_dim = 3;
    config.d_model = 64;
    config.ff_dim = 128;
    config.layers = 2;
    config.heads = 2;
    config.cond_layers = 1;
    config.frames = 12;
    config.dropout = 0;  // the loop must see the same function as the batch
    return config;
}

struct Batch {
    at::Tensor x_t, t, cond, keep, target;  // rows = units * draws
};

Batch random_batch(int64_t units, int64_t draws, const sb::model::DenoiserConfig& config) {
    const int64_t rows = units * draws;
    Batch b;
    b.x_t = torch::randn({rows, config.frames, config.feature_dim}, torch::kDouble);
    b.t = torch::randint(0, 1000, {rows}, torch::kLong);
    b.cond = torch::randn({rows, config.frames, config.condition_dim}, torch::kDouble);
    b.keep = torch::rand({rows}) > 0.4;
    b.keep[1] = false;  // the null condition is used at least once
    b.target = torch::randn({rows, config.frames, config.feature_dim}, torch::kDouble);
    return b;
}

// Each unit's loss: the mean over its draws of the rows' MSE.
at::Tensor unit_losses(sb::model::Denoiser& model, const Batch& b, int64_t units, int64_t first_row,
                       int64_t rows) {
    at::Tensor predicted =
        model(b.x_t.narrow(0, first_row, rows), b.t.narrow(0, first_row, rows),
              b.cond.narrow(0, first_row, rows), b.keep.narrow(0, first_row, rows));
    at::Tensor row_loss =
        (predicted - b.target.narrow(0, first_row, rows)).pow(2).mean(std::vector<int64_t>{1, 2});
    return row_loss.view({units, -1}).mean(1);
}

std::vector<at::Tensor> gradients_of(sb::model::Denoiser& model) {
    std::vector<at::Tensor> grads;
    for (auto& p : model->parameters()) {
        grads.push_back(p.grad().defined() ? p.grad().clone() : torch::zeros_like(p));
    }
    return grads;
}

double norm_of(const std::vector<at::Tensor>& grads) {
    double sum = 0;
    for (const auto& g : grads) sum += g.pow(2).sum().item<double>();
    return std::sqrt(sum);
}

// Every unit's gradient by a loop of single-unit backward passes.
std::vector<std::vector<at::Tensor>> loop_gradients(sb::model::Denoiser& model, const Batch& b,
                                                    int64_t units, int64_t draws) {
    std::vector<std::vector<at::Tensor>> per_unit;
    for (int64_t u = 0; u < units; ++u) {
        model->zero_grad();
        unit_losses(model, b, 1, u * draws, draws).sum().backward();
        per_unit.push_back(gradients_of(model));
    }
    return per_unit;
}

}  // namespace

TEST_CASE("dp: per-unit gradient norms equal a per-example loop's to 1e-5 relative", "[site][dp]") {
    torch::manual_seed(5);
    const auto config = small_config();
    sb::model::Denoiser model(config);
    model->to(torch::kDouble);
    model->train();
    const int64_t units = 5, draws = 2;
    const Batch b = random_batch(units, draws, config);

    sb::model::ActivationCapture capture;
    at::Tensor losses;
    {
        sb::model::CaptureScope scope(capture);
        losses = unit_losses(model, b, units, 0, units * draws);
    }
    model->zero_grad();
    sb::site::PerUnitGradients gradients(capture, losses.sum(), units);
    REQUIRE(gradients.parameters().size() == model->parameters().size());

    const auto expected = loop_gradients(model, b, units, draws);
    for (int64_t u = 0; u < units; ++u) {
        const double loop_norm = norm_of(expected[static_cast<size_t>(u)]);
        INFO("unit " << u);
        CHECK(gradients.norms()[u].item<double>() == Approx(loop_norm).epsilon(1e-5));
    }

    // The weighted sum equals the loop's gradients weighted the same way, parameter by parameter.
    const at::Tensor weights = torch::tensor({0.5, 1.0, 0.0, 2.0, 0.25}, torch::kDouble);
    gradients.write_weighted_sum(weights);
    const auto written = gradients_of(model);
    for (size_t i = 0; i < written.size(); ++i) {
        at::Tensor sum = torch::zeros_like(written[i]);
        for (int64_t u = 0; u < units; ++u) {
            sum += weights[u].item<double>() * expected[static_cast<size_t>(u)][i];
        }
        const double scale = std::max(sum.abs().max().item<double>(), 1e-12);
        INFO("parameter " << i << " of shape " << sum.sizes());
        CHECK((written[i] - sum).abs().max().item<double>() <= 1e-5 * scale);
    }
}

TEST_CASE("dp: clipping bounds every unit's contribution by the clip norm", "[site][dp]") {
    torch::manual_seed(8);
    const auto config = small_config();
    sb::model::Denoiser model(config);
    model->to(torch::kDouble);
    const int64_t units = 4, draws = 1;
    const Batch b = random_batch(units, draws, config);
    const auto loop = loop_gradients(model, b, units, draws);
    std::vector<double> loop_norms;
    for (const auto& g : loop) loop_norms.push_back(norm_of(g));
    // A clip norm between the smallest and the largest unit norm: some clipped, some not.
    std::vector<double> sorted = loop_norms;
    std::sort(sorted.begin(), sorted.end());
    const double clip = 0.5 * (sorted[1] + sorted[2]);

    for (int64_t u = 0; u < units; ++u) {
        sb::model::ActivationCapture capture;
        at::Tensor losses;
        {
            sb::model::CaptureScope scope(capture);
            losses = unit_losses(model, b, units, 0, units * draws);
        }
        sb::site::PerUnitGradients gradients(capture, losses.sum(), units);
        const at::Tensor factors = sb::site::clip_factors(gradients.norms(), clip);
        // Only unit u's clipped gradient: its contribution to the sum.
        at::Tensor only = torch::zeros({units}, torch::kDouble);
        only[u] = factors[u].item<double>();
        gradients.write_weighted_sum(only);
        const double contribution = norm_of(gradients_of(model));
        INFO("unit " << u << " norm " << loop_norms[static_cast<size_t>(u)] << " clip " << clip);
        CHECK(contribution <= clip * (1 + 1e-6));
        CHECK(contribution ==
              Approx(std::min(loop_norms[static_cast<size_t>(u)], clip)).epsilon(1e-5));
    }
}

namespace {

sb::site::TrainingSet synthetic_set(const TempDir& dir, const std::string& style, int files) {
    auto result = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                         (dir / "data").string(), "--style", style, "--clips",
                                         std::to_string(files), "--seed", "3", "--frames", "150"});
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
    auto set = sb::site::load_training_set(dir / "data", /*frames=*/60, /*stride=*/8);
    REQUIRE(set.ok());
    return std::move(*set);
}

sb::site::TrainerOptions dp_options(bool unit_is_file) {
    sb::site::TrainerOptions options;
    options.batch = 4;
    options.seed = 11;
    options.dp.enabled = true;
    options.dp.noise_multiplier = 1.1;
    options.dp.clip_norm = 1.0;
    options.dp.unit_is_file = unit_is_file;
    options.dp.noise_draws = 2;
    return options;
}

}  // namespace

TEST_CASE("dp: a resumed DP-SGD run equals the uninterrupted one, accountant included",
          "[site][dp]") {
    TempDir dir;
    auto set = synthetic_set(dir, "happy", 2);
    auto config =
        sb::model::preset_config("tiny", set.layout.feature_dim(), set.layout.condition_dim());
    REQUIRE(config.ok());
    const auto options = dp_options(/*unit_is_file=*/false);

    sb::site::Trainer straight(*config, options, set.features, set.condition, set.clip_files);
    for (int i = 0; i < 8; ++i) straight.step();
    {
        sb::site::Trainer first(*config, options, set.features, set.condition, set.clip_files);
        for (int i = 0; i < 3; ++i) first.step();
        REQUIRE(sb::site::write_checkpoint(dir / "ckpt.safetensors", first).ok());
        first.step();  // lost
    }
    sb::site::Trainer resumed(*config, options, set.features, set.condition, set.clip_files);
    REQUIRE(sb::site::read_checkpoint(dir / "ckpt.safetensors", resumed).ok());
    CHECK(resumed.privacy_spent().epsilon ==
          sb::privacy::epsilon_for(resumed.sample_rate(), 1.1, 3, options.dp.delta));
    for (int i = 0; i < 5; ++i) resumed.step();

    CHECK(resumed.checkpoint_state() == straight.checkpoint_state());
    const auto a = resumed.checkpoint_tensors(), b = straight.checkpoint_tensors();
    REQUIRE(a.size() == b.size());
    for (const auto& [name, tensor] : a) {
        INFO(name);
        CHECK(torch::equal(tensor, b.at(name)));
    }
    CHECK(resumed.privacy_spent().epsilon == straight.privacy_spent().epsilon);
    CHECK(straight.privacy_spent().epsilon ==
          sb::privacy::epsilon_for(straight.sample_rate(), 1.1, 8, options.dp.delta));
    // 24 clips from 2 files: the clip unit samples 4 / 24 of them per step.
    CHECK(straight.privacy_units() == set.features.size(0));
    CHECK(straight.sample_rate() == Approx(4.0 / static_cast<double>(set.features.size(0))));
}

TEST_CASE("dp: with the file unit each file is one unit, and a DP step changes the weights",
          "[site][dp]") {
    TempDir dir;
    auto set = synthetic_set(dir, "proud", 3);
    auto config =
        sb::model::preset_config("tiny", set.layout.feature_dim(), set.layout.condition_dim());
    REQUIRE(config.ok());
    auto options = dp_options(/*unit_is_file=*/true);
    options.batch = 1;
    sb::site::Trainer trainer(*config, options, set.features, set.condition, set.clip_files);
    CHECK(trainer.privacy_units() == 3);
    CHECK(trainer.sample_rate() == Approx(1.0 / 3.0));
    std::map<std::string, at::Tensor> before;
    for (const auto& [name, tensor] : trainer.ema_weights()) before[name] = tensor.clone();
    for (int i = 0; i < 3; ++i) CHECK(std::isfinite(trainer.step().total));
    bool changed = false;
    for (const auto& [name, tensor] : trainer.ema_weights())
        changed |= !torch::equal(tensor, before.at(name));
    CHECK(changed);
}

TEST_CASE("dp: train refuses an epsilon it cannot meet, with the reason", "[site][dp]") {
    TempDir dir;
    auto result = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                         (dir / "data").string(), "--style", "tired", "--clips",
                                         "2", "--seed", "3", "--frames", "150"});
    REQUIRE(result.exit_code == 0);
    const std::string site_trainer = sb::test::executable("site_trainer").string();
    const std::vector<std::string> base = {
        site_trainer, "train", "--data",   (dir / "data").string(),
        "--style",    "tired", "--preset", "tiny",
        "--steps",    "20",    "--batch",  "4",
        "--dp-unit",  "clip"};
    auto with = [&](std::vector<std::string> extra, const std::string& out) {
        std::vector<std::string> argv = base;
        argv.push_back("--out");
        argv.push_back((dir / out).string());
        argv.insert(argv.end(), extra.begin(), extra.end());
        return sb::test::run_process(argv);
    };
    auto tiny = with({"--dp-epsilon", "0.001"}, "a");
    CHECK(tiny.exit_code != 0);
    CHECK_THAT(tiny.err, Catch::Contains("cannot be met"));
    auto over = with({"--dp-epsilon", "0.5", "--dp-noise", "0.7"}, "b");
    CHECK(over.exit_code != 0);
    CHECK_THAT(over.err, Catch::Contains("spend epsilon"));
    auto big_delta = with({"--dp-epsilon", "5", "--dp-delta", "0.2"}, "c");
    CHECK(big_delta.exit_code != 0);
    CHECK_THAT(big_delta.err, Catch::Contains("1 / units"));
    CHECK_FALSE(std::filesystem::exists(dir / "a" / "manifest.json"));

    auto fine = with({"--dp-epsilon", "8", "--json"}, "d");
    INFO(fine.err);
    REQUIRE(fine.exit_code == 0);
    CHECK_THAT(fine.out, Catch::Contains("\"dp_epsilon\""));
}

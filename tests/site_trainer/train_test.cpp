#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <torch/torch.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <regex>
#include <thread>
#include <tuple>

#include "common/model/model_dir.h"
#include "common/motion/bvh.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/trainer.h"
#include "tests/test_support.h"

namespace {

using sb::test::TempDir;

// Writes `clips` synthetic BVH walks of `style` (150 frames each) into `dir`.
void write_synthetic(const std::filesystem::path& dir, const std::string& style, int clips) {
    auto result = sb::test::run_process({sb::test::executable("synth_motion").string(), "--out",
                                         dir.string(), "--style", style, "--clips",
                                         std::to_string(clips), "--seed", "3", "--frames", "150"});
    INFO(result.err);
    REQUIRE(result.exit_code == 0);
}

sb::site::TrainingSet synthetic_set(const TempDir& dir, const std::string& style, int clips) {
    write_synthetic(dir / "data", style, clips);
    auto set = sb::site::load_training_set(dir / "data", /*frames=*/60, /*stride=*/8);
    REQUIRE(set.ok());
    return std::move(*set);
}

sb::model::DenoiserConfig tiny_for(const sb::site::TrainingSet& set) {
    auto config =
        sb::model::preset_config("tiny", set.layout.feature_dim(), set.layout.condition_dim());
    REQUIRE(config.ok());
    return *config;
}

bool same_tensors(const sb::bundle::TensorMap& a, const sb::bundle::TensorMap& b) {
    if (a.size() != b.size()) return false;
    for (const auto& [name, tensor] : a) {
        auto it = b.find(name);
        if (it == b.end() || !torch::equal(tensor, it->second)) {
            UNSCOPED_INFO("tensor differs: " << name);
            return false;
        }
    }
    return true;
}

std::string slurp(const std::filesystem::path& path) {
    auto bytes = sb::util::read_file(path, 1 << 28);
    REQUIRE(bytes.ok());
    return *bytes;
}

}  // namespace

TEST_CASE("train: clips are standardized per channel", "[site][train]") {
    TempDir dir;
    auto set = synthetic_set(dir, "sneaky", 2);
    CHECK(set.files == 2);
    CHECK(set.features.size(0) == 2 * ((150 - 60) / 8 + 1));
    CHECK(set.features.size(1) == 60);
    auto flat = set.features.reshape({-1, set.features.size(2)});
    at::Tensor channel_mean = flat.mean(0);
    at::Tensor channel_std = (flat - channel_mean).square().mean(0).sqrt();
    // Channels with spread are at mean 0 / std 1; constant channels stay at 0 (floored std).
    CHECK(channel_mean.abs().max().item<float>() < 1e-3);
    CHECK(channel_std.max().item<float>() == Approx(1.0).epsilon(1e-3));
}

TEST_CASE("train: condition dropout with p = 1 makes the output independent of the condition",
          "[site][train]") {
    torch::manual_seed(4);
    CHECK_FALSE(sb::site::condition_keep_mask(64, 1.0).any().item<bool>());
    CHECK(sb::site::condition_keep_mask(64, 0.0).all().item<bool>());
    auto kept = sb::site::condition_keep_mask(4000, 0.25).to(torch::kFloat).mean().item<float>();
    CHECK(kept == Approx(0.75).margin(0.03));

    auto config = sb::model::preset_config("tiny", 40, 3);
    REQUIRE(config.ok());
    sb::model::Denoiser model(*config);
    model->eval();
    torch::NoGradGuard no_grad;
    auto x = torch::randn({3, 60, 40});
    auto t = torch::tensor({5, 500, 995}, torch::kLong);
    auto cond_a = torch::randn({3, 60, 3});
    auto cond_b = torch::randn({3, 60, 3}) * 2 + 1;
    auto drop_all = sb::site::condition_keep_mask(3, 1.0);
    CHECK(torch::equal(model(x, t, cond_a, drop_all), model(x, t, cond_b, drop_all)));
}

TEST_CASE(
    "train: a tiny model's loss on synthetic clips falls by at least half, the position "
    "loss's too",
    "[site][train]") {
    TempDir dir;
    auto set = synthetic_set(dir, "sneaky", 3);
    sb::site::TrainerOptions options;
    options.batch = 16;
    options.seed = 1;
    options.position_weight = GENERATE(0.0, 1.0);
    const auto positions = sb::site::BodyPositions::make(set.layout, set.standardization).value();
    sb::site::Trainer trainer(tiny_for(set), options, set.features, set.condition, {}, positions);
    double first = 0, last = 0;  // of the position loss
    for (int i = 0; i < 300; ++i) {
        const sb::site::StepLoss loss = trainer.step();
        if (i < 20) first += loss.position / 20;
        if (i >= 280) last += loss.position / 20;
        REQUIRE(loss.total ==
                Approx(loss.x0 + loss.velocity + options.position_weight * loss.position)
                    .epsilon(1e-4));
    }
    INFO("first " << trainer.first_loss() << " final " << trainer.final_loss() << "; position "
                  << first << " -> " << last);
    CHECK(trainer.final_loss() < 0.5 * trainer.first_loss());
    CHECK(std::isfinite(trainer.final_loss()));
    if (options.position_weight > 0) {
        CHECK(first > 0);
        CHECK(last < 0.5 * first);
    } else {
        CHECK(first == 0);  // off: not computed
    }
}

TEST_CASE("train: interrupted and resumed training equals uninterrupted training",
          "[site][train]") {
    TempDir dir;
    auto set = synthetic_set(dir, "happy", 2);
    sb::site::TrainerOptions options;
    options.batch = 8;
    options.seed = 9;
    // Without and with the position loss (train's default).
    options.position_weight = GENERATE(0.0, 1.0);
    const auto positions = sb::site::BodyPositions::make(set.layout, set.standardization).value();
    const auto config = tiny_for(set);
    auto make = [&] {
        return sb::site::Trainer(config, options, set.features, set.condition, {}, positions);
    };

    sb::site::Trainer straight = make();
    for (int i = 0; i < 14; ++i) straight.step();  // crosses an epoch boundary (24 clips)

    {
        sb::site::Trainer first = make();
        for (int i = 0; i < 5; ++i) first.step();
        REQUIRE(sb::site::write_checkpoint(dir / "ckpt.safetensors", first).ok());
        // Work after the checkpoint is lost, as when a run is killed.
        first.step();
    }
    sb::site::Trainer resumed = make();
    REQUIRE(sb::site::read_checkpoint(dir / "ckpt.safetensors", resumed).ok());
    CHECK(resumed.steps_done() == 5);
    for (int i = 0; i < 9; ++i) resumed.step();

    CHECK(same_tensors(resumed.checkpoint_tensors(), straight.checkpoint_tensors()));
    CHECK(resumed.checkpoint_state() == straight.checkpoint_state());
    CHECK(resumed.final_loss() == straight.final_loss());
}

TEST_CASE("train: a checkpoint is refused for other data or options", "[site][train]") {
    TempDir dir;
    auto set = synthetic_set(dir, "tired", 2);
    sb::site::TrainerOptions options;
    options.batch = 4;
    const auto config = tiny_for(set);
    sb::site::Trainer trainer(config, options, set.features, set.condition);
    trainer.step();
    REQUIRE(sb::site::write_checkpoint(dir / "ckpt.safetensors", trainer).ok());

    sb::site::TrainerOptions other_seed = options;
    other_seed.seed = 5;
    sb::site::Trainer seeded(config, other_seed, set.features, set.condition);
    auto status = sb::site::read_checkpoint(dir / "ckpt.safetensors", seeded);
    CHECK_THAT(status.message(), Catch::Contains("options"));

    sb::site::Trainer other_data(config, options, set.features * 2, set.condition);
    status = sb::site::read_checkpoint(dir / "ckpt.safetensors", other_data);
    CHECK_THAT(status.message(), Catch::Contains("training data differ"));

    auto bytes = slurp(dir / "ckpt.safetensors");
    bytes.resize(bytes.size() - 10);
    REQUIRE(sb::util::write_file_atomic(dir / "ckpt.safetensors", bytes).ok());
    sb::site::Trainer truncated(config, options, set.features, set.condition);
    CHECK_FALSE(sb::site::read_checkpoint(dir / "ckpt.safetensors", truncated).ok());
}

namespace {

// Starts `argv` with stdout/stderr in files under `dir`; returns the child's pid.
pid_t spawn(const std::vector<std::string>& argv, const std::filesystem::path& dir) {
    pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
        int out = ::open((dir / "stdout").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        int err = ::open((dir / "stderr").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        ::dup2(out, 1);
        ::dup2(err, 2);
        std::vector<char*> args;
        for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
        args.push_back(nullptr);
        ::execv(args[0], args.data());
        ::_exit(127);
    }
    return pid;
}

int wait_exit(pid_t pid) {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0) {
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::vector<std::string> train_args(const std::filesystem::path& data,
                                    const std::filesystem::path& out, int64_t steps) {
    return {sb::test::executable("site_trainer").string(),
            "train",
            "--data",
            data.string(),
            "--style",
            "happy",
            "--out",
            out.string(),
            "--preset",
            "tiny",
            "--batch",
            "8",
            "--seed",
            "2",
            "--steps",
            std::to_string(steps),
            "--checkpoint-every",
            "3"};
}

}  // namespace

TEST_CASE("train: Ctrl-C checkpoints, and --resume then gives the uninterrupted model",
          "[site][train]") {
    TempDir dir;
    write_synthetic(dir / "data", "happy", 2);
    std::filesystem::create_directories(dir / "logs");

    // Interrupt a long run once its first checkpoint is on disk.
    std::filesystem::path interrupted = dir / "interrupted";
    pid_t pid = spawn(train_args(dir / "data", interrupted, 100000), dir / "logs");
    auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
    while (!std::filesystem::exists(interrupted / "checkpoint.safetensors") &&
           std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    // Without a checkpoint by the guard the run is stopped and the test fails here: a Ctrl-C then
    // would still write one, and the checks below would pass on a run that never checkpointed.
    const bool checkpointed = std::filesystem::exists(interrupted / "checkpoint.safetensors");
    if (!checkpointed) {
        ::kill(pid, SIGKILL);
        (void)wait_exit(pid);
    }
    INFO("no checkpoint within 5 minutes (--checkpoint-every 3)");
    REQUIRE(checkpointed);
    ::kill(pid, SIGINT);
    int code = wait_exit(pid);
    std::string err = slurp(dir / "logs" / "stderr");
    INFO(err);
    REQUIRE(code == 1);
    std::smatch match;
    REQUIRE(std::regex_search(err, match, std::regex("interrupted at step ([0-9]+) of 100000")));
    CHECK_THAT(err, Catch::Contains("--resume"));
    CHECK_FALSE(std::filesystem::exists(interrupted / "manifest.json"));
    const int64_t stopped_at = std::stoll(match[1]);
    const int64_t total = stopped_at + 4;

    auto resumed = sb::test::run_process([&] {
        auto a = train_args(dir / "data", interrupted, total);
        a.push_back("--resume");
        return a;
    }());
    INFO(resumed.err);
    REQUIRE(resumed.exit_code == 0);

    std::filesystem::path straight = dir / "straight";
    auto uninterrupted = sb::test::run_process(train_args(dir / "data", straight, total));
    INFO(uninterrupted.err);
    REQUIRE(uninterrupted.exit_code == 0);

    CHECK(slurp(interrupted / "weights.safetensors") == slurp(straight / "weights.safetensors"));
    CHECK(slurp(interrupted / "manifest.json") == slurp(straight / "manifest.json"));
    auto model = sb::model::load_model_dir(interrupted);
    REQUIRE(model.ok());
    CHECK(model->manifest.training.steps == total);
    CHECK(model->manifest.style == "happy");
}

TEST_CASE("train: bad input is refused with the cause and nothing is lost", "[site][train]") {
    TempDir dir;
    write_synthetic(dir / "data", "stiff", 1);
    auto site_trainer = sb::test::executable("site_trainer").string();

    auto missing = sb::test::run_process({site_trainer, "train", "--data", (dir / "nope").string(),
                                          "--style", "stiff", "--out", (dir / "m").string()});
    CHECK(missing.exit_code == 1);
    CHECK_THAT(missing.err, Catch::Contains("nope"));

    auto bad_style =
        sb::test::run_process({site_trainer, "train", "--data", (dir / "data").string(), "--style",
                               "Stiff Walk", "--out", (dir / "m").string()});
    CHECK(bad_style.exit_code == 2);
    CHECK_THAT(bad_style.err, Catch::Contains("a-z"));

    auto bad_preset =
        sb::test::run_process({site_trainer, "train", "--data", (dir / "data").string(), "--style",
                               "stiff", "--out", (dir / "m").string(), "--preset", "huge"});
    CHECK(bad_preset.exit_code == 2);

    auto no_checkpoint = sb::test::run_process(
        {site_trainer, "train", "--data", (dir / "data").string(), "--style", "stiff", "--out",
         (dir / "m").string(), "--preset", "tiny", "--resume"});
    CHECK(no_checkpoint.exit_code == 1);
    CHECK_THAT(no_checkpoint.err, Catch::Contains("no checkpoint"));

    auto trained = sb::test::run_process({site_trainer, "train", "--data", (dir / "data").string(),
                                          "--style", "stiff", "--out", (dir / "m").string(),
                                          "--preset", "tiny", "--steps", "2", "--batch", "4"});
    REQUIRE(trained.exit_code == 0);
    std::string weights = slurp(dir / "m" / "weights.safetensors");
    auto again = sb::test::run_process({site_trainer, "train", "--data", (dir / "data").string(),
                                        "--style", "stiff", "--out", (dir / "m").string(),
                                        "--preset", "tiny", "--steps", "2", "--batch", "4"});
    CHECK(again.exit_code == 1);
    CHECK_THAT(again.err, Catch::Contains("--resume"));
    CHECK(slurp(dir / "m" / "weights.safetensors") == weights);

    auto other_seed =
        sb::test::run_process({site_trainer, "train", "--data", (dir / "data").string(), "--style",
                               "stiff", "--out", (dir / "m").string(), "--preset", "tiny",
                               "--steps", "3", "--batch", "4", "--seed", "8", "--resume"});
    CHECK(other_seed.exit_code == 1);
    CHECK_THAT(other_seed.err, Catch::Contains("same --batch, --seed"));
    CHECK(slurp(dir / "m" / "weights.safetensors") == weights);
}

TEST_CASE(
    "train: joint names are published stripped of namespaces, one it cannot publish is "
    "refused with how to rename it",
    "[site][train][files]") {
    TempDir dir;
    write_synthetic(dir / "synth", "stiff", 1);
    const std::filesystem::path synth = *std::filesystem::directory_iterator(dir / "synth");
    auto motion = sb::motion::read_bvh(synth);
    REQUIRE(motion.ok());
    auto site_trainer = sb::test::executable("site_trainer").string();

    // An exporter's namespace ("mixamorig:") is not published: the manifest has the bare names.
    sb::motion::Motion namespaced = *motion;
    for (auto& joint : namespaced.skeleton.joints) joint.name = "mixamorig:" + joint.name;
    std::filesystem::create_directories(dir / "mixamo");
    REQUIRE(sb::motion::write_bvh(dir / "mixamo" / "walk.bvh", namespaced).ok());
    // Under umask 022 the checkpoint (weights and optimizer state of a run on private data) is
    // the owner's alone; the model's weights and manifest, made to be published, follow the umask.
    const mode_t old_mask = ::umask(022);
    auto trained = sb::test::run_process(
        {site_trainer, "train", "--data", (dir / "mixamo").string(), "--style", "stiff", "--out",
         (dir / "m").string(), "--preset", "tiny", "--steps", "2", "--batch", "4"});
    ::umask(old_mask);
    INFO(trained.err);
    REQUIRE(trained.exit_code == 0);
    auto manifest = sb::json::parse(slurp(dir / "m" / "manifest.json"));
    REQUIRE(manifest.ok());
    const auto& joints = manifest->find("layout")->find("skeleton")->find("joints")->as_array();
    REQUIRE(joints.size() == motion->skeleton.joints.size());
    for (size_t j = 0; j < joints.size(); ++j) {
        CHECK(joints[j].find("name")->as_string() == motion->skeleton.joints[j].name);
    }
    auto mode = [](const std::filesystem::path& path) {
        struct stat st {};
        REQUIRE(::stat(path.c_str(), &st) == 0);
        return st.st_mode & 0777;
    };
    CHECK(mode(dir / "m" / "checkpoint.safetensors") == 0600);
    CHECK(mode(dir / "m" / "weights.safetensors") == 0644);
    CHECK(mode(dir / "m" / "manifest.json") == 0644);

    // A name outside the set, or longer than 32 bytes: refused before any training, with the
    // rule and a name that would do.
    for (const auto& [name, cause, suggestion] :
         std::vector<std::tuple<std::string, std::string, std::string>>{
             {"Jane Doe, MRN 0012345", "holds a character other than letters, digits",
              "'Jane Doe_ MRN 0012345'"},
             {"LeftUpLeg_of_patient_born_1960_01_01", "is 36 bytes, more than 32",
              "'LeftUpLeg_of_patient_born_1960_0'"}}) {
        INFO(name);
        sb::motion::Motion renamed = *motion;
        renamed.skeleton.joints[3].name = name;
        const std::filesystem::path data = dir / ("bad" + std::to_string(name.size()));
        std::filesystem::create_directories(data);
        REQUIRE(sb::motion::write_bvh(data / "walk.bvh", renamed).ok());
        auto refused = sb::test::run_process({site_trainer, "train", "--data", data.string(),
                                              "--style", "stiff", "--out", (dir / "never").string(),
                                              "--preset", "tiny", "--steps", "2", "--batch", "4"});
        CHECK(refused.exit_code == 1);
        CHECK_THAT(refused.err, Catch::Contains("joint name '" + name + "' " + cause));
        CHECK_THAT(refused.err,
                   Catch::Contains("rename it in every training file, e.g. to " + suggestion));
        CHECK_FALSE(std::filesystem::exists(dir / "never" / "weights.safetensors"));
    }
}

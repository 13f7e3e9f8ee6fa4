// The site_trainer commands called in process (run_x + print): keygen, train, sample, publish,
// audit and inspect, on real files in a TempDir.
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <fstream>
#include <sstream>

#include "common/motion/bvh.h"
#include "common/net/identity.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "site_trainer/audit_command.h"
#include "site_trainer/inspect_command.h"
#include "site_trainer/keygen_command.h"
#include "site_trainer/publish_command.h"
#include "site_trainer/sample_command.h"
#include "site_trainer/train_command.h"
#include "tests/common/motion/procedural.h"
#include "tests/test_support.h"

namespace fs = std::filesystem;
using namespace sb;

namespace {

// Three procedural walks of 200 frames at different speeds and turns in `dir`.
void write_walks(const fs::path& dir) {
    REQUIRE(util::ensure_directory(dir).ok());
    for (int i = 0; i < 3; ++i) {
        test::WalkOptions walk;
        walk.frames = 200;
        walk.speed = 1.0 + 0.2 * i;
        walk.turn_rate = 0.2 * i;
        const fs::path file = dir / ("walk_" + std::to_string(i) + ".bvh");
        REQUIRE(motion::write_bvh(file, test::procedural_walk(walk)).ok());
    }
}

site::TrainOptions tiny_training(const fs::path& data, const fs::path& out) {
    site::TrainOptions options;
    options.data_dir = data.string();
    options.style = "brisk";
    options.out_dir = out.string();
    options.preset = "tiny";
    options.steps = 3;
    options.checkpoint_every = 0;
    options.trainer.batch = 4;
    return options;
}

}  // namespace

TEST_CASE("keygen in process: the key pair it writes loads and matches the fingerprint", "[site]") {
    test::TempDir dir;
    site::KeygenOptions options;
    options.out = dir / "keys";
    options.name = "clinic";
    const site::KeygenReport report = site::run_keygen(options).value();
    CHECK(report.secret_key == dir / "keys" / "clinic.key");
    CHECK(report.public_key == dir / "keys" / "clinic.pub");

    const net::SecretIdentity secret = net::read_secret_identity(report.secret_key).value();
    const net::PublicIdentity pub = net::read_public_identity(report.public_key).value();
    CHECK(net::fingerprint(pub) == report.fingerprint);
    CHECK(net::fingerprint(secret.public_identity) == report.fingerprint);
    struct stat st {};
    REQUIRE(::stat(report.secret_key.c_str(), &st) == 0);
    CHECK((st.st_mode & 0777) == 0600);

    std::ostringstream text;
    site::print(report, text);
    CHECK_THAT(text.str(), Catch::Contains("fingerprint: " + report.fingerprint + "\n"));

    // Never overwrites a key: the second call fails and the first key still loads.
    CHECK_FALSE(site::run_keygen(options).ok());
    CHECK(net::fingerprint(net::read_public_identity(report.public_key).value()) ==
          report.fingerprint);
    // The usage check of the command applies to the call.
    options.name = "../escape";
    CHECK(site::run_keygen(options).status().code() == StatusCode::kInvalidArgument);
}

TEST_CASE("inspect in process: a data directory that does not exist is an error naming it",
          "[site][inspect]") {
    test::TempDir dir;
    site::InspectOptions options;
    options.data_dir = (dir / "no-such-dir").string();
    const auto report = site::run_inspect(options);
    REQUIRE_FALSE(report.ok());
    CHECK_THAT(report.status().message(), Catch::Contains("no-such-dir"));
}

TEST_CASE("train and sample in process: a tiny model is written, refused twice, then sampled",
          "[site][model]") {
    test::TempDir dir;
    write_walks(dir / "data");
    const fs::path model = dir / "model";

    const site::TrainReport trained = site::run_train(tiny_training(dir / "data", model)).value();
    CHECK(trained.steps == 3);
    CHECK(trained.style == "brisk");
    CHECK(trained.clips > 0);
    CHECK_FALSE(trained.privacy.has_value());
    CHECK(fs::is_regular_file(model / "manifest.json"));
    CHECK(fs::is_regular_file(model / "weights.safetensors"));
    std::ostringstream json;
    site::print(trained, /*json=*/true, json);
    const json::Value summary = json::parse(json.str()).value();
    CHECK(summary.find("steps")->as_int() == 3);
    CHECK(summary.find("model")->as_string() == model.string());

    // A second run into the same directory would lose the first model: refused, naming it.
    const auto again = site::run_train(tiny_training(dir / "data", model));
    REQUIRE_FALSE(again.ok());
    CHECK(again.status().code() == StatusCode::kAlreadyExists);
    CHECK_THAT(again.status().message(), Catch::StartsWith(model.string()));
    // --resume without a checkpoint names the file it looked for.
    site::TrainOptions resume = tiny_training(dir / "data", dir / "other");
    resume.resume = true;
    const auto resumed = site::run_train(resume);
    REQUIRE_FALSE(resumed.ok());
    CHECK(resumed.status().code() == StatusCode::kNotFound);
    CHECK_THAT(resumed.status().message(), Catch::Contains("checkpoint.safetensors"));

    site::SampleOptions sample;
    sample.model_dir = model.string();
    sample.out_dir = (dir / "samples").string();
    sample.count = 2;
    sample.steps = 4;
    const site::SampleReport sampled = site::run_sample(sample).value();
    CHECK(sampled.style == "brisk");
    CHECK(sampled.condition == "straight_walk");
    REQUIRE(sampled.files.size() == 2);
    CHECK(sampled.files[0] == (dir / "samples" / "brisk_sample_000.bvh").string());
    for (const std::string& file : sampled.files) {
        const motion::Motion motion = motion::read_bvh(file).value();
        CHECK(motion.frames() == 60);  // the tiny preset's clip length
    }
    std::ostringstream listed;
    site::print(sampled, /*json=*/false, listed);
    CHECK(listed.str() == sampled.files[0] + "\n" + sampled.files[1] + "\n");
}

TEST_CASE("publish and audit in process: bad inputs fail before anything is sent or run",
          "[site]") {
    test::TempDir dir;
    site::PublishOptions publish;
    publish.model_dir = (dir / "model").string();
    publish.key = (dir / "site.key").string();
    publish.coordinator = "localhost:5555";
    publish.coordinator_key = (dir / "coordinator.pub").string();
    const auto bad_endpoint = site::run_publish(publish);
    REQUIRE_FALSE(bad_endpoint.ok());
    CHECK(bad_endpoint.status().code() == StatusCode::kInvalidArgument);
    CHECK_THAT(bad_endpoint.status().message(), Catch::Contains("tcp://HOST:PORT"));
    publish.coordinator = "tcp://127.0.0.1:9";
    const auto no_key = site::run_publish(publish);
    REQUIRE_FALSE(no_key.ok());
    CHECK_THAT(no_key.status().message(), Catch::Contains("site.key"));

    site::AuditCommandOptions audit;
    audit.audit.model_dir = dir / "no-model";
    audit.audit.training_dir = dir / "train";
    audit.audit.holdout_dir = dir / "held";
    audit.summary_path = (dir / "summary.json").string();
    const auto no_model = site::run_audit(audit);
    REQUIRE_FALSE(no_model.ok());
    CHECK_THAT(no_model.status().message(), Catch::Contains("no-model"));
    CHECK_FALSE(fs::exists(dir / "summary.json"));
}

// The coordinator's transfers step together when batching is on: what `coordinator serve` runs
// on its worker threads (TransferService::run) gives the motions an unbatched service gives.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <latch>
#include <string>
#include <thread>
#include <vector>

#include "common/motion/bvh.h"
#include "common/util/fs.h"
#include "coordinator/server/transfer_service.h"
#include "coordinator/store/registry.h"
#include "coordinator/store/store.h"
#include "tests/coordinator/federation/walk_models.h"
#include "tests/test_support.h"

using namespace sb;

namespace {

// Largest difference of the joint rotations' quaternion components (unit quaternions).
double rotation_difference(const motion::Motion& a, const motion::Motion& b) {
    REQUIRE(a.local_rotation.size() == b.local_rotation.size());
    double worst = 0;
    for (size_t i = 0; i < a.local_rotation.size(); ++i) {
        const motion::Quat& p = a.local_rotation[i];
        const motion::Quat& q = b.local_rotation[i];
        worst = std::max({worst, std::abs(p.w - q.w), std::abs(p.x - q.x), std::abs(p.y - q.y),
                          std::abs(p.z - q.z)});
    }
    return worst;
}

}  // namespace

TEST_CASE(
    "transfer service: transfers running at once step together and return the motions "
    "of an unbatched service",
    "[coordinator][batching]") {
    test::TempDir dir;
    const auto models = dir / "models";
    test::write_walk_model(models / "stomp" / "1", "stomp", 1);
    test::write_walk_model(models / "glide" / "1", "glide", 2);
    coord::Registry registry(models);
    coord::RegistryEntry from;
    from.style = "stomp";
    from.version = 1;
    coord::RegistryEntry to;
    to.style = "glide";
    to.version = 1;

    struct Job {
        net::TransferRequest request;
        std::string bvh;
        std::string unbatched;
        std::string batched;
    };
    std::vector<Job> jobs;
    for (int i = 0; i < 4; ++i) {
        Job job;
        job.request.from_style = "stomp";
        job.request.to_style = "glide";
        job.request.method = i % 2 == 0 ? "kmcg" : "vanilla";
        job.request.steps = 8;
        job.request.seed = i;
        job.bvh = test::walk_bvh(i < 2 ? 60 : 90, 0.5 * i);  // 90 frames: two windows
        jobs.push_back(std::move(job));
    }
    coord::TransferService unbatched(registry, 4);
    CHECK_FALSE(unbatched.batch_stats().has_value());
    for (Job& job : jobs) {
        auto out = unbatched.run(job.request, job.bvh, from, to);
        REQUIRE(out.ok());
        job.unbatched = *out;
    }

    coord::TransferService batched(registry, 4,
                                   diffusion::BatchOptions{.max_batch = 8, .queue_delay_ms = 1000});
    // Every transfer waits at its first step until all four have their models bound, so they
    // step together from the first call on (decided by this latch, not by the clock).
    std::latch all_started(static_cast<std::ptrdiff_t>(jobs.size()));
    std::vector<std::thread> workers;
    for (Job& job : jobs) {
        workers.emplace_back([&] {
            bool first = true;
            coord::TransferControl control;
            control.interrupted = [&]() -> Status {
                if (first) {
                    first = false;
                    all_started.arrive_and_wait();
                }
                return {};
            };
            auto out = batched.run(job.request, job.bvh, from, to, control);
            if (out.ok()) job.batched = *out;
        });
    }
    for (std::thread& t : workers) t.join();

    const auto stats = batched.batch_stats();
    REQUIRE(stats.has_value());
    INFO("forward calls " << stats->forward_calls << ", shared " << stats->shared_calls
                          << ", most transfers in one call " << stats->max_requests);
    CHECK(stats->shared_calls > 0);
    CHECK(stats->max_requests >= 2);
    for (size_t i = 0; i < jobs.size(); ++i) {
        INFO("job " << i << " (" << jobs[i].request.method << ")");
        REQUIRE_FALSE(jobs[i].batched.empty());
        auto a = motion::parse_bvh(jobs[i].unbatched, "unbatched");
        auto b = motion::parse_bvh(jobs[i].batched, "batched");
        REQUIRE(a.ok());
        REQUIRE(b.ok());
        CHECK(rotation_difference(*a, *b) <= 1e-5);
    }
}

TEST_CASE("transfer service: coordinator.json keeps the batch settings and refuses bad ones",
          "[coordinator][batching]") {
    test::TempDir dir;
    coord::StoreConfig config;
    config.transfer_batch = 16;
    config.transfer_batch_delay_ms = 5;
    REQUIRE(coord::init_store(dir / "store", config).ok());
    const coord::StorePaths paths{dir / "store"};
    auto read = coord::read_config(paths);
    REQUIRE(read.ok());
    CHECK(read->transfer_batch == 16);
    CHECK(read->transfer_batch_delay_ms == 5);

    CHECK(coord::StoreConfig{}.transfer_batch == 1);  // off unless asked for
    for (const char* bad :
         {R"("transfer_batch": 0)", R"("transfer_batch": 257)", R"("transfer_batch_delay_ms": -1)",
          R"("transfer_batch_delay_ms": 5000)"}) {
        INFO(bad);
        const std::string text =
            std::string(R"({"format": "stylebridge-coordinator", "version": 1, )") + bad + "}";
        REQUIRE(util::write_file_atomic(paths.config(), text).ok());
        auto refused = coord::read_config(paths);
        REQUIRE_FALSE(refused.ok());
        CHECK_THAT(refused.status().message(), Catch::Contains("transfer_batch"));
        CHECK_THAT(refused.status().message(), Catch::Contains("coordinator.json"));
    }
}

#include "common/diffusion/batched_steps.h"

#include <torch/torch.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "common/diffusion/transfer.h"
#include "tests/common/diffusion/bridge_fixture.h"

using namespace sb;
using namespace sb::diffusion;

namespace {

// The largest difference between two transfers' outputs relative to the reference's largest
// magnitude, over the root positions and (separately) the joint rotations' components.
struct Difference {
    double position = 0;  // max |a - b| / max |reference| over root positions
    double rotation = 0;  // the same over quaternion components
};

Difference relative_difference(const motion::Motion& reference, const motion::Motion& other) {
    REQUIRE(reference.frames() == other.frames());
    REQUIRE(reference.local_rotation.size() == other.local_rotation.size());
    double position_scale = 0, position_diff = 0, rotation_scale = 0, rotation_diff = 0;
    for (size_t i = 0; i < reference.root_position.size(); ++i) {
        const motion::Vec3& a = reference.root_position[i];
        const motion::Vec3& b = other.root_position[i];
        for (auto [u, v] : {std::pair{a.x, b.x}, {a.y, b.y}, {a.z, b.z}}) {
            position_scale = std::max(position_scale, std::abs(u));
            position_diff = std::max(position_diff, std::abs(u - v));
        }
    }
    for (size_t i = 0; i < reference.local_rotation.size(); ++i) {
        const motion::Quat& a = reference.local_rotation[i];
        const motion::Quat& b = other.local_rotation[i];
        for (auto [u, v] : {std::pair{a.w, b.w}, {a.x, b.x}, {a.y, b.y}, {a.z, b.z}}) {
            rotation_scale = std::max(rotation_scale, std::abs(u));
            rotation_diff = std::max(rotation_diff, std::abs(u - v));
        }
    }
    return {position_diff / position_scale, rotation_diff / rotation_scale};
}

struct Job {
    motion::Motion input;
    TransferOptions options;
    motion::Motion reference;  // unbatched
    motion::Motion batched;
};

TransferOptions options_for(TransferMethod method, uint64_t seed) {
    TransferOptions options;
    options.method = method;
    options.steps = 12;
    options.seed = seed;
    return options;
}

// Waits until `ready` holds; false if it did not within 60 s. The 60 s is a guard against a
// batcher that never gets there (what is waited for comes within milliseconds), not a timing:
// the caller fails the test on false.
template <typename F>
bool wait_for(F&& ready) {
    const auto guard = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!ready()) {
        if (std::chrono::steady_clock::now() >= guard) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    return true;
}

// Runs every job's batched transfer on its own thread, as `coordinator serve` does.
void run_batched(StepBatcher& batcher, std::vector<Job>& jobs, const StyleModel& source,
                 const StyleModel& target) {
    std::vector<std::thread> threads;
    for (Job& job : jobs) {
        threads.emplace_back([&] {
            auto out = transfer_motion(source, target, job.input, job.options, {},
                                       batcher.window_denoisers());
            if (out.ok()) job.batched = std::move(*out);
        });
    }
    for (std::thread& t : threads) t.join();
}

}  // namespace

TEST_CASE(
    "batched steps: concurrent transfers equal their unbatched results (vanilla, KMCG, "
    "long motions in windows, short ones at their own length)",
    "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source_style = test::make_tiny_style(skeleton, 21);
    const auto target_style = test::make_tiny_style(skeleton, 22);
    const StyleModel source = source_style.view("a");
    const StyleModel target = target_style.view("b");
    // One window (60 frames), a short motion (45: its own group of rows), and a long one (150
    // frames: 4 windows of the 60-frame model, which always go into one call together).
    std::vector<Job> jobs;
    uint64_t seed = 1;
    for (int frames : {60, 45, 150, 60}) {
        for (TransferMethod method : {TransferMethod::kVanilla, TransferMethod::kKmcg}) {
            Job job;
            job.input =
                test::procedural_walk(skeleton, frames, 30.0, 1.0 + 0.1 * static_cast<double>(seed),
                                      0.2, static_cast<double>(seed));
            job.options = options_for(method, seed);
            // Grids of 10, 12 and 14 steps: rows of one call sit at different diffusion times.
            job.options.steps = 10 + 2 * static_cast<int>(seed % 3);
            ++seed;
            job.reference = transfer_motion(source, target, job.input, job.options).value();
            jobs.push_back(std::move(job));
        }
    }
    BatchOptions options;
    options.max_batch = 8;
    options.queue_delay_ms = 1000;  // batches form when every transfer waits, not by the clock
    StepBatcher batcher(options);
    // All first calls queue before any runs, so they start together and share calls.
    batcher.hold();
    // (Released also when the guard ends the wait, so that the transfers finish; the test fails.)
    bool all_queued = false;
    std::thread release([&] {
        all_queued = wait_for([&] { return batcher.queued() == static_cast<int>(jobs.size()); });
        batcher.release();
    });
    run_batched(batcher, jobs, source, target);
    release.join();
    REQUIRE(all_queued);

    const BatchStats stats = batcher.stats();
    INFO("forward calls " << stats.forward_calls << ", shared " << stats.shared_calls
                          << ", most rows " << stats.max_rows << ", most transfers "
                          << stats.max_requests);
    CHECK(stats.shared_calls > 0);
    CHECK(stats.max_requests >= 2);
    CHECK(stats.backward_calls > 0);
    CHECK(stats.max_shared_rows <= options.max_batch);
    CHECK(batcher.clients() == 0);
    for (size_t i = 0; i < jobs.size(); ++i) {
        const Job& job = jobs[i];
        INFO("job " << i << ": " << job.input.frames() << " frames, "
                    << transfer_method_name(job.options.method));
        REQUIRE(job.batched.frames() == job.input.frames());
        const Difference d = relative_difference(job.reference, job.batched);
        INFO("relative difference: positions " << d.position << ", rotations " << d.rotation);
        CHECK(d.position <= 1e-5);
        CHECK(d.rotation <= 1e-5);
    }
}

TEST_CASE(
    "batched steps: a transfer joining another mid-run shares its calls at other step "
    "indices and both equal their unbatched results",
    "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto source_style = test::make_tiny_style(skeleton, 31);
    const auto target_style = test::make_tiny_style(skeleton, 32);
    const StyleModel source = source_style.view("a");
    const StyleModel target = target_style.view("b");
    const motion::Motion first_input = test::procedural_walk(skeleton, 60, 30.0, 1.1, 0.1, 0.0);
    const motion::Motion second_input = test::procedural_walk(skeleton, 60, 30.0, 1.4, -0.2, 1.0);
    TransferOptions options = options_for(TransferMethod::kKmcg, 5);
    options.steps = 20;
    options.renoise_time = 0;  // a full inversion: the first is well ahead when the second joins
    options.invert_time = 999;
    const motion::Motion first_reference =
        transfer_motion(source, target, first_input, options).value();
    const motion::Motion second_reference =
        transfer_motion(source, target, second_input, options).value();

    BatchOptions batch_options;
    batch_options.queue_delay_ms = 1000;
    StepBatcher batcher(batch_options);
    std::promise<void> first_at_step_8;
    std::promise<void> second_joined;
    std::shared_future<void> joined = second_joined.get_future().share();
    bool signalled = false;
    motion::Motion first_out, second_out;
    std::thread first([&] {
        // At its 8th inversion step the first transfer waits until the second is bound to
        // the batcher (its first model call comes next): from there on they step together.
        const TransferProgress progress = [&](std::string_view phase, int done, int) {
            if (phase == "invert" && done == 8 && !signalled) {
                signalled = true;
                first_at_step_8.set_value();
                joined.wait();
            }
        };
        first_out = transfer_motion(source, target, first_input, options, progress,
                                    batcher.window_denoisers())
                        .value();
    });
    first_at_step_8.get_future().wait();
    std::thread second([&] {
        second_out =
            transfer_motion(source, target, second_input, options, {}, batcher.window_denoisers())
                .value();
    });
    const bool both_in = wait_for([&] { return batcher.clients() == 2; });
    second_joined.set_value();
    first.join();
    second.join();
    REQUIRE(both_in);

    const BatchStats stats = batcher.stats();
    INFO("forward calls " << stats.forward_calls << ", shared " << stats.shared_calls);
    // 20 inversion and 20 KMCG decoding calls each; the 12 inversion steps the first has left
    // are shared, then each decodes while the other inverts, then 8 decoding steps are shared.
    CHECK(stats.shared_calls >= 12);
    CHECK(stats.forward_calls < 80);
    const Difference a = relative_difference(first_reference, first_out);
    const Difference b = relative_difference(second_reference, second_out);
    INFO("first: " << a.position << ", " << a.rotation << "; second: " << b.position << ", "
                   << b.rotation);
    CHECK(a.position <= 1e-5);
    CHECK(a.rotation <= 1e-5);
    CHECK(b.position <= 1e-5);
    CHECK(b.rotation <= 1e-5);
}

TEST_CASE(
    "batched steps: no shared call holds more windows than max_batch, a longer motion "
    "runs alone",
    "[diffusion]") {
    const auto skeleton = test::test_skeleton();
    const auto style = test::make_tiny_style(skeleton, 41);
    const StyleModel model = style.view("a");
    std::vector<Job> jobs;
    for (int i = 0; i < 5; ++i) {
        Job job;
        job.input = test::procedural_walk(skeleton, 60, 30.0, 1.0 + 0.1 * i, 0.0, i);
        job.options = options_for(TransferMethod::kVanilla, static_cast<uint64_t>(i));
        job.options.steps = 6;
        job.reference = transfer_motion(model, model, job.input, job.options).value();
        jobs.push_back(std::move(job));
    }
    Job long_job;  // 150 frames: 4 windows
    long_job.input = test::procedural_walk(skeleton, 150, 30.0);
    long_job.options = options_for(TransferMethod::kVanilla, 9);
    long_job.options.steps = 6;
    long_job.options.path_guidance = 0.75;  // guided: 2 rows per window in decoding
    long_job.reference = transfer_motion(model, model, long_job.input, long_job.options).value();
    jobs.push_back(std::move(long_job));

    BatchOptions options;
    options.max_batch = 3;
    options.queue_delay_ms = 1000;
    StepBatcher batcher(options);
    batcher.hold();
    bool all_queued = false;
    std::thread release([&] {
        all_queued = wait_for([&] { return batcher.queued() == static_cast<int>(jobs.size()); });
        batcher.release();
    });
    run_batched(batcher, jobs, model, model);
    release.join();
    REQUIRE(all_queued);

    const BatchStats stats = batcher.stats();
    INFO("forward calls " << stats.forward_calls << ", most rows " << stats.max_rows
                          << ", most rows shared " << stats.max_shared_rows);
    CHECK(stats.max_shared_rows == 3);  // 5 one-window calls queued at once: 3 go first
    // The long motion's 4 windows alone, twice over in the guided decoding ([x; x] rows).
    CHECK(stats.max_rows == 8);
    for (const Job& job : jobs) {
        const Difference d = relative_difference(job.reference, job.batched);
        CHECK(d.rotation <= 1e-5);
    }
}

TEST_CASE("batched steps: options are validated", "[diffusion]") {
    BatchOptions options;
    CHECK(options.validate().ok());
    options.max_batch = 0;
    CHECK_FALSE(options.validate().ok());
    options.max_batch = 4;
    options.queue_delay_ms = -1;
    CHECK_FALSE(options.validate().ok());
    options.queue_delay_ms = std::nan("");
    CHECK_FALSE(options.validate().ok());
    options.queue_delay_ms = 5;
    options.torch_threads = 0;
    CHECK_FALSE(options.validate().ok());
}

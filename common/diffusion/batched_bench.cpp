#include "common/diffusion/batched_bench.h"

#include <ATen/Parallel.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <string>
#include <thread>

namespace sb::diffusion {
namespace {

using Clock = std::chrono::steady_clock;

double process_cpu_s() {
    timespec ts{};
    ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

double percentile(std::vector<double> values, double p) {
    std::sort(values.begin(), values.end());
    const auto index = static_cast<size_t>(std::lround(p * static_cast<double>(values.size() - 1)));
    return values[index];
}

// Largest |a - b| over the joint rotations' components (unit quaternions: relative to 1).
double rotation_difference(const motion::Motion& a, const motion::Motion& b) {
    if (a.local_rotation.size() != b.local_rotation.size()) return INFINITY;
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

Result<ConcurrentTransferBench> bench_concurrent_transfers(
    const StyleModel& source, const StyleModel& target, const std::vector<motion::Motion>& inputs,
    const TransferOptions& options, int concurrency, int rounds, const BatchOptions& batching) {
    if (concurrency < 1 || rounds < 1 || inputs.empty()) {
        return Status::invalid_argument(
            "concurrent transfer bench: needs concurrency >= 1, "
            "rounds >= 1 and at least one motion");
    }
    SB_RETURN_IF_ERROR(batching.validate());
    SB_RETURN_IF_ERROR(transfer_motion(source, target, inputs.front(), options).status());

    const size_t total = static_cast<size_t>(concurrency) * static_cast<size_t>(rounds);
    auto run = [&](const WindowDenoiserFactory& denoisers, std::vector<motion::Motion>& outputs,
                   ConcurrentTransferTimes& times) -> Status {
        outputs.assign(total, {});
        std::vector<double> latency_ms(total, 0.0);
        std::vector<Status> errors(static_cast<size_t>(concurrency));
        std::vector<std::thread> threads;
        const Clock::time_point start = Clock::now();
        const double cpu_start = process_cpu_s();
        for (int i = 0; i < concurrency; ++i) {
            threads.emplace_back([&, i] {
                at::set_num_threads(batching.torch_threads);
                const motion::Motion& input = inputs[static_cast<size_t>(i) % inputs.size()];
                for (int r = 0; r < rounds; ++r) {
                    const size_t index = static_cast<size_t>(i * rounds + r);
                    const Clock::time_point begin = Clock::now();
                    try {
                        Result<motion::Motion> out =
                            transfer_motion(source, target, input, options, {}, denoisers);
                        if (!out.ok()) {
                            errors[static_cast<size_t>(i)] = out.status();
                            return;
                        }
                        outputs[index] = std::move(*out);
                    } catch (const std::exception& e) {
                        errors[static_cast<size_t>(i)] = Status::internal(e.what());
                        return;
                    }
                    latency_ms[index] =
                        std::chrono::duration<double, std::milli>(Clock::now() - begin).count();
                }
            });
        }
        for (std::thread& t : threads) t.join();
        times.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
        times.cpu_s = process_cpu_s() - cpu_start;
        for (const Status& e : errors) SB_RETURN_IF_ERROR(e);
        times.transfers_per_s = static_cast<double>(total) / times.wall_s;
        times.transfers_per_cpu_s = static_cast<double>(total) / times.cpu_s;
        times.p50_ms = percentile(latency_ms, 0.5);
        times.p95_ms = percentile(latency_ms, 0.95);
        return {};
    };

    ConcurrentTransferBench bench;
    bench.concurrency = concurrency;
    bench.transfers = static_cast<int>(total);
    std::vector<motion::Motion> unbatched, batched;
    SB_RETURN_IF_ERROR(run({}, unbatched, bench.unbatched));
    {
        StepBatcher batcher(batching);
        SB_RETURN_IF_ERROR(run(batcher.window_denoisers(), batched, bench.batched));
        bench.stats = batcher.stats();
    }
    for (size_t i = 0; i < total; ++i) {
        const double difference = rotation_difference(unbatched[i], batched[i]);
        if (!(difference <= 1e-4)) {
            return Status::internal("concurrent transfer bench: batched transfer " +
                                    std::to_string(i) + " differs from its unbatched result by " +
                                    std::to_string(difference) + " (a batching bug)");
        }
    }
    return bench;
}

}  // namespace sb::diffusion

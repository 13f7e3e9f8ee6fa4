// Admission by cost (coordinator/server/transfer_cost.h): the estimate counts the windows a
// transfer really runs, the defaults it assumes are the transfer's, and the refusals name the
// bound.
#include "coordinator/server/transfer_cost.h"

#include <catch2/catch.hpp>
#include <cmath>

#include "common/diffusion/transfer.h"
#include "common/diffusion/windows.h"

using namespace sb;

TEST_CASE("transfer cost: windows are those the transfer lays out", "[coordinator][limits]") {
    for (int64_t clip : {60, 150}) {
        for (int64_t frames : {8, 59, 60, 61, 150, 151, 449, 1000, 9000}) {
            CAPTURE(clip, frames);
            const int64_t overlap = clip / 3;  // TransferOptions{}.window_overlap = 0: a third
            CHECK(coord::window_count(frames, clip, overlap) ==
                  diffusion::plan_windows(frames, clip, overlap).count());
        }
    }
}

TEST_CASE("transfer cost: steps x windows x rows x parameters, with the transfer's defaults",
          "[coordinator][limits]") {
    net::TransferRequest request;
    request.steps = 1000;
    motion::BvhHeader header;
    header.frame_lines = 9000;
    header.fps = 30;
    // Two models of 1 M parameters each (4 MB of float32 weights), clips of 150 frames.
    coord::RegistryEntry from, to;
    from.weights_bytes = to.weights_bytes = 4'000'000;
    const double parameters = coord::transfer_parameters(from, to, {});
    CHECK(parameters == Approx(2e6));
    // Path guidance absent: the coordinator's default, which runs the null condition too.
    REQUIRE(std::abs(diffusion::TransferOptions{}.path_guidance - 1.0) > 1e-9);
    const coord::TransferCost cost =
        coord::estimate_transfer_cost(request, header, 30.0, 150, parameters);
    CHECK(cost.frames == 9000);
    CHECK(cost.windows == 90);  // 1 + ceil((9000 - 150) / (150 - 50))
    CHECK(cost.rows == 300);    // 150 frames, twice
    CHECK(cost.units == Approx(1000.0 * 90 * 300 * 2e6 / 1e9));
    // Guidance 1 is the path-conditioned model alone: half the rows.
    request.path_guidance = 1.0;
    CHECK(coord::estimate_transfer_cost(request, header, 30.0, 150, parameters).rows == 150);
    // A motion at 120 fps is resampled to the model's 30 first.
    header.fps = 120;
    header.frame_lines = 36000;
    CHECK(coord::estimate_transfer_cost(request, header, 30.0, 150, parameters).frames == 9000);
    // An adapter runs its base: the base's weights count.
    coord::RegistryEntry adapter = from, base;
    adapter.kind = "adapter";
    adapter.base = "mocap-base";
    adapter.weights_bytes = 40'000;
    base.style = "mocap-base";
    base.kind = "base";
    base.weights_bytes = 4'000'000;
    CHECK(coord::transfer_parameters(adapter, to, {base}) == Approx((4'040'000 + 4'000'000) / 4.0));
}

TEST_CASE("transfer cost: a client over max_cost_per_client is refused naming it",
          "[coordinator][limits]") {
    coord::TransferCost cost;
    cost.units = 600;
    CHECK(coord::check_client_cost("viewer", 0, cost, 1000).ok());
    CHECK(coord::check_client_cost("viewer", 400, cost, 1000).ok());
    Status busy = coord::check_client_cost("viewer", 401, cost, 1000);
    CHECK(busy.code() == StatusCode::kUnavailable);
    CHECK_THAT(busy.message(), Catch::Contains("'viewer' already has transfers of estimated "
                                               "cost 401 running or waiting"));
    CHECK_THAT(busy.message(), Catch::Contains("max_cost_per_client = 1000"));
    Status never = coord::check_client_cost("viewer", 0, cost, 500);
    CHECK(never.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(never.message(), Catch::Contains("is more than max_cost_per_client = 500"));
    CHECK_THAT(never.message(), Catch::Contains("fewer steps or a shorter motion"));
}

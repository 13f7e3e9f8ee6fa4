// Known answers for the metrics that decide every default (examples/evaluate): FMD, the mean
// joint acceleration, the pose error and the posture classifier, each on a case small enough to
// be worked out by hand. The expected numbers were computed apart from this code (the working is
// in the comments; FMD's with exact fractions and the 2x2 closed form of tr((S1 S2)^1/2)).
#include <catch2/catch.hpp>
#include <vector>

#include "common/metrics/frechet.h"
#include "common/metrics/motion_metrics.h"
#include "common/metrics/posture.h"

using namespace sb::metrics;

namespace {

// One joint moving along +x by `steps` (metres per frame) from x = 0: positions [T*1*3].
std::vector<double> walk_along_x(const std::vector<double>& steps) {
    std::vector<double> positions = {0.0, 0.0, 0.0};
    double x = 0.0;
    for (double step : steps) {
        x += step;
        positions.insert(positions.end(), {x, 0.0, 0.0});
    }
    return positions;
}

}  // namespace

TEST_CASE("known answer: FMD of two small motions is the hand-computed Frechet distance",
          "[metrics][known-answer]") {
    // At 10 fps, steps d_t give rows (speed d_t * 10, acceleration |d_t - d_t-1| * 100) for
    // t = 1 .. T-2:
    //   A: steps 0.1 0.2 0.4 0.5 -> (2, 10) (4, 20) (5, 10);  mean (11/3, 40/3),
    //      covariance [[7/3, 5/3], [5/3, 100/3]], det 75
    //   B: steps 0.3 0.3 0.1 0.4 -> (3, 0) (1, 20) (4, 30);   mean (8/3, 50/3),
    //      covariance [[7/3, 10/3], [10/3, 700/3]], det 1600/3
    // d^2 = |mu_A - mu_B|^2 + tr S_A + tr S_B - 2 tr((S_A S_B)^1/2)
    //     = (1 + 100/9) + 107/3 + 707/3 - 2 sqrt(tr(S_A S_B) + 2 sqrt(det S_A det S_B))
    //     = 12.1111 + 271.3333 - 2 sqrt(7794.3333 + 400) = 102.39933036142557
    const double fps = 10.0;
    const auto a = dynamics_features(walk_along_x({0.1, 0.2, 0.4, 0.5}), 5, 1, fps);
    const auto b = dynamics_features(walk_along_x({0.3, 0.3, 0.1, 0.4}), 5, 1, fps);
    const std::vector<double> rows_a = {2, 10, 4, 20, 5, 10};  // speed, then acceleration
    REQUIRE(a.size() == rows_a.size());
    for (size_t i = 0; i < a.size(); ++i) CHECK(a[i] == Approx(rows_a[i]).epsilon(1e-12));
    auto fmd = frechet_distance(a, b, 2);
    REQUIRE(fmd.ok());
    CHECK(*fmd == Approx(102.39933036142557).epsilon(1e-9));
    auto back = frechet_distance(b, a, 2);
    REQUIRE(back.ok());
    CHECK(*back == Approx(*fmd).epsilon(1e-12));
}

TEST_CASE("known answer: the mean joint acceleration of a falling joint beside a still one",
          "[metrics][known-answer]") {
    // Joint 0 accelerates at 2 m/s^2 along x from rest: x = t^2 / 100 at 10 fps (0, .01, .04,
    // .09, .16 m), so its speeds at t = 1..3 are 0.3, 0.5, 0.7 m/s and its accelerations 2 m/s^2;
    // joint 1 stays at (1, 0, 0). Mean speed (0.3 + 0.5 + 0.7) / 6 = 0.25 m/s, mean acceleration
    // 3 * 2 / 6 = 1 m/s^2.
    std::vector<double> positions;
    for (int t = 0; t < 5; ++t) {
        positions.insert(positions.end(), {t * t / 100.0, 0.0, 0.0, 1.0, 0.0, 0.0});
    }
    const auto rows = dynamics_features(positions, 5, 2, 10.0);
    const MeanDynamics mean = mean_dynamics(rows, 2);
    CHECK(mean.speed == Approx(0.25).epsilon(1e-12));
    CHECK(mean.acceleration == Approx(1.0).epsilon(1e-12));
}

TEST_CASE("known answer: the pose error is the mean distance of paired joints",
          "[metrics][known-answer]") {
    // Two joints, each pose once: joint 0 off by (3, 4, 0) -> 5, joint 1 by (0, 0, 12) -> 12;
    // mean 8.5 (in the poses' unit). A third pose pair that matches brings it to 17 / 3.
    const std::vector<double> a = {0, 0, 0, 1, 1, 1};
    const std::vector<double> b = {3, 4, 0, 1, 1, 13};
    CHECK(mean_point_distance(a, b) == Approx(8.5).epsilon(1e-12));
    const std::vector<double> a3 = {0, 0, 0, 1, 1, 1, 2, 2, 2};
    const std::vector<double> b3 = {3, 4, 0, 1, 1, 13, 2, 2, 2};
    CHECK(mean_point_distance(a3, b3) == Approx(17.0 / 3.0).epsilon(1e-12));
}

TEST_CASE("known answer: the posture classifier labels by the nearest centroid",
          "[metrics][known-answer]") {
    // A posture is a mean pose: poses (0,0,0) and (2,0,0) -> (1,0,0).
    const std::vector<double> poses = {0, 0, 0, 2, 0, 0};
    CHECK(mean_pose(poses, 2, 3) == std::vector<double>({1, 0, 0}));
    // Style a: x = 0, 2 (centroid 1); style b: x = 10, 12, 5 (centroid 9).
    const NearestCentroid classifier({{{0, 0, 0}, {2, 0, 0}}, {{10, 0, 0}, {12, 0, 0}, {5, 0, 0}}});
    CHECK(classifier.centroid(1) == std::vector<double>({9, 0, 0}));
    CHECK(classifier.classify(std::vector<double>{4.9, 0, 0}) == 0);  // 3.9 from a, 4.1 from b
    CHECK(classifier.classify(std::vector<double>{5.1, 0, 0}) == 1);
    // Leave one out, style b: without 5 its centroid is 11, and 5 is nearer a's 1 (wrong);
    // without 10 it is 8.5, without 12 it is 7.5, both right: 2 of 3. Style a: without 0 the
    // centroid is 2 (0 is 2 from it, 9 from b's), without 2 it is 0: both right.
    CHECK(classifier.leave_one_out_accuracy(1) == Approx(2.0 / 3.0).epsilon(1e-12));
    CHECK(classifier.leave_one_out_accuracy(0) == 1.0);
}

#include "common/metrics/frechet.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

using sb::metrics::fit_gaussian;
using sb::metrics::frechet_distance;

namespace {

// N samples of a D-dimensional correlated Gaussian: x = mean + L z with a fixed random L.
std::vector<double> correlated_samples(size_t n, size_t d, unsigned seed, double shift = 0.0) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> normal;
    std::vector<double> mix(d * d);
    std::mt19937 mix_rng(1234);  // same mixing matrix for every set
    for (double& m : mix) m = normal(mix_rng);
    std::vector<double> samples(n * d);
    std::vector<double> z(d);
    for (size_t i = 0; i < n; ++i) {
        for (double& v : z) v = normal(rng);
        for (size_t r = 0; r < d; ++r) {
            double v = shift;
            for (size_t c = 0; c < d; ++c) v += mix[r * d + c] * z[c];
            samples[i * d + r] = v;
        }
    }
    return samples;
}

}  // namespace

TEST_CASE("frechet: identical sets are at distance 0", "[metrics]") {
    const auto a = correlated_samples(200, 12, 1);
    const double d = frechet_distance(a, a, 12).value();
    // The trace terms are ~12 * 12 here; 0 up to rounding.
    CHECK(d == Approx(0.0).margin(1e-8));
}

TEST_CASE("frechet: the distance is symmetric", "[metrics]") {
    const auto a = correlated_samples(150, 10, 1);
    const auto b = correlated_samples(90, 10, 2, 0.3);
    const double ab = frechet_distance(a, b, 10).value();
    const double ba = frechet_distance(b, a, 10).value();
    CHECK(ab > 0.1);
    CHECK(ab == Approx(ba).epsilon(1e-9));
}

TEST_CASE("frechet: shifting a set by c costs exactly ||c||^2", "[metrics]") {
    const size_t d = 8;
    const auto a = correlated_samples(100, d, 3);
    std::vector<double> shifted = a;
    const std::vector<double> c = {0.5, -1.0, 2.0, 0.0, 0.25, -0.75, 1.5, 3.0};
    double c2 = 0.0;
    for (double v : c) c2 += v * v;
    for (size_t i = 0; i < shifted.size(); ++i) shifted[i] += c[i % d];
    CHECK(frechet_distance(a, shifted, d).value() == Approx(c2).epsilon(1e-9));
}

TEST_CASE("frechet: matches the closed form for diagonal covariances", "[metrics]") {
    // d^2 = sum (mu1 - mu2)^2 + sum (sqrt(s1) - sqrt(s2))^2 for diagonal S1, S2.
    sb::metrics::Gaussian a;
    sb::metrics::Gaussian b;
    a.dim = b.dim = 4;
    a.mean = {0.0, 1.0, -2.0, 0.5};
    b.mean = {1.0, 1.0, 0.0, -0.5};
    const std::vector<double> var_a = {1.0, 4.0, 0.25, 9.0};
    const std::vector<double> var_b = {2.0, 1.0, 0.25, 0.0};  // one degenerate direction
    a.covariance.assign(16, 0.0);
    b.covariance.assign(16, 0.0);
    double expected = 0.0;
    for (size_t i = 0; i < 4; ++i) {
        a.covariance[i * 5] = var_a[i];
        b.covariance[i * 5] = var_b[i];
        const double dm = a.mean[i] - b.mean[i];
        const double ds = std::sqrt(var_a[i]) - std::sqrt(var_b[i]);
        expected += dm * dm + ds * ds;
    }
    CHECK(frechet_distance(a, b) == Approx(expected).epsilon(1e-12));
    CHECK(frechet_distance(b, a) == Approx(expected).epsilon(1e-12));
}

TEST_CASE("frechet: singular covariances give a finite distance", "[metrics]") {
    // Fewer samples than dimensions, and a set whose samples all lie on a line: both covariances
    // are rank deficient, which breaks sqrtm-based implementations.
    const size_t d = 30;
    const auto few = correlated_samples(10, d, 4);
    std::vector<double> line(20 * d);
    for (size_t i = 0; i < 20; ++i) {
        for (size_t k = 0; k < d; ++k)
            line[i * d + k] = static_cast<double>(i) * 0.1 * static_cast<double>(k % 3);
    }
    const double dist = frechet_distance(few, line, d).value();
    CHECK(std::isfinite(dist));
    CHECK(dist > 0.0);
    std::vector<double> constant(5 * d, 1.0);
    const double to_constant = frechet_distance(constant, constant, d).value();
    CHECK(to_constant == Approx(0.0).margin(1e-12));
}

TEST_CASE("frechet: refuses sets it cannot summarise", "[metrics]") {
    const std::vector<double> one = {1.0, 2.0};
    auto r = frechet_distance(one, one, 2);
    REQUIRE_FALSE(r.ok());
    CHECK(r.status().message().find("at least 2 samples") != std::string::npos);
    const std::vector<double> ragged = {1.0, 2.0, 3.0};
    CHECK_FALSE(fit_gaussian(ragged, 2).ok());
}

TEST_CASE("frechet: the symmetric eigensolver reconstructs its matrix", "[metrics]") {
    const size_t n = 6;
    const auto samples = correlated_samples(50, n, 5);
    const auto g = fit_gaussian(samples, n).value();
    const auto eig = sb::metrics::symmetric_eigen(g.covariance, n);
    for (size_t i = 1; i < n; ++i) CHECK(eig.values[i - 1] <= eig.values[i]);
    for (size_t i = 0; i < n; ++i) {
        for (size_t j = 0; j < n; ++j) {
            double v = 0.0;
            for (size_t k = 0; k < n; ++k)
                v += eig.vectors[i * n + k] * eig.values[k] * eig.vectors[j * n + k];
            CHECK(v == Approx(g.covariance[i * n + j]).margin(1e-10));
        }
    }
    const auto root = sb::metrics::symmetric_sqrt(g.covariance, n);
    for (size_t i = 0; i < n; ++i) {
        for (size_t j = 0; j < n; ++j) {
            double v = 0.0;
            for (size_t k = 0; k < n; ++k) v += root[i * n + k] * root[k * n + j];
            CHECK(v == Approx(g.covariance[i * n + j]).margin(1e-10));
        }
    }
}

#pragma once

#include <cmath>
#include <cstdint>
#include <random>
#include <string_view>

// Randomness with the same stream on every platform and standard library: std::mt19937_64 is
// specified bit for bit, but std::uniform_real_distribution and std::normal_distribution are
// not, so the draws are made here.
namespace sb::synth {

// 64-bit FNV-1a, to derive a stream from a name ("proud") without depending on std::hash.
constexpr uint64_t fnv1a(std::string_view text) {
    uint64_t h = 1469598103934665603ull;
    for (char c : text) {
        h ^= static_cast<uint8_t>(c);
        h *= 1099511628211ull;
    }
    return h;
}

// SplitMix64 finaliser: decorrelates neighbouring seeds (seed 1 vs 2).
constexpr uint64_t mix_seed(uint64_t a, uint64_t b) {
    uint64_t z = a + 0x9E3779B97F4A7C15ull * (b + 1);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

class Rng {
public:
    explicit Rng(uint64_t seed) : engine_(seed) {}

    // Uniform in [0, 1), 53 random bits.
    double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
    // Standard normal (Box-Muller; one value per call keeps the stream simple to reason about).
    double normal() {
        double u1 = 1.0 - uniform();  // (0, 1]
        double u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
    }
    // +1 or -1 with equal probability.
    double sign() { return uniform() < 0.5 ? -1.0 : 1.0; }

private:
    std::mt19937_64 engine_;
};

}  // namespace sb::synth

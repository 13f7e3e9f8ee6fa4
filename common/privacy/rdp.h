#pragma once

#include <cstdint>
#include <vector>

#include "common/util/status.h"

// Privacy accounting of DP-SGD: Renyi differential privacy (RDP) of the Poisson-subsampled
// Gaussian mechanism, composed over steps and converted to (epsilon, delta).
//
// Ref: Mironov, Talwar, Zhang, "Renyi Differential Privacy of the Sampled Gaussian Mechanism"
// (2019), section 3.3: A_alpha for integer orders (a binomial sum) and for fractional orders (two
// series of erfc terms split at z0 = sigma^2 log(1/q - 1) + 1/2); RDP(alpha) = log(A_alpha) /
// (alpha - 1) per step, additive over steps. Conversion to (epsilon, delta): Balle et al.,
// "Hypothesis Testing Interpretations and Renyi Differential Privacy" (AISTATS 2020), Thm. 21:
//   epsilon = rdp - (log delta + log alpha) / (alpha - 1) + log((alpha - 1) / alpha),
// minimized over the order grid. These are the formulas of Opacus' RDP accountant, whose
// documented numbers tests/common/privacy/rdp_test.cpp reproduces.
//
// Sensitivity is one clip norm: the noise multiplier is the noise's standard deviation over the
// clip norm C (noise N(0, (sigma C)^2) on the sum of the clipped per-unit gradients).
namespace sb::privacy {

// The default RDP orders: 1.1 .. 10.9 by 0.1 plus 1.25 and 1.75, 12 .. 64, and 128, 256, 512
// (the large orders tighten small epsilons). Sorted ascending.
const std::vector<double>& default_orders();

// RDP of one step of the sampled Gaussian mechanism at `order` (> 1): sample rate q in [0, 1],
// noise multiplier sigma >= 0. Returns +inf when sigma == 0 (no privacy).
double sampled_gaussian_rdp(double q, double sigma, double order);

struct PrivacySpent {
    double epsilon = 0;  // of the whole run so far, at the given delta
    double order = 0;    // the RDP order that gave it
};

// epsilon of an RDP curve (rdp[i] at orders[i]) at delta in (0, 1). +inf when every order is
// infinite.
PrivacySpent rdp_to_epsilon(const std::vector<double>& orders, const std::vector<double>& rdp,
                            double delta);

// One phase of training at a fixed sample rate and noise multiplier.
struct AccountedPhase {
    double sample_rate = 0;       // q: probability that a unit is in a step's batch
    double noise_multiplier = 0;  // sigma
    int64_t steps = 0;
};

// The privacy spent by a run of DP-SGD: its phases (consecutive steps with the same q and sigma
// are merged), composed in RDP. Copyable value; its history is everything a checkpoint keeps.
class RdpAccountant {
public:
    explicit RdpAccountant(std::vector<double> orders = default_orders());

    // Accounts `steps` more steps at (q, sigma).
    void step(double sample_rate, double noise_multiplier, int64_t steps = 1);
    PrivacySpent spent(double delta) const;
    // The epsilon after `more` further steps at (q, sigma), without accounting them.
    PrivacySpent spent_after(double sample_rate, double noise_multiplier, int64_t more,
                             double delta) const;

    const std::vector<AccountedPhase>& history() const { return history_; }
    // Replaces the history (restoring a checkpoint); refuses negative or non-finite entries.
    Status set_history(std::vector<AccountedPhase> history);
    int64_t steps() const;

private:
    std::vector<double> orders_;
    std::vector<AccountedPhase> history_;
};

// epsilon of `steps` steps at (q, sigma) and delta.
double epsilon_for(double sample_rate, double noise_multiplier, int64_t steps, double delta);
// epsilon of the composition of `phases` (in any order: RDP adds) at delta; 0 for no steps.
double epsilon_for(const std::vector<AccountedPhase>& phases, double delta);

// The smallest noise multiplier (to a relative 1e-4, rounded up) whose epsilon over `steps`
// steps at sample rate q and `delta` is at most `target_epsilon`. Fails, with the reason, when
// no sigma up to `max_noise_multiplier` meets it (the target is below what the order grid can
// certify, or would need more noise than that). `before`: mechanisms already run on the same
// units (e.g. the DP standardization statistics), composed with the steps, so the target covers
// them too; the search fails when they alone spend the target.
Result<double> noise_multiplier_for(double target_epsilon, double delta, double sample_rate,
                                    int64_t steps, double max_noise_multiplier = 1000.0,
                                    const std::vector<AccountedPhase>& before = {});

}  // namespace sb::privacy

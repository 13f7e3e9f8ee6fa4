#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "common/util/status.h"

// Membership-inference statistics of a memorization audit (site_trainer audit): how well a score
// tells the records a model was trained on (members) from records it never saw (non-members).
// Scores are "higher = more likely a member" (for a loss attack, minus the loss).
//
// Ref: Carlini et al., "Membership Inference Attacks From First Principles" (S&P 2022): report
// the true-positive rate at a low false-positive rate beside the ROC AUC; Carlini et al.,
// "Extracting Training Data from Diffusion Models" (USENIX Security 2023), section 6: the loss
// threshold attack on diffusion models.
namespace sb::privacy {

// ROC AUC = P(score of a random member > score of a random non-member) + P(equal) / 2 (the
// Mann-Whitney U statistic over the product of the sizes). 1: perfectly separable, 0.5: chance.
// Throws std::invalid_argument on an empty side or a non-finite score.
double roc_auc(std::span<const double> members, std::span<const double> non_members);

// The true-positive rate of the threshold test "score > tau" with the smallest tau whose
// false-positive rate is at most `fpr` in [0, 1]: tau is the (floor(fpr * n) + 1)-th largest
// non-member score, so at most floor(fpr * n) non-members pass. Throws as roc_auc.
double tpr_at_fpr(std::span<const double> members, std::span<const double> non_members, double fpr);

// The q-quantile (q in [0, 1]) of `values` with linear interpolation between order statistics
// (numpy's default). Throws std::invalid_argument on an empty input.
double quantile(std::vector<double> values, double q);

struct Interval {
    double low = 0;
    double high = 0;
};

struct BootstrapOptions {
    int resamples = 1000;      // bootstrap replicates
    double confidence = 0.95;  // two-sided percentile interval
    uint64_t seed = 0;         // of the resampling (std::mt19937_64)

    Status validate() const;
};

// One side of a membership test: a score per record and the group (a file: clips of one
// recording are not independent) each record belongs to.
struct ScoredRecords {
    std::vector<double> scores;
    std::vector<int64_t> groups;  // [scores.size()], any ids; records of one id resample together
};

struct MembershipResult {
    double auc = 0;
    Interval auc_interval;
    double tpr = 0;  // at `fpr`
    Interval tpr_interval;
    double fpr = 0;
    int64_t member_groups = 0;
    int64_t non_member_groups = 0;
};

// AUC and TPR at `fpr` with percentile bootstrap intervals: each replicate draws the groups of
// each side with replacement (a cluster bootstrap) and recomputes both statistics on their
// records. Errors: a side with fewer than 2 groups or 2 records, sizes that disagree, a
// non-finite score, fpr outside [0, 1], invalid options.
Result<MembershipResult> membership_test(const ScoredRecords& members,
                                         const ScoredRecords& non_members, double fpr,
                                         const BootstrapOptions& options = {});

}  // namespace sb::privacy

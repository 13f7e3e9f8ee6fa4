// The membership statistics of the audit on constructed scores whose answers are known.
#include "common/privacy/membership.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

using sb::privacy::ScoredRecords;

namespace {

// Each record its own group.
ScoredRecords singletons(std::vector<double> scores) {
    ScoredRecords r;
    for (size_t i = 0; i < scores.size(); ++i) r.groups.push_back(static_cast<int64_t>(i));
    r.scores = std::move(scores);
    return r;
}

std::vector<double> normal_scores(size_t n, double mean, uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> normal(mean, 1.0);
    std::vector<double> out(n);
    for (double& v : out) v = normal(rng);
    return out;
}

}  // namespace

TEST_CASE("membership: perfectly separable scores give AUC 1 and TPR 1, reversed ones AUC 0",
          "[privacy]") {
    const std::vector<double> members = {5, 6, 7, 8}, non_members = {1, 2, 3, 4};
    CHECK(sb::privacy::roc_auc(members, non_members) == 1.0);
    CHECK(sb::privacy::tpr_at_fpr(members, non_members, 0.01) == 1.0);
    CHECK(sb::privacy::roc_auc(non_members, members) == 0.0);
    CHECK(sb::privacy::tpr_at_fpr(non_members, members, 0.01) == 0.0);
}

TEST_CASE("membership: identical distributions give AUC 0.5, ties counted half", "[privacy]") {
    const std::vector<double> same = {1, 2, 3, 4, 5};
    CHECK(sb::privacy::roc_auc(same, same) == 0.5);
    CHECK(sb::privacy::roc_auc(std::vector<double>(7, 2.0), std::vector<double>(3, 2.0)) == 0.5);
    // One member above all, one tied with the top non-member: (1 + 0.5) / 2 of 2 x 1 pairs.
    CHECK(sb::privacy::roc_auc(std::vector<double>{9, 3}, std::vector<double>{3}) == 0.75);
    // Draws of one distribution: AUC near 0.5 (its standard error here is ~0.009).
    const double auc = sb::privacy::roc_auc(normal_scores(2000, 0, 1), normal_scores(2000, 0, 2));
    CHECK(auc == Approx(0.5).margin(0.03));
    // A unit shift between the distributions: AUC = Phi(1 / sqrt 2) = 0.760.
    const double shifted =
        sb::privacy::roc_auc(normal_scores(2000, 1, 3), normal_scores(2000, 0, 4));
    CHECK(shifted == Approx(0.7602).margin(0.03));
}

TEST_CASE("membership: TPR at a false-positive rate allows floor(fpr * n) non-members through",
          "[privacy]") {
    std::vector<double> non_members;
    for (int i = 0; i < 100; ++i) non_members.push_back(i);  // 0 .. 99
    const std::vector<double> members = {50.5, 98.5, 99.5, 100.5};
    // 1 % of 100: one non-member (99) may pass, so the threshold is 98 and "> 98" passes 3.
    CHECK(sb::privacy::tpr_at_fpr(members, non_members, 0.01) == 0.75);
    // 0 %: nothing above 99 among non-members; two members are.
    CHECK(sb::privacy::tpr_at_fpr(members, non_members, 0.0) == 0.5);
    // 50 %: threshold 49; all four members are above it.
    CHECK(sb::privacy::tpr_at_fpr(members, non_members, 0.5) == 1.0);
    CHECK_THROWS_AS(sb::privacy::tpr_at_fpr(members, {}, 0.01), std::invalid_argument);
    CHECK_THROWS_AS(sb::privacy::roc_auc(std::vector<double>{NAN}, members), std::invalid_argument);
}

TEST_CASE("membership: quantiles interpolate between order statistics", "[privacy]") {
    CHECK(sb::privacy::quantile({3, 1, 2, 4}, 0.5) == 2.5);
    CHECK(sb::privacy::quantile({3, 1, 2, 4}, 0.0) == 1.0);
    CHECK(sb::privacy::quantile({3, 1, 2, 4}, 1.0) == 4.0);
    CHECK(sb::privacy::quantile({10, 20}, 0.25) == 12.5);
}

TEST_CASE(
    "membership: bootstrap intervals are seeded, cover the estimate, and are exact when "
    "separable",
    "[privacy]") {
    auto separable =
        sb::privacy::membership_test(singletons({5, 6, 7, 8}), singletons({1, 2, 3, 4}), 0.01);
    REQUIRE(separable.ok());
    CHECK(separable->auc == 1.0);
    CHECK(separable->auc_interval.low == 1.0);
    CHECK(separable->auc_interval.high == 1.0);
    CHECK(separable->tpr_interval.low == 1.0);

    sb::privacy::BootstrapOptions options;
    options.seed = 5;
    const auto m = singletons(normal_scores(300, 0.5, 7)), n = singletons(normal_scores(300, 0, 8));
    auto a = sb::privacy::membership_test(m, n, 0.01, options);
    auto b = sb::privacy::membership_test(m, n, 0.01, options);
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    CHECK(a->auc_interval.low == b->auc_interval.low);
    CHECK(a->auc_interval.high == b->auc_interval.high);
    CHECK(a->auc_interval.low < a->auc);
    CHECK(a->auc < a->auc_interval.high);
    // The standard error of an AUC near 0.64 over 300 x 300 is ~0.022: a 95 % interval ~0.09 wide.
    CHECK(a->auc_interval.high - a->auc_interval.low == Approx(0.088).margin(0.03));
    options.seed = 6;
    auto c = sb::privacy::membership_test(m, n, 0.01, options);
    REQUIRE(c.ok());
    CHECK(c->auc_interval.low != a->auc_interval.low);
}

TEST_CASE("membership: the bootstrap resamples groups, so correlated records widen the interval",
          "[privacy]") {
    // 300 records per side, in 6 groups of 50 identical scores: 6 independent values per side.
    ScoredRecords m, n;
    const auto m_values = normal_scores(6, 0.5, 9), n_values = normal_scores(6, 0, 10);
    for (int64_t g = 0; g < 6; ++g) {
        for (int k = 0; k < 50; ++k) {
            m.scores.push_back(m_values[static_cast<size_t>(g)]);
            m.groups.push_back(g);
            n.scores.push_back(n_values[static_cast<size_t>(g)]);
            n.groups.push_back(100 + g);
        }
    }
    auto grouped = sb::privacy::membership_test(m, n, 0.01);
    ScoredRecords m_flat = m, n_flat = n;
    for (size_t i = 0; i < m_flat.groups.size(); ++i) m_flat.groups[i] = static_cast<int64_t>(i);
    for (size_t i = 0; i < n_flat.groups.size(); ++i) n_flat.groups[i] = static_cast<int64_t>(i);
    auto flat = sb::privacy::membership_test(m_flat, n_flat, 0.01);
    REQUIRE(grouped.ok());
    REQUIRE(flat.ok());
    CHECK(grouped->auc == flat->auc);
    CHECK(grouped->member_groups == 6);
    const double grouped_width = grouped->auc_interval.high - grouped->auc_interval.low;
    const double flat_width = flat->auc_interval.high - flat->auc_interval.low;
    CHECK(grouped_width > 3 * flat_width);
}

TEST_CASE("membership: inputs it cannot judge are refused with the reason", "[privacy]") {
    auto one_group =
        sb::privacy::membership_test(ScoredRecords{{1, 2}, {0, 0}}, singletons({1, 2}), 0.01);
    REQUIRE_FALSE(one_group.ok());
    CHECK_THAT(one_group.status().message(), Catch::Contains("at least 2 groups"));
    auto mismatch =
        sb::privacy::membership_test(ScoredRecords{{1, 2, 3}, {0, 1}}, singletons({1, 2}), 0.01);
    REQUIRE_FALSE(mismatch.ok());
    CHECK_THAT(mismatch.status().message(), Catch::Contains("3 scores but 2 group ids"));
    auto infinite =
        sb::privacy::membership_test(singletons({1, INFINITY}), singletons({1, 2}), 0.01);
    REQUIRE_FALSE(infinite.ok());
    CHECK_THAT(infinite.status().message(), Catch::Contains("not finite"));
    auto bad_fpr = sb::privacy::membership_test(singletons({1, 2}), singletons({1, 2}), 1.5);
    REQUIRE_FALSE(bad_fpr.ok());
    sb::privacy::BootstrapOptions few;
    few.resamples = 2;
    CHECK_FALSE(
        sb::privacy::membership_test(singletons({1, 2}), singletons({1, 2}), 0.01, few).ok());
}

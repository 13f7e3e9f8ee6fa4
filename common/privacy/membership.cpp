#include "common/privacy/membership.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <stdexcept>
#include <string>

namespace sb::privacy {

namespace {

void check_scores(std::span<const double> members, std::span<const double> non_members) {
    if (members.empty() || non_members.empty()) {
        throw std::invalid_argument("membership statistics need scores on both sides");
    }
    for (auto side : {members, non_members}) {
        for (double s : side) {
            if (!std::isfinite(s)) throw std::invalid_argument("non-finite membership score");
        }
    }
}

}  // namespace

double roc_auc(std::span<const double> members, std::span<const double> non_members) {
    check_scores(members, non_members);
    // Mann-Whitney: the members' rank sum in the pooled sample, ties at their mean rank.
    std::vector<std::pair<double, bool>> pooled;  // (score, is member)
    pooled.reserve(members.size() + non_members.size());
    for (double s : members) pooled.emplace_back(s, true);
    for (double s : non_members) pooled.emplace_back(s, false);
    std::sort(pooled.begin(), pooled.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    double member_rank_sum = 0;
    for (size_t i = 0; i < pooled.size();) {
        size_t end = i;
        while (end < pooled.size() && pooled[end].first == pooled[i].first) ++end;
        const double mean_rank = (static_cast<double>(i + 1) + static_cast<double>(end)) / 2.0;
        for (size_t k = i; k < end; ++k) {
            if (pooled[k].second) member_rank_sum += mean_rank;
        }
        i = end;
    }
    const double n1 = static_cast<double>(members.size());
    const double n0 = static_cast<double>(non_members.size());
    return (member_rank_sum - n1 * (n1 + 1) / 2.0) / (n1 * n0);
}

double tpr_at_fpr(std::span<const double> members, std::span<const double> non_members,
                  double fpr) {
    check_scores(members, non_members);
    if (!(fpr >= 0 && fpr <= 1)) throw std::invalid_argument("fpr must be in [0, 1]");
    std::vector<double> sorted(non_members.begin(), non_members.end());
    std::sort(sorted.begin(), sorted.end(), std::greater<>());
    const auto allowed = static_cast<size_t>(std::floor(fpr * static_cast<double>(sorted.size())));
    if (allowed >= sorted.size()) return 1.0;  // every non-member may pass: so does every member
    const double tau = sorted[allowed];
    const auto passed =
        std::count_if(members.begin(), members.end(), [tau](double s) { return s > tau; });
    return static_cast<double>(passed) / static_cast<double>(members.size());
}

double quantile(std::vector<double> values, double q) {
    if (values.empty()) throw std::invalid_argument("quantile of no values");
    std::sort(values.begin(), values.end());
    const double position = std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1);
    const auto below = static_cast<size_t>(std::floor(position));
    const size_t above = std::min(below + 1, values.size() - 1);
    const double fraction = position - static_cast<double>(below);
    return values[below] + fraction * (values[above] - values[below]);
}

Status BootstrapOptions::validate() const {
    if (resamples < 10 || resamples > 100000) {
        return Status::invalid_argument("bootstrap resamples must be in [10, 100000], got " +
                                        std::to_string(resamples));
    }
    if (!(confidence > 0 && confidence < 1)) {
        return Status::invalid_argument("bootstrap confidence must be in (0, 1)");
    }
    return {};
}

namespace {

// The records of each group, in first-seen order.
std::vector<std::vector<double>> by_group(const ScoredRecords& records) {
    std::map<int64_t, size_t> index;
    std::vector<std::vector<double>> groups;
    for (size_t i = 0; i < records.scores.size(); ++i) {
        auto [it, inserted] = index.emplace(records.groups[i], groups.size());
        if (inserted) groups.emplace_back();
        groups[it->second].push_back(records.scores[i]);
    }
    return groups;
}

Status check_side(const ScoredRecords& records, const char* side) {
    if (records.scores.size() != records.groups.size()) {
        return Status::invalid_argument(std::string(side) + ": " +
                                        std::to_string(records.scores.size()) + " scores but " +
                                        std::to_string(records.groups.size()) + " group ids");
    }
    if (records.scores.size() < 2) {
        return Status::invalid_argument(std::string(side) +
                                        ": a membership test needs at least 2 "
                                        "records per side, got " +
                                        std::to_string(records.scores.size()));
    }
    for (double s : records.scores) {
        if (!std::isfinite(s)) {
            return Status::invalid_argument(std::string(side) + ": a score is not finite");
        }
    }
    return {};
}

std::vector<double> resample(const std::vector<std::vector<double>>& groups, std::mt19937_64& rng) {
    std::uniform_int_distribution<size_t> pick(0, groups.size() - 1);
    std::vector<double> out;
    for (size_t g = 0; g < groups.size(); ++g) {
        const auto& chosen = groups[pick(rng)];
        out.insert(out.end(), chosen.begin(), chosen.end());
    }
    return out;
}

}  // namespace

Result<MembershipResult> membership_test(const ScoredRecords& members,
                                         const ScoredRecords& non_members, double fpr,
                                         const BootstrapOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_RETURN_IF_ERROR(check_side(members, "members"));
    SB_RETURN_IF_ERROR(check_side(non_members, "non-members"));
    if (!(fpr >= 0 && fpr <= 1)) {
        return Status::invalid_argument("the false-positive rate must be in [0, 1], got " +
                                        std::to_string(fpr));
    }
    const auto member_groups = by_group(members), non_member_groups = by_group(non_members);
    if (member_groups.size() < 2 || non_member_groups.size() < 2) {
        return Status::invalid_argument(
            "a membership test needs records of at least 2 groups (files) per side, got " +
            std::to_string(member_groups.size()) + " member and " +
            std::to_string(non_member_groups.size()) + " non-member groups");
    }
    MembershipResult result;
    result.fpr = fpr;
    result.member_groups = static_cast<int64_t>(member_groups.size());
    result.non_member_groups = static_cast<int64_t>(non_member_groups.size());
    result.auc = roc_auc(members.scores, non_members.scores);
    result.tpr = tpr_at_fpr(members.scores, non_members.scores, fpr);

    std::mt19937_64 rng(options.seed);
    std::vector<double> aucs, tprs;
    aucs.reserve(static_cast<size_t>(options.resamples));
    tprs.reserve(static_cast<size_t>(options.resamples));
    for (int r = 0; r < options.resamples; ++r) {
        const auto m = resample(member_groups, rng);
        const auto n = resample(non_member_groups, rng);
        aucs.push_back(roc_auc(m, n));
        tprs.push_back(tpr_at_fpr(m, n, fpr));
    }
    const double tail = (1.0 - options.confidence) / 2.0;
    result.auc_interval = {quantile(aucs, tail), quantile(aucs, 1.0 - tail)};
    result.tpr_interval = {quantile(tprs, tail), quantile(tprs, 1.0 - tail)};
    return result;
}

}  // namespace sb::privacy

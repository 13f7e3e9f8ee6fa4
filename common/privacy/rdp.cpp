#include "common/privacy/rdp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

namespace sb::privacy {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// log(exp(a) + exp(b)), exact when either is -inf.
double log_add(double a, double b) {
    if (a < b) std::swap(a, b);
    if (b == -kInf) return a;
    return a + std::log1p(std::exp(b - a));
}

// log(exp(a) - exp(b)) for a >= b. The fractional series subtracts terms smaller than the
// running sum; rounding can make them equal, which is a zero.
double log_sub(double a, double b) {
    if (b == -kInf) return a;
    if (a <= b) return -kInf;
    const double diff = a - b;
    // expm1 overflows past ~709: then exp(b) is negligible next to exp(a).
    if (diff > 700) return a;
    return b + std::log(std::expm1(diff));
}

// log(erfc(x)), accurate where erfc underflows (x > ~26): the asymptotic series
// erfc(x) ~ exp(-x^2) / (x sqrt(pi)) * (1 - 1/(2x^2) + 3/(4x^4) - 15/(8x^6) + 105/(16x^8)).
double log_erfc(double x) {
    if (x < 20) return std::log(std::erfc(x));
    const double r = 1.0 / (x * x);
    const double series = 1 - r / 2 + 3 * r * r / 4 - 15 * r * r * r / 8 + 105 * r * r * r * r / 16;
    return -x * x - std::log(x) - 0.5 * std::log(M_PI) + std::log(series);
}

// log A_alpha for an integer order: sum_i C(alpha, i) q^i (1 - q)^(alpha - i) exp((i^2 - i) /
// 2s^2).
double log_a_integer(double q, double sigma, int64_t alpha) {
    double log_a = -kInf;
    const double log_q = std::log(q), log_1q = std::log1p(-q);
    const double a = static_cast<double>(alpha);
    for (int64_t k = 0; k <= alpha; ++k) {
        const double i = static_cast<double>(k);
        const double log_binomial =
            std::lgamma(a + 1) - std::lgamma(i + 1) - std::lgamma(a - i + 1);
        const double term =
            log_binomial + i * log_q + (a - i) * log_1q + (i * i - i) / (2 * sigma * sigma);
        log_a = log_add(log_a, term);
    }
    return log_a;
}

// log A_alpha for a fractional order: the integral split at z0 into two series whose binomial
// coefficients C(alpha, i) alternate in sign once i > alpha; summed until both terms fall below
// exp(-30) of nothing (the stopping rule of the reference implementation).
double log_a_fractional(double q, double sigma, double alpha) {
    double log_a0 = -kInf, log_a1 = -kInf;
    const double z0 = sigma * sigma * std::log(1 / q - 1) + 0.5;
    const double log_q = std::log(q), log_1q = std::log1p(-q);
    const double root2_sigma = std::sqrt(2.0) * sigma;
    double log_abs_binomial =
        0;                 // log |C(alpha, i)|, updated by C(a, i+1) = C(a, i) (a - i) / (i + 1)
    bool positive = true;  // sign of C(alpha, i)
    for (int64_t k = 0;; ++k) {
        const double i = static_cast<double>(k);
        const double j = alpha - i;
        const double log_t0 = log_abs_binomial + i * log_q + j * log_1q;
        const double log_t1 = log_abs_binomial + j * log_q + i * log_1q;
        const double log_e0 = std::log(0.5) + log_erfc((i - z0) / root2_sigma);
        const double log_e1 = std::log(0.5) + log_erfc((z0 - j) / root2_sigma);
        const double log_s0 = log_t0 + (i * i - i) / (2 * sigma * sigma) + log_e0;
        const double log_s1 = log_t1 + (j * j - j) / (2 * sigma * sigma) + log_e1;
        if (positive) {
            log_a0 = log_add(log_a0, log_s0);
            log_a1 = log_add(log_a1, log_s1);
        } else {
            log_a0 = log_sub(log_a0, log_s0);
            log_a1 = log_sub(log_a1, log_s1);
        }
        if (std::max(log_s0, log_s1) < -30 || k > 100000) break;
        const double factor = (alpha - i) / (i + 1);
        log_abs_binomial += std::log(std::fabs(factor));
        if (factor < 0) positive = !positive;
    }
    return log_add(log_a0, log_a1);
}

std::vector<double> make_default_orders() {
    std::vector<double> orders;
    for (int x = 1; x < 100; ++x) orders.push_back(1 + x / 10.0);
    orders.push_back(1.25);
    orders.push_back(1.75);
    for (int a = 12; a <= 64; ++a) orders.push_back(a);
    for (double a : {128.0, 256.0, 512.0}) orders.push_back(a);
    std::sort(orders.begin(), orders.end());
    return orders;
}

}  // namespace

const std::vector<double>& default_orders() {
    static const std::vector<double> orders = make_default_orders();
    return orders;
}

double sampled_gaussian_rdp(double q, double sigma, double order) {
    if (q <= 0) return 0;
    if (sigma <= 0 || std::isinf(order)) return kInf;
    if (q >= 1) return order / (2 * sigma * sigma);
    const double whole = std::round(order);
    const double log_a = order == whole ? log_a_integer(q, sigma, static_cast<int64_t>(whole))
                                        : log_a_fractional(q, sigma, order);
    return log_a / (order - 1);
}

PrivacySpent rdp_to_epsilon(const std::vector<double>& orders, const std::vector<double>& rdp,
                            double delta) {
    PrivacySpent best{kInf, 0};
    for (size_t i = 0; i < orders.size() && i < rdp.size(); ++i) {
        const double a = orders[i];
        if (!(a > 1) || !std::isfinite(rdp[i])) continue;
        const double epsilon =
            rdp[i] - (std::log(delta) + std::log(a)) / (a - 1) + std::log((a - 1) / a);
        if (epsilon < best.epsilon) best = {epsilon, a};
    }
    // A conversion can come out below zero for tiny rdp; epsilon is never negative.
    if (best.epsilon < 0) best.epsilon = 0;
    return best;
}

RdpAccountant::RdpAccountant(std::vector<double> orders) : orders_(std::move(orders)) {}

void RdpAccountant::step(double sample_rate, double noise_multiplier, int64_t steps) {
    if (steps <= 0) return;
    if (!history_.empty() && history_.back().sample_rate == sample_rate &&
        history_.back().noise_multiplier == noise_multiplier) {
        history_.back().steps += steps;
        return;
    }
    history_.push_back({sample_rate, noise_multiplier, steps});
}

PrivacySpent RdpAccountant::spent(double delta) const { return spent_after(0, 0, 0, delta); }

PrivacySpent RdpAccountant::spent_after(double sample_rate, double noise_multiplier, int64_t more,
                                        double delta) const {
    std::vector<double> rdp(orders_.size(), 0.0);
    auto add = [&](double q, double sigma, int64_t steps) {
        if (steps <= 0) return;
        for (size_t i = 0; i < orders_.size(); ++i) {
            rdp[i] += static_cast<double>(steps) * sampled_gaussian_rdp(q, sigma, orders_[i]);
        }
    };
    for (const AccountedPhase& phase : history_)
        add(phase.sample_rate, phase.noise_multiplier, phase.steps);
    add(sample_rate, noise_multiplier, more);
    if (steps() + std::max<int64_t>(more, 0) == 0) return {0, 0};
    return rdp_to_epsilon(orders_, rdp, delta);
}

Status RdpAccountant::set_history(std::vector<AccountedPhase> history) {
    for (const AccountedPhase& phase : history) {
        if (!(phase.sample_rate >= 0 && phase.sample_rate <= 1) ||
            !(phase.noise_multiplier >= 0 && std::isfinite(phase.noise_multiplier)) ||
            phase.steps < 0) {
            return Status::corrupt(
                "privacy accountant: a phase has sample rate, noise or steps "
                "out of range");
        }
    }
    history_ = std::move(history);
    return {};
}

int64_t RdpAccountant::steps() const {
    int64_t total = 0;
    for (const AccountedPhase& phase : history_) total += phase.steps;
    return total;
}

double epsilon_for(double sample_rate, double noise_multiplier, int64_t steps, double delta) {
    RdpAccountant accountant;
    accountant.step(sample_rate, noise_multiplier, steps);
    return accountant.spent(delta).epsilon;
}

double epsilon_for(const std::vector<AccountedPhase>& phases, double delta) {
    RdpAccountant accountant;
    for (const AccountedPhase& phase : phases)
        accountant.step(phase.sample_rate, phase.noise_multiplier, phase.steps);
    return accountant.spent(delta).epsilon;
}

Result<double> noise_multiplier_for(double target_epsilon, double delta, double sample_rate,
                                    int64_t steps, double max_noise_multiplier,
                                    const std::vector<AccountedPhase>& before) {
    auto describe = [&] {
        std::ostringstream out;
        out << "epsilon " << target_epsilon << " at delta " << delta << " over " << steps
            << " steps at sample rate " << sample_rate;
        if (!before.empty()) out << " after the statistics' " << before.size() << " phase(s)";
        return out.str();
    };
    auto epsilon_with = [&](double sigma) {
        std::vector<AccountedPhase> phases = before;
        phases.push_back({sample_rate, sigma, steps});
        return epsilon_for(phases, delta);
    };
    if (!(target_epsilon > 0) || !(delta > 0 && delta < 1) ||
        !(sample_rate > 0 && sample_rate <= 1) || steps < 1) {
        return Status::invalid_argument("cannot search a noise multiplier for " + describe() +
                                        ": epsilon, delta, sample rate and steps must be positive");
    }
    auto meets = [&](double sigma) { return epsilon_with(sigma) <= target_epsilon; };
    if (!meets(max_noise_multiplier)) {
        std::ostringstream out;
        out << describe() << " cannot be met: even noise multiplier " << max_noise_multiplier
            << " spends epsilon " << epsilon_with(max_noise_multiplier);
        if (!before.empty()) out << " (the statistics alone: " << epsilon_for(before, delta) << ")";
        out << " (ask for a larger epsilon, fewer --steps or a smaller --batch)";
        return Status::invalid_argument(out.str());
    }
    // Bracket then bisect: epsilon falls as sigma grows.
    double high = std::min(1.0, max_noise_multiplier);
    while (!meets(high)) high = std::min(2 * high, max_noise_multiplier);
    double low = high / 2;
    while (meets(low) && low > 1e-3) {
        high = low;
        low /= 2;
    }
    if (meets(low)) return low;
    while ((high - low) > 1e-4 * high) {
        const double mid = 0.5 * (low + high);
        (meets(mid) ? high : low) = mid;
    }
    return high;
}

}  // namespace sb::privacy

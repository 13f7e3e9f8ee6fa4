#include "common/metrics/frechet.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace sb::metrics {

Result<Gaussian> fit_gaussian(std::span<const double> samples, size_t dim) {
    if (dim == 0) return Status::invalid_argument("fit_gaussian: feature dimension is 0");
    if (samples.size() % dim != 0) {
        return Status::invalid_argument("fit_gaussian: " + std::to_string(samples.size()) +
                                        " values are not a whole number of " + std::to_string(dim) +
                                        "-dimensional samples");
    }
    const size_t count = samples.size() / dim;
    if (count < 2) {
        return Status::invalid_argument("fit_gaussian: needs at least 2 samples, got " +
                                        std::to_string(count) + " (more motions or frames?)");
    }
    Gaussian g;
    g.dim = dim;
    g.count = count;
    g.mean.assign(dim, 0.0);
    for (size_t n = 0; n < count; ++n) {
        for (size_t i = 0; i < dim; ++i) g.mean[i] += samples[n * dim + i];
    }
    for (double& m : g.mean) m /= static_cast<double>(count);
    g.covariance.assign(dim * dim, 0.0);
    std::vector<double> centred(dim);
    for (size_t n = 0; n < count; ++n) {
        for (size_t i = 0; i < dim; ++i) centred[i] = samples[n * dim + i] - g.mean[i];
        for (size_t i = 0; i < dim; ++i) {
            const double ci = centred[i];
            for (size_t j = i; j < dim; ++j) g.covariance[i * dim + j] += ci * centred[j];
        }
    }
    const double denominator = static_cast<double>(count - 1);
    for (size_t i = 0; i < dim; ++i) {
        for (size_t j = i; j < dim; ++j) {
            const double c = g.covariance[i * dim + j] / denominator;
            g.covariance[i * dim + j] = c;
            g.covariance[j * dim + i] = c;
        }
    }
    return g;
}

SymmetricEigen symmetric_eigen(std::span<const double> matrix, size_t n) {
    if (matrix.size() != n * n) {
        throw std::invalid_argument("symmetric_eigen: expected " + std::to_string(n * n) +
                                    " values, got " + std::to_string(matrix.size()));
    }
    // Ref: Golub & Van Loan, Matrix Computations, 8.5 (cyclic Jacobi). Symmetrise first so an
    // input with rounding asymmetry still converges to a symmetric answer.
    std::vector<double> a(n * n);
    for (size_t i = 0; i < n; ++i) {
        for (size_t j = 0; j < n; ++j) a[i * n + j] = 0.5 * (matrix[i * n + j] + matrix[j * n + i]);
    }
    std::vector<double> v(n * n, 0.0);
    for (size_t i = 0; i < n; ++i) v[i * n + i] = 1.0;

    auto off_diagonal = [&] {
        double s = 0.0;
        for (size_t i = 0; i < n; ++i) {
            for (size_t j = i + 1; j < n; ++j) s += a[i * n + j] * a[i * n + j];
        }
        return s;
    };
    double scale = 0.0;
    for (double x : a) scale += x * x;
    const double tolerance = 1e-30 * std::max(scale, 1e-300);
    for (int sweep = 0; sweep < 100 && off_diagonal() > tolerance; ++sweep) {
        for (size_t p = 0; p + 1 < n; ++p) {
            for (size_t q = p + 1; q < n; ++q) {
                const double apq = a[p * n + q];
                if (apq == 0.0) continue;
                const double app = a[p * n + p];
                const double aqq = a[q * n + q];
                // The rotation that zeroes a[p][q]: t = tan(theta), the smaller root.
                const double theta = (aqq - app) / (2.0 * apq);
                const double t =
                    std::copysign(1.0, theta) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
                const double c = 1.0 / std::sqrt(t * t + 1.0);
                const double s = t * c;
                for (size_t k = 0; k < n; ++k) {
                    const double akp = a[k * n + p];
                    const double akq = a[k * n + q];
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for (size_t k = 0; k < n; ++k) {
                    const double apk = a[p * n + k];
                    const double aqk = a[q * n + k];
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                a[p * n + q] = 0.0;
                a[q * n + p] = 0.0;
                for (size_t k = 0; k < n; ++k) {
                    const double vkp = v[k * n + p];
                    const double vkq = v[k * n + q];
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    std::vector<size_t> order(n);
    std::iota(order.begin(), order.end(), size_t{0});
    std::sort(order.begin(), order.end(),
              [&](size_t x, size_t y) { return a[x * n + x] < a[y * n + y]; });
    SymmetricEigen result;
    result.values.resize(n);
    result.vectors.resize(n * n);
    for (size_t col = 0; col < n; ++col) {
        const size_t src = order[col];
        result.values[col] = a[src * n + src];
        for (size_t row = 0; row < n; ++row) result.vectors[row * n + col] = v[row * n + src];
    }
    return result;
}

std::vector<double> symmetric_sqrt(std::span<const double> matrix, size_t n) {
    const SymmetricEigen eig = symmetric_eigen(matrix, n);
    std::vector<double> root(n * n, 0.0);
    for (size_t k = 0; k < n; ++k) {
        const double s = std::sqrt(std::max(eig.values[k], 0.0));
        if (s == 0.0) continue;
        for (size_t i = 0; i < n; ++i) {
            const double vik = eig.vectors[i * n + k] * s;
            for (size_t j = 0; j < n; ++j) root[i * n + j] += vik * eig.vectors[j * n + k];
        }
    }
    return root;
}

double frechet_distance(const Gaussian& a, const Gaussian& b) {
    if (a.dim != b.dim || a.mean.size() != a.dim || b.mean.size() != b.dim ||
        a.covariance.size() != a.dim * a.dim || b.covariance.size() != b.dim * b.dim) {
        throw std::invalid_argument(
            "frechet_distance: Gaussians of different or inconsistent "
            "dimensions (" +
            std::to_string(a.dim) + " vs " + std::to_string(b.dim) + ")");
    }
    const size_t n = a.dim;
    double mean_term = 0.0;
    for (size_t i = 0; i < n; ++i) {
        const double d = a.mean[i] - b.mean[i];
        mean_term += d * d;
    }
    double trace_a = 0.0;
    double trace_b = 0.0;
    for (size_t i = 0; i < n; ++i) {
        trace_a += a.covariance[i * n + i];
        trace_b += b.covariance[i * n + i];
    }
    // M = A S2 A with A = S1^1/2.
    const std::vector<double> root_a = symmetric_sqrt(a.covariance, n);
    std::vector<double> tmp(n * n, 0.0);
    for (size_t i = 0; i < n; ++i) {
        for (size_t k = 0; k < n; ++k) {
            const double aik = root_a[i * n + k];
            if (aik == 0.0) continue;
            for (size_t j = 0; j < n; ++j) tmp[i * n + j] += aik * b.covariance[k * n + j];
        }
    }
    std::vector<double> m(n * n, 0.0);
    for (size_t i = 0; i < n; ++i) {
        for (size_t k = 0; k < n; ++k) {
            const double tik = tmp[i * n + k];
            if (tik == 0.0) continue;
            for (size_t j = 0; j < n; ++j) m[i * n + j] += tik * root_a[k * n + j];
        }
    }
    const SymmetricEigen eig = symmetric_eigen(m, n);
    double trace_sqrt = 0.0;
    for (double lambda : eig.values) trace_sqrt += std::sqrt(std::max(lambda, 0.0));
    // Rounding can leave a tiny negative value for two identical Gaussians.
    return std::max(mean_term + trace_a + trace_b - 2.0 * trace_sqrt, 0.0);
}

Result<double> frechet_distance(std::span<const double> samples_a,
                                std::span<const double> samples_b, size_t dim) {
    SB_ASSIGN_OR_RETURN(Gaussian a, fit_gaussian(samples_a, dim));
    SB_ASSIGN_OR_RETURN(Gaussian b, fit_gaussian(samples_b, dim));
    return frechet_distance(a, b);
}

}  // namespace sb::metrics

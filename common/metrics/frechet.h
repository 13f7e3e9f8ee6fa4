#pragma once

#include <cstddef>
#include <span>
#include <vector>

#include "common/util/status.h"

// Fréchet distance between two sets of feature vectors, each summarised by a Gaussian, in double
// precision (the FID/FMD/FPD convention: the squared 2-Wasserstein distance between Gaussians).
//
//   d^2 = ||mu1 - mu2||^2 + tr(S1) + tr(S2) - 2 tr((S1 S2)^1/2)
//
// Ref: Heusel et al. 2017 (FID). Instead of a complex-valued square root of the non-symmetric
// S1 S2 (scipy.linalg.sqrtm, which returns NaN or imaginary parts on singular covariances), we
// use tr((S1 S2)^1/2) = sum_i sqrt(max(eig_i(A S2 A), 0)) with A = S1^1/2: A S2 A is symmetric
// positive semi-definite and similar to S1 S2, so a symmetric eigendecomposition suffices.
namespace sb::metrics {

// Mean and covariance of a set of D-dimensional samples.
struct Gaussian {
    size_t dim = 0;
    size_t count = 0;                // samples the statistics came from
    std::vector<double> mean;        // [D]
    std::vector<double> covariance;  // [D*D], row-major, unbiased (divides by count - 1)
};

// Fits a Gaussian to `samples` ([N*D] row-major, one sample per row). Needs N >= 2 and D >= 1.
Result<Gaussian> fit_gaussian(std::span<const double> samples, size_t dim);

// Eigenvalues (ascending) and eigenvectors (column i of `vectors` belongs to value i, [N*N]
// row-major) of a symmetric matrix, by cyclic Jacobi rotations. Accurate to a few ulps of the
// largest eigenvalue; fine for the tens to hundreds of dimensions the metrics use.
struct SymmetricEigen {
    std::vector<double> values;
    std::vector<double> vectors;
};
SymmetricEigen symmetric_eigen(std::span<const double> matrix, size_t n);

// Square root of a symmetric positive semi-definite matrix ([N*N]); negative eigenvalues from
// rounding are treated as 0.
std::vector<double> symmetric_sqrt(std::span<const double> matrix, size_t n);

// The Fréchet distance between the two Gaussians (both of the same dimension), >= 0 and finite
// for any positive semi-definite covariances, singular ones included.
double frechet_distance(const Gaussian& a, const Gaussian& b);

// Fits both sets and returns their Fréchet distance. Errors: fewer than 2 samples in a set, or
// sets of different dimensions.
Result<double> frechet_distance(std::span<const double> samples_a,
                                std::span<const double> samples_b, size_t dim);

}  // namespace sb::metrics

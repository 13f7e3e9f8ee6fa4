#include "common/model/attention.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

namespace sb::model {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The Fortran BLAS GEMM of libblas.so.3, the library LibTorch itself calls (OpenBLAS here,
// through Debian's alternatives). Declared here as LibTorch does (ATen/native/CPUBlas.cpp), so
// the build needs no BLAS -dev package. Column-major, 32-bit integers (LP64).
extern "C" {
void sgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
            const float* alpha, const float* a, const int* lda, const float* b, const int* ldb,
            const float* beta, float* c, const int* ldc);
void dgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
            const double* alpha, const double* a, const int* lda, const double* b, const int* ldb,
            const double* beta, double* c, const int* ldc);
}

// Row-major C [m, n] = op(A) op(B): as column-major, C^T = op(B)^T op(A)^T, so the operands
// and their flags swap and the leading dimensions stay.
template <typename T>
void gemm(bool trans_a, bool trans_b, int64_t m, int64_t n, int64_t k, const T* a, int64_t lda,
          const T* b, int64_t ldb, T* c, int64_t ldc) {
    const char ta = trans_b ? 'T' : 'N', tb = trans_a ? 'T' : 'N';
    const int fm = static_cast<int>(n), fn = static_cast<int>(m), fk = static_cast<int>(k);
    const int flda = static_cast<int>(ldb), fldb = static_cast<int>(lda),
              fldc = static_cast<int>(ldc);
    const T one = 1, zero = 0;
    if constexpr (std::is_same_v<T, float>) {
        sgemm_(&ta, &tb, &fm, &fn, &fk, &one, b, &flda, a, &fldb, &zero, c, &fldc);
    } else {
        dgemm_(&ta, &tb, &fm, &fn, &fk, &one, b, &flda, a, &fldb, &zero, c, &fldc);
    }
}

// The (b, i) matrix of a tensor whose rows are dim 1 and heads dim 2 ([B, T, h, hd]) or whose
// heads are dim 1 and rows dim 2 ([B, h, T, T']): base pointer and row stride.
template <typename T>
struct Matrices {
    T* data;
    int64_t batch_stride, head_stride, row_stride;
    T* at(int64_t b, int64_t i) const { return data + b * batch_stride + i * head_stride; }
};
template <typename T>
Matrices<T> token_major(const at::Tensor& x) {  // [B, T, h, hd], blas_ready
    // A single row's stride is arbitrary in LibTorch; BLAS wants a leading dimension >= hd.
    const int64_t row_stride = x.size(1) == 1 ? std::max(x.stride(1), x.size(3)) : x.stride(1);
    return {x.data_ptr<T>(), x.stride(0), x.stride(2), row_stride};
}
template <typename T>
Matrices<T> head_major(const at::Tensor& x) {  // [B, h, R, C] contiguous
    return {x.data_ptr<T>(), x.stride(0), x.stride(1), x.stride(2)};
}

// C(b, i) = op(A(b, i)) op(B(b, i)) for every batch b and head i: [m, k] x [k, n] -> [m, n].
template <typename T>
void gemm_per_head(int64_t batch, int64_t heads, bool trans_a, bool trans_b, int64_t m, int64_t n,
                   int64_t k, const Matrices<T>& a, const Matrices<T>& b, const Matrices<T>& c) {
    for (int64_t j = 0; j < batch; ++j) {
        for (int64_t i = 0; i < heads; ++i) {
            gemm(trans_a, trans_b, m, n, k, a.at(j, i), a.row_stride, b.at(j, i), b.row_stride,
                 c.at(j, i), c.row_stride);
        }
    }
}

template <typename T>
at::Tensor attention_forward(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                             at::Tensor& weights_out) {
    const int64_t batch = q.size(0), tq = q.size(1), heads = q.size(2), hd = q.size(3);
    const int64_t tk = k.size(1);
    at::Tensor scores = at::empty({batch, heads, tq, tk}, q.options());
    auto Q = token_major<T>(q), K = token_major<T>(k), V = token_major<T>(v);
    auto S = head_major<T>(scores);
    gemm_per_head(batch, heads, false, true, tq, tk, hd, Q, K, S);  // scores = q k^T
    weights_out = at::_softmax(scores, /*dim=*/-1, /*half_to_float=*/false);
    at::Tensor out = at::empty({batch, tq, heads, hd}, q.options());
    auto P = head_major<T>(weights_out), O = token_major<T>(out);
    gemm_per_head(batch, heads, false, false, tq, hd, tk, P, V, O);  // out = weights v
    return out;
}

// Gradients of q, k and v where `needed` says so (undefined elsewhere): a cross-attention
// memory computed without gradients (sampling, KMCG) costs no GEMMs for its keys and values.
template <typename T>
variable_list attention_backward(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                                 const at::Tensor& weights, const at::Tensor& grad_out,
                                 const bool (&needed)[3]) {
    const int64_t batch = q.size(0), tq = q.size(1), heads = q.size(2), hd = q.size(3);
    const int64_t tk = k.size(1);
    auto Q = token_major<T>(q), K = token_major<T>(k), V = token_major<T>(v);
    auto P = head_major<T>(weights), dO = token_major<T>(grad_out);
    at::Tensor grad_q, grad_k, grad_v;
    if (needed[2]) {
        grad_v = at::empty({batch, tk, heads, hd}, v.options());
        gemm_per_head(batch, heads, true, false, tk, hd, tq, P, dO,
                      token_major<T>(grad_v));  // d v = weights^T d out
    }
    if (!needed[0] && !needed[1]) return {grad_q, grad_k, grad_v};
    at::Tensor grad_weights = at::empty_like(weights);
    gemm_per_head(batch, heads, false, true, tq, tk, hd, dO, V,
                  head_major<T>(grad_weights));  // d weights = d out v^T
    at::Tensor grad_scores =
        at::_softmax_backward_data(grad_weights, weights, /*dim=*/-1, weights.scalar_type());
    auto dS = head_major<T>(grad_scores);
    if (needed[0]) {
        grad_q = at::empty({batch, tq, heads, hd}, q.options());
        gemm_per_head(batch, heads, false, false, tq, hd, tk, dS, K,
                      token_major<T>(grad_q));  // d q = d scores k
    }
    if (needed[1]) {
        grad_k = at::empty({batch, tk, heads, hd}, k.options());
        gemm_per_head(batch, heads, true, false, tk, hd, tq, dS, Q,
                      token_major<T>(grad_k));  // d k = d scores^T q
    }
    return {grad_q, grad_k, grad_v};
}

class AttentionFunction : public torch::autograd::Function<AttentionFunction> {
public:
    static at::Tensor forward(AutogradContext* ctx, const at::Tensor& q, const at::Tensor& k,
                              const at::Tensor& v) {
        at::Tensor weights;
        at::Tensor out = q.scalar_type() == at::kDouble
                             ? attention_forward<double>(q, k, v, weights)
                             : attention_forward<float>(q, k, v, weights);
        ctx->save_for_backward({q, k, v, weights});
        return out.view({q.size(0), q.size(1), q.size(2) * q.size(3)});
    }

    static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
        auto saved = ctx->get_saved_variables();
        const at::Tensor& q = saved[0];
        at::Tensor grad_out = grad_outputs[0].contiguous().view(q.sizes());
        const bool needed[3] = {ctx->needs_input_grad(0), ctx->needs_input_grad(1),
                                ctx->needs_input_grad(2)};
        return q.scalar_type() == at::kDouble
                   ? attention_backward<double>(q, saved[1], saved[2], saved[3], grad_out, needed)
                   : attention_backward<float>(q, saved[1], saved[2], saved[3], grad_out, needed);
    }
};

// x itself when BLAS can read each (batch, head) matrix [T, hd] of it in place (unit stride
// along hd, rows that do not overlap), else a contiguous copy. Batch and head strides are free
// (0 for a broadcast memory).
at::Tensor blas_ready(const at::Tensor& x) {
    const bool unit_columns = x.stride(3) == 1 || x.size(3) == 1;
    const bool separate_rows = x.size(1) == 1 || x.stride(1) >= x.size(3);
    return unit_columns && separate_rows ? x : x.contiguous();
}

// out[2i] = x[2i] c[2i] + x[2i+1] s[2i], out[2i+1] = x[2i+1] c[2i+1] + x[2i] s[2i+1] (forward);
// its transpose, grad[2i] = g[2i] c[2i] + g[2i+1] s[2i+1], grad[2i+1] = g[2i+1] c[2i+1] +
// g[2i] s[2i] (backward). x may be strided over [B, T, N]; out and the tables are contiguous.
template <typename T, bool kTranspose>
void rotate_pairs_kernel(const at::Tensor& x, const at::Tensor& cos, const at::Tensor& sin,
                         at::Tensor& out) {
    const int64_t batch = x.size(0), frames = x.size(1), vectors = x.size(2), width = x.size(3);
    const int64_t table_vectors = cos.size(1);
    const T* x_data = x.data_ptr<T>();
    const T* cos_data = cos.data_ptr<T>();
    const T* sin_data = sin.data_ptr<T>();
    T* out_data = out.data_ptr<T>();
    const int64_t sb = x.stride(0), st = x.stride(1), sn = x.stride(2);
    at::parallel_for(0, batch * frames, /*grain_size=*/16, [&](int64_t begin, int64_t end) {
        for (int64_t bt = begin; bt < end; ++bt) {
            const int64_t b = bt / frames, t = bt % frames;
            for (int64_t n = 0; n < vectors; ++n) {
                const T* in = x_data + b * sb + t * st + n * sn;
                const int64_t table = (t * table_vectors + (table_vectors == 1 ? 0 : n)) * width;
                const T* c = cos_data + table;
                const T* s = sin_data + table;
                T* o = out_data + ((b * frames + t) * vectors + n) * width;
                for (int64_t i = 0; i < width; i += 2) {
                    const T first = in[i], second = in[i + 1];
                    if constexpr (kTranspose) {
                        o[i] = first * c[i] + second * s[i + 1];
                        o[i + 1] = second * c[i + 1] + first * s[i];
                    } else {
                        o[i] = first * c[i] + second * s[i];
                        o[i + 1] = second * c[i + 1] + first * s[i + 1];
                    }
                }
            }
        }
    });
}

template <bool kTranspose>
at::Tensor rotate_pairs_dispatch(const at::Tensor& x, const at::Tensor& cos,
                                 const at::Tensor& sin) {
    at::Tensor out = at::empty(x.sizes(), x.options());
    if (x.scalar_type() == at::kDouble) {
        rotate_pairs_kernel<double, kTranspose>(x, cos, sin, out);
    } else {
        rotate_pairs_kernel<float, kTranspose>(x, cos, sin, out);
    }
    return out;
}

class RotatePairsFunction : public torch::autograd::Function<RotatePairsFunction> {
public:
    static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& cos,
                              const at::Tensor& sin) {
        ctx->save_for_backward({cos, sin});
        return rotate_pairs_dispatch</*kTranspose=*/false>(x, cos, sin);
    }

    static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
        auto saved = ctx->get_saved_variables();
        at::Tensor grad = grad_outputs[0];
        if (grad.stride(3) != 1) grad = grad.contiguous();
        return {rotate_pairs_dispatch</*kTranspose=*/true>(grad, saved[0], saved[1]), at::Tensor(),
                at::Tensor()};
    }
};

}  // namespace

at::Tensor rotate_pairs(const at::Tensor& x, const at::Tensor& cos, const at::Tensor& sin) {
    TORCH_CHECK(x.dim() == 4 && x.size(3) % 2 == 0,
                "rotary expects x of [B, T, N, W], W even, got ", x.sizes());
    TORCH_CHECK(cos.dim() == 3 && cos.sizes() == sin.sizes() && cos.size(0) == x.size(1) &&
                    (cos.size(1) == 1 || cos.size(1) == x.size(2)) && cos.size(2) == x.size(3),
                "rotary tables ", cos.sizes(), " and ", sin.sizes(), " do not fit x ", x.sizes());
    TORCH_CHECK(x.scalar_type() == cos.scalar_type() && x.scalar_type() == sin.scalar_type() &&
                    (x.scalar_type() == at::kFloat || x.scalar_type() == at::kDouble),
                "rotary takes float32 or float64 of one dtype, got ", x.scalar_type(), ", ",
                cos.scalar_type(), ", ", sin.scalar_type());
    TORCH_CHECK(x.device().is_cpu(), "rotary runs on the CPU");
    const at::Tensor input = x.size(3) == 1 || x.stride(3) == 1 ? x : x.contiguous();
    return RotatePairsFunction::apply(input, cos.contiguous(), sin.contiguous());
}

at::Tensor multi_head_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v) {
    TORCH_CHECK(q.dim() == 4 && k.dim() == 4 && v.dim() == 4,
                "attention expects q, k, v of [B, T, h, hd], got ", q.sizes(), ", ", k.sizes(),
                ", ", v.sizes());
    TORCH_CHECK(k.sizes() == v.sizes() && q.size(0) == k.size(0) && q.size(2) == k.size(2) &&
                    q.size(3) == k.size(3),
                "attention shapes disagree: q ", q.sizes(), ", k ", k.sizes(), ", v ", v.sizes());
    TORCH_CHECK(q.scalar_type() == k.scalar_type() && q.scalar_type() == v.scalar_type() &&
                    (q.scalar_type() == at::kFloat || q.scalar_type() == at::kDouble),
                "attention takes float32 or float64, got ", q.scalar_type());
    TORCH_CHECK(q.device().is_cpu(), "attention runs on the CPU");
    return AttentionFunction::apply(blas_ready(q), blas_ready(k), blas_ready(v));
}

at::Tensor byte_dropout(const at::Tensor& x, double p, bool training) {
    if (!training || p <= 0) return x;
    const int64_t threshold = std::lround(p * 256.0);
    if (threshold <= 0) return x;
    TORCH_CHECK(threshold < 256, "dropout probability ", p, " rounds to 1");
    const int64_t words = (x.numel() + 7) / 8;
    at::Tensor random = at::empty({words}, x.options().dtype(at::kLong))
                            .random_(std::numeric_limits<int64_t>::min(), c10::optional<int64_t>());
    at::Tensor bytes = random.view(at::kByte).narrow(0, 0, x.numel()).view(x.sizes());
    at::Tensor mask = (bytes >= threshold).to(x.scalar_type());
    mask.mul_(256.0 / static_cast<double>(256 - threshold));
    return x * mask;
}

}  // namespace sb::model

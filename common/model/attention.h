#pragma once

#include <ATen/core/Tensor.h>

// Attention and dropout kernels of the denoiser, written for LibTorch 1.13 on CPU.
//
// Why not at::bmm / at::matmul: this build's batched GEMM (no MKL) took 103 ms for
// [128, 150, 32] x [128, 32, 150], while one GEMM per (batch, head) through the same BLAS took
// 3.2 ms (measured here). So attention calls the BLAS GEMM once per (batch, head), on the strided
// projections as they are (no copies to split heads), with its own backward.
namespace sb::model {

// Softmax attention per head. q: [B, Tq, h, hd] (already scaled by 1/sqrt(hd)), k and v:
// [B, Tk, h, hd]; float32 or float64, on the CPU. Strided views (heads split off a projection,
// a batch-1 memory expanded over the batch) are read in place; layouts BLAS cannot read are
// copied. Returns [B, Tq, h * hd] contiguous. Differentiable in q, k and v, once (no
// double backward).
at::Tensor multi_head_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v);

// Rotary turn of interleaved pairs: out = x * cos + swap_pairs(x) * sin over the last dim, where
// swap_pairs maps (a, b) -> (b, a) within each pair (2i, 2i+1). x: [B, T, N, W] float32 or
// float64 on the CPU, the last dim contiguous (any other strides); cos and sin: [T, N or 1, W]
// contiguous, x's dtype (a table per frame, shared by the N vectors when 1). Returns [B, T, N, W]
// contiguous. One pass over x instead of the four of view / flip / mul / addcmul (a copy for the
// flip alone); differentiable in x (the tables take no gradient), once.
at::Tensor rotate_pairs(const at::Tensor& x, const at::Tensor& cos, const at::Tensor& sin);

// Inverted dropout that draws one random byte per element (8 per generator call, from the
// default CPU generator): an element is zeroed when its byte < round(256 p), the rest are scaled
// by 256 / (256 - round(256 p)). So p is used to 1/256 (0.1 acts as 0.1016). Measured 9 ms per
// 2.4 M elements against 21-130 ms for at::dropout here. Identity when !training or p == 0.
at::Tensor byte_dropout(const at::Tensor& x, double p, bool training);

}  // namespace sb::model

#include "common/model/attention.h"

#include <torch/torch.h>

#include <catch2/catch.hpp>
#include <functional>
#include <string>
#include <vector>

#include "common/model/denoiser.h"

namespace {

// Plain autograd attention as the reference: softmax(q k^T) v per head.
at::Tensor reference_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v) {
    auto qh = q.permute({0, 2, 1, 3}), kh = k.permute({0, 2, 1, 3}), vh = v.permute({0, 2, 1, 3});
    auto weights = torch::softmax(torch::matmul(qh, kh.transpose(-2, -1)), /*dim=*/-1);
    auto mixed = torch::matmul(weights, vh).permute({0, 2, 1, 3});
    return mixed.reshape({q.size(0), q.size(1), q.size(2) * q.size(3)});
}

// Leaves (q, k, v) and a function that builds the attention inputs from them, so that strided
// or broadcast views are what reaches the kernel while gradients are taken at the leaves.
struct Case {
    std::string name;
    std::vector<at::Tensor> leaves;
    std::function<std::vector<at::Tensor>(const std::vector<at::Tensor>&)> views;
};

void check_against_reference(const Case& c, double rtol, double atol) {
    INFO(c.name << ", " << c.leaves[0].scalar_type());
    std::vector<at::Tensor> mine, theirs;
    for (const auto& leaf : c.leaves) {
        mine.push_back(leaf.detach().clone().requires_grad_(true));
        theirs.push_back(leaf.detach().clone().requires_grad_(true));
    }
    auto in = c.views(mine);
    auto out = sb::model::multi_head_attention(in[0], in[1], in[2]);
    auto ref_in = c.views(theirs);
    auto expected = reference_attention(ref_in[0], ref_in[1], ref_in[2]);
    REQUIRE(out.sizes() == expected.sizes());
    CHECK(out.is_contiguous());
    CHECK(torch::allclose(out, expected, rtol, atol));

    auto upstream = torch::randn_like(out);
    auto grads = torch::autograd::grad({(out * upstream).sum()}, mine);
    auto expected_grads = torch::autograd::grad({(expected * upstream).sum()}, theirs);
    for (size_t i = 0; i < grads.size(); ++i) {
        INFO("gradient of leaf " << i);
        REQUIRE(grads[i].sizes() == expected_grads[i].sizes());
        CHECK(torch::allclose(grads[i], expected_grads[i], rtol, atol));
    }
}

std::vector<Case> strided_cases(torch::Dtype dtype) {
    auto o = torch::TensorOptions().dtype(dtype);
    std::vector<Case> cases;
    // Self-attention as the denoiser calls it: q, k, v are views of one [B, T, 3, d] projection.
    cases.push_back({"views of a fused projection",
                     {torch::randn({2, 9, 3, 12}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         std::vector<at::Tensor> qkv;
                         for (int i = 0; i < 3; ++i)
                             qkv.push_back(l[0].select(2, i).view({2, 9, 3, 4}));
                         return qkv;
                     }});
    // Cross-attention: more keys than queries, contiguous tensors.
    cases.push_back({"contiguous, Tk != Tq",
                     {torch::randn({3, 7, 2, 8}, o), torch::randn({3, 13, 2, 8}, o),
                      torch::randn({3, 13, 2, 8}, o)},
                     [](const std::vector<at::Tensor>& l) { return l; }});
    // Head-major storage seen through a permute: row stride hd, head stride T * hd.
    cases.push_back({"permuted head-major",
                     {torch::randn({2, 3, 10, 4}, o), torch::randn({2, 3, 6, 4}, o),
                      torch::randn({2, 3, 6, 4}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         std::vector<at::Tensor> r;
                         for (const auto& t : l) r.push_back(t.permute({0, 2, 1, 3}));
                         return r;
                     }});
    // Non-unit stride along hd (every other column): must be copied, not misread.
    cases.push_back({"every other column",
                     {torch::randn({2, 5, 2, 8}, o), torch::randn({2, 6, 2, 8}, o),
                      torch::randn({2, 6, 2, 8}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         std::vector<at::Tensor> r;
                         for (const auto& t : l) r.push_back(t.slice(3, 0, 8, 2));
                         return r;
                     }});
    // One query row whose stride (1) is smaller than hd: legal in LibTorch, not as a BLAS lda.
    cases.push_back({"single query with a tiny row stride",
                     {torch::randn({2, 1, 3, 4}, o), torch::randn({2, 5, 3, 4}, o),
                      torch::randn({2, 5, 3, 4}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         auto q = l[0].as_strided({2, 1, 3, 4}, {12, 1, 4, 1});
                         return std::vector<at::Tensor>{q, l[1], l[2]};
                     }});
    // Keys repeated along time with stride 0 (overlapping rows): must be copied.
    cases.push_back({"keys expanded over time",
                     {torch::randn({2, 4, 2, 4}, o), torch::randn({2, 1, 2, 4}, o),
                      torch::randn({2, 6, 2, 4}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         return std::vector<at::Tensor>{l[0], l[1].expand({2, 6, 2, 4}), l[2]};
                     }});
    // A batch-1 memory broadcast over a batch of queries (batch stride 0), read in place.
    cases.push_back({"batch-1 memory broadcast",
                     {torch::randn({4, 6, 2, 4}, o), torch::randn({1, 9, 2, 4}, o),
                      torch::randn({1, 9, 2, 4}, o)},
                     [](const std::vector<at::Tensor>& l) {
                         return std::vector<at::Tensor>{l[0], l[1].expand({4, 9, 2, 4}),
                                                        l[2].expand({4, 9, 2, 4})};
                     }});
    return cases;
}

}  // namespace

TEST_CASE("attention: per-head GEMMs equal softmax attention and its gradients, any strides",
          "[model]") {
    torch::manual_seed(7);
    for (const Case& c : strided_cases(torch::kDouble)) check_against_reference(c, 1e-12, 1e-12);
    for (const Case& c : strided_cases(torch::kFloat)) check_against_reference(c, 1e-5, 1e-6);
}

TEST_CASE("attention: gradients match central finite differences (double)", "[model]") {
    torch::manual_seed(9);
    auto o = torch::TensorOptions().dtype(torch::kDouble);
    std::vector<at::Tensor> inputs = {torch::randn({2, 5, 2, 3}, o), torch::randn({2, 7, 2, 3}, o),
                                      torch::randn({2, 7, 2, 3}, o)};
    auto upstream = torch::randn({2, 5, 6}, o);
    auto loss = [&](const std::vector<at::Tensor>& in) {
        return (sb::model::multi_head_attention(in[0], in[1], in[2]) * upstream).sum();
    };
    std::vector<at::Tensor> leaves;
    for (const auto& t : inputs) leaves.push_back(t.clone().requires_grad_(true));
    auto grads = torch::autograd::grad({loss(leaves)}, leaves);
    torch::NoGradGuard no_grad;
    const double eps = 1e-6;
    for (size_t i = 0; i < inputs.size(); ++i) {
        for (int trial = 0; trial < 3; ++trial) {
            auto direction = torch::randn_like(inputs[i]);
            auto plus = inputs, minus = inputs;
            plus[i] = inputs[i] + eps * direction;
            minus[i] = inputs[i] - eps * direction;
            const double numeric = (loss(plus) - loss(minus)).item<double>() / (2 * eps);
            const double analytic = (grads[i] * direction).sum().item<double>();
            INFO("input " << i << " trial " << trial);
            CHECK(analytic == Approx(numeric).epsilon(1e-7).margin(1e-8));
        }
    }
}

TEST_CASE("attention: a batch-1 cross-attention memory serves every query of a batch", "[model]") {
    torch::manual_seed(10);
    const int64_t d = 16, batch = 3;
    sb::model::CrossAttention cross(sb::model::AttentionOptions{d, 4});
    sb::model::RotaryEmbedding rotary(d, 12);
    auto condition = torch::randn({1, 6, d}).requires_grad_(true);
    auto time = torch::randn({1, 2, d}).requires_grad_(true);
    auto x = torch::randn({batch, 8, d});

    auto broadcast =
        cross(x, cross->memory(condition, 0, rotary), cross->memory(time, 6, rotary), rotary);
    REQUIRE(broadcast.sizes() == x.sizes());
    auto grads = torch::autograd::grad({broadcast.square().sum()}, {condition, time});

    // Reference: each query alone with the batch-1 memory, no broadcast anywhere.
    at::Tensor loss = torch::zeros({});
    for (int64_t b = 0; b < batch; ++b) {
        auto alone = cross(x.slice(0, b, b + 1), cross->memory(condition, 0, rotary),
                           cross->memory(time, 6, rotary), rotary);
        INFO("batch element " << b);
        CHECK(torch::allclose(broadcast.slice(0, b, b + 1), alone, 1e-5, 1e-6));
        loss = loss + alone.square().sum();
    }
    auto expected = torch::autograd::grad({loss}, {condition, time});
    CHECK(torch::allclose(grads[0], expected[0], 1e-4, 1e-5));
    CHECK(torch::allclose(grads[1], expected[1], 1e-4, 1e-5));

    // A memory of another batch size is refused with both sizes in the message.
    auto two = cross->memory(torch::randn({2, 6, d}), 0, rotary);
    CHECK_THROWS_WITH(cross(x, two, cross->memory(time, 6, rotary), rotary),
                      Catch::Contains("batch 2") && Catch::Contains("batch 3"));
}

TEST_CASE("attention: a memory without gradients gives the queries' gradient unchanged",
          "[model]") {
    // Sampling and KMCG differentiate only through the queries: the kernel then skips the keys'
    // and values' GEMMs, which must not change the queries' gradient by a bit.
    torch::manual_seed(12);
    auto q = torch::randn({2, 7, 3, 4});
    auto k = torch::randn({2, 9, 3, 4});
    auto v = torch::randn({2, 9, 3, 4});
    auto weight = torch::randn({2, 7, 12});
    auto q_all = q.clone().requires_grad_(true);
    auto k_all = k.clone().requires_grad_(true);
    auto v_all = v.clone().requires_grad_(true);
    auto all = torch::autograd::grad(
        {(sb::model::multi_head_attention(q_all, k_all, v_all) * weight).sum()},
        {q_all, k_all, v_all});
    auto q_only = q.clone().requires_grad_(true);
    auto grad_q = torch::autograd::grad(
        {(sb::model::multi_head_attention(q_only, k, v) * weight).sum()}, {q_only})[0];
    CHECK(torch::equal(grad_q, all[0]));
    // Values alone (queries and keys fixed) also match.
    auto v_only = v.clone().requires_grad_(true);
    auto grad_v = torch::autograd::grad(
        {(sb::model::multi_head_attention(q, k, v_only) * weight).sum()}, {v_only})[0];
    CHECK(torch::equal(grad_v, all[2]));
}

TEST_CASE("attention: shapes and dtypes it cannot take are refused", "[model]") {
    auto q = torch::randn({2, 5, 2, 4});
    CHECK_THROWS_WITH(sb::model::multi_head_attention(q.flatten(2), q, q),
                      Catch::Contains("[B, T, h, hd]"));
    CHECK_THROWS_WITH(sb::model::multi_head_attention(q, q.slice(3, 0, 3), q.slice(3, 0, 3)),
                      Catch::Contains("disagree"));
    CHECK_THROWS_WITH(sb::model::multi_head_attention(q, q.to(torch::kDouble), q),
                      Catch::Contains("float32 or float64"));
}

TEST_CASE("attention: byte dropout zeroes about p of the elements and keeps the mean", "[model]") {
    torch::manual_seed(8);
    auto x = torch::ones({400, 1000});
    auto dropped = sb::model::byte_dropout(x, 0.1, /*training=*/true);
    double zero_fraction = (dropped == 0).to(torch::kDouble).mean().item<double>();
    CHECK(zero_fraction == Approx(26.0 / 256.0).margin(0.003));
    CHECK(dropped.mean().item<double>() == Approx(1.0).margin(0.005));
    // Kept elements are scaled by 256 / (256 - 26).
    CHECK(dropped.max().item<float>() == Approx(256.0 / 230.0));
    // Each call draws new bytes from the default generator; the same seed draws the same.
    CHECK_FALSE(torch::equal(sb::model::byte_dropout(x, 0.1, true), dropped));
    torch::manual_seed(8);
    CHECK(torch::equal(sb::model::byte_dropout(x, 0.1, true), dropped));
    // An odd element count (not a multiple of the 8 bytes per draw) and a non-contiguous input.
    auto odd = torch::ones({13, 7}).t();
    auto odd_dropped = sb::model::byte_dropout(odd, 0.5, true);
    CHECK(odd_dropped.sizes() == odd.sizes());
    CHECK(((odd_dropped == 0) | (odd_dropped == 2.0)).all().item<bool>());
    // Evaluation and p = 0 are the identity; p that rounds to 1 is refused.
    CHECK(torch::equal(sb::model::byte_dropout(x, 0.1, false), x));
    CHECK(torch::equal(sb::model::byte_dropout(x, 0.0, true), x));
    CHECK_THROWS_WITH(sb::model::byte_dropout(x, 0.999, true), Catch::Contains("rounds to 1"));
    // Gradients pass through the kept elements only, with the same scale.
    auto y = torch::ones({1000}).requires_grad_(true);
    auto grad = torch::autograd::grad({sb::model::byte_dropout(y, 0.5, true).sum()}, {y})[0];
    CHECK(((grad == 0) | (grad == 2.0)).all().item<bool>());
    CHECK((grad == 0).to(torch::kDouble).mean().item<double>() == Approx(0.5).margin(0.08));
}

TEST_CASE("rotary: the fused pair rotation equals x cos + swap(x) sin and its gradient, strided",
          "[model]") {
    torch::manual_seed(12);
    for (auto dtype : {torch::kDouble, torch::kFloat}) {
        const double tolerance = dtype == torch::kDouble ? 1e-12 : 1e-6;
        auto o = torch::TensorOptions().dtype(dtype);
        // x: the first two of three vectors per frame, as a fused projection's view is.
        const at::Tensor leaf = torch::randn({3, 5, 3, 8}, o).requires_grad_(true);
        for (int64_t table_vectors : {1, 2}) {
            const at::Tensor cos = torch::randn({5, table_vectors, 8}, o);
            const at::Tensor sin = torch::randn({5, table_vectors, 8}, o);
            const at::Tensor x = leaf.narrow(2, 0, 2);
            const at::Tensor swapped = x.reshape({3, 5, 2, 4, 2}).flip({-1}).reshape({3, 5, 2, 8});
            const at::Tensor expected = x * cos + swapped * sin;
            const at::Tensor fused = sb::model::rotate_pairs(x, cos, sin);
            INFO("dtype " << dtype << ", table vectors " << table_vectors);
            CHECK(fused.is_contiguous());
            CHECK(torch::allclose(fused, expected, tolerance, tolerance));
            const at::Tensor upstream = torch::randn_like(expected);
            const at::Tensor grad_expected =
                torch::autograd::grad({(expected * upstream).sum()}, {leaf})[0];
            const at::Tensor grad_fused =
                torch::autograd::grad({(fused * upstream).sum()}, {leaf})[0];
            CHECK(torch::allclose(grad_fused, grad_expected, tolerance, tolerance));
            CHECK(grad_fused.narrow(2, 2, 1).abs().max().item<double>() == 0.0);
        }
    }
    CHECK_THROWS_WITH(sb::model::rotate_pairs(torch::zeros({1, 2, 1, 4}), torch::zeros({2, 1, 6}),
                                              torch::zeros({2, 1, 6})),
                      Catch::Contains("do not fit"));
}

// Style-conditioned denoisers (a base's style table, an adapter's style and FiLM offsets) and the
// manifests of bases and adapters.
#include <torch/torch.h>

#include <catch2/catch.hpp>

#include "common/model/denoiser.h"
#include "common/model/manifest.h"
#include "common/model/model_dir.h"
#include "common/motion/features.h"
#include "tests/common/model/model_fixtures.h"

using sb::model::DenoiserConfig;
using sb::model::StyleCondition;

namespace {

DenoiserConfig styled_config(int64_t styles = 3) {
    auto config = sb::model::preset_config("tiny", /*feature_dim=*/20, /*condition_dim=*/3);
    REQUIRE(config.ok());
    config->styles = styles;
    REQUIRE(config->validate().ok());
    return *config;
}

StyleCondition embedding_only(const at::Tensor& embedding) {
    StyleCondition style;
    style.embedding = embedding;
    return style;
}

StyleCondition film_style(const at::Tensor& embedding, const at::Tensor& scale,
                          const at::Tensor& shift) {
    StyleCondition style = embedding_only(embedding);
    style.film_scale = scale;
    style.film_shift = shift;
    return style;
}

StyleCondition random_style(const DenoiserConfig& c, int64_t rows, bool film,
                            bool low_rank = false) {
    StyleCondition style = embedding_only(torch::randn({rows, c.d_model}));
    if (film) {
        style.film_scale = 0.3 * torch::randn({rows, c.layers, 3, c.d_model});
        style.film_shift = 0.3 * torch::randn({rows, c.layers, 3, c.d_model});
    }
    if (low_rank) {
        const int64_t r = sb::model::kAdapterRank;
        style.ff_down = 0.3 * torch::randn({rows, c.layers, r, c.ff_dim});
        style.ff_up = 0.3 * torch::randn({rows, c.layers, c.d_model, r});
        style.out_down = 0.3 * torch::randn({rows, r, c.d_model});
        style.out_up = 0.3 * torch::randn({rows, c.feature_dim, r});
    }
    return style;
}

}  // namespace

TEST_CASE("style denoiser: a base's parameters are the expected tensors, with its style table",
          "[model]") {
    const DenoiserConfig config = styled_config(5);
    sb::model::Denoiser model(config);
    const auto expected = sb::model::expected_tensors(config);
    CHECK(sb::model::parameter_shapes(*model) == expected);
    CHECK(expected.at("style_embeddings") == std::vector<int64_t>{6, config.d_model});
    DenoiserConfig plain = config;
    plain.styles = 0;
    CHECK(sb::model::expected_tensors(plain).count("style_embeddings") == 0);
    CHECK(sb::model::parameter_count(config) ==
          sb::model::parameter_count(plain) + 6 * config.d_model);
    // Adapters: the style vector, and the FiLM offsets of every layer's three sublayers.
    CHECK(sb::model::adapter_parameter_count(config, sb::model::AdapterKind::kEmbedding) ==
          config.d_model);
    CHECK(sb::model::adapter_parameter_count(config, sb::model::AdapterKind::kFilm) ==
          config.d_model + 2 * config.layers * 3 * config.d_model);
    // Low-rank: rank-4 factors of every feed-forward output (ff_dim -> d) and of the output
    // projection (d -> F) on top of the FiLM offsets: 64 + 768 + 2 (1024 + 256) + 256 + 80.
    CHECK(sb::model::adapter_parameter_count(config, sb::model::AdapterKind::kLowRank) ==
          config.d_model + 2 * config.layers * 3 * config.d_model +
              config.layers * 4 * (config.ff_dim + config.d_model) +
              4 * (config.d_model + config.feature_dim));
    CHECK(sb::model::adapter_parameter_count(config, sb::model::AdapterKind::kLowRank) == 3728);
}

TEST_CASE("style denoiser: the style changes the prediction, and a bound style is the default",
          "[model]") {
    torch::manual_seed(3);
    const DenoiserConfig config = styled_config();
    sb::model::Denoiser model(config);
    model->eval();
    torch::NoGradGuard no_grad;
    const at::Tensor x = torch::randn({2, 24, config.feature_dim});
    const at::Tensor t = torch::tensor({50, 600}, torch::kLong);
    const at::Tensor cond = torch::randn({2, 24, config.condition_dim});
    const at::Tensor keep = torch::ones({2}, torch::kBool);
    const StyleCondition a = random_style(config, 1, /*film=*/true);
    const StyleCondition b = random_style(config, 1, /*film=*/false);
    const at::Tensor with_a = model->forward_styled(x, t, cond, keep, a);
    const at::Tensor with_b = model->forward_styled(x, t, cond, keep, b);
    CHECK((with_a - with_b).abs().max().item<double>() > 1e-3);
    // Without a style the null style (row 0) applies; set_style makes a the default.
    const at::Tensor null_style = model->forward_styled(x, t, cond, keep, model->table_style(0));
    CHECK(torch::equal(model(x, t, cond, keep), null_style));
    model->set_style(a);
    CHECK(torch::allclose(model(x, t, cond, keep), with_a, 1e-6, 1e-6));
    // One style per row: the rows of a batch of styles are the single-style predictions.
    const StyleCondition both =
        film_style(torch::cat({a.embedding, b.embedding}),
                   torch::cat({a.film_scale, torch::zeros_like(a.film_scale)}),
                   torch::cat({a.film_shift, torch::zeros_like(a.film_shift)}));
    const at::Tensor rows = model->forward_styled(x, t, cond, keep, both);
    CHECK(torch::allclose(rows[0], with_a[0], 1e-5, 1e-5));
    CHECK(torch::allclose(rows[1], with_b[1], 1e-5, 1e-5));
    // Dropping the path keeps the style.
    const at::Tensor dropped = torch::zeros({2}, torch::kBool);
    CHECK((model->forward_styled(x, t, cond, dropped, a) -
           model->forward_styled(x, t, cond, dropped, b))
              .abs()
              .max()
              .item<double>() > 1e-3);
}

TEST_CASE("style denoiser: the cached forward of a bound style equals its forward", "[model]") {
    torch::manual_seed(4);
    const bool low_rank = GENERATE(false, true);
    INFO("low-rank updates: " << low_rank);
    const DenoiserConfig config = styled_config();
    sb::model::Denoiser model(config);
    model->eval();
    model->set_style(random_style(config, 1, /*film=*/true, low_rank));
    torch::NoGradGuard no_grad;
    const at::Tensor cond = torch::randn({3, 30, config.condition_dim});
    const std::vector<int64_t> grid = {0, 100, 400, 999};
    const sb::model::DenoiserCache cache = model->prepare(cond, grid);
    for (size_t i = 0; i < grid.size(); ++i) {
        const at::Tensor x = torch::randn({3, 30, config.feature_dim});
        const at::Tensor t = torch::full({3}, grid[i], torch::kLong);
        const at::Tensor cached = model->forward_cached(x, i, cache);
        CHECK(torch::allclose(cached, model(x, t, cond), 1e-4, 1e-5));
    }
}

TEST_CASE("style denoiser: low-rank updates change the prediction, per row, and round trip",
          "[model]") {
    torch::manual_seed(5);
    const DenoiserConfig config = styled_config();
    sb::model::Denoiser model(config);
    model->eval();
    torch::NoGradGuard no_grad;
    const at::Tensor x = torch::randn({2, 24, config.feature_dim});
    const at::Tensor t = torch::tensor({50, 600}, torch::kLong);
    const at::Tensor cond = torch::randn({2, 24, config.condition_dim});
    const at::Tensor keep = torch::ones({2}, torch::kBool);
    const StyleCondition a = random_style(config, 1, /*film=*/true, /*low_rank=*/true);
    StyleCondition zero = a;  // the same style with its updates at 0: the FiLM adapter
    zero.ff_up = torch::zeros_like(a.ff_up);
    zero.out_up = torch::zeros_like(a.out_up);
    const StyleCondition film_only = film_style(a.embedding, a.film_scale, a.film_shift);
    const at::Tensor with_a = model->forward_styled(x, t, cond, keep, a);
    CHECK((with_a - model->forward_styled(x, t, cond, keep, film_only)).abs().max().item<double>() >
          1e-3);
    CHECK(torch::allclose(model->forward_styled(x, t, cond, keep, zero),
                          model->forward_styled(x, t, cond, keep, film_only), 1e-6, 1e-6));
    // One style per row, as for the FiLM offsets: row 0 is a's, row 1 the zero update's.
    StyleCondition both =
        film_style(torch::cat({a.embedding, a.embedding}), torch::cat({a.film_scale, a.film_scale}),
                   torch::cat({a.film_shift, a.film_shift}));
    both.ff_down = torch::cat({a.ff_down, zero.ff_down});
    both.ff_up = torch::cat({a.ff_up, zero.ff_up});
    both.out_down = torch::cat({a.out_down, zero.out_down});
    both.out_up = torch::cat({a.out_up, zero.out_up});
    const at::Tensor rows = model->forward_styled(x, t, cond, keep, both);
    CHECK(torch::allclose(rows[0], with_a[0], 1e-5, 1e-5));
    CHECK(torch::allclose(rows[1], model->forward_styled(x, t, cond, keep, film_only)[1], 1e-5,
                          1e-5));
    // Published as seven tensors, and read back as the same style.
    const sb::bundle::TensorMap tensors = sb::model::adapter_tensor_map(a);
    CHECK(tensors.size() == 7);
    auto back = sb::model::adapter_style(tensors, config, sb::model::AdapterKind::kLowRank);
    REQUIRE(back.ok());
    CHECK(torch::equal(model->forward_styled(x, t, cond, keep, *back), with_a));
    // A FiLM adapter's three tensors are not a low-rank adapter.
    auto short_of = sb::model::adapter_style(sb::model::adapter_tensor_map(film_only), config,
                                             sb::model::AdapterKind::kLowRank);
    CHECK_FALSE(short_of.ok());
    // Partial updates are refused.
    StyleCondition partial = a;
    partial.out_up = at::Tensor();
    CHECK_THROWS_WITH(model->set_style(partial), Catch::Contains("all four"));
}

TEST_CASE("style denoiser: wrong style shapes are refused, and a model of one style takes none",
          "[model]") {
    const DenoiserConfig config = styled_config();
    sb::model::Denoiser model(config);
    CHECK_THROWS_WITH(model->set_style(embedding_only(torch::randn({1, config.d_model + 1}))),
                      Catch::Contains("[1, 64]"));
    CHECK_THROWS_WITH(
        model->set_style(film_style(torch::randn({1, config.d_model}),
                                    torch::randn({1, config.layers, 3, config.d_model}), {})),
        Catch::Contains("both"));
    CHECK_THROWS_WITH(model->table_style(config.styles + 1), Catch::Contains("outside"));
    DenoiserConfig plain = config;
    plain.styles = 0;
    sb::model::Denoiser one_style(plain);
    CHECK_THROWS(one_style->set_style(embedding_only(torch::randn({1, config.d_model}))));
    const at::Tensor x = torch::randn({1, 10, config.feature_dim});
    CHECK_THROWS_WITH(one_style->forward_styled(x, torch::zeros({1}, torch::kLong),
                                                torch::randn({1, 10, config.condition_dim}),
                                                torch::ones({1}, torch::kBool),
                                                embedding_only(torch::randn({1, config.d_model}))),
                      Catch::Contains("without style input"));
}

TEST_CASE("config: styles is written only when above 0 and read back bounded", "[model]") {
    DenoiserConfig config = styled_config(7);
    auto json = sb::model::to_json(config);
    CHECK(json.as_object().at("styles").as_int() == 7);
    auto back = sb::model::denoiser_config_from_json(json);
    REQUIRE(back.ok());
    CHECK(*back == config);
    config.styles = 0;
    CHECK(sb::model::to_json(config).as_object().count("styles") == 0);
    auto object = json.as_object();
    object["styles"] = sb::json::Value(int64_t{0});
    CHECK_FALSE(sb::model::denoiser_config_from_json(object).ok());
    object["styles"] = sb::json::Value(int64_t{100000});
    CHECK_FALSE(sb::model::denoiser_config_from_json(object).ok());
}

namespace {

sb::model::Manifest base_manifest() {
    sb::model::Manifest m = sb::test::legged_manifest();
    m.format_version = sb::model::kManifestFormatVersionBaseAdapter;
    m.kind = sb::model::ModelKind::kBase;
    m.style = "public-walks";
    m.base_styles = {"brisk", "shuffle", "stroll"};
    m.architecture.styles = 3;
    return m;
}

sb::model::Manifest adapter_of(const sb::model::Manifest& base) {
    sb::model::Manifest m = base;
    m.kind = sb::model::ModelKind::kAdapter;
    m.style = "clinic-gait";
    m.base_styles.clear();
    m.adapter =
        sb::model::AdapterRecord{"film", base.style, sb::model::base_digest(base), "shuffle"};
    return m;
}

std::string manifest_refusal(const sb::model::Manifest& m) {
    auto parsed = sb::model::parse_manifest(sb::model::serialize_manifest(m));
    REQUIRE_FALSE(parsed.ok());
    return parsed.status().message();
}

}  // namespace

TEST_CASE("manifest: bases and adapters round trip as format 4, and style models stay as they were",
          "[model]") {
    const sb::model::Manifest base = base_manifest();
    const sb::model::Manifest adapter = adapter_of(base);
    for (const sb::model::Manifest& m : {base, adapter}) {
        auto back = sb::model::parse_manifest(sb::model::serialize_manifest(m));
        REQUIRE(back.ok());
        CHECK(*back == m);
    }
    CHECK(sb::model::serialize_manifest(base).find("\"kind\": \"base\"") != std::string::npos);
    // A style model's bytes carry none of the new members.
    const std::string plain = sb::model::serialize_manifest(sb::test::legged_manifest());
    for (const char* member : {"\"kind\"", "\"styles\"", "\"adapter\""}) {
        CHECK(plain.find(member) == std::string::npos);
    }
    // The expected weights follow the kind: the architecture's, or the adapter's few tensors.
    CHECK(sb::model::expected_weights(base).count("style_embeddings") == 1);
    CHECK(sb::model::expected_weights(adapter) ==
          sb::model::adapter_tensors(adapter.architecture, sb::model::AdapterKind::kFilm));
}

TEST_CASE("manifest: a base or adapter that does not add up is refused with the field named",
          "[model]") {
    sb::model::Manifest base = base_manifest();
    base.base_styles.pop_back();
    CHECK_THAT(manifest_refusal(base), Catch::Contains("2 styles but its architecture has 3"));
    base = base_manifest();
    base.base_styles[1] = "brisk";
    CHECK_THAT(manifest_refusal(base), Catch::Contains("'brisk' twice"));
    base = base_manifest();
    base.format_version = 3;
    CHECK_THAT(manifest_refusal(base), Catch::Contains("format_version 4"));
    sb::model::Manifest adapter = adapter_of(base_manifest());
    adapter.adapter->base_sha256 = "abc";
    CHECK_THAT(manifest_refusal(adapter), Catch::Contains("base_sha256"));
    adapter = adapter_of(base_manifest());
    adapter.adapter->kind = "lora";
    CHECK_THAT(manifest_refusal(adapter), Catch::Contains("unknown adapter kind 'lora'"));
    adapter = adapter_of(base_manifest());
    adapter.adapter.reset();
    CHECK_THAT(manifest_refusal(adapter), Catch::Contains("adapter record"));
    sb::model::Manifest style = sb::test::legged_manifest();
    style.architecture.styles = 2;
    CHECK_THAT(manifest_refusal(style), Catch::Contains("styles belongs to a base"));
}

TEST_CASE("manifest: an adapter fits only the base it names, by content digest", "[model]") {
    const sb::model::Manifest base = base_manifest();
    const sb::model::Manifest adapter = adapter_of(base);
    CHECK(sb::model::describe_base_mismatch(adapter, base).empty());
    // Publishing the base (site, time, audit) keeps its digest.
    sb::model::Manifest published = base;
    published.site = "consortium";
    published.published_at = 1'765'500'000'000;
    CHECK(sb::model::base_digest(published) == sb::model::base_digest(base));
    CHECK(sb::model::describe_base_mismatch(adapter, published).empty());
    // Other weights, or statistics of the site's own data, do not fit.
    sb::model::Manifest retrained = base;
    retrained.weights_sha256 = std::string(64, 'e');
    CHECK_THAT(sb::model::describe_base_mismatch(adapter, retrained),
               Catch::Contains("was trained on base"));
    sb::model::Manifest own_statistics = adapter;
    own_statistics.standardization.feature_mean[0] += 0.5f;
    CHECK_THAT(sb::model::describe_base_mismatch(own_statistics, base),
               Catch::Contains("standardization"));
    sb::model::Manifest unknown_start = adapter;
    unknown_start.adapter->init_style = "march";
    CHECK_THAT(sb::model::describe_base_mismatch(unknown_start, base), Catch::Contains("'march'"));
}

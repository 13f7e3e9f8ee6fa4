#include "common/net/protocol.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "common/util/json.h"

using namespace sb;
using namespace sb::net;

namespace {

std::vector<std::string_view> views(const std::vector<std::string>& frames) {
    return {frames.begin(), frames.end()};
}

Result<Request> round_trip(const Request& request) {
    static std::vector<std::string> frames;  // the decoded payload refers into these
    frames = encode_request(request);
    auto v = views(frames);
    return decode_request(v);
}

Status decode_status(std::vector<std::string> frames) {
    auto v = views(frames);
    auto decoded = decode_request(v);
    return decoded.ok() ? Status() : decoded.status();
}

}  // namespace

TEST_CASE("protocol: every request kind round-trips", "[net][protocol]") {
    Request ping{7, PingRequest{}, {}};
    auto p = round_trip(ping);
    REQUIRE(p.ok());
    CHECK(p->id == 7);
    CHECK(std::holds_alternative<PingRequest>(p->body));

    PublishBeginRequest begin;
    begin.style = "limp-left";
    begin.manifest_bytes = 1234;
    begin.weights_bytes = 5678;
    begin.sha256 = std::string(64, 'a');
    auto b = round_trip({8, begin, {}});
    REQUIRE(b.ok());
    const auto& got_begin = std::get<PublishBeginRequest>(b->body);
    CHECK(got_begin.style == "limp-left");
    CHECK(got_begin.total_bytes() == 1234 + 64 + 5678);
    CHECK(got_begin.sha256 == begin.sha256);

    std::string chunk_bytes(1000, 'x');
    auto c = round_trip({9, PublishChunkRequest{std::string(32, 'f'), 4096}, chunk_bytes});
    REQUIRE(c.ok());
    CHECK(std::get<PublishChunkRequest>(c->body).offset == 4096);
    CHECK(c->payload == chunk_bytes);

    TransferRequest transfer;
    transfer.from_style = "neutral";
    transfer.to_style = "proud";
    transfer.method = "vanilla";
    transfer.steps = 20;
    transfer.keyframes = 2.5;
    transfer.alpha = 0.5;
    transfer.seed = 42;
    auto t = round_trip({10, transfer, "HIERARCHY\n"});
    REQUIRE(t.ok());
    const auto& got = std::get<TransferRequest>(t->body);
    CHECK(got.from_style == "neutral");
    CHECK(got.to_style == "proud");
    CHECK(got.method == "vanilla");
    CHECK(got.steps == 20);
    CHECK(got.keyframes == 2.5);
    CHECK(got.alpha == Approx(0.5));
    CHECK(got.seed == 42);
    CHECK(got.from_version == 0);  // latest
    CHECK(got.to_version == 0);
    CHECK_FALSE(got.path_guidance.has_value());  // absent: the coordinator's default
    CHECK(t->payload == "HIERARCHY\n");
    transfer.path_guidance = 1.25;
    auto guided = round_trip({12, transfer, "HIERARCHY\n"});
    REQUIRE(guided.ok());
    CHECK(std::get<TransferRequest>(guided->body).path_guidance == 1.25);
    transfer.path_guidance.reset();
    CHECK_FALSE(got.content.has_value());
    transfer.content = 0.6;
    auto content = round_trip({14, transfer, "HIERARCHY\n"});
    REQUIRE(content.ok());
    CHECK(std::get<TransferRequest>(content->body).content == 0.6);
    transfer.content.reset();
    CHECK_FALSE(got.invert_time.has_value());
    transfer.invert_time = 999;
    auto full = round_trip({13, transfer, "HIERARCHY\n"});
    REQUIRE(full.ok());
    CHECK(std::get<TransferRequest>(full->body).invert_time == 999);
    transfer.invert_time.reset();
    // Coordinator-only execution: absent (and false) unless asked, then on the wire.
    CHECK_FALSE(got.coordinator_only);
    CHECK(encode_request({15, transfer, "HIERARCHY\n"})[0].find("coordinator_only") ==
          std::string::npos);
    transfer.coordinator_only = true;
    auto own = round_trip({15, transfer, "HIERARCHY\n"});
    REQUIRE(own.ok());
    CHECK(std::get<TransferRequest>(own->body).coordinator_only);
    transfer.coordinator_only = false;

    // Pinned versions and every transfer method travel too.
    transfer.from_version = 3;
    transfer.to_version = 1;
    for (const char* method : {"vanilla", "projection", "kmcg"}) {
        transfer.method = method;
        auto pinned = round_trip({11, transfer, "HIERARCHY\n"});
        REQUIRE(pinned.ok());
        const auto& got_pinned = std::get<TransferRequest>(pinned->body);
        CHECK(got_pinned.method == method);
        CHECK(got_pinned.from_version == 3);
        CHECK(got_pinned.to_version == 1);
    }
}

TEST_CASE("protocol: transfer options out of range are refused with the field's name",
          "[net][protocol]") {
    const std::string prefix = R"({"v":1,"kind":"transfer","id":1,"from":"a","to":"b",)";
    auto status = [&](const std::string& rest) {
        return decode_status({prefix + rest, "HIERARCHY\n"});
    };
    const std::string ok_rest = R"("method":"kmcg","steps":8,"alpha":1,"seed":0)";
    CHECK(status(ok_rest + R"(,"keyframes":5})").ok());
    CHECK_THAT(status(ok_rest + R"(,"keyframes":1001})").message(), Catch::Contains("keyframes"));
    CHECK_THAT(status(ok_rest + R"(,"keyframes":"5"})").message(), Catch::Contains("keyframes"));
    CHECK_THAT(status(ok_rest + R"(,"keyframes":5,"path_guidance":4.5})").message(),
               Catch::Contains("path_guidance"));
    CHECK(status(ok_rest + R"(,"keyframes":5,"path_guidance":0})").ok());
    CHECK_THAT(status(ok_rest + R"(,"keyframes":5,"content":1.5})").message(),
               Catch::Contains("content"));
    CHECK_THAT(status(ok_rest + R"(,"keyframes":5,"content":-0.1})").message(),
               Catch::Contains("content"));
    CHECK(status(ok_rest + R"(,"keyframes":5,"content":0})").ok());
    for (const char* bad : {"0", "1000", "400.5", "\"400\""}) {
        CHECK_THAT(status(ok_rest + R"(,"keyframes":5,"invert_time":)" + bad + "}").message(),
                   Catch::Contains("invert_time"));
    }
    CHECK(status(ok_rest + R"(,"keyframes":5,"invert_time":1})").ok());
    CHECK_THAT(status(ok_rest + R"(,"keyframes":5,"from_version":0})").message(),
               Catch::Contains("from_version"));
    CHECK_THAT(
        status(R"("method":"cyclegan","steps":8,"alpha":1,"seed":0,"keyframes":5})").message(),
        Catch::Contains("method"));
}

TEST_CASE("protocol: every reply kind round-trips", "[net][protocol]") {
    ModelsReply models;
    ModelInfo walk;
    walk.style = "walk";
    walk.version = 2;
    walk.site = "clinic-a";
    walk.manifest_sha256 = std::string(64, '1');
    walk.weights_sha256 = std::string(64, '2');
    walk.weights_bytes = 123456;
    walk.published_at = 1700000000000;
    ModelInfo adapter = walk;
    adapter.style = "elderly";
    adapter.kind = "adapter";
    adapter.base = "mocap-base";
    adapter.base_sha256 = std::string(64, '7');
    models.models = {walk, adapter};
    ReceiptReply receipt{"walk",
                         2,
                         "clinic-a",
                         std::string(64, '3'),
                         std::string(64, '4'),
                         17,
                         std::string(64, '5'),
                         "2026-12-12T21:30:00.123Z",
                         std::string(128, '6')};
    std::vector<Reply> replies = {
        {1, PongReply{"clinic-a", "site", "stylebridge-coordinator 0.1.0"}, {}},
        {2, models, {}},
        {3, UploadReply{std::string(32, 'a'), 10, 100, 4096}, {}},
        {4, receipt, {}},
        {5, TransferReply{1, 2, 40}, "MOTION\n"},
        {6, ErrorReply{"refused", "style 'walk' belongs to site 'clinic-b'"}, {}},
    };
    for (const Reply& reply : replies) {
        auto frames = encode_reply(reply);
        auto v = views(frames);
        auto decoded = decode_reply(v);
        INFO(reply_kind(reply.body));
        REQUIRE(decoded.ok());
        CHECK(decoded->id == reply.id);
        CHECK(reply_kind(decoded->body) == reply_kind(reply.body));
    }
    auto frames = encode_reply(replies[1]);
    auto v = views(frames);
    auto decoded = decode_reply(v);
    REQUIRE(decoded.ok());
    const auto& list = std::get<ModelsReply>(decoded->body).models;
    REQUIRE(list.size() == 2);
    CHECK(list[0].site == "clinic-a");
    CHECK(list[0].published_at == 1700000000000);
    CHECK(list[0].kind == "style");
    CHECK(list[0].base.empty());
    // An adapter's listing names the base it needs and that base's digest.
    CHECK(list[1].kind == "adapter");
    CHECK(list[1].base == "mocap-base");
    CHECK(list[1].base_sha256 == std::string(64, '7'));

    frames = encode_reply(replies[3]);
    v = views(frames);
    decoded = decode_reply(v);
    REQUIRE(decoded.ok());
    const auto& got = std::get<ReceiptReply>(decoded->body);
    CHECK(receipt_signed_bytes(got) == receipt_signed_bytes(receipt));
}

TEST_CASE("protocol: a kept publish receipt round-trips, naming the key it was checked with",
          "[net][protocol][receipt]") {
    ReceiptReply receipt{"walk",
                         2,
                         "clinic-a",
                         std::string(64, '3'),
                         std::string(64, '4'),
                         17,
                         std::string(64, '5'),
                         "2026-12-12T21:30:00.123Z",
                         std::string(128, '6')};
    // Kept before receipts named their key: still read, with no key.
    auto old = publish_receipt_from_json(json::Value(publish_receipt_to_json(receipt)));
    REQUIRE(old.ok());
    CHECK(old->coordinator_key.empty());
    CHECK(receipt_signed_bytes(*old) == receipt_signed_bytes(receipt));

    receipt.coordinator_key = std::string(64, '7');
    json::Object kept = publish_receipt_to_json(receipt);
    kept["bytes"] = int64_t{1000};  // what `site_trainer publish --json` adds
    auto read = publish_receipt_from_json(json::Value(kept));
    REQUIRE(read.ok());
    CHECK(read->coordinator_key == receipt.coordinator_key);
    CHECK(read->signature == receipt.signature);
    // The key is not signed (older sites check the same bytes) and never goes on the wire.
    CHECK(receipt_signed_bytes(*read) == receipt_signed_bytes(*old));
    auto frames = encode_reply({4, receipt, {}});
    CHECK(frames[0].find("coordinator_key") == std::string::npos);

    kept["coordinator_key"] = "not hex";
    CHECK_FALSE(publish_receipt_from_json(json::Value(kept)).ok());
}

TEST_CASE("protocol: frame count and sizes are bounded before parsing", "[net][protocol]") {
    auto frames = encode_request({1, PingRequest{}, {}});
    frames.push_back("payload");
    frames.push_back("one too many");
    CHECK_THAT(decode_status(frames).message(), Catch::Contains("at most 2"));

    CHECK_THAT(decode_status({}).message(), Catch::Contains("empty message"));
    CHECK_THAT(decode_status({std::string(kMaxHeaderBytes + 1, ' ')}).message(),
               Catch::Contains("exceeds the limit"));
    CHECK_THAT(decode_status({encode_request({1, PingRequest{}, {}})[0],
                              std::string(kMaxPayloadBytes + 1, 'x')})
                   .message(),
               Catch::Contains("exceeds the limit"));
    // A chunk bigger than a chunk is refused even when it fits in a frame.
    std::string big_chunk(kChunkBytes + 1, 'x');
    CHECK_THAT(
        decode_status(encode_request({1, PublishChunkRequest{std::string(32, 'a'), 0}, big_chunk}))
            .message(),
        Catch::Contains("chunks hold"));
}

TEST_CASE("protocol: malformed headers are refused with a reason", "[net][protocol]") {
    auto header_status = [](std::string header) { return decode_status({std::move(header)}); };
    CHECK_FALSE(header_status("not json").ok());
    CHECK_FALSE(header_status("[1,2]").ok());
    CHECK_THAT(header_status(R"({"v":2,"kind":"ping","id":1})").message(),
               Catch::Contains("protocol version 2 is not supported"));
    CHECK_THAT(header_status(R"({"v":1,"kind":"ping","id":1,"note":"hi"})").message(),
               Catch::Contains("unexpected field 'note'"));
    CHECK_THAT(header_status(R"({"v":1,"kind":"ping","id":1,"id":2})").message(),
               Catch::Contains("duplicate key"));
    CHECK_THAT(header_status(R"({"v":1,"kind":"ping","id":-1})").message(),
               Catch::Contains("outside"));
    CHECK_THAT(header_status(R"({"v":1,"kind":"launch","id":1})").message(),
               Catch::Contains("unknown request kind"));
    CHECK_THAT(
        header_status(R"({"v":1,"kind":"publish-commit","id":1,"upload":"../../etc"})").message(),
        Catch::Contains("hex digits"));
    // A payload where none belongs, and none where one is needed.
    CHECK_THAT(decode_status({R"({"v":1,"kind":"ping","id":1})", "x"}).message(),
               Catch::Contains("takes no payload"));
    CHECK_THAT(header_status(R"({"v":1,"kind":"publish-chunk","id":1,"upload":")" +
                             std::string(32, 'a') + R"(","offset":0})")
                   .message(),
               Catch::Contains("needs a payload"));
}

TEST_CASE("protocol: names that could escape the registry directory are refused",
          "[net][protocol]") {
    std::vector<std::string> bad_names = {"..",
                                          "../walk",
                                          "walk/1",
                                          "Walk",
                                          "",
                                          "-walk",
                                          std::string(65, 'a'),
                                          std::string("wa\0lk", 5)};
    for (const std::string& bad : bad_names) {
        INFO(bad);
        CHECK_FALSE(is_valid_name(bad));
        PublishBeginRequest begin;
        begin.style = bad;
        begin.manifest_bytes = 10;
        begin.weights_bytes = 10;
        begin.sha256 = std::string(64, 'a');
        CHECK_FALSE(decode_status(encode_request({1, begin, {}})).ok());
    }
    CHECK(is_valid_name("clinic-a_2"));
    CHECK(is_valid_name(std::string(64, 'a')));
}

TEST_CASE("protocol: publish-begin bounds the declared sizes", "[net][protocol]") {
    PublishBeginRequest begin;
    begin.style = "walk";
    begin.manifest_bytes = kMaxManifestBytes + 1;
    begin.weights_bytes = 100;
    begin.sha256 = std::string(64, 'a');
    CHECK_THAT(decode_status(encode_request({1, begin, {}})).message(),
               Catch::Contains("manifest_bytes"));
    begin.manifest_bytes = 100;
    begin.weights_bytes = kMaxWeightsBytes + 1;
    CHECK_THAT(decode_status(encode_request({1, begin, {}})).message(),
               Catch::Contains("weights_bytes"));
    begin.weights_bytes = 100;
    begin.signature_bytes = 65;
    CHECK_THAT(decode_status(encode_request({1, begin, {}})).message(),
               Catch::Contains("signature_bytes"));
}

TEST_CASE("protocol: the request id is found even in an otherwise bad header", "[net][protocol]") {
    CHECK(peek_request_id(R"({"v":1,"kind":"nonsense","id":99})") == 99);
    CHECK(peek_request_id("garbage") == 0);
}

TEST_CASE("protocol: messages for logs and replies are bounded and printable", "[net][protocol]") {
    std::string hostile = "a\nb\x01" + std::string(5000, 'c');
    std::string safe = safe_message(hostile);
    CHECK(safe.size() <= kMaxErrorMessage + 3);
    CHECK(safe.substr(0, 4) == "a?b?");
    CHECK(quote_untrusted("x\"y") == "\"x\\x22y\"");
}

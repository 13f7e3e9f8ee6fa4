#include "common/net/mdp.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "common/net/protocol.h"

using namespace sb;
using namespace sb::net::mdp;

namespace {

std::vector<std::string_view> views(const std::vector<std::string>& frames) {
    return {frames.begin(), frames.end()};
}

Status decode_status(const std::vector<std::string>& frames) {
    auto v = views(frames);
    auto decoded = decode(v);
    return decoded.ok() ? Status() : decoded.status();
}

const std::string kDigestA(64, 'a');
const std::string kDigestB(64, 'b');

}  // namespace

TEST_CASE("mdp: every worker command and the client message round-trip as 7/MDP frames",
          "[net][mdp]") {
    auto ready = encode(WorkerMessage{Command::kReady, std::string(kTransferService), "", {}});
    REQUIRE(ready.size() == 4);
    CHECK(ready[0].empty());
    CHECK(ready[1] == "MDPW01");
    CHECK(ready[2] == std::string(1, '\x01'));
    auto v = views(ready);
    auto decoded = decode(v);
    REQUIRE(decoded.ok());
    CHECK(std::get<WorkerMessage>(*decoded).command == Command::kReady);
    CHECK(std::get<WorkerMessage>(*decoded).service == kTransferService);

    const std::string body0 = "header";
    const std::string body1 = std::string("bvh\0bytes", 9);
    for (Command command : {Command::kRequest, Command::kReply}) {
        auto frames = encode(WorkerMessage{command, "", "42", {body0, body1}});
        REQUIRE(frames.size() == 7);
        CHECK(frames[3] == "42");
        CHECK(frames[4].empty());
        auto fv = views(frames);
        auto message = decode(fv);
        REQUIRE(message.ok());
        const auto& worker = std::get<WorkerMessage>(*message);
        CHECK(worker.command == command);
        CHECK(worker.job == "42");
        REQUIRE(worker.body.size() == 2);
        CHECK(worker.body[1] == body1);
    }
    for (Command command : {Command::kHeartbeat, Command::kDisconnect}) {
        auto frames = encode(WorkerMessage{command, "", "", {}});
        CHECK(frames.size() == 3);
        auto fv = views(frames);
        auto message = decode(fv);
        REQUIRE(message.ok());
        CHECK(std::get<WorkerMessage>(*message).command == command);
    }
    auto fetch = encode(ClientMessage{std::string(kModelService), {body0}});
    CHECK(fetch[1] == "MDPC01");
    auto fv = views(fetch);
    auto client = decode(fv);
    REQUIRE(client.ok());
    CHECK(std::get<ClientMessage>(*client).service == kModelService);
    CHECK(std::get<ClientMessage>(*client).body.size() == 1);
}

TEST_CASE("mdp: malformed frames are refused with a bounded message", "[net][mdp]") {
    const std::string w = "MDPW01";
    CHECK(decode_status({"", w}).code() == StatusCode::kInvalidArgument);           // too short
    CHECK(decode_status({"x", w, "\x04"}).code() == StatusCode::kInvalidArgument);  // frame 0
    CHECK(decode_status({"", "MDPW02", "\x04"}).code() == StatusCode::kInvalidArgument);
    CHECK(decode_status({"", w, "\x09"}).code() == StatusCode::kInvalidArgument);  // command
    CHECK(decode_status({"", w, "\x04", "extra"}).code() == StatusCode::kInvalidArgument);
    CHECK(decode_status({"", w, "\x01"}).code() == StatusCode::kInvalidArgument);  // no service
    CHECK(decode_status({"", w, "\x01", std::string(65, 's')}).code() ==
          StatusCode::kInvalidArgument);
    CHECK(decode_status({"", w, "\x01", "has space"}).code() == StatusCode::kInvalidArgument);
    CHECK(decode_status({"", w, "\x03", "7", "not-empty", "b"}).code() ==
          StatusCode::kInvalidArgument);
    CHECK(decode_status({"", w, "\x03", "7", ""}).code() ==
          StatusCode::kInvalidArgument);  // no body
    CHECK(decode_status({"", w, "\x03", std::string(33, '7'), "", "b"}).code() ==
          StatusCode::kInvalidArgument);
    std::vector<std::string> many = {"", w, "\x02", "7", "", "a", "b", "c", "d"};
    Status too_many = decode_status(many);
    CHECK(too_many.code() == StatusCode::kInvalidArgument);
    CHECK_THAT(too_many.message(), Catch::Contains("at most 8"));
    CHECK(decode_status({"", "MDPC01", "svc"}).code() == StatusCode::kInvalidArgument);  // no body
    CHECK(
        decode_status({"", w, "\x03", "7", "", std::string(kMaxBodyFrameBytes + 1, 'x')}).code() ==
        StatusCode::kInvalidArgument);
}

TEST_CASE("mdp: job headers, model fetches and chunks round-trip and are parsed strictly",
          "[net][mdp]") {
    JobHeader header;
    header.from = {"stomp", 2, kDigestA};
    header.to = {"glide", 1, kDigestB};
    header.deadline_ms = 119000;
    header.max_motion_seconds = 300;
    header.max_transfer_frames = 9000;
    header.request_seq = 17;
    auto decoded = decode_job_header(encode_job_header(header));
    REQUIRE(decoded.ok());
    CHECK(decoded->from.style == "stomp");
    CHECK(decoded->from.version == 2);
    CHECK(decoded->to.manifest_sha256 == kDigestB);
    CHECK(decoded->deadline_ms == 119000);
    CHECK(decoded->max_transfer_frames == 9000);
    CHECK(decoded->request_seq == 17);
    CHECK(decoded->bases.empty());

    // A job between adapters names the base they need; at most two bases, each a valid model.
    JobHeader adapters = header;
    adapters.bases = {{"mocap-base", 1, kDigestA}};
    auto with_base = decode_job_header(encode_job_header(adapters));
    REQUIRE(with_base.ok());
    REQUIRE(with_base->bases.size() == 1);
    CHECK(with_base->bases[0].style == "mocap-base");
    CHECK(with_base->bases[0].manifest_sha256 == kDigestA);
    adapters.bases.assign(3, {"mocap-base", 1, kDigestA});
    CHECK_FALSE(decode_job_header(encode_job_header(adapters)).ok());
    adapters.bases = {{"../base", 1, kDigestA}};
    CHECK_FALSE(decode_job_header(encode_job_header(adapters)).ok());

    // Unknown fields, a bad digest, a wrong version and bad limits are refused.
    std::string text = encode_job_header(header);
    CHECK_FALSE(decode_job_header(text.substr(0, text.size() - 1) + R"(,"extra":1})").ok());
    std::string upper = text;
    upper.replace(upper.find(kDigestA), 64, std::string(64, 'A'));
    CHECK_FALSE(decode_job_header(upper).ok());
    std::string v2 = text;
    v2.replace(v2.find("\"v\":1"), 5, "\"v\":2");
    auto wrong_version = decode_job_header(v2);
    REQUIRE_FALSE(wrong_version.ok());
    CHECK_THAT(wrong_version.status().message(), Catch::Contains("same release"));
    header.max_motion_seconds = 0;
    CHECK_FALSE(decode_job_header(encode_job_header(header)).ok());
    CHECK_FALSE(decode_job_header(std::string(kMaxBodyHeaderBytes + 1, ' ')).ok());

    auto fetch = decode_model_fetch(encode_model_fetch({{"glide", 1, kDigestB}, 4096}));
    REQUIRE(fetch.ok());
    CHECK(fetch->model.style == "glide");
    CHECK(fetch->offset == 4096);
    CHECK_FALSE(
        decode_model_fetch(R"({"v":1,"model":{"style":"../x","version":1,"manifest_sha256":")" +
                           kDigestA + R"("},"offset":0})")
            .ok());

    ModelChunk chunk;
    chunk.model = {"glide", 1, kDigestB};
    chunk.site = "clinic-b";
    chunk.site_key = std::string(64, 'c');
    chunk.manifest_bytes = 900;
    chunk.signature_bytes = 64;
    chunk.weights_bytes = 100000;
    chunk.offset = 0;
    auto again = decode_model_reply(encode_model_chunk(chunk));
    REQUIRE(again.ok());
    CHECK(again->total() == 900 + 64 + 100000);
    CHECK(again->site == "clinic-b");
    chunk.offset = chunk.total() + 1;
    CHECK_FALSE(decode_model_reply(encode_model_chunk(chunk)).ok());

    // The broker's refusal comes back as the Status it was.
    auto refused = decode_model_reply(encode_model_error(Status::permission_denied("not yours")));
    REQUIRE_FALSE(refused.ok());
    CHECK(refused.status().code() == StatusCode::kPermissionDenied);
    CHECK_THAT(refused.status().message(), Catch::Contains("not yours"));
}

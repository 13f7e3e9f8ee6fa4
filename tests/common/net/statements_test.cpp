// The coordinator's signed statements (transfer receipts, audit heads): their wire form is
// bounded and strict, and a signature covers every field.
#include "common/net/statements.h"

#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "common/net/identity.h"
#include "common/util/digest.h"

using namespace sb;
using namespace sb::net;

namespace {

std::vector<std::string_view> views(const std::vector<std::string>& frames) {
    return {frames.begin(), frames.end()};
}

const std::string kMotion = "HIERARCHY\nROOT Hips\n";
const std::string kOutput = "HIERARCHY\nROOT Hips\nMOTION\n";

TransferReceipt signed_receipt(const SecretIdentity& coordinator) {
    TransferReceipt r;
    r.coordinator_key = signing_key_hex(coordinator.public_identity.signing_key);
    r.client = "viewer";
    r.from_style = "walk";
    r.from_version = 1;
    r.to_style = "stomp";
    r.to_version = 3;
    r.request_seq = 11;
    r.motion_sha256 = util::sha256_hex(kMotion);
    r.audit_seq = 12;
    r.audit_hash = std::string(64, 'a');
    r.time = "2026-12-16T19:00:00.000Z";
    r.output_sha256 = util::sha256_hex(kOutput);
    r.output_bytes = static_cast<int64_t>(kOutput.size());
    REQUIRE(sign_transfer_receipt(r, coordinator.signing_secret).ok());
    return r;
}

Result<Reply> through_the_wire(const Reply& reply) {
    static std::vector<std::string> frames;
    frames = encode_reply(reply);
    auto v = views(frames);
    return decode_reply(v);
}

// A transfer-result whose receipt member is `receipt` (any JSON).
Status decode_with_receipt(json::Value receipt) {
    json::Object header;
    header["v"] = kProtocolVersion;
    header["kind"] = "transfer-result";
    header["id"] = 5;
    header["from_version"] = 1;
    header["to_version"] = 3;
    header["audit_seq"] = 11;
    header["receipt"] = std::move(receipt);
    std::vector<std::string> frames{json::dump(header), kOutput};
    auto v = views(frames);
    auto decoded = decode_reply(v);
    return decoded.ok() ? Status() : decoded.status();
}

}  // namespace

TEST_CASE("statements: a transfer receipt crosses the wire with its signature intact",
          "[net][protocol][receipt]") {
    auto coordinator = generate_identity();
    REQUIRE(coordinator.ok());
    TransferReceipt receipt = signed_receipt(*coordinator);
    auto decoded = through_the_wire({5, TransferReply{1, 3, 11, receipt}, kOutput});
    REQUIRE(decoded.ok());
    const auto& reply = std::get<TransferReply>(decoded->body);
    REQUIRE(reply.receipt.has_value());
    CHECK(
        transfer_receipt_signature_valid(*reply.receipt, coordinator->public_identity.signing_key));
    TransferRequest asked;
    asked.from_style = "walk";
    asked.to_style = "stomp";
    CHECK(check_transfer_receipt(*reply.receipt, coordinator->public_identity.signing_key, kMotion,
                                 kOutput, asked, "viewer")
              .ok());

    // Without one (a request that did not ask), the reply is the one older clients read.
    auto plain = through_the_wire({6, TransferReply{1, 3, 11, std::nullopt}, kOutput});
    REQUIRE(plain.ok());
    CHECK_FALSE(std::get<TransferReply>(plain->body).receipt.has_value());
    CHECK(encode_reply({6, TransferReply{1, 3, 11, std::nullopt}, kOutput})[0].find("receipt") ==
          std::string::npos);
}

TEST_CASE("statements: a receipt that was edited, is another's or does not match is refused",
          "[net][protocol][receipt]") {
    auto coordinator = generate_identity();
    auto other = generate_identity();
    REQUIRE(coordinator.ok());
    REQUIRE(other.ok());
    const auto& key = coordinator->public_identity.signing_key;
    TransferRequest asked;
    asked.from_style = "walk";
    asked.to_style = "stomp";

    TransferReceipt edited = signed_receipt(*coordinator);
    edited.to_version = 4;
    CHECK_FALSE(transfer_receipt_signature_valid(edited, key));
    auto refused = check_transfer_receipt(edited, key, kMotion, kOutput, asked, "viewer");
    CHECK(refused.code() == StatusCode::kCorrupt);
    CHECK_THAT(refused.message(), Catch::Contains("not signed by the key in --coordinator-key"));

    TransferReceipt foreign = signed_receipt(*other);
    CHECK_THAT(check_transfer_receipt(foreign, key, kMotion, kOutput, asked, "viewer").message(),
               Catch::Contains("names another signing key"));

    TransferReceipt good = signed_receipt(*coordinator);
    CHECK_THAT(check_transfer_receipt(good, key, kMotion, kOutput + "x", asked, "viewer").message(),
               Catch::Contains("does not match the motion returned"));
    CHECK_THAT(check_transfer_receipt(good, key, kMotion + "x", kOutput, asked, "viewer").message(),
               Catch::Contains("another motion than the one sent"));
    CHECK_THAT(check_transfer_receipt(good, key, kMotion, kOutput, asked, "intruder").message(),
               Catch::Contains("another client"));
}

TEST_CASE("statements: a receipt names the worker that ran the transfer, under its signature",
          "[net][protocol][receipt]") {
    auto coordinator = generate_identity();
    auto worker = generate_identity();
    REQUIRE(coordinator.ok());
    REQUIRE(worker.ok());
    const auto& key = coordinator->public_identity.signing_key;
    TransferRequest asked;
    asked.from_style = "walk";
    asked.to_style = "stomp";

    // The coordinator's own run: no worker members, the bytes signed before the field existed.
    const TransferReceipt own = signed_receipt(*coordinator);
    CHECK(transfer_receipt_to_json(own).count("worker") == 0);
    CHECK(transfer_receipt_signed_bytes(own).find("worker") == std::string::npos);

    TransferReceipt ran = signed_receipt(*coordinator);
    ran.worker = "w1";
    ran.worker_key = signing_key_hex(worker->public_identity.signing_key);
    auto worker_signature = sign_worker_result(worker_result_of(ran), worker->signing_secret);
    REQUIRE(worker_signature.ok());
    ran.worker_signature = *worker_signature;
    REQUIRE(sign_transfer_receipt(ran, coordinator->signing_secret).ok());
    auto decoded = through_the_wire({5, TransferReply{1, 3, 11, ran}, kOutput});
    REQUIRE(decoded.ok());
    const TransferReceipt& got = *std::get<TransferReply>(decoded->body).receipt;
    CHECK(got.worker == "w1");
    CHECK(got.worker_key == ran.worker_key);
    CHECK(got.worker_signature == ran.worker_signature);
    CHECK(check_transfer_receipt(got, key, kMotion, kOutput, asked, "viewer").ok());
    // The worker's signature is over the result itself: a receipt the coordinator signed over
    // another output (or with the signature of another key) names a worker that never said so.
    TransferReceipt forged = got;
    forged.output_sha256 = util::sha256_hex(kOutput + "x");
    forged.output_bytes += 1;
    REQUIRE(sign_transfer_receipt(forged, coordinator->signing_secret).ok());
    auto unsigned_by_worker =
        check_transfer_receipt(forged, key, kMotion, kOutput + "x", asked, "viewer");
    CHECK(unsigned_by_worker.code() == StatusCode::kCorrupt);
    CHECK_THAT(unsigned_by_worker.message(),
               Catch::Contains("carries no valid signature of that worker"));
    TransferReceipt other_key = got;
    auto by_coordinator = sign_worker_result(worker_result_of(got), coordinator->signing_secret);
    REQUIRE(by_coordinator.ok());
    other_key.worker_signature = *by_coordinator;
    REQUIRE(sign_transfer_receipt(other_key, coordinator->signing_secret).ok());
    CHECK_FALSE(receipt_worker_signature_valid(other_key));
    CHECK(receipt_worker_signature_valid(got));
    // The signature covers who ran it: another worker's name, or none, does not verify.
    TransferReceipt renamed = got;
    renamed.worker = "w2";
    CHECK_FALSE(transfer_receipt_signature_valid(renamed, key));
    TransferReceipt hidden = got;
    hidden.worker.clear();
    hidden.worker_key.clear();
    hidden.worker_signature.clear();
    CHECK_FALSE(transfer_receipt_signature_valid(hidden, key));
    // A name without its key (or a key without its name) is malformed.
    json::Object half = transfer_receipt_to_json(got);
    half.erase("worker_key");
    CHECK_THAT(decode_with_receipt(half).message(), Catch::Contains("'worker_key'"));
    json::Object no_signature = transfer_receipt_to_json(got);
    no_signature.erase("worker_signature");
    CHECK_THAT(decode_with_receipt(no_signature).message(), Catch::Contains("'worker_signature'"));
    // A client that asked for the coordinator only refuses a receipt naming a worker.
    asked.coordinator_only = true;
    CHECK(check_transfer_receipt(own, key, kMotion, kOutput, asked, "viewer").ok());
    auto refused = check_transfer_receipt(got, key, kMotion, kOutput, asked, "viewer");
    CHECK(refused.code() == StatusCode::kCorrupt);
    CHECK_THAT(refused.message(), Catch::Contains("worker 'w1' ran a transfer asked for the "
                                                  "coordinator only"));
}

TEST_CASE("statements: a receipt in a reply is checked field by field and bounded",
          "[net][protocol][receipt]") {
    auto coordinator = generate_identity();
    REQUIRE(coordinator.ok());
    const json::Object good = transfer_receipt_to_json(signed_receipt(*coordinator));
    CHECK(decode_with_receipt(good).ok());

    auto with = [&](const std::string& key, json::Value value) {
        json::Object o = good;
        o[key] = std::move(value);
        return decode_with_receipt(o);
    };
    CHECK_THAT(with("signature", std::string(127, 'b')).message(), Catch::Contains("'signature'"));
    CHECK_THAT(with("output_sha256", std::string(64, 'G')).message(),
               Catch::Contains("'output_sha256'"));
    CHECK_THAT(with("client", "../etc").message(), Catch::Contains("'client'"));
    CHECK_THAT(with("audit_seq", 11).message(), Catch::Contains("must follow its request record"));
    CHECK_THAT(with("output_bytes", int64_t{kMaxPayloadBytes} + 1).message(),
               Catch::Contains("'output_bytes'"));
    CHECK_THAT(with("format", "stylebridge-audit-head").message(),
               Catch::Contains("stylebridge-transfer-receipt was expected"));
    CHECK_THAT(with("v", 2).message(), Catch::Contains("version 2 is not supported"));
    CHECK_THAT(with("note", "free text").message(), Catch::Contains("note"));
    CHECK_FALSE(decode_with_receipt(json::Value("a string")).ok());

    // Saved files are bounded before they are parsed.
    CHECK(parse_statement(json::dump(good)).ok());
    CHECK_THAT(parse_statement(std::string(kMaxStatementBytes + 1, ' ')).status().message(),
               Catch::Contains("at most"));
    CHECK_FALSE(parse_statement("[1, 2]").ok());
}

TEST_CASE("statements: an audit head request and its signed reply round-trip",
          "[net][protocol][receipt]") {
    std::vector<std::string> request = encode_request({9, AuditHeadRequest{}, {}});
    auto rv = views(request);
    auto decoded_request = decode_request(rv);
    REQUIRE(decoded_request.ok());
    CHECK(std::holds_alternative<AuditHeadRequest>(decoded_request->body));
    request.push_back("payload");
    rv = views(request);
    CHECK_THAT(decode_request(rv).status().message(), Catch::Contains("takes no payload"));

    auto coordinator = generate_identity();
    REQUIRE(coordinator.ok());
    AuditHead head{signing_key_hex(coordinator->public_identity.signing_key), 40,
                   std::string(64, 'c'), "2026-12-16T19:00:00.000Z", ""};
    REQUIRE(sign_audit_head(head, coordinator->signing_secret).ok());
    auto decoded = through_the_wire({9, AuditHeadReply{head}, {}});
    REQUIRE(decoded.ok());
    const AuditHead& got = std::get<AuditHeadReply>(decoded->body).head;
    CHECK(audit_head_signature_valid(got, coordinator->public_identity.signing_key));
    AuditHead moved = got;
    moved.seq = 41;
    CHECK_FALSE(audit_head_signature_valid(moved, coordinator->public_identity.signing_key));

    // A transfer request asks for a receipt with an optional member, absent by default.
    TransferRequest transfer;
    transfer.from_style = "walk";
    transfer.to_style = "stomp";
    auto plain = encode_request({10, transfer, kMotion});
    CHECK(plain[0].find("receipt") == std::string::npos);
    transfer.want_receipt = true;
    auto asking = encode_request({10, transfer, kMotion});
    auto av = views(asking);
    auto decoded_transfer = decode_request(av);
    REQUIRE(decoded_transfer.ok());
    CHECK(std::get<TransferRequest>(decoded_transfer->body).want_receipt);
}

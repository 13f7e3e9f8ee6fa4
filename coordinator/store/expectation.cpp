#include "coordinator/store/expectation.h"

#include <cctype>

#include "common/net/statements.h"
#include "common/net/uploader.h"

namespace sb::coord {

namespace {

template <class... Ts>
struct Overloaded : Ts... {
    using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

Status problem(const Expectation& expectation, const std::string& what) {
    return Status::corrupt(describe_expectation(expectation) + ": " + what);
}

std::string short_key(const std::string& hex) { return hex.substr(0, 16) + "..."; }

// The record `seq` of the chain with `hash`, or why it is not there.
Result<const audit::Record*> chained_record(const Expectation& expectation,
                                            const std::vector<audit::Record>& records, int64_t seq,
                                            const std::string& hash) {
    if (seq < 1 || seq > static_cast<int64_t>(records.size())) {
        return problem(expectation, "record " + std::to_string(seq) +
                                        " is not in the verified log (" +
                                        std::to_string(records.size()) +
                                        " records): the log was truncated or rewritten");
    }
    const audit::Record& record = records[static_cast<size_t>(seq - 1)];
    if (record.hash != hash) {
        return problem(expectation, "record " + std::to_string(seq) +
                                        " has another hash than the statement: the log was "
                                        "rewritten");
    }
    return &record;
}

std::string detail_string(const audit::Record& record, std::string_view key) {
    const auto it = record.entry.detail.find(std::string(key));
    return it != record.entry.detail.end() && it->second.is_string() ? it->second.as_string() : "";
}

int64_t detail_int(const audit::Record& record, std::string_view key) {
    const auto it = record.entry.detail.find(std::string(key));
    return it != record.entry.detail.end() && it->second.is_int() ? it->second.as_int() : -1;
}

// A statement that names its signer: another coordinator's, or signed by ours.
Status check_signer(const Expectation& expectation, const std::string& named,
                    const bundle::Ed25519PublicKey& store_key, bool signature_valid) {
    const std::string ours = net::signing_key_hex(store_key);
    if (named != ours) {
        return problem(expectation, "signed by another coordinator (key " + short_key(named) +
                                        ", this store's key is " + short_key(ours) + ")");
    }
    if (!signature_valid) {
        return problem(expectation,
                       "its signature does not verify with this store's key: it "
                       "was edited or forged");
    }
    return {};
}

Status check_publish(const net::ReceiptReply& r, const Expectation& e,
                     const std::vector<audit::Record>& records,
                     const bundle::Ed25519PublicKey& key) {
    if (!r.coordinator_key.empty()) {
        SB_RETURN_IF_ERROR(
            check_signer(e, r.coordinator_key, key, net::receipt_signature_valid(r, key)));
    } else if (!net::receipt_signature_valid(r, key)) {  // kept before receipts named their key
        return problem(e,
                       "its signature does not verify with this store's key "
                       "(keys/coordinator.pub): it was edited, forged, or is another "
                       "coordinator's");
    }
    SB_ASSIGN_OR_RETURN(const audit::Record* record,
                        chained_record(e, records, r.audit_seq, r.audit_hash));
    if (record->entry.kind != "publish-commit" || record->entry.decision != "accepted" ||
        record->entry.peer != r.site || detail_string(*record, "style") != r.style ||
        detail_int(*record, "version") != r.version ||
        detail_string(*record, "manifest_sha256") != r.manifest_sha256 ||
        detail_string(*record, "weights_sha256") != r.weights_sha256) {
        return problem(e, "record " + std::to_string(r.audit_seq) +
                              " is not the accepted publication the receipt describes");
    }
    return {};
}

Status check_transfer(const net::TransferReceipt& r, const Expectation& e,
                      const std::vector<audit::Record>& records,
                      const bundle::Ed25519PublicKey& key) {
    SB_RETURN_IF_ERROR(
        check_signer(e, r.coordinator_key, key, net::transfer_receipt_signature_valid(r, key)));
    SB_ASSIGN_OR_RETURN(const audit::Record* reply,
                        chained_record(e, records, r.audit_seq, r.audit_hash));
    if (reply->entry.kind != "transfer-reply" || reply->entry.decision != "sent" ||
        reply->entry.peer != r.client || reply->entry.sha256 != r.output_sha256 ||
        reply->entry.size != static_cast<uint64_t>(r.output_bytes) || reply->time != r.time ||
        detail_int(*reply, "request_seq") != r.request_seq ||
        detail_string(*reply, "worker") != r.worker ||
        detail_string(*reply, "worker_signature") != r.worker_signature) {
        return problem(e, "record " + std::to_string(r.audit_seq) +
                              " is not the transfer reply the receipt describes");
    }
    // A worker-run transfer: the worker's own signature of the result, under its key.
    if (!net::receipt_worker_signature_valid(r)) {
        return problem(e, "names worker '" + r.worker +
                              "' but its worker_signature does not verify with worker_key over "
                              "the result the receipt describes");
    }
    const audit::Record& request = records[static_cast<size_t>(r.request_seq - 1)];
    if (request.entry.kind != "transfer" || request.entry.decision != "accepted" ||
        request.entry.peer != r.client || detail_string(request, "from") != r.from_style ||
        detail_string(request, "to") != r.to_style ||
        detail_int(request, "from_version") != r.from_version ||
        detail_int(request, "to_version") != r.to_version) {
        return problem(e, "record " + std::to_string(r.request_seq) +
                              " is not the transfer request the receipt describes");
    }
    return {};
}

}  // namespace

Result<Expectation> parse_expectation(std::string_view text) {
    const size_t colon = text.find(':');
    bool all_digits = colon != std::string_view::npos && colon > 0 && colon <= 18;
    for (size_t i = 0; all_digits && i < colon; ++i) {
        all_digits = std::isdigit(static_cast<unsigned char>(text[i])) != 0;
    }
    if (all_digits && text.size() == colon + 65) {
        RecordExpectation record{std::stoll(std::string(text.substr(0, colon))),
                                 std::string(text.substr(colon + 1))};
        for (char c : record.hash) {
            if (!std::isxdigit(static_cast<unsigned char>(c)) ||
                std::isupper(static_cast<unsigned char>(c))) {
                return Status::invalid_argument("SEQ:HASH: HASH must be 64 lower-case hex digits");
            }
        }
        return Expectation(std::move(record));
    }
    const size_t first = text.find_first_not_of(" \t\r\n");
    if (first == std::string_view::npos || text[first] != '{') {
        return Status::invalid_argument(
            "expected SEQ:HASH (a record number and its 64 hex digit hash) or a receipt or head "
            "file (JSON)");
    }
    SB_ASSIGN_OR_RETURN(json::Object object, net::parse_statement(text));
    const json::Value value(object);
    const auto format = object.find("format");
    if (format == object.end()) {
        SB_ASSIGN_OR_RETURN(net::ReceiptReply receipt, net::publish_receipt_from_json(value));
        return Expectation(std::move(receipt));
    }
    if (format->second.is_string() && format->second.as_string() == net::kAuditHeadFormat) {
        SB_ASSIGN_OR_RETURN(net::AuditHead head, net::audit_head_from_json(value));
        return Expectation(std::move(head));
    }
    SB_ASSIGN_OR_RETURN(net::TransferReceipt receipt, net::transfer_receipt_from_json(value));
    return Expectation(std::move(receipt));
}

std::string describe_expectation(const Expectation& expectation) {
    return std::visit(
        Overloaded{
            [](const RecordExpectation& r) {
                return "receipt " + std::to_string(r.seq) + ":" + r.hash;
            },
            [](const net::ReceiptReply& r) {
                return "publish receipt of " + r.style + "/" + std::to_string(r.version) +
                       " (record " + std::to_string(r.audit_seq) + ")";
            },
            [](const net::TransferReceipt& r) {
                return "transfer receipt of " + r.client + "'s " + r.from_style + " -> " +
                       r.to_style + " (record " + std::to_string(r.audit_seq) + ")";
            },
            [](const net::AuditHead& h) { return "audit head at record " + std::to_string(h.seq); },
        },
        expectation);
}

Status check_expectation(const Expectation& expectation, const std::vector<audit::Record>& records,
                         const bundle::Ed25519PublicKey& store_key) {
    return std::visit(
        Overloaded{
            [&](const RecordExpectation& r) {
                return chained_record(expectation, records, r.seq, r.hash).status();
            },
            [&](const net::ReceiptReply& r) {
                return check_publish(r, expectation, records, store_key);
            },
            [&](const net::TransferReceipt& r) {
                return check_transfer(r, expectation, records, store_key);
            },
            [&](const net::AuditHead& h) {
                SB_RETURN_IF_ERROR(check_signer(expectation, h.coordinator_key, store_key,
                                                net::audit_head_signature_valid(h, store_key)));
                SB_ASSIGN_OR_RETURN(const audit::Record* record,
                                    chained_record(expectation, records, h.seq, h.hash));
                if (record->time != h.time) {
                    return problem(expectation, "record " + std::to_string(h.seq) +
                                                    " has another time than the head");
                }
                return Status{};
            },
        },
        expectation);
}

}  // namespace sb::coord

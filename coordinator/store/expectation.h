#pragma once

#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/crypto/ed25519.h"
#include "common/net/protocol.h"
#include "common/util/status.h"

// What `coordinator audit verify --expect` checks against a store's audit log: a statement a
// peer kept, proving that the log held a record when the coordinator answered it.
//   SEQ:HASH                      record SEQ has hash HASH (what `site_trainer publish` prints)
//   a publish receipt file        `site_trainer publish --json` output (a ReceiptReply)
//   a transfer receipt file       `coordinator transfer --connect ... --receipt FILE`
//   an audit head file            `coordinator audit head --connect ... --out FILE`
// A file's signature must verify with the store's own key (keys/coordinator.pub), its record
// must be in the chain at its seq with its hash, and the record must say what the statement
// says (kind, peer, styles and versions, digests).
namespace sb::coord {

struct RecordExpectation {
    int64_t seq = 0;
    std::string hash;
};

using Expectation =
    std::variant<RecordExpectation, net::ReceiptReply, net::TransferReceipt, net::AuditHead>;

// A statement from its text: "SEQ:HASH", or the JSON of one of the files above (told apart by
// their "format" member; a publish receipt has none). kInvalidArgument saying what is wrong.
Result<Expectation> parse_expectation(std::string_view text);

// What the statement is, for messages: "publish receipt of walk/3 (record 12)".
std::string describe_expectation(const Expectation& expectation);

// Checks `expectation` against the verified records of a log (`records[i]` has seq i + 1) and
// the key the store signs with. kCorrupt naming the first problem: signed by another
// coordinator, a signature that does not verify (edited or forged), a record missing from the
// log (truncated or rewritten), or a record that says something else.
Status check_expectation(const Expectation& expectation, const std::vector<audit::Record>& records,
                         const bundle::Ed25519PublicKey& store_key);

}  // namespace sb::coord

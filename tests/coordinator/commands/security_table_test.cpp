// docs/security.md's table of bounds (the README's Security section points to it) states each
// bound's default. This test holds every such statement to the code's value, so that a default
// changed in code, or a new field of ServerLimits, fails here until the table says so (the BVH
// reader's rows are bvh_test.cpp's).
#include <catch2/catch.hpp>
#include <chrono>
#include <cstdint>
#include <initializer_list>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/net/protocol.h"
#include "common/net/transport.h"
#include "common/util/fs.h"
#include "common/util/transfer_limits.h"
#include "coordinator/server/limits.h"

using namespace sb;

namespace {

std::string cat(std::initializer_list<std::string_view> parts) {
    std::string out;
    for (std::string_view part : parts) out.append(part);
    return out;
}

// A count as the table writes it: "512", "9000", "216,000", "4,000,000" (commas from 10,000).
std::string count_text(int64_t n) {
    std::string digits = std::to_string(n);
    if (n < 10000) return digits;
    std::string out;
    for (size_t i = 0; i < digits.size(); ++i) {
        if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
        out += digits[i];
    }
    return out;
}

// Bytes as the table writes them: "1 GiB", "256 MiB", "4 KiB", "32 bytes", "8 MiB + 64 KiB".
std::string bytes_text(uint64_t bytes) {
    constexpr uint64_t kKiB = 1024, kMiB = kKiB << 10, kGiB = kMiB << 10;
    if (bytes >= kGiB && bytes % kGiB == 0) return cat({std::to_string(bytes / kGiB), " GiB"});
    if (bytes >= kMiB && bytes % kMiB == 0) return cat({std::to_string(bytes / kMiB), " MiB"});
    if (bytes >= kMiB && bytes % kKiB == 0) {
        return cat(
            {std::to_string(bytes / kMiB), " MiB + ", std::to_string(bytes % kMiB / kKiB), " KiB"});
    }
    if (bytes >= kKiB && bytes % kKiB == 0) return cat({std::to_string(bytes / kKiB), " KiB"});
    return cat({std::to_string(bytes), " bytes"});
}

// A duration as the table writes it: "5 s", "120 s", "10 min".
std::string duration_text(std::chrono::milliseconds ms) {
    REQUIRE(ms.count() % 1000 == 0);
    if (ms.count() >= 600000 && ms.count() % 60000 == 0) {
        return cat({std::to_string(ms.count() / 60000), " min"});
    }
    return cat({std::to_string(ms.count() / 1000), " s"});
}

// The table's rows, each as its cells.
std::vector<std::vector<std::string>> table_rows() {
    auto text = util::read_file(cat({SB_SOURCE_DIR, "/docs/security.md"}), 1 << 20);
    REQUIRE(text.ok());
    std::vector<std::vector<std::string>> rows;
    std::istringstream lines(*text);
    for (std::string line; std::getline(lines, line);) {
        if (line.rfind("| ", 0) != 0 || line.rfind("|---", 0) == 0) continue;
        std::vector<std::string> cells;
        size_t begin = 2;
        for (size_t end; (end = line.find(" | ", begin)) != std::string::npos; begin = end + 3) {
            cells.push_back(line.substr(begin, end - begin));
        }
        if (line.size() >= begin + 2) cells.push_back(line.substr(begin, line.size() - 2 - begin));
        if (cells.size() == 3) rows.push_back(std::move(cells));
    }
    return rows;
}

// Whether some row states `value` as the default of `name` (in backticks): the row whose bound
// names it has the value in its default cell, or a cell names it beside the value.
bool states(const std::vector<std::vector<std::string>>& rows, const std::string& name,
            const std::string& value) {
    const std::string ticked = cat({"`", name, "`"});
    for (const auto& row : rows) {
        if (row[0].find(ticked) != std::string::npos && row[1].find(value) != std::string::npos) {
            return true;
        }
        for (const std::string& cell : row) {
            if (cell.find(ticked) != std::string::npos && cell.find(value) != std::string::npos) {
                return true;
            }
        }
    }
    return false;
}

}  // namespace

TEST_CASE("security table: every bound's default is the code's", "[coordinator][security]") {
    const auto rows = table_rows();
    REQUIRE(rows.size() > 20);
    const coord::ServerLimits limits;
    // ServerLimits has exactly these 21 fields: a new one stops this from compiling until it is
    // added to `expected` below, and so to the table.
    [[maybe_unused]] const auto& [l1, l2, l3, l4, l5, l6, l7, l8, l9, l10, l11, l12, l13, l14, l15,
                                  l16, l17, l18, l19, l20, l21] = limits;
    const net::SocketOptions socket;
    auto count = [](auto n) { return count_text(static_cast<int64_t>(n)); };
    // {name in the table, its default as the table writes it}
    const std::vector<std::pair<std::string, std::string>> expected = {
        // ServerLimits, every field.
        {"max_message_bytes", bytes_text(limits.max_message_bytes)},
        {"max_unread_bytes", bytes_text(limits.max_unread_bytes)},
        {"max_unread_bytes_total", bytes_text(limits.max_unread_bytes_total)},
        {"max_connections_per_key", count(limits.max_connections_per_key)},
        {"first_message_timeout", duration_text(limits.first_message_timeout)},
        {"refusal_summary_interval", duration_text(limits.refusal_summary_interval)},
        {"rate_limit_per_second", cat({count(limits.rate_limit_per_second), " per second"})},
        {"rate_limit_burst", cat({count(limits.rate_limit_burst), " at once"})},
        {"request_summary_interval", duration_text(limits.request_summary_interval)},
        {"max_motion_seconds", cat({count(limits.max_motion_seconds), " s"})},
        {"max_transfer_frames", count(limits.max_transfer_frames)},
        {"transfer_deadline", duration_text(limits.transfer_deadline)},
        {"worker_grace", duration_text(limits.worker_grace)},
        {"worker_recheck_share", transfer_limits::RealRange::format(limits.worker_recheck_share)},
        {"max_transfers_per_client", count(limits.max_transfers_per_client)},
        {"max_cost_per_client", count(limits.max_cost_per_client)},
        {"upload_sweep_interval", duration_text(limits.upload_sweep_interval)},
        {"max_staging_bytes", bytes_text(limits.max_staging_bytes)},
        {"max_queued_commits", count(limits.max_queued_commits)},
        {"max_versions_per_site", count(limits.max_versions_per_site)},
        {"max_bytes_per_site", bytes_text(limits.max_bytes_per_site)},
        // The BVH reader's rows: bvh_test.cpp ("docs/security.md lists every bound of the reader").
        // The transport's and the protocol's.
        {"SocketOptions::handshake_ms",
         duration_text(std::chrono::milliseconds(socket.handshake_ms))},
        {"SocketOptions::high_water_mark", count(socket.high_water_mark)},
        {"kMaxStatementBytes", bytes_text(net::kMaxStatementBytes)},
    };
    for (const auto& [name, value] : expected) {
        INFO(name << " should be stated as " << value);
        CHECK(states(rows, name, value));
    }
}

TEST_CASE("security table: the formats it is checked in", "[coordinator][security]") {
    CHECK(count_text(9000) == "9000");
    CHECK(count_text(216000) == "216,000");
    CHECK(count_text(4000000) == "4,000,000");
    CHECK(bytes_text(uint64_t{1} << 30) == "1 GiB");
    CHECK(bytes_text((8u << 20) + (64u << 10)) == "8 MiB + 64 KiB");
    CHECK(bytes_text(4096) == "4 KiB");
    CHECK(bytes_text(32) == "32 bytes");
    CHECK(duration_text(std::chrono::milliseconds(5000)) == "5 s");
    CHECK(duration_text(std::chrono::milliseconds(600000)) == "10 min");
}

// Fuzzes the wire protocol's decoders (common/net/protocol.h) on hostile frames: they must never
// crash, hang or allocate without bound, and whatever they accept must encode back to frames
// that decode to the same message kind and id.
//
// Input layout: byte 0 picks the decoder (even: request, odd: reply); then frames, each a 2-byte
// little-endian length followed by that many bytes (the last frame takes what is left).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "common/net/protocol.h"

namespace {

std::vector<std::string_view> split_frames(std::string_view rest) {
    std::vector<std::string_view> frames;
    while (!rest.empty() && frames.size() < 5) {
        if (rest.size() < 2) {
            frames.push_back(rest);
            break;
        }
        size_t length = static_cast<uint8_t>(rest[0]) |
                        (static_cast<size_t>(static_cast<uint8_t>(rest[1])) << 8);
        rest.remove_prefix(2);
        length = std::min(length, rest.size());
        frames.push_back(rest.substr(0, length));
        rest.remove_prefix(length);
    }
    return frames;
}

std::vector<std::string_view> views(const std::vector<std::string>& frames) {
    return {frames.begin(), frames.end()};
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size == 0) return 0;
    bool reply = (data[0] & 1) != 0;
    std::vector<std::string_view> frames =
        split_frames(std::string_view(reinterpret_cast<const char*>(data) + 1, size - 1));
    if (reply) {
        auto decoded = sb::net::decode_reply(frames);
        if (!decoded.ok()) return 0;
        auto encoded = sb::net::encode_reply(*decoded);
        auto again = sb::net::decode_reply(views(encoded));
        if (!again.ok() || again->id != decoded->id ||
            sb::net::reply_kind(again->body) != sb::net::reply_kind(decoded->body)) {
            std::abort();
        }
    } else {
        auto decoded = sb::net::decode_request(frames);
        (void)sb::net::peek_request_id(frames.empty() ? std::string_view() : frames[0]);
        if (!decoded.ok()) return 0;
        auto encoded = sb::net::encode_request(*decoded);
        auto again = sb::net::decode_request(views(encoded));
        if (!again.ok() || again->id != decoded->id ||
            sb::net::request_kind(again->body) != sb::net::request_kind(decoded->body) ||
            again->payload != decoded->payload) {
            std::abort();
        }
    }
    return 0;
}

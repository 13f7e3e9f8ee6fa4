// Fuzzes the Majordomo decoders of transfer workers (common/net/mdp.h) on hostile frames: they
// must never crash, hang or allocate without bound; whatever decode() accepts must encode back to
// frames that decode to the same command, service, job and body; the body decoders (job header,
// model fetch, model reply) must accept only what they can encode again.
//
// Input layout: byte 0 picks what to fuzz (0: frames, 1: job header, 2: model fetch, 3: model
// reply); for frames, then frames, each a 2-byte little-endian length followed by that many
// bytes (the last frame takes what is left); for the others, the rest is the body's bytes.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "common/net/mdp.h"

namespace mdp = sb::net::mdp;

namespace {

std::vector<std::string_view> split_frames(std::string_view rest) {
    std::vector<std::string_view> frames;
    while (!rest.empty() && frames.size() < mdp::kMaxFrames + 2) {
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

void check_frames(std::string_view rest) {
    std::vector<std::string_view> frames = split_frames(rest);
    auto decoded = mdp::decode(frames);
    if (!decoded.ok()) return;
    std::vector<std::string> encoded =
        std::visit([](const auto& message) { return mdp::encode(message); }, *decoded);
    std::vector<std::string_view> views(encoded.begin(), encoded.end());
    auto again = mdp::decode(views);
    if (!again.ok() || again->index() != decoded->index()) std::abort();
    if (const auto* a = std::get_if<mdp::WorkerMessage>(&*decoded)) {
        const auto& b = std::get<mdp::WorkerMessage>(*again);
        if (a->command != b.command || a->service != b.service || a->job != b.job ||
            a->body != b.body) {
            std::abort();
        }
    } else {
        const auto& first = std::get<mdp::ClientMessage>(*decoded);
        const auto& second = std::get<mdp::ClientMessage>(*again);
        if (first.service != second.service || first.body != second.body) std::abort();
    }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size == 0) return 0;
    std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
    switch (data[0] % 4) {
        case 0:
            check_frames(rest);
            break;
        case 1:
            if (auto header = mdp::decode_job_header(rest); header.ok()) {
                auto again = mdp::decode_job_header(mdp::encode_job_header(*header));
                if (!again.ok() || again->deadline_ms != header->deadline_ms ||
                    again->from.manifest_sha256 != header->from.manifest_sha256) {
                    std::abort();
                }
            }
            break;
        case 2:
            if (auto fetch = mdp::decode_model_fetch(rest); fetch.ok()) {
                auto again = mdp::decode_model_fetch(mdp::encode_model_fetch(*fetch));
                if (!again.ok() || again->offset != fetch->offset) std::abort();
            }
            break;
        default:
            if (auto chunk = mdp::decode_model_reply(rest); chunk.ok()) {
                auto again = mdp::decode_model_reply(mdp::encode_model_chunk(*chunk));
                if (!again.ok() || again->total() != chunk->total()) std::abort();
            }
            break;
    }
    return 0;
}

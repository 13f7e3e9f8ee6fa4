#include "coordinator/commands/bulk_done_marker.h"

#include <spdlog/spdlog.h>

#include <cstdint>
#include <system_error>

#include "common/util/digest.h"
#include "common/util/fs.h"

namespace sb::coord::bulk {
namespace fs = std::filesystem;
namespace {

constexpr int64_t kMarkerFormat = 1;
constexpr uint64_t kMaxMarkerBytes = uint64_t{1} << 20;
constexpr std::string_view kMarkerSuffix = ".done";

json::Value model_json(const ResolvedModel& m) {
    json::Object o;
    o["style"] = m.stored.style;
    o["version"] = m.stored.version;
    o["manifest_sha256"] = m.manifest_sha256;
    return o;
}

}  // namespace

json::Value job_json(const std::string& input_sha256, const ResolvedModel& from,
                     const ResolvedModel& to, diffusion::TransferMethod method,
                     const BulkTransferConfig& config) {
    const diffusion::TransferOptions& options = config.options;
    json::Object o;
    o["input_sha256"] = input_sha256;
    o["from"] = model_json(from);
    o["to"] = model_json(to);
    o["method"] = std::string(diffusion::transfer_method_name(method));
    o["steps"] = options.steps;
    o["keyframes"] = options.keyframes;
    o["min_gap"] = options.min_gap;
    o["alpha"] = options.alpha;
    o["blend_frames"] = options.blend_frames;
    o["keyframe_restyle"] = options.keyframe_restyle;
    o["content"] = options.content;
    o["renoise_time"] = options.renoise_time;
    o["invert_time"] = options.invert_time;
    o["path_guidance"] = options.path_guidance;
    o["measurement_noise"] =
        std::string(diffusion::measurement_noise_name(options.measurement_noise));
    o["seed"] = static_cast<int64_t>(options.seed);
    o["window_overlap"] = options.window_overlap;
    o["threads"] = config.threads;
    return o;
}

fs::path marker_path(const fs::path& output) {
    fs::path marker = output;
    marker += kMarkerSuffix;
    return marker;
}

std::optional<std::string> not_done_reason(const fs::path& output, const json::Value& job) {
    const fs::path marker = marker_path(output);
    std::error_code ec;
    if (!fs::exists(marker, ec)) return "no done-marker";
    auto text = util::read_file(marker, kMaxMarkerBytes);
    if (!text.ok()) return text.status().message();
    auto parsed = json::parse(*text);
    if (!parsed.ok() || !parsed->is_object()) return marker.string() + ": not a done-marker";
    const json::Object& o = parsed->as_object();
    const auto format = json::get_int(o, "format", 1, INT32_MAX);
    if (!format.ok() || *format != kMarkerFormat) return marker.string() + ": another format";
    const json::Value* recorded = parsed->find("job");
    if (recorded == nullptr || *recorded != job) {
        return "done before for another input, model or option";
    }
    const auto bytes = json::get_int(o, "bytes", 0, INT64_MAX);
    const auto digest = json::get_string(o, "sha256", 64);
    if (!bytes.ok() || !digest.ok()) return marker.string() + ": no bytes or sha256";
    const auto size = fs::file_size(output, ec);
    if (ec) return output.string() + ": missing";
    if (static_cast<int64_t>(size) != *bytes) return output.string() + ": size differs from marker";
    const auto actual = util::sha256_file_hex(output);
    if (!actual.ok() || *actual != *digest)
        return output.string() + ": SHA-256 differs from marker";
    return std::nullopt;
}

Status write_done_marker(const fs::path& output_path, const std::string& output_name,
                         std::string_view output_text, const std::string& input_text,
                         const json::Value& job) {
    json::Object marker;
    marker["format"] = kMarkerFormat;
    marker["output"] = output_name;
    marker["bytes"] = static_cast<int64_t>(output_text.size());
    marker["sha256"] = util::sha256_hex(output_text);
    marker["input"] = input_text;
    marker["job"] = job;
    return util::write_file_atomic(marker_path(output_path), json::dump_pretty(marker) + "\n",
                                   util::FileAccess::kOwnerOnly);
}

void remove_stale_temporaries(const fs::path& out_dir, const std::set<std::string>& own_names) {
    std::error_code ec;
    for (fs::directory_iterator it(out_dir, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        const size_t tmp = name.rfind(".tmp.");
        if (tmp == std::string::npos) continue;
        const std::string base = name.substr(0, tmp);
        const bool own = own_names.contains(base) ||
                         (base.ends_with(kMarkerSuffix) &&
                          own_names.contains(base.substr(0, base.size() - kMarkerSuffix.size())));
        if (!own) continue;
        std::error_code remove_ec;
        fs::remove(it->path(), remove_ec);
        if (remove_ec) {
            spdlog::warn("{}: cannot remove a killed run's temporary file: {}", it->path().string(),
                         remove_ec.message());
        } else {
            spdlog::info("removed {} (left by a killed run)", it->path().string());
        }
    }
}

}  // namespace sb::coord::bulk

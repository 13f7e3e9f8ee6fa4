#include "coordinator/store/uploads.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <vector>

#include "common/audit/audit_log.h"
#include "common/util/digest.h"
#include "common/util/fs.h"
#include "common/util/json.h"

namespace sb::coord {

namespace {

constexpr std::string_view kPlanFormat = "stylebridge-upload";

struct Segment {
    const char* file;
    uint64_t begin;  // stream offset of the file's first byte
    uint64_t size;
};

std::array<Segment, 3> segments(const net::PublishBeginRequest& d) {
    return {Segment{"manifest.json", 0, d.manifest_bytes},
            Segment{"manifest.sig", d.manifest_bytes, d.signature_bytes},
            Segment{"weights.safetensors", d.manifest_bytes + d.signature_bytes, d.weights_bytes}};
}

uint64_t file_size_or_zero(const std::filesystem::path& path) {
    struct stat info {};
    if (::stat(path.c_str(), &info) != 0) return 0;
    return static_cast<uint64_t>(info.st_size);
}

std::string plan_to_json(const UploadPlan& plan) {
    json::Object o;
    o["format"] = std::string(kPlanFormat);
    o["v"] = 1;
    o["upload"] = plan.upload;
    o["peer"] = plan.peer;
    o["style"] = plan.declared.style;
    o["manifest_bytes"] = static_cast<int64_t>(plan.declared.manifest_bytes);
    o["signature_bytes"] = static_cast<int64_t>(plan.declared.signature_bytes);
    o["weights_bytes"] = static_cast<int64_t>(plan.declared.weights_bytes);
    o["sha256"] = plan.declared.sha256;
    o["started"] = plan.started;
    return json::dump_pretty(o);
}

Result<UploadPlan> plan_from_json(std::string_view text) {
    SB_ASSIGN_OR_RETURN(json::Value value, json::parse(text));
    if (!value.is_object()) return Status::corrupt("plan.json must be an object");
    const json::Object& o = value.as_object();
    UploadPlan plan;
    SB_ASSIGN_OR_RETURN(std::string format, json::get_string(o, "format", 64));
    if (format != kPlanFormat) return Status::corrupt("plan.json: wrong format");
    SB_ASSIGN_OR_RETURN(plan.upload, json::get_string(o, "upload", 32));
    SB_ASSIGN_OR_RETURN(plan.peer, json::get_string(o, "peer", net::kMaxNameLength));
    SB_ASSIGN_OR_RETURN(plan.declared.style, json::get_string(o, "style", net::kMaxNameLength));
    SB_ASSIGN_OR_RETURN(int64_t m, json::get_int(o, "manifest_bytes", 0, INT64_MAX));
    SB_ASSIGN_OR_RETURN(int64_t s, json::get_int(o, "signature_bytes", 0, INT64_MAX));
    SB_ASSIGN_OR_RETURN(int64_t w, json::get_int(o, "weights_bytes", 0, INT64_MAX));
    plan.declared.manifest_bytes = static_cast<uint64_t>(m);
    plan.declared.signature_bytes = static_cast<uint64_t>(s);
    plan.declared.weights_bytes = static_cast<uint64_t>(w);
    SB_ASSIGN_OR_RETURN(plan.declared.sha256, json::get_string(o, "sha256", 64));
    SB_ASSIGN_OR_RETURN(plan.started, json::get_string(o, "started", 32));
    return plan;
}

Status pwrite_all(const std::filesystem::path& path, uint64_t offset, std::string_view bytes) {
    int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0600);
    if (fd < 0) return Status::io_error(path.string() + ": cannot open: " + std::strerror(errno));
    size_t done = 0;
    while (done < bytes.size()) {
        ssize_t n = ::pwrite(fd, bytes.data() + done, bytes.size() - done,
                             static_cast<off_t>(offset + done));
        if (n < 0) {
            if (errno == EINTR) continue;
            std::string why = std::strerror(errno);
            ::close(fd);
            return Status::io_error(path.string() + ": write failed: " + why + " (disk full?)");
        }
        done += static_cast<size_t>(n);
    }
    ::close(fd);
    return {};
}

net::UploadReply reply_for(const UploadPlan& plan, uint64_t received) {
    return net::UploadReply{plan.upload, received, plan.declared.total_bytes(), net::kChunkBytes};
}

}  // namespace

std::string UploadArea::upload_id(std::string_view peer, const net::PublishBeginRequest& begin) {
    util::Sha256 hash;
    hash.update(std::string_view("stylebridge-upload-v1"));
    for (const std::string& part :
         {std::string(peer), begin.style, std::to_string(begin.manifest_bytes),
          std::to_string(begin.signature_bytes), std::to_string(begin.weights_bytes),
          begin.sha256}) {
        hash.update(std::string_view(part));
        hash.update(std::string_view("\n"));
    }
    return util::to_hex(hash.finish()).substr(0, 32);
}

Result<int> UploadArea::clean(std::chrono::hours max_age) {
    int removed = 0;
    std::error_code ec;
    auto now = std::filesystem::file_time_type::clock::now();
    for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
        auto plan_path = entry.path() / "plan.json";
        bool keep = entry.is_directory() && std::filesystem::exists(plan_path);
        if (keep) {
            auto age = now - std::filesystem::last_write_time(plan_path, ec);
            keep = !ec && age < max_age;
        }
        if (!keep) {
            std::filesystem::remove_all(entry.path(), ec);
            ++removed;
        }
    }
    if (ec) return Status::io_error(dir_.string() + ": " + ec.message());
    return removed;
}

uint64_t UploadArea::received(const UploadPlan& plan) const {
    uint64_t total = 0;
    for (const Segment& s : segments(plan.declared)) {
        uint64_t have =
            std::min(file_size_or_zero(upload_dir(plan.upload) / "bundle" / s.file), s.size);
        total += have;
        if (have < s.size) break;
    }
    return total;
}

Result<UploadPlan> UploadArea::load_plan(const std::string& peer, const std::string& upload) const {
    Result<std::string> text = util::read_file(upload_dir(upload) / "plan.json", 1 << 16);
    if (!text.ok()) {
        return Status::not_found("no upload " + upload +
                                 " in progress (finished, refused, expired, or never begun); "
                                 "start again with publish-begin");
    }
    SB_ASSIGN_OR_RETURN(UploadPlan plan, plan_from_json(*text));
    if (plan.peer != peer) {
        return Status::permission_denied("upload " + upload + " belongs to another peer");
    }
    return plan;
}

Result<net::UploadReply> UploadArea::begin(const std::string& peer,
                                           const net::PublishBeginRequest& begin) {
    std::string id = upload_id(peer, begin);
    if (Result<UploadPlan> existing = load_plan(peer, id); existing.ok()) {
        return reply_for(*existing, received(*existing));
    }
    // One upload per peer: drop this peer's other unfinished uploads.
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
        std::string other = entry.path().filename().string();
        if (other == id) continue;
        Result<UploadPlan> plan = load_plan(peer, other);
        if (plan.ok()) {
            spdlog::info("upload {} of {} replaced by a new upload", other, peer);
            discard(other);
        }
    }
    // Staging in total: the declared sizes of every other site's unfinished upload.
    if (max_total_bytes_ != UINT64_MAX) {
        uint64_t staged = 0;
        for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
            Result<std::string> text = util::read_file(entry.path() / "plan.json", 1 << 16);
            if (!text.ok()) continue;
            if (Result<UploadPlan> other = plan_from_json(*text); other.ok()) {
                staged += other->declared.total_bytes();
            }
        }
        if (staged + begin.total_bytes() > max_total_bytes_) {
            return Status::unavailable(
                "the coordinator's staging area is full: " + std::to_string(staged) +
                " bytes of unfinished uploads are staged and this one declares " +
                std::to_string(begin.total_bytes()) + " (max_staging_bytes = " +
                std::to_string(max_total_bytes_) + "); try again once they finish or expire");
        }
    }
    UploadPlan plan{id, peer, begin, audit::utc_now()};
    auto dir = upload_dir(id);
    SB_RETURN_IF_ERROR(util::ensure_directory(dir / "bundle"));
    SB_RETURN_IF_ERROR(util::write_file_atomic(dir / "plan.json", plan_to_json(plan)));
    return reply_for(plan, 0);
}

Result<net::UploadReply> UploadArea::write_chunk(const std::string& peer,
                                                 const net::PublishChunkRequest& chunk,
                                                 std::string_view bytes) {
    SB_ASSIGN_OR_RETURN(UploadPlan plan, load_plan(peer, chunk.upload));
    uint64_t have = received(plan);
    uint64_t total = plan.declared.total_bytes();
    if (chunk.offset + bytes.size() <= have) return reply_for(plan, have);  // a resend
    if (chunk.offset != have) {
        return Status::invalid_argument("chunk at offset " + std::to_string(chunk.offset) +
                                        " but " + std::to_string(have) +
                                        " bytes are staged; continue at " + std::to_string(have));
    }
    if (chunk.offset + bytes.size() > total) {
        return Status::invalid_argument("chunk ends at " +
                                        std::to_string(chunk.offset + bytes.size()) +
                                        ", past the declared " + std::to_string(total) + " bytes");
    }
    for (const Segment& s : segments(plan.declared)) {
        uint64_t from = std::max(chunk.offset, s.begin);
        uint64_t to = std::min(chunk.offset + bytes.size(), s.begin + s.size);
        if (from >= to) continue;
        SB_RETURN_IF_ERROR(pwrite_all(upload_dir(plan.upload) / "bundle" / s.file, from - s.begin,
                                      bytes.substr(from - chunk.offset, to - from)));
    }
    return reply_for(plan, chunk.offset + bytes.size());
}

Status UploadArea::check_complete(const std::string& peer, const std::string& upload) const {
    SB_ASSIGN_OR_RETURN(UploadPlan plan, load_plan(peer, upload));
    uint64_t have = received(plan);
    if (have != plan.declared.total_bytes()) {
        return Status::invalid_argument("upload " + upload +
                                        " is incomplete: " + std::to_string(have) + " of " +
                                        std::to_string(plan.declared.total_bytes()) +
                                        " bytes staged; send the rest before committing");
    }
    return {};
}

Result<StagedBundle> UploadArea::finish(const std::string& peer, const std::string& upload) {
    SB_RETURN_IF_ERROR(check_complete(peer, upload));
    SB_ASSIGN_OR_RETURN(UploadPlan plan, load_plan(peer, upload));
    util::Sha256 hash;
    std::vector<char> buffer(1 << 20);
    auto bundle_dir = upload_dir(upload) / "bundle";
    for (const Segment& s : segments(plan.declared)) {
        std::ifstream in(bundle_dir / s.file, std::ios::binary);
        if (!in) return Status::io_error((bundle_dir / s.file).string() + ": cannot read");
        uint64_t left = s.size;
        while (left > 0) {
            auto n = static_cast<std::streamsize>(std::min<uint64_t>(left, buffer.size()));
            in.read(buffer.data(), n);
            if (in.gcount() != n)
                return Status::io_error((bundle_dir / s.file).string() + ": short read");
            hash.update(std::string_view(buffer.data(), static_cast<size_t>(n)));
            left -= static_cast<uint64_t>(n);
        }
    }
    std::string digest = util::to_hex(hash.finish());
    if (digest != plan.declared.sha256) {
        discard(upload);
        return Status::corrupt("upload " + upload + ": the staged bytes have SHA-256 " + digest +
                               ", not the declared " + plan.declared.sha256 +
                               " (damaged in transit or on disk); upload discarded, publish again");
    }
    return StagedBundle{plan, bundle_dir};
}

void UploadArea::discard(const std::string& upload) {
    std::error_code ec;
    std::filesystem::remove_all(upload_dir(upload), ec);
    if (ec) spdlog::warn("cannot remove upload {}: {}", upload, ec.message());
}

}  // namespace sb::coord

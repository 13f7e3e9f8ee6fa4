#include <algorithm>
#include <fstream>

#include "common/bundle/bundle_check.h"
#include "common/util/digest.h"
#include "coordinator/server/broker.h"

// The broker's model service (mdp::kModelService): a worker fetches, by digest and in chunks,
// the models of the job it holds and nothing else.
namespace sb::coord {

namespace mdp = net::mdp;

namespace {

bool same_model(const mdp::ModelRef& ref, const RegistryEntry& entry) {
    return ref.style == entry.style && ref.version == entry.version &&
           ref.manifest_sha256 == entry.manifest_sha256;
}

// `length` bytes at `offset` of the stream manifest.json || manifest.sig || weights.safetensors.
Result<std::string> read_stream(const std::filesystem::path& dir, const uint64_t sizes[3],
                                uint64_t offset, uint64_t length) {
    const char* files[3] = {bundle::kManifestFile, bundle::kSignatureFile, bundle::kWeightsFile};
    std::string out;
    out.reserve(length);
    uint64_t start = 0;
    for (int i = 0; i < 3 && out.size() < length; ++i) {
        const uint64_t end = start + sizes[i];
        if (offset + out.size() < end) {
            const uint64_t at = offset + out.size() - start;
            const uint64_t take = std::min<uint64_t>(length - out.size(), sizes[i] - at);
            std::ifstream in(dir / files[i], std::ios::binary);
            in.seekg(static_cast<std::streamoff>(at));
            std::string part(take, '\0');
            in.read(part.data(), static_cast<std::streamsize>(take));
            if (!in) return Status::internal("cannot read " + (dir / files[i]).string());
            out += part;
        }
        start = end;
    }
    return out;
}

}  // namespace

void Broker::serve_model(const Worker* worker, const net::InboundMessage& message,
                         const std::string& peer, const mdp::ClientMessage& request) {
    auto answer = [&](std::vector<std::string_view> body) {
        send(message.routing_id, mdp::encode(mdp::ClientMessage{request.service, std::move(body)}));
    };
    auto refuse_fetch = [&](const Status& why) {
        refuse(message, peer, "model-fetch", why);
        const std::string error = mdp::encode_model_error(why);
        answer({error});
    };
    if (request.service != mdp::kModelService) {
        refuse_fetch(Status::not_found("no service " + net::quote_untrusted(request.service)));
        return;
    }
    if (worker == nullptr) {
        refuse_fetch(
            Status::permission_denied("only a ready worker may fetch models (send READY)"));
        return;
    }
    if (request.body.size() != 1) {
        refuse_fetch(Status::invalid_argument("a model fetch is one frame"));
        return;
    }
    Result<mdp::ModelFetch> fetch = mdp::decode_model_fetch(request.body[0]);
    if (!fetch.ok()) {
        refuse_fetch(fetch.status());
        return;
    }
    // Least privilege: the models of the job the worker holds (its two styles and the bases they
    // adapt), by digest, nothing else.
    const RegistryEntry* entry = nullptr;
    if (worker->job) {
        const TransferJob& job = jobs_.at(*worker->job).transfer;
        if (same_model(fetch->model, job.from)) entry = &job.from;
        if (same_model(fetch->model, job.to)) entry = &job.to;
        for (const RegistryEntry& base : job.bases) {
            if (same_model(fetch->model, base)) entry = &base;
        }
    }
    if (entry == nullptr) {
        refuse_fetch(
            Status::permission_denied("a worker may fetch only the models of the job it "
                                      "holds, by their digest"));
        return;
    }
    std::optional<bundle::Ed25519PublicKey> site_key = hooks_.site_key(entry->site);
    if (!site_key) {
        refuse_fetch(Status::not_found("the site of " + model_name(*entry) + " is not registered"));
        return;
    }
    const std::filesystem::path dir = registry_.version_dir(entry->style, entry->version);
    uint64_t sizes[3] = {0, 0, 0};
    const char* files[3] = {bundle::kManifestFile, bundle::kSignatureFile, bundle::kWeightsFile};
    for (int i = 0; i < 3; ++i) {
        std::error_code ec;
        sizes[i] = std::filesystem::file_size(dir / files[i], ec);
        if (ec) {
            refuse_fetch(Status::internal("model " + model_name(*entry) + " is unreadable"));
            return;
        }
    }
    mdp::ModelChunk chunk;
    chunk.model = fetch->model;
    chunk.site = entry->site;
    chunk.site_key = util::to_hex(*site_key);
    chunk.manifest_bytes = sizes[0];
    chunk.signature_bytes = sizes[1];
    chunk.weights_bytes = sizes[2];
    chunk.offset = fetch->offset;
    if (fetch->offset >= chunk.total()) {
        refuse_fetch(Status::invalid_argument("offset past the end of the model"));
        return;
    }
    const uint64_t length = std::min<uint64_t>(net::kChunkBytes, chunk.total() - fetch->offset);
    Result<std::string> bytes = read_stream(dir, sizes, fetch->offset, length);
    if (!bytes.ok()) {
        refuse_fetch(bytes.status());
        return;
    }
    json::Object detail;
    detail["model"] = model_name(*entry);
    detail["manifest_sha256"] = entry->manifest_sha256;
    detail["offset"] = static_cast<int64_t>(fetch->offset);
    if (!hooks_
             .record(peer, "model-fetch", bytes->size(), util::sha256_hex(*bytes), "sent", "",
                     detail)
             .ok()) {
        const std::string error =
            mdp::encode_model_error(Status::unavailable("audit log unavailable"));
        answer({error});
        return;
    }
    const std::string header = mdp::encode_model_chunk(chunk);
    answer({header, *bytes});
}

}  // namespace sb::coord

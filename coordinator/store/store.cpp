#include "coordinator/store/store.h"

#include "common/audit/audit_log.h"
#include "common/util/fs.h"
#include "common/util/json.h"
#include "coordinator/store/sites.h"

namespace sb::coord {

namespace {

constexpr std::string_view kConfigFormat = "stylebridge-coordinator";

json::Value config_to_json(const StoreConfig& config) {
    json::Object o;
    o["format"] = std::string(kConfigFormat);
    o["version"] = kStoreFormatVersion;
    o["workers"] = config.workers;
    o["model_cache"] = config.model_cache;
    o["transfer_queue"] = config.transfer_queue;
    o["upload_max_age_hours"] = config.upload_max_age_hours;
    o["torch_threads"] = config.torch_threads;
    o["transfer_batch"] = config.transfer_batch;
    o["transfer_batch_delay_ms"] = config.transfer_batch_delay_ms;
    o["max_epsilon"] = config.publish.max_epsilon;
    o["require_dp"] = config.publish.require_dp;
    o["require_audit"] = config.publish.require_audit;
    if (!config.publish.base_sites.empty()) {
        json::Array sites;
        for (const std::string& site : config.publish.base_sites) sites.emplace_back(site);
        o["base_sites"] = sites;
    }
    return o;
}

}  // namespace

Status StoreConfig::validate() const {
    if (workers < 1 || workers > 64) return Status::invalid_argument("workers must be in [1, 64]");
    if (model_cache < 1 || model_cache > 256) {
        return Status::invalid_argument("model_cache must be in [1, 256]");
    }
    if (transfer_queue < 0 || transfer_queue > 1024) {
        return Status::invalid_argument("transfer_queue must be in [0, 1024]");
    }
    if (upload_max_age_hours < 1)
        return Status::invalid_argument("upload_max_age_hours must be >= 1");
    if (torch_threads < 1 || torch_threads > 64) {
        return Status::invalid_argument("torch_threads must be in [1, 64]");
    }
    if (transfer_batch < 1 || transfer_batch > 256) {
        return Status::invalid_argument(
            "transfer_batch must be in [1, 256] (windows per model call; 1 turns batching off)");
    }
    if (transfer_batch_delay_ms < 0 || transfer_batch_delay_ms > 1000) {
        return Status::invalid_argument("transfer_batch_delay_ms must be in [0, 1000]");
    }
    return publish.validate();
}

Result<net::PublicIdentity> init_store(const std::filesystem::path& root,
                                       const StoreConfig& config) {
    SB_RETURN_IF_ERROR(config.validate());
    StorePaths store{root};
    if (std::filesystem::exists(store.config())) {
        return Status::already_exists(root.string() +
                                      ": already holds a coordinator store (coordinator.json); "
                                      "refusing to replace its keys and registry");
    }
    SB_RETURN_IF_ERROR(util::ensure_directory(root / "keys"));
    SB_RETURN_IF_ERROR(util::ensure_directory(store.models()));
    SB_RETURN_IF_ERROR(util::ensure_directory(store.uploads()));
    std::filesystem::permissions(root / "keys", std::filesystem::perms::owner_all);
    SB_ASSIGN_OR_RETURN(net::SecretIdentity identity, net::generate_identity());
    SB_RETURN_IF_ERROR(net::write_identity(root / "keys", "coordinator", identity));
    SB_RETURN_IF_ERROR(write_site_list(store.sites(), SiteList{}));
    SB_RETURN_IF_ERROR(write_style_assignments(store.styles(), StyleAssignments{}));
    SB_RETURN_IF_ERROR(audit::create_log(store.audit_log()));
    // The config is written last: its presence marks a complete store.
    SB_RETURN_IF_ERROR(
        util::write_file_atomic(store.config(), json::dump_pretty(config_to_json(config))));
    SB_RETURN_IF_ERROR(util::fsync_directory(root));
    return identity.public_identity;
}

Result<StorePaths> open_store(const std::filesystem::path& root) {
    StorePaths store{root};
    if (!std::filesystem::exists(store.config())) {
        return Status::not_found(root.string() +
                                 ": not a coordinator store (no coordinator.json); create one "
                                 "with `coordinator init --store " +
                                 root.string() + "`");
    }
    return store;
}

Result<StoreConfig> read_config(const StorePaths& store) {
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(store.config(), 1 << 16));
    Result<json::Value> value = json::parse(text);
    if (!value.ok()) return value.status().with_prefix(store.config().string());
    if (!value->is_object()) {
        return Status::invalid_argument(store.config().string() + ": must be a JSON object");
    }
    const json::Object& o = value->as_object();
    auto prefixed = [&](Status s) { return s.with_prefix(store.config().string()); };
    Status keys = json::only_keys(
        o,
        {"format", "version", "workers", "model_cache", "transfer_queue", "upload_max_age_hours",
         "torch_threads", "transfer_batch", "transfer_batch_delay_ms", "max_epsilon", "require_dp",
         "require_audit", "base_sites"},
        "config");
    if (!keys.ok()) return prefixed(keys);
    Result<std::string> format = json::get_string(o, "format", 64);
    if (!format.ok() || *format != kConfigFormat) {
        return Status::invalid_argument(store.config().string() + ": not a coordinator config");
    }
    Result<int64_t> version = json::get_int(o, "version", 1, 1);
    if (!version.ok()) {
        return prefixed(
            Status::invalid_argument("unsupported config version (this build reads 1)"));
    }
    StoreConfig config;
    struct Field {
        const char* key;
        int* out;
    };
    for (Field f : {Field{"workers", &config.workers}, Field{"model_cache", &config.model_cache},
                    Field{"transfer_queue", &config.transfer_queue},
                    Field{"upload_max_age_hours", &config.upload_max_age_hours},
                    Field{"torch_threads", &config.torch_threads},
                    Field{"transfer_batch", &config.transfer_batch},
                    Field{"transfer_batch_delay_ms", &config.transfer_batch_delay_ms}}) {
        if (o.find(f.key) == o.end()) continue;  // missing: the default
        Result<int64_t> v = json::get_int(o, f.key, 0, 1 << 20);
        if (!v.ok()) return prefixed(v.status());
        *f.out = static_cast<int>(*v);
    }
    if (o.find("max_epsilon") != o.end()) {
        Result<double> v = json::get_double(o, "max_epsilon");
        if (!v.ok()) return prefixed(v.status());
        config.publish.max_epsilon = *v;
    }
    for (auto [key, out] : {std::pair{"require_dp", &config.publish.require_dp},
                            std::pair{"require_audit", &config.publish.require_audit}}) {
        if (o.find(key) == o.end()) continue;
        if (!o.at(key).is_bool()) {
            return prefixed(
                Status::invalid_argument("'" + std::string(key) + "' must be true or false"));
        }
        *out = o.at(key).as_bool();
    }
    if (o.find("base_sites") != o.end()) {
        Result<const json::Array*> sites = json::get_array(o, "base_sites", 256);
        if (!sites.ok()) return prefixed(sites.status());
        for (const json::Value& site : **sites) {
            if (!site.is_string()) {
                return prefixed(Status::invalid_argument("'base_sites' must list site names"));
            }
            config.publish.base_sites.push_back(site.as_string());
        }
    }
    Status valid = config.validate();
    if (!valid.ok()) return prefixed(valid);
    return config;
}

Status record_operator_action(const StorePaths& store, const std::string& kind,
                              const std::string& reason, json::Object detail) {
    SB_ASSIGN_OR_RETURN(std::unique_ptr<audit::AuditLog> log,
                        audit::AuditLog::open(store.audit_log()));
    audit::Entry entry;
    entry.peer = "operator";
    entry.kind = kind;
    entry.decision = "recorded";
    entry.reason = reason;
    entry.detail = std::move(detail);
    SB_ASSIGN_OR_RETURN(audit::Receipt receipt, log->append(entry));
    (void)receipt;
    return {};
}

}  // namespace sb::coord

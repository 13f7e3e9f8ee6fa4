#include "coordinator/store/model_store.h"

#include <algorithm>
#include <system_error>

#include "common/model/manifest.h"
#include "common/util/fs.h"
#include "common/util/names.h"

namespace sb::coord {
namespace fs = std::filesystem;
namespace {

std::string join(const std::vector<std::string>& items) {
    std::string out;
    for (const auto& item : items) out += (out.empty() ? "" : ", ") + item;
    return out.empty() ? "none" : out;
}

Result<std::vector<std::string>> styles_in(const fs::path& store) {
    const fs::path models = store / "models";
    std::error_code ec;
    if (!fs::is_directory(models, ec)) {
        return Status::not_found(store.string() +
                                 ": not a model store (no models/ directory; create one with "
                                 "`coordinator init --store DIR`)");
    }
    return scan_styles(models);
}

}  // namespace

std::optional<int64_t> parse_version_name(std::string_view name) {
    if (name.empty() || name.size() > 18 || name[0] == '0') return std::nullopt;
    int64_t value = 0;
    for (char c : name) {
        if (c < '0' || c > '9') return std::nullopt;
        value = value * 10 + (c - '0');
    }
    return value;
}

Result<std::vector<std::string>> scan_styles(const fs::path& models_dir) {
    std::vector<std::string> styles;
    std::error_code ec;
    for (fs::directory_iterator it(models_dir, ec), end; !ec && it != end; it.increment(ec)) {
        std::string name = it->path().filename().string();
        std::error_code type_ec;
        if (util::is_valid_name(name) && it->is_directory(type_ec))
            styles.push_back(std::move(name));
    }
    if (ec) return Status::io_error(models_dir.string() + ": cannot list styles: " + ec.message());
    std::sort(styles.begin(), styles.end());
    return styles;
}

Result<std::vector<int64_t>> scan_versions(const fs::path& style_dir) {
    std::vector<int64_t> versions;
    std::error_code ec;
    for (fs::directory_iterator it(style_dir, ec), end; !ec && it != end; it.increment(ec)) {
        std::optional<int64_t> version = parse_version_name(it->path().filename().string());
        std::error_code type_ec;
        if (version && it->is_directory(type_ec)) versions.push_back(*version);
    }
    if (ec) {
        return Status::io_error(style_dir.string() +
                                ": cannot list model versions: " + ec.message());
    }
    std::sort(versions.begin(), versions.end());
    return versions;
}

Status check_style_name(std::string_view style) { return util::check_name(style, "style"); }

Result<std::vector<StoredModel>> list_models(const fs::path& store) {
    SB_ASSIGN_OR_RETURN(std::vector<std::string> styles, styles_in(store));
    std::vector<StoredModel> models;
    for (const std::string& style : styles) {
        const fs::path style_dir = store / "models" / style;
        SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, scan_versions(style_dir));
        for (int64_t v : versions) models.push_back({style, v, style_dir / std::to_string(v)});
    }
    return models;
}

Result<StoredModel> find_model(const fs::path& store, std::string_view style, int64_t version) {
    SB_RETURN_IF_ERROR(check_style_name(style));
    if (version < 0) {
        return Status::invalid_argument("model version " + std::to_string(version) +
                                        " is not positive (0 means the latest)");
    }
    SB_ASSIGN_OR_RETURN(std::vector<std::string> styles, styles_in(store));
    const std::string name(style);
    if (std::find(styles.begin(), styles.end(), name) == styles.end()) {
        return Status::not_found("style '" + name + "' not in store " + store.string() +
                                 " (styles: " + join(styles) + ")");
    }
    const fs::path style_dir = store / "models" / name;
    SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, scan_versions(style_dir));
    if (versions.empty()) {
        return Status::not_found("style '" + name + "' in store " + store.string() +
                                 " has no published version yet");
    }
    if (version == 0) version = versions.back();
    if (!std::binary_search(versions.begin(), versions.end(), version)) {
        std::vector<std::string> names;
        for (int64_t v : versions) names.push_back(std::to_string(v));
        return Status::not_found("version " + std::to_string(version) + " of '" + name +
                                 "' not in store " + store.string() + " (versions: " + join(names) +
                                 ")");
    }
    return StoredModel{name, version, style_dir / std::to_string(version)};
}

Result<motion::FeatureLayout> model_layout(const fs::path& model_dir) {
    SB_ASSIGN_OR_RETURN(std::string text,
                        util::read_file(model_dir / "manifest.json", model::kMaxManifestBytes));
    Result<model::Manifest> manifest = model::parse_manifest(text);
    if (!manifest.ok())
        return manifest.status().with_prefix((model_dir / "manifest.json").string());
    return std::move(manifest->layout);
}

Result<double> model_frame_rate(const fs::path& model_dir) {
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, model_layout(model_dir));
    return layout.fps;
}

Result<int64_t> model_clip_frames(const fs::path& model_dir) {
    SB_ASSIGN_OR_RETURN(std::string text,
                        util::read_file(model_dir / "manifest.json", model::kMaxManifestBytes));
    Result<model::Manifest> manifest = model::parse_manifest(text);
    if (!manifest.ok())
        return manifest.status().with_prefix((model_dir / "manifest.json").string());
    return manifest->architecture.frames;
}

Result<motion::BvhHeader> read_transfer_header(const fs::path& motion, const StoredModel& source) {
    SB_ASSIGN_OR_RETURN(motion::BvhHeader header, motion::read_bvh_header(motion));
    SB_ASSIGN_OR_RETURN(motion::FeatureLayout layout, model_layout(source.dir));
    const std::string model = "model '" + source.style + "' v" + std::to_string(source.version);
    SB_RETURN_IF_ERROR(
        motion::check_header_skeleton(header, layout.skeleton, model).with_prefix(motion.string()));
    return header;
}

fs::path models_dir_of(const fs::path& model_dir) {
    return model_dir.lexically_normal().parent_path().parent_path();
}

Result<fs::path> find_base_dir(const fs::path& models_dir, std::string_view base,
                               std::string_view base_sha256) {
    SB_RETURN_IF_ERROR(check_style_name(base));
    const fs::path style_dir = models_dir / std::string(base);
    auto versions = scan_versions(style_dir);
    if (versions.ok()) {
        for (auto it = versions->rbegin(); it != versions->rend(); ++it) {
            const fs::path dir = style_dir / std::to_string(*it);
            auto text = util::read_file(dir / "manifest.json", model::kMaxManifestBytes);
            if (!text.ok()) continue;
            auto manifest = model::parse_manifest(*text);
            if (manifest.ok() && manifest->kind == model::ModelKind::kBase &&
                model::base_digest(*manifest) == base_sha256) {
                return dir;
            }
        }
    }
    return Status::not_found("base '" + std::string(base) + "' " +
                             std::string(base_sha256.substr(0, 12)) + " is not in " +
                             models_dir.string() + " (publish the base before its adapters)");
}

}  // namespace sb::coord

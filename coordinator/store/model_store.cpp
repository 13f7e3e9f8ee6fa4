#include "coordinator/store/model_store.h"

#include <algorithm>
#include <charconv>
#include <system_error>

#include "common/net/protocol.h"

namespace sb::coord {
namespace fs = std::filesystem;
namespace {

// A version directory name: positive decimal integer, no sign, no leading zeros.
bool parse_version(const std::string& name, int64_t* version) {
    if (name.empty() || name.size() > 18 || name[0] == '0') return false;
    if (!std::all_of(name.begin(), name.end(), [](char c) { return c >= '0' && c <= '9'; })) {
        return false;
    }
    auto [ptr, ec] = std::from_chars(name.data(), name.data() + name.size(), *version);
    return ec == std::errc() && ptr == name.data() + name.size();
}

std::string join(const std::vector<std::string>& items) {
    std::string out;
    for (const auto& item : items) out += (out.empty() ? "" : ", ") + item;
    return out.empty() ? "none" : out;
}

Result<std::vector<int64_t>> versions_of(const fs::path& style_dir) {
    std::vector<int64_t> versions;
    std::error_code ec;
    for (fs::directory_iterator it(style_dir, ec), end; !ec && it != end; it.increment(ec)) {
        int64_t version = 0;
        std::error_code type_ec;
        if (it->is_directory(type_ec) && parse_version(it->path().filename().string(), &version)) {
            versions.push_back(version);
        }
    }
    if (ec) {
        return Status::io_error(style_dir.string() + ": cannot list model versions: " + ec.message());
    }
    std::sort(versions.begin(), versions.end());
    return versions;
}

Result<std::vector<std::string>> styles_in(const fs::path& store) {
    const fs::path models = store / "models";
    std::error_code ec;
    if (!fs::is_directory(models, ec)) {
        return Status::not_found(store.string() +
                                 ": not a model store (no models/ directory; create one with "
                                 "`coordinator init --store DIR`)");
    }
    std::vector<std::string> styles;
    for (fs::directory_iterator it(models, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        std::error_code type_ec;
        if (it->is_directory(type_ec) && net::is_valid_name(name)) styles.push_back(name);
    }
    if (ec) return Status::io_error(models.string() + ": cannot list styles: " + ec.message());
    std::sort(styles.begin(), styles.end());
    return styles;
}

}  // namespace

Status check_style_name(std::string_view style) {
    if (net::is_valid_name(style)) return {};
    return Status::invalid_argument("style '" + std::string(style) +
                                    "' is not a valid name (1 to 64 of a-z, 0-9, '_' and '-', "
                                    "starting with a letter or digit)");
}

Result<std::vector<StoredModel>> list_models(const fs::path& store) {
    SB_ASSIGN_OR_RETURN(std::vector<std::string> styles, styles_in(store));
    std::vector<StoredModel> models;
    for (const std::string& style : styles) {
        const fs::path style_dir = store / "models" / style;
        SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, versions_of(style_dir));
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
    SB_ASSIGN_OR_RETURN(std::vector<int64_t> versions, versions_of(style_dir));
    if (versions.empty()) {
        return Status::not_found("style '" + name + "' in store " + store.string() +
                                 " has no published version yet");
    }
    if (version == 0) version = versions.back();
    if (!std::binary_search(versions.begin(), versions.end(), version)) {
        std::vector<std::string> names;
        for (int64_t v : versions) names.push_back(std::to_string(v));
        return Status::not_found("version " + std::to_string(version) + " of '" + name +
                                 "' not in store " + store.string() + " (versions: " +
                                 join(names) + ")");
    }
    return StoredModel{name, version, style_dir / std::to_string(version)};
}

}  // namespace sb::coord

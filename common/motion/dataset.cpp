#include "common/motion/dataset.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <optional>

#include "common/motion/mirror.h"

namespace sb::motion {

namespace {

constexpr size_t kMaxStatistics = size_t{1} << 20;

std::string fps_text(double fps) {
    char buffer[32];
    std::snprintf(buffer, sizeof(buffer), "%g", fps);
    return buffer;
}

void add_note(FileReport& report, const std::string& note) {
    report.note += (report.note.empty() ? "" : "; ") + note;
}

bool has_bvh_extension(const std::filesystem::path& path) {
    std::string ext = path.extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return ext == ".bvh";
}

json::Value floats_json(const std::vector<float>& values) {
    json::Array a;
    a.reserve(values.size());
    for (float v : values) a.emplace_back(static_cast<double>(v));
    return a;
}

Result<std::vector<float>> floats_from_json(const json::Object& object, std::string_view key,
                                            bool positive) {
    SB_ASSIGN_OR_RETURN(const json::Array* a, json::get_array(object, key, kMaxStatistics));
    std::vector<float> out;
    out.reserve(a->size());
    for (const json::Value& v : *a) {
        if (!v.is_number()) {
            return Status::invalid_argument("standardization '" + std::string(key) +
                                            "' must hold numbers");
        }
        double d = v.as_double();
        if (!std::isfinite(d) || std::fabs(d) > 3e38 || (positive && !(d > 0))) {
            return Status::invalid_argument(
                "standardization '" + std::string(key) + "' holds " + std::to_string(d) +
                (positive ? " (must be a positive finite number)" : " (must be a finite float)"));
        }
        out.push_back(static_cast<float>(d));
    }
    return out;
}

void apply(std::vector<float>& values, const std::vector<float>& mean,
           const std::vector<float>& std, bool forward) {
    size_t n = mean.size();
    if (n == 0) return;
    for (size_t i = 0; i < values.size(); ++i) {
        size_t c = i % n;
        values[i] = forward ? (values[i] - mean[c]) / std[c] : values[i] * std[c] + mean[c];
    }
}

}  // namespace

Status ClipOptions::validate() const {
    if (!(fps > 0 && fps <= 2000))
        return Status::invalid_argument("clips: fps must be in (0, 2000]");
    if (frames < 1 || frames > 100000)
        return Status::invalid_argument("clips: frames must be in 1..100000");
    if (stride < 1) return Status::invalid_argument("clips: stride must be at least 1 frame");
    FeatureOptions f = features;
    f.fps = fps;
    return f.validate();
}

int Dataset::failed_files() const {
    return static_cast<int>(std::count_if(files.begin(), files.end(),
                                          [](const FileReport& r) { return !r.status.ok(); }));
}

Result<PreparedFile> prepare_motion(Motion source, const std::string& name,
                                    const ClipOptions& options, const FeatureLayout* layout) {
    PreparedFile prepared;
    prepared.source = std::move(source);
    if (layout == nullptr) {
        FeatureOptions f = options.features;
        f.fps = options.fps;
        auto made = make_layout(prepared.source.skeleton, f);
        if (!made.ok()) return made.status().with_prefix(name);
        prepared.layout = std::move(made).value();
    } else {
        prepared.layout = *layout;
        std::string difference = describe_skeleton_difference(
            layout->skeleton, prepared.source.skeleton, "the dataset", "this file");
        if (!difference.empty()) {
            return Status::invalid_argument(name +
                                            ": skeleton differs from the dataset's: " + difference);
        }
    }
    auto resampled = resample(prepared.source, options.fps);
    if (!resampled.ok()) return resampled.status().with_prefix(name);
    prepared.resampled = std::move(resampled).value();
    auto encoded = encode_motion(prepared.layout, prepared.resampled);
    if (!encoded.ok()) return encoded.status().with_prefix(name);
    prepared.encoded = std::move(encoded).value();
    return prepared;
}

Result<PreparedFile> prepare_file(const std::filesystem::path& path, const ClipOptions& options,
                                  const FeatureLayout* layout) {
    SB_ASSIGN_OR_RETURN(Motion source, read_bvh(path, options.bvh));
    return prepare_motion(std::move(source), path.string(), options, layout);
}

std::vector<Clip> slice_clips(const EncodedMotion& encoded, const FeatureLayout& layout,
                              const ClipOptions& options, const std::string& file) {
    std::vector<Clip> clips;
    size_t f_dim = static_cast<size_t>(layout.feature_dim());
    size_t c_dim = static_cast<size_t>(layout.condition_dim());
    size_t frames = static_cast<size_t>(options.frames);
    for (int start = 0; start + options.frames <= encoded.frames; start += options.stride) {
        size_t s = static_cast<size_t>(start);
        Clip clip;
        clip.file = file;
        clip.start_frame = start;
        clip.features.assign(
            encoded.features.begin() + static_cast<std::ptrdiff_t>(s * f_dim),
            encoded.features.begin() + static_cast<std::ptrdiff_t>((s + frames) * f_dim));
        clip.condition.assign(
            encoded.condition.begin() + static_cast<std::ptrdiff_t>(s * c_dim),
            encoded.condition.begin() + static_cast<std::ptrdiff_t>((s + frames) * c_dim));
        clips.push_back(std::move(clip));
    }
    return clips;
}

Result<Dataset> scan_clips(const std::filesystem::path& dir, const ClipOptions& options,
                           const FileVisitor& visit) {
    SB_RETURN_IF_ERROR(options.validate());
    std::error_code ec;
    if (!std::filesystem::is_directory(dir, ec)) {
        return Status::not_found(dir.string() +
                                 ": no such directory (expected a directory of .bvh files)");
    }
    std::vector<std::filesystem::path> paths;
    for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        if (has_bvh_extension(it->path()) && it->is_regular_file(ec)) paths.push_back(it->path());
    }
    if (ec) return Status::io_error(dir.string() + ": cannot list: " + ec.message());
    if (paths.empty())
        return Status::invalid_argument(dir.string() + ": no .bvh files in this directory");
    std::sort(paths.begin(), paths.end());

    Dataset dataset;
    std::optional<MirrorMap> mirror_map;  // made from the first good file
    bool have_layout = false;
    std::string layout_file;
    if (options.layout) {
        dataset.layout = *options.layout;
        layout_file = "the given layout";
        have_layout = true;
    }
    for (const std::filesystem::path& path : paths) {
        FileReport report;
        report.path = path;
        auto source = read_bvh(path, options.bvh, &report.read);
        if (source.ok()) {
            report.frames_in = source->frames();
            report.fps_in = source->fps;
            report.joints = source->joints();
            for (const std::string& n : report.read.notes) add_note(report, n);
        }
        const FeatureLayout* shared =
            have_layout && !options.mixed_skeletons ? &dataset.layout : nullptr;
        auto prepared =
            source.ok() ? prepare_motion(std::move(source).value(), path.string(), options, shared)
                        : Result<PreparedFile>(source.status());
        if (!prepared.ok()) {
            report.status = prepared.status();
            if (have_layout &&
                report.status.message().find("skeleton differs") != std::string::npos) {
                report.status = Status::invalid_argument(report.status.message() +
                                                         " (the dataset's is " + layout_file + ")");
            }
            if (visit) visit(report, nullptr);
            dataset.files.push_back(std::move(report));
            continue;
        }
        if (!have_layout) {
            dataset.layout = prepared->layout;
            layout_file = path.filename().string();
            have_layout = true;
        }
        const PreparedFile& p = *prepared;
        report.frames_out = p.resampled.frames();
        std::vector<Clip> clips =
            slice_clips(p.encoded, p.layout, options, path.filename().string());
        if (options.mirror && !clips.empty()) {
            if (!mirror_map) {
                auto made = make_mirror_map(p.resampled);
                if (!made.ok()) return made.status().with_prefix(path.string());
                mirror_map = std::move(made).value();
            }
            auto image = mirror_motion(p.resampled, *mirror_map);
            if (!image.ok()) return image.status().with_prefix(path.string());
            auto encoded = encode_motion(p.layout, *image);
            if (!encoded.ok()) return encoded.status().with_prefix(path.string() + " (mirrored)");
            for (Clip& c : slice_clips(*encoded, p.layout, options, path.filename().string())) {
                c.mirrored = true;
                clips.push_back(std::move(c));
            }
        }
        report.clips = static_cast<int>(clips.size());
        if (clips.empty()) {
            add_note(report, "shorter than one clip (" + std::to_string(report.frames_out) + " < " +
                                 std::to_string(options.frames) + " frames at " +
                                 fps_text(options.fps) + " fps): no clips");
        }
        std::string difference =
            describe_difference(dataset.layout, p.layout, layout_file, "this file");
        if (difference.empty()) {
            for (Clip& c : clips) dataset.clips.push_back(std::move(c));
        } else {
            add_note(report, "own skeleton, clips not in the dataset (" + difference + ")");
        }
        if (visit) visit(report, &p);
        dataset.files.push_back(std::move(report));
    }
    return dataset;
}

Result<Dataset> load_clips(const std::filesystem::path& dir, const ClipOptions& options) {
    SB_ASSIGN_OR_RETURN(Dataset dataset, scan_clips(dir, options));
    int failed = dataset.failed_files();
    if (failed > 0) {
        const FileReport* first = nullptr;
        for (const FileReport& r : dataset.files) {
            if (!r.status.ok()) {
                first = &r;
                break;
            }
        }
        std::string more = failed > 1 ? " (and " + std::to_string(failed - 1) + " more)" : "";
        return Status::invalid_argument(first->status.message() + more +
                                        "; fix or remove the file (site_trainer inspect --data " +
                                        dir.string() + " lists every problem)");
    }
    if (dataset.clips.empty()) {
        return Status::invalid_argument(dir.string() + ": no file is long enough for one clip of " +
                                        std::to_string(options.frames) + " frames at " +
                                        fps_text(options.fps) + " fps");
    }
    return dataset;
}

// ---- standardization -----------------------------------------------------------------------

json::Value Standardization::to_json() const {
    json::Object o;
    o["version"] = version;
    o["feature_mean"] = floats_json(feature_mean);
    o["feature_std"] = floats_json(feature_std);
    o["condition_mean"] = floats_json(condition_mean);
    o["condition_std"] = floats_json(condition_std);
    return o;
}

Result<Standardization> Standardization::from_json(const json::Value& value) {
    if (!value.is_object())
        return Status::invalid_argument("standardization must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(json::only_keys(
        o, {"version", "feature_mean", "feature_std", "condition_mean", "condition_std"},
        "standardization"));
    Standardization s;
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(o, "version", 1, 1000));
    if (version != kStandardizationVersion) {
        return Status::invalid_argument("standardization version " + std::to_string(version) +
                                        " is not supported (this build reads version " +
                                        std::to_string(kStandardizationVersion) + ")");
    }
    SB_ASSIGN_OR_RETURN(s.feature_mean, floats_from_json(o, "feature_mean", false));
    SB_ASSIGN_OR_RETURN(s.feature_std, floats_from_json(o, "feature_std", true));
    SB_ASSIGN_OR_RETURN(s.condition_mean, floats_from_json(o, "condition_mean", false));
    SB_ASSIGN_OR_RETURN(s.condition_std, floats_from_json(o, "condition_std", true));
    if (s.feature_mean.size() != s.feature_std.size() ||
        s.condition_mean.size() != s.condition_std.size()) {
        return Status::invalid_argument("standardization: mean and std sizes differ");
    }
    return s;
}

void Standardization::standardize_features(std::vector<float>& values) const {
    apply(values, feature_mean, feature_std, true);
}
void Standardization::unstandardize_features(std::vector<float>& values) const {
    apply(values, feature_mean, feature_std, false);
}
void Standardization::standardize_condition(std::vector<float>& values) const {
    apply(values, condition_mean, condition_std, true);
}
void Standardization::unstandardize_condition(std::vector<float>& values) const {
    apply(values, condition_mean, condition_std, false);
}

Result<Standardization> compute_standardization(const std::vector<Clip>& clips,
                                                const FeatureLayout& layout, double min_std) {
    if (clips.empty()) return Status::invalid_argument("standardization: no clips");
    if (!(min_std > 0))
        return Status::invalid_argument("standardization: min_std must be positive");
    size_t f_dim = static_cast<size_t>(layout.feature_dim());
    size_t c_dim = static_cast<size_t>(layout.condition_dim());
    auto stats = [&](auto member, size_t dim, std::vector<float>& mean_out,
                     std::vector<float>& std_out) -> Status {
        std::vector<double> sum(dim, 0.0), sum_sq(dim, 0.0);
        size_t rows = 0;
        for (const Clip& clip : clips) {
            const std::vector<float>& v = clip.*member;
            if (dim == 0 || v.size() % dim != 0) {
                return Status::invalid_argument(
                    "standardization: clip from " + clip.file + " has " + std::to_string(v.size()) +
                    " values, not a multiple of " + std::to_string(dim));
            }
            rows += v.size() / dim;
            for (size_t i = 0; i < v.size(); ++i) sum[i % dim] += v[i];
        }
        mean_out.resize(dim);
        for (size_t c = 0; c < dim; ++c)
            mean_out[c] = static_cast<float>(sum[c] / static_cast<double>(rows));
        // Second pass around the mean: no cancellation for channels with a large offset.
        for (const Clip& clip : clips) {
            const std::vector<float>& v = clip.*member;
            for (size_t i = 0; i < v.size(); ++i) {
                double d = v[i] - sum[i % dim] / static_cast<double>(rows);
                sum_sq[i % dim] += d * d;
            }
        }
        std_out.resize(dim);
        for (size_t c = 0; c < dim; ++c) {
            double sd = std::sqrt(sum_sq[c] / static_cast<double>(rows));
            std_out[c] = static_cast<float>(std::max(sd, min_std));
        }
        return {};
    };
    Standardization s;
    SB_RETURN_IF_ERROR(stats(&Clip::features, f_dim, s.feature_mean, s.feature_std));
    SB_RETURN_IF_ERROR(stats(&Clip::condition, c_dim, s.condition_mean, s.condition_std));
    return s;
}

}  // namespace sb::motion

#include "common/motion/bvh.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>
#include <memory>
#include <optional>
#include <unordered_map>
#include <vector>

#include "common/motion/joint_names.h"
#include "common/motion/motion_size.h"
#include "common/util/fs.h"

namespace sb::motion {

namespace {

// Frame rates within this relative distance of an integer are taken as that integer: "Frame
// Time: 0.0083333" is 120 fps, not 120.0005.
constexpr double kFpsSnapTolerance = 1e-4;
// Plausible frame times: 1 to 2000 frames per second.
constexpr double kMinFrameTime = 1.0 / 2000;
constexpr double kMaxFrameTime = 1.0;
// Channel values beyond this magnitude (file units or degrees) are not motion capture: 1e7 cm
// is 100 km, 1e7 degrees is 27 000 turns.
constexpr double kMaxChannelValue = 1e7;
// Joint channels count as constant (for static-root folding) within this many file units or
// degrees of their first value.
constexpr double kConstantTolerance = 1e-9;
// Unit guess from the rest pose's largest extent in file units (a person's height or arm span):
// below 6 it is metres; 6..45 is neither a person in metres nor in centimetres, but 0.34..2.5 m
// in CMU units (cgspeed's CMU conversions: 25-35 units); then centimetres up to 600.
constexpr double kMaxMetresExtent = 6;
constexpr double kMaxCmuExtent = 45;
constexpr double kMaxCentimetresExtent = 600;
// A figure smaller than this in centimetres may be an adult in inches: the reader says so.
constexpr double kSmallFigureCentimetres = 110;
// Up-axis detection: frames sampled, and how closely the mean feet-to-head direction must
// follow one axis (cosine) to be taken.
constexpr int kUpSampleFrames = 32;
constexpr double kUpAxisAgreement = 0.7;

std::string lower(std::string_view s) {
    std::string out(s);
    for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return out;
}

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string_view trim(std::string_view s) {
    while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
    while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
    return s;
}

// Splits on whitespace.
void split_words(std::string_view line, std::vector<std::string_view>& out) {
    out.clear();
    size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && is_space(line[i])) ++i;
        size_t start = i;
        while (i < line.size() && !is_space(line[i])) ++i;
        if (i > start) out.push_back(line.substr(start, i - start));
    }
}

enum class NumberError { kNone, kNotANumber, kNotFinite };

NumberError parse_double(std::string_view text, double& value) {
    if (!text.empty() && text.front() == '+') text.remove_prefix(1);
    if (text.empty()) return NumberError::kNotANumber;
    auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
    if (ec == std::errc::result_out_of_range) return NumberError::kNotFinite;
    if (ec != std::errc() || ptr != text.data() + text.size()) return NumberError::kNotANumber;
    if (!std::isfinite(value)) return NumberError::kNotFinite;
    return NumberError::kNone;
}

// "1.5 GiB", "12.0 MiB", "900 bytes".
std::string size_text(uint64_t bytes) {
    char buffer[64];
    if (bytes >= (uint64_t{1} << 30)) {
        std::snprintf(buffer, sizeof(buffer), "%.1f GiB", static_cast<double>(bytes) / (1 << 30));
    } else if (bytes >= (uint64_t{1} << 20)) {
        std::snprintf(buffer, sizeof(buffer), "%.1f MiB", static_cast<double>(bytes) / (1 << 20));
    } else {
        std::snprintf(buffer, sizeof(buffer), "%llu bytes", static_cast<unsigned long long>(bytes));
    }
    return buffer;
}

// 1 / frame_time, snapped to the nearest integer when within kFpsSnapTolerance of it.
double fps_of_frame_time(double frame_time) {
    double fps = 1 / frame_time;
    double nearest = std::round(fps);
    return std::fabs(fps - nearest) <= kFpsSnapTolerance * fps ? nearest : fps;
}

// ---- line sources: the parser reads one line at a time, from memory or streamed from a file --

class LineSource {
public:
    LineSource(size_t max_line_bytes, const std::function<Status()>& interrupted)
        : max_line_bytes_(max_line_bytes), interrupted_(interrupted) {}
    virtual ~LineSource() = default;
    // The next line without its line end; false at the end of the input or on an error (then
    // error() is set), an interruption included (BvhReadOptions::interrupted, every
    // bvh_limits::kInterruptLines lines).
    bool next(std::string_view& line) {
        if (interrupted_ && line_number_ % bvh_limits::kInterruptLines == 0 && line_number_ > 0) {
            Status stop = interrupted_();
            if (!stop.ok()) {
                error_ = Status(stop.code(), "stopped after " + std::to_string(line_number_) +
                                                 " lines: " + stop.message());
                return false;
            }
        }
        if (!read_line(line)) return false;
        ++line_number_;
        if (line_number_ == 1 && line.substr(0, 3) == "\xEF\xBB\xBF") line.remove_prefix(3);
        while (!line.empty() && line.back() == '\r') line.remove_suffix(1);
        return true;
    }
    int64_t line_number() const { return line_number_; }
    const Status& error() const { return error_; }

protected:
    virtual bool read_line(std::string_view& line) = 0;
    Status too_long() {
        error_line_ = line_number_ + 1;
        return Status::invalid_argument("line is longer than " + size_text(max_line_bytes_) +
                                        " (not a BVH file?)");
    }
    int64_t error_line_ = 0;

public:
    // The line an error is about (0 when it is not about a line).
    int64_t error_line() const { return error_line_; }

protected:
    size_t max_line_bytes_;
    const std::function<Status()>& interrupted_;
    Status error_;
    int64_t line_number_ = 0;
};

class TextLines : public LineSource {
public:
    TextLines(std::string_view text, const BvhReadOptions& options)
        : LineSource(options.max_line_bytes, options.interrupted), text_(text) {}

protected:
    bool read_line(std::string_view& line) override {
        if (pos_ >= text_.size()) return false;
        size_t end = text_.find('\n', pos_);
        if (end == std::string_view::npos) end = text_.size();
        if (end - pos_ > max_line_bytes_) {
            error_ = too_long();
            return false;
        }
        line = text_.substr(pos_, end - pos_);
        pos_ = end + 1;
        return true;
    }

private:
    std::string_view text_;
    size_t pos_ = 0;
};

class FileLines : public LineSource {
public:
    FileLines(std::FILE* file, const BvhReadOptions& options)
        : LineSource(options.max_line_bytes, options.interrupted),
          file_(file),
          buffer_(size_t{1} << 20) {}

protected:
    bool read_line(std::string_view& line) override {
        line_.clear();
        bool any = false;
        while (true) {
            if (begin_ == end_) {
                if (eof_) break;
                size_t n = std::fread(buffer_.data(), 1, buffer_.size(), file_);
                if (n == 0) {
                    if (std::ferror(file_)) {
                        error_ =
                            Status::io_error(std::string("read failed: ") + std::strerror(errno));
                        return false;
                    }
                    eof_ = true;
                    break;
                }
                begin_ = 0;
                end_ = n;
            }
            any = true;
            const char* start = buffer_.data() + begin_;
            const void* newline = std::memchr(start, '\n', end_ - begin_);
            size_t take = newline != nullptr
                              ? static_cast<size_t>(static_cast<const char*>(newline) - start)
                              : end_ - begin_;
            if (line_.size() + take > max_line_bytes_) {
                error_ = too_long();
                return false;
            }
            line_.append(start, take);
            begin_ += take;
            if (newline != nullptr) {
                ++begin_;
                line = line_;
                return true;
            }
        }
        if (!any) return false;
        line = line_;
        return true;
    }

private:
    std::FILE* file_;
    std::vector<char> buffer_;
    size_t begin_ = 0, end_ = 0;
    bool eof_ = false;
    std::string line_;
};

// ---- the parser ----------------------------------------------------------------------------

struct ParsedJoint {
    Joint joint;       // offset and end site still in file units
    int64_t line = 0;  // where ROOT/JOINT was
    bool has_offset = false;
    std::vector<int> rotation_axes;  // per rotation channel, in order
};

class Parser {
public:
    Parser(LineSource& lines, std::string_view name, const BvhReadOptions& options,
           BvhReadInfo* info)
        : lines_(lines),
          name_(name),
          options_(options),
          info_(info != nullptr ? info : &own_info_) {}

    Result<Motion> parse();
    // The hierarchy and the MOTION header as parse() checks them, then the frame lines counted.
    Result<BvhHeader> parse_header();

private:
    Status error_at(int64_t line, const std::string& cause) const {
        return Status::invalid_argument(name_ + ":" + std::to_string(line) + ": " + cause);
    }
    Status error_here(const std::string& cause) const {
        return error_at(lines_.line_number(), cause);
    }
    Status source_error() const {
        const Status& error = lines_.error();
        if (error.code() != StatusCode::kInvalidArgument) {
            // An I/O error, or an interruption: its code is the caller's (kCancelled, kTimeout).
            return Status(error.code(), name_ + ": " + error.message());
        }
        if (lines_.error_line() > 0) return error_at(lines_.error_line(), error.message());
        return Status::invalid_argument(name_ + ": " + error.message());
    }
    Status end_of_file(const std::string& what) const {
        if (!lines_.error().ok()) return source_error();
        return error_at(lines_.line_number(), "file ends " + what + " (truncated file?)");
    }

    // Hierarchy tokens: words, with '{' and '}' always tokens of their own.
    bool next_token(std::string& token, int64_t& line);
    void push_back_token() { --token_index_; }
    bool tokens_left_on_line() const { return token_index_ < tokens_.size(); }
    Status parse_hierarchy();
    Status parse_joint_header(bool is_root, int64_t line);
    Status parse_offset(Vec3& offset);
    Status parse_channels(ParsedJoint& joint);
    Status parse_end_site(int64_t line);
    Status parse_motion();
    Status parse_motion_header();                    // channel counts, 'Frames:' and 'Frame Time:'
    Status check_frame_count(int64_t frames) const;  // refuses fewer frames than declared
    // Refuses the frame line `frames` (1-based) when it passes max_frame_lines or, with the
    // hierarchy's joints, max_joint_frames.
    Status check_frame_line(int64_t frames) const;
    Status parse_frame(std::string_view line);
    Result<Motion> build();

    LineSource& lines_;
    std::string name_;
    BvhReadOptions options_;
    BvhReadInfo own_info_;
    BvhReadInfo* info_;  // where the reader's decisions go (own_info_ when the caller passed none)

    std::vector<std::string> tokens_;
    size_t token_index_ = 0;
    int64_t token_line_ = 0;

    std::vector<ParsedJoint> joints_;
    std::unordered_map<std::string, int64_t> name_lines_;  // joint name -> its line
    std::vector<int> open_;  // stack of joints whose '{' block is open
    bool root_closed_ = false;

    int channel_count_ = 0;
    int64_t frames_declared_ = 0;
    double frame_time_ = 0;
    bool non_root_positions_ = false;
    std::vector<Vec3> root_position_;  // file units
    std::vector<Quat> local_rotation_;
    std::vector<Vec3> local_translation_;  // file units; only when non_root_positions_
    std::vector<double> first_values_;
    std::vector<char> channel_varies_;
    std::vector<double> values_;
    std::vector<std::string_view> words_;
};

bool Parser::next_token(std::string& token, int64_t& line) {
    while (token_index_ >= tokens_.size()) {
        std::string_view text;
        if (!lines_.next(text)) return false;
        tokens_.clear();
        token_index_ = 0;
        token_line_ = lines_.line_number();
        size_t i = 0;
        while (i < text.size()) {
            if (is_space(text[i])) {
                ++i;
            } else if (text[i] == '{' || text[i] == '}') {
                tokens_.emplace_back(1, text[i]);
                ++i;
            } else {
                size_t start = i;
                while (i < text.size() && !is_space(text[i]) && text[i] != '{' && text[i] != '}')
                    ++i;
                tokens_.emplace_back(text.substr(start, i - start));
            }
        }
    }
    token = tokens_[token_index_++];
    line = token_line_;
    return true;
}

Status Parser::parse_offset(Vec3& offset) {
    for (int axis = 0; axis < 3; ++axis) {
        std::string token;
        int64_t line = 0;
        if (!next_token(token, line)) return end_of_file("inside an OFFSET");
        double v = 0;
        NumberError e = parse_double(token, v);
        if (e != NumberError::kNone) {
            return error_at(
                line, "OFFSET value '" + token + "' is " +
                          (e == NumberError::kNotFinite ? "not a finite number" : "not a number") +
                          " (expected OFFSET x y z)");
        }
        if (std::fabs(v) > kMaxChannelValue) {
            return error_at(line, "OFFSET value '" + token.substr(0, 40) +
                                      "' is implausibly large (more than 1e7 file units)");
        }
        offset[axis] = v;
    }
    return {};
}

Status Parser::parse_channels(ParsedJoint& joint) {
    std::string token;
    int64_t line = 0;
    if (!next_token(token, line)) return end_of_file("inside CHANNELS");
    int count = -1;
    auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), count);
    if (ec != std::errc() || ptr != token.data() + token.size() || count < 0 || count > 6) {
        return error_at(line, "CHANNELS count '" + token + "' is not a number from 0 to 6");
    }
    if (!joint.joint.channels.empty()) {
        return error_at(line, "joint '" + joint.joint.name + "' has a second CHANNELS line");
    }
    for (int i = 0; i < count; ++i) {
        if (!next_token(token, line)) return end_of_file("inside CHANNELS");
        static const std::pair<const char*, Channel> kNames[] = {
            {"xposition", Channel::kXposition}, {"yposition", Channel::kYposition},
            {"zposition", Channel::kZposition}, {"xrotation", Channel::kXrotation},
            {"yrotation", Channel::kYrotation}, {"zrotation", Channel::kZrotation}};
        std::string key = lower(token);
        std::optional<Channel> channel;
        for (const auto& [n, c] : kNames) {
            if (key == n) channel = c;
        }
        if (!channel) {
            return error_at(line, "unknown channel '" + token + "' for joint '" + joint.joint.name +
                                      "' (CHANNELS says " + std::to_string(count) +
                                      "; expected Xposition .. Zrotation)");
        }
        if (std::find(joint.joint.channels.begin(), joint.joint.channels.end(), *channel) !=
            joint.joint.channels.end()) {
            return error_at(line, "joint '" + joint.joint.name + "' lists " + token + " twice");
        }
        joint.joint.channels.push_back(*channel);
        if (!is_position(*channel))
            joint.rotation_axes.push_back(static_cast<int>(channel_axis(*channel)));
    }
    return {};
}

Status Parser::parse_joint_header(bool is_root, int64_t line) {
    if (is_root && (root_closed_ || !joints_.empty())) {
        return error_at(line, "a second ROOT: only one skeleton per file is supported");
    }
    if (!is_root && open_.empty()) {
        return error_at(line, root_closed_ ? "JOINT after the root's closing '}' (misplaced brace?)"
                                           : "JOINT before ROOT");
    }
    if (static_cast<int>(joints_.size()) >= options_.max_joints) {
        return error_at(line, "more than " + std::to_string(options_.max_joints) +
                                  " joints, the reader's limit max_joints (real rigs have 20 to "
                                  "150; remove the joints that carry no motion)");
    }
    // The name is the rest of the line up to '{' (names may contain spaces).
    std::string name;
    while (tokens_left_on_line()) {
        std::string token;
        int64_t l = 0;
        next_token(token, l);
        if (token == "{") {
            push_back_token();
            break;
        }
        if (!name.empty()) name += ' ';
        name += token;
    }
    const char* keyword = is_root ? "ROOT" : "JOINT";
    if (name.empty()) return error_at(line, std::string(keyword) + " without a joint name");
    auto [seen, inserted] = name_lines_.emplace(name, line);
    if (!inserted) {
        return error_at(line, "two joints are named '" + name + "' (the other at line " +
                                  std::to_string(seen->second) + ")");
    }
    std::string token;
    int64_t brace_line = 0;
    if (!next_token(token, brace_line))
        return end_of_file("after " + std::string(keyword) + " " + name);
    if (token != "{") {
        return error_at(brace_line, "expected '{' after " + std::string(keyword) + " " + name +
                                        ", found '" + token + "'");
    }
    ParsedJoint joint;
    joint.joint.name = name;
    joint.joint.parent = open_.empty() ? -1 : open_.back();
    joint.line = line;
    joints_.push_back(std::move(joint));
    open_.push_back(static_cast<int>(joints_.size()) - 1);
    return {};
}

Status Parser::parse_end_site(int64_t line) {
    if (open_.empty()) return error_at(line, "End Site outside a joint");
    std::string token;
    int64_t l = 0;
    if (!next_token(token, l)) return end_of_file("after End Site");
    if (token != "{") return error_at(l, "expected '{' after End Site, found '" + token + "'");
    if (!next_token(token, l)) return end_of_file("inside End Site");
    if (lower(token) != "offset") {
        return error_at(l, "expected OFFSET inside End Site, found '" + token + "'");
    }
    Vec3 offset;
    SB_RETURN_IF_ERROR(parse_offset(offset));
    if (!next_token(token, l)) return end_of_file("inside End Site");
    if (token != "}") return error_at(l, "expected '}' to close End Site, found '" + token + "'");
    ParsedJoint& joint = joints_[static_cast<size_t>(open_.back())];
    // A second End Site on one joint carries no motion; the first one is kept.
    if (!joint.joint.end_site) joint.joint.end_site = offset;
    return {};
}

Status Parser::parse_hierarchy() {
    std::string token;
    int64_t line = 0;
    if (!next_token(token, line)) {
        if (!lines_.error().ok()) return source_error();
        return Status::invalid_argument(
            name_ + ": the file is empty (expected a BVH file starting with HIERARCHY)");
    }
    if (lower(token) != "hierarchy") {
        return error_at(
            line, "expected HIERARCHY, found '" + token.substr(0, 40) + "' (not a BVH file?)");
    }
    while (true) {
        if (!next_token(token, line)) {
            if (!open_.empty()) {
                const ParsedJoint& j = joints_[static_cast<size_t>(open_.back())];
                return end_of_file("inside joint '" + j.joint.name + "' (opened at line " +
                                   std::to_string(j.line) + ")");
            }
            return end_of_file(joints_.empty() ? "before any ROOT joint" : "before MOTION");
        }
        std::string key = lower(token);
        if (key == "root" || key == "joint") {
            SB_RETURN_IF_ERROR(parse_joint_header(key == "root", line));
        } else if (key == "end" || key == "endsite") {
            if (key == "end") {
                std::string site;
                int64_t l = 0;
                if (!next_token(site, l) || lower(site) != "site") {
                    return error_at(line, "expected 'End Site'");
                }
            }
            SB_RETURN_IF_ERROR(parse_end_site(line));
        } else if (key == "offset") {
            if (open_.empty()) return error_at(line, "OFFSET outside a joint");
            ParsedJoint& j = joints_[static_cast<size_t>(open_.back())];
            if (j.has_offset)
                return error_at(line, "joint '" + j.joint.name + "' has a second OFFSET");
            SB_RETURN_IF_ERROR(parse_offset(j.joint.offset));
            j.has_offset = true;
        } else if (key == "channels") {
            if (open_.empty()) return error_at(line, "CHANNELS outside a joint");
            SB_RETURN_IF_ERROR(parse_channels(joints_[static_cast<size_t>(open_.back())]));
        } else if (token == "}") {
            if (open_.empty()) return error_at(line, "'}' without a matching '{'");
            const ParsedJoint& j = joints_[static_cast<size_t>(open_.back())];
            if (!j.has_offset) {
                return error_at(line, "joint '" + j.joint.name + "' (line " +
                                          std::to_string(j.line) + ") has no OFFSET");
            }
            open_.pop_back();
            if (open_.empty()) root_closed_ = true;
        } else if (key == "motion") {
            if (joints_.empty()) return error_at(line, "the hierarchy has no ROOT joint");
            if (!open_.empty()) {
                const ParsedJoint& j = joints_[static_cast<size_t>(open_.back())];
                return error_at(line, "MOTION inside joint '" + j.joint.name +
                                          "' (opened at line " + std::to_string(j.line) +
                                          "): missing '}'");
            }
            tokens_.clear();
            token_index_ = 0;
            return {};
        } else if (token == "{") {
            return error_at(line, "unexpected '{'");
        } else {
            return error_at(line, "unknown keyword '" + token.substr(0, 40) +
                                      "' in the hierarchy (expected ROOT, JOINT, End Site, OFFSET, "
                                      "CHANNELS or '}')");
        }
    }
}

// "Frames: 120" / "Frame Time: 0.0083333": the label (any case, any spacing) and the value.
bool split_label(std::string_view line, std::string& label, std::string_view& value) {
    size_t colon = line.find(':');
    if (colon == std::string_view::npos) return false;
    std::vector<std::string_view> words;
    split_words(line.substr(0, colon), words);
    label.clear();
    for (std::string_view w : words) {
        if (!label.empty()) label += ' ';
        label += lower(w);
    }
    value = trim(line.substr(colon + 1));
    return true;
}

Status Parser::parse_frame(std::string_view line) {
    split_words(line, words_);
    if (static_cast<int>(words_.size()) != channel_count_) {
        std::string hint = static_cast<int>(words_.size()) < channel_count_
                               ? " (truncated frame?)"
                               : " (do the CHANNELS lines match the data?)";
        return error_here("expected " + std::to_string(channel_count_) + " channel values, found " +
                          std::to_string(words_.size()) + hint);
    }
    values_.resize(static_cast<size_t>(channel_count_));
    size_t v = 0;
    for (const ParsedJoint& j : joints_) {
        for (Channel c : j.joint.channels) {
            NumberError e = parse_double(words_[v], values_[v]);
            if (e != NumberError::kNone) {
                return error_here(
                    "value " + std::to_string(v + 1) + " ('" +
                    std::string(words_[v].substr(0, 40)) + "', " + std::string(channel_name(c)) +
                    " of joint '" + j.joint.name + "') is " +
                    (e == NumberError::kNotFinite ? "not a finite number" : "not a number"));
            }
            if (std::fabs(values_[v]) > kMaxChannelValue) {
                return error_here("value " + std::to_string(v + 1) + " ('" +
                                  std::string(words_[v].substr(0, 40)) + "', " +
                                  std::string(channel_name(c)) + " of joint '" + j.joint.name +
                                  "') is implausibly large (more than 1e7 file units or degrees)");
            }
            ++v;
        }
    }
    bool first = root_position_.empty();
    if (first) {
        first_values_ = values_;
        channel_varies_.assign(values_.size(), 0);
    } else {
        for (size_t i = 0; i < values_.size(); ++i) {
            if (std::fabs(values_[i] - first_values_[i]) > kConstantTolerance)
                channel_varies_[i] = 1;
        }
    }
    v = 0;
    for (size_t ji = 0; ji < joints_.size(); ++ji) {
        const Joint& j = joints_[ji].joint;
        Vec3 translation = j.offset;
        Quat rotation;
        for (Channel c : j.channels) {
            double value = values_[v++];
            if (is_position(c)) {
                translation[static_cast<int>(channel_axis(c))] = value;
            } else {
                rotation =
                    rotation * quat_from_axis_angle(axis_vector(channel_axis(c)), radians(value));
            }
        }
        if (ji == 0) {
            root_position_.push_back(translation);
        }
        if (non_root_positions_) local_translation_.push_back(translation);
        local_rotation_.push_back(normalized(rotation));
    }
    return {};
}

Status Parser::parse_motion_header() {
    for (const ParsedJoint& j : joints_) {
        channel_count_ += static_cast<int>(j.joint.channels.size());
        if (j.joint.parent >= 0) {
            for (Channel c : j.joint.channels)
                non_root_positions_ = non_root_positions_ || is_position(c);
        }
    }
    std::string_view line;
    std::string label;
    std::string_view value;
    // Frames: N
    do {
        if (!lines_.next(line)) return end_of_file("after MOTION, before 'Frames:'");
    } while (trim(line).empty());
    if (!split_label(line, label, value) || label != "frames") {
        return error_here("expected 'Frames: <count>', found '" +
                          std::string(trim(line).substr(0, 40)) + "'");
    }
    auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), frames_declared_);
    if (ec != std::errc() || ptr != value.data() + value.size() || frames_declared_ < 0) {
        return error_here("'Frames:' count '" + std::string(value.substr(0, 40)) +
                          "' is not a whole number");
    }
    if (frames_declared_ == 0) return error_here("'Frames: 0': the file holds no motion");
    if (frames_declared_ > options_.max_frame_lines) {
        return error_here("'Frames: " + std::to_string(frames_declared_) + "' is more than " +
                          std::to_string(options_.max_frame_lines) +
                          " frames, the reader's limit max_frame_lines (split the take into "
                          "shorter files)");
    }
    const int64_t joints = static_cast<int64_t>(joints_.size());
    if (frames_declared_ > options_.max_joint_frames / joints) {
        return error_here(std::to_string(joints) +
                          " joints x 'Frames: " + std::to_string(frames_declared_) +
                          "' is more than " + std::to_string(options_.max_joint_frames) +
                          " joint-frames, the reader's limit max_joint_frames (split the take "
                          "into shorter files, or remove joints that carry no motion)");
    }
    // Frame Time: seconds
    do {
        if (!lines_.next(line)) return end_of_file("before 'Frame Time:'");
    } while (trim(line).empty());
    if (!split_label(line, label, value) || label != "frame time") {
        return error_here("expected 'Frame Time: <seconds>', found '" +
                          std::string(trim(line).substr(0, 40)) + "'");
    }
    NumberError e = parse_double(value, frame_time_);
    if (e != NumberError::kNone) {
        return error_here("'Frame Time:' value '" + std::string(value.substr(0, 40)) + "' is " +
                          (e == NumberError::kNotFinite ? "not a finite number" : "not a number"));
    }
    if (frame_time_ <= 0) {
        return error_here(
            "'Frame Time: " + std::string(value) +
            "' is not a frame rate (expected seconds per frame, e.g. 0.0333333 for 30 fps)");
    }
    if (frame_time_ < kMinFrameTime || frame_time_ > kMaxFrameTime) {
        return error_here(
            "'Frame Time: " + std::string(value) + "' is " + std::to_string(1 / frame_time_) +
            " fps, outside the plausible 1..2000 fps (expected seconds per frame, e.g. "
            "0.0333333 for 30 fps)");
    }
    return {};
}

Status Parser::check_frame_count(int64_t frames) const {
    if (frames < frames_declared_) {
        return error_here("file ends after " + std::to_string(frames) + " of the " +
                          std::to_string(frames_declared_) +
                          " frames 'Frames:' declares (truncated file?)");
    }
    return {};
}

Status Parser::check_frame_line(int64_t frames) const {
    if (frames > options_.max_frame_lines) {
        return error_here("more than " + std::to_string(options_.max_frame_lines) +
                          " frame lines (the reader's limit max_frame_lines), though 'Frames:' "
                          "declares " +
                          std::to_string(frames_declared_) +
                          " (split the take into shorter files)");
    }
    const int64_t joints = static_cast<int64_t>(joints_.size());
    if (frames > options_.max_joint_frames / joints) {
        return error_here(std::to_string(joints) + " joints x " + std::to_string(frames) +
                          " frame lines is more than " + std::to_string(options_.max_joint_frames) +
                          " joint-frames (the reader's limit max_joint_frames), though 'Frames:' "
                          "declares " +
                          std::to_string(frames_declared_) +
                          " (split the take into shorter files)");
    }
    return {};
}

Status Parser::parse_motion() {
    SB_RETURN_IF_ERROR(parse_motion_header());
    // The frames, one per line; blank lines are skipped. Lines beyond the declared count are
    // read too (Rokoko Studio declares one frame less than it writes); each must be a whole frame.
    int64_t frames = 0;
    std::string_view line;
    while (lines_.next(line)) {
        if (trim(line).empty()) continue;
        SB_RETURN_IF_ERROR(check_frame_line(frames + 1));
        SB_RETURN_IF_ERROR(parse_frame(line));
        ++frames;
    }
    if (!lines_.error().ok()) return source_error();
    SB_RETURN_IF_ERROR(check_frame_count(frames));
    info_->frames_declared = frames_declared_;
    if (frames > frames_declared_) {
        info_->notes.push_back(std::to_string(frames) + " frame lines where 'Frames:' declares " +
                               std::to_string(frames_declared_) + " (all " +
                               std::to_string(frames) + " read)");
    }
    return {};
}

// Largest side of the bounding box of the first frame's pose with every rotation at identity,
// end sites included: the figure's size in file units.
double rest_extent(const std::vector<ParsedJoint>& joints, const std::vector<Vec3>& translations) {
    std::vector<Vec3> position(joints.size());
    Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    auto grow = [&](const Vec3& p) {
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], p[a]);
            hi[a] = std::max(hi[a], p[a]);
        }
    };
    for (size_t i = 0; i < joints.size(); ++i) {
        const Joint& j = joints[i].joint;
        position[i] =
            j.parent < 0 ? Vec3{} : position[static_cast<size_t>(j.parent)] + translations[i];
        grow(position[i]);
        if (j.end_site) grow(position[i] + *j.end_site);
    }
    return std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z});
}

bool name_contains(std::string_view name, std::initializer_list<std::string_view> words) {
    std::string key = lower(name);
    return std::any_of(words.begin(), words.end(),
                       [&](std::string_view w) { return key.find(w) != std::string::npos; });
}

// The file's up axis: the mean direction from the feet (or the root) to the head (or neck) over
// a sample of frames, when it clearly follows one axis; Y otherwise (and without such joints).
UpAxis detect_up_axis(const Motion& motion) {
    const Skeleton& sk = motion.skeleton;
    int top = -1;
    for (std::string_view word : {"head", "neck"}) {
        for (int i = 0; i < sk.size() && top < 0; ++i) {
            if (name_contains(sk.joints[static_cast<size_t>(i)].name, {word})) top = i;
        }
    }
    if (top < 0) return UpAxis::kY;
    std::vector<int> feet;
    for (int i = 0; i < sk.size(); ++i) {
        if (i != top &&
            name_contains(sk.joints[static_cast<size_t>(i)].name, {"foot", "ankle", "toe"})) {
            feet.push_back(i);
        }
    }
    int frames = motion.frames();
    int step = std::max(1, frames / kUpSampleFrames);
    Vec3 sum;
    int count = 0;
    for (int t = 0; t < frames; t += step) {
        std::vector<Vec3> p = forward_kinematics_frame(motion, t);
        Vec3 bottom = p[0];
        if (!feet.empty()) {
            bottom = {};
            for (int f : feet) bottom += p[static_cast<size_t>(f)];
            bottom = bottom / static_cast<double>(feet.size());
        }
        Vec3 d = p[static_cast<size_t>(top)] - bottom;
        if (norm(d) < 1e-9) continue;
        sum += normalized(d);
        ++count;
    }
    if (count == 0) return UpAxis::kY;
    Vec3 mean = sum / count;
    int axis = 0;
    for (int a = 1; a < 3; ++a) {
        if (std::fabs(mean[a]) > std::fabs(mean[axis])) axis = a;
    }
    if (std::fabs(mean[axis]) < kUpAxisAgreement) return UpAxis::kY;
    bool positive = mean[axis] > 0;
    if (axis == 0) return positive ? UpAxis::kX : UpAxis::kMinusX;
    if (axis == 1) return positive ? UpAxis::kY : UpAxis::kMinusY;
    return positive ? UpAxis::kZ : UpAxis::kMinusZ;
}

Result<Motion> Parser::build() {
    size_t joint_count = joints_.size();
    size_t frames = root_position_.size();
    // The unit, from the first frame's translations (position channels replace offsets).
    std::vector<Vec3> first(joint_count);
    for (size_t i = 0; i < joint_count; ++i) {
        first[i] = non_root_positions_ ? local_translation_[i] : joints_[i].joint.offset;
    }
    LengthUnit unit = options_.unit;
    if (unit == LengthUnit::kAuto) {
        double extent = rest_extent(joints_, first);
        unit = extent < kMaxMetresExtent        ? LengthUnit::kMetres
               : extent < kMaxCmuExtent         ? LengthUnit::kCmu
               : extent < kMaxCentimetresExtent ? LengthUnit::kCentimetres
                                                : LengthUnit::kMillimetres;
        if (unit == LengthUnit::kCentimetres && extent < kSmallFigureCentimetres) {
            char buffer[200];
            std::snprintf(buffer, sizeof(buffer),
                          "read as centimetres, the figure is %.2f m tall: if the file is in "
                          "inches (%.2f m), read it with unit 'in'",
                          extent * 0.01, extent * 0.0254);
            info_->notes.push_back(buffer);
        }
    }
    info_->unit = unit;
    info_->unit_detected = options_.unit == LengthUnit::kAuto;
    double scale = metres_per_unit(unit);

    Motion motion;
    motion.fps = fps_of_frame_time(frame_time_);
    motion.skeleton.file_unit_in_metres = scale;
    for (ParsedJoint& j : joints_) {
        j.joint.offset = j.joint.offset * scale;
        if (j.joint.end_site) j.joint.end_site = *j.joint.end_site * scale;
        motion.skeleton.joints.push_back(j.joint);
    }
    for (Vec3& p : root_position_) p = p * scale;
    for (Vec3& p : local_translation_) p = p * scale;
    motion.root_position = std::move(root_position_);
    motion.local_rotation = std::move(local_rotation_);
    motion.local_translation = std::move(local_translation_);

    // Which joints never move (all their channels constant over the file).
    std::vector<char> joint_varies(joint_count, 0);
    {
        size_t v = 0;
        for (size_t i = 0; i < joint_count; ++i) {
            for (size_t c = 0; c < joints_[i].joint.channels.size(); ++c, ++v) {
                if (channel_varies_[v]) joint_varies[i] = 1;
            }
        }
    }

    // Fold static roots into their only child.
    Skeleton& sk = motion.skeleton;
    // A root is a static root when none of its channels change, it has one child joint and no
    // end site, and that child has position channels of its own (it carries the translation:
    // "Reference" above Hips). A one-frame pose of a real root does not qualify.
    auto has_positions = [](const Joint& joint) {
        return std::any_of(joint.channels.begin(), joint.channels.end(), is_position);
    };
    while (options_.fold_static_roots && sk.joints.size() > 1 && !joint_varies[0] &&
           !sk.joints[0].end_site && sk.children(0).size() == 1 && sk.children(0)[0] == 1 &&
           has_positions(sk.joints[1])) {
        size_t j = sk.joints.size();
        // The root's world transform, made local to the static roots folded before it.
        Vec3 outer_translation;
        Quat outer_rotation;
        for (const StaticRoot& s : sk.static_roots) {
            outer_translation = outer_translation + rotate(outer_rotation, s.translation);
            outer_rotation = normalized(outer_rotation * s.rotation);
        }
        StaticRoot fixed;
        fixed.joint = sk.joints[0];
        Vec3 world_translation = motion.root_position[0];
        Quat world_rotation = motion.local_rotation[0];
        fixed.translation =
            rotate(conjugate(outer_rotation), world_translation - outer_translation);
        fixed.rotation = normalized(conjugate(outer_rotation) * world_rotation);
        std::vector<Vec3> root_position(frames);
        std::vector<Quat> rotation;
        rotation.reserve(frames * (j - 1));
        std::vector<Vec3> translation;
        if (!motion.local_translation.empty()) translation.reserve(frames * (j - 1));
        for (size_t t = 0; t < frames; ++t) {
            Vec3 child_translation = motion.translation(static_cast<int>(t), 1);
            root_position[t] = world_translation + rotate(world_rotation, child_translation);
            for (size_t k = 1; k < j; ++k) {
                Quat q = motion.local_rotation[t * j + k];
                rotation.push_back(k == 1 ? normalized(world_rotation * q) : q);
                if (!motion.local_translation.empty()) {
                    translation.push_back(motion.local_translation[t * j + k]);
                }
            }
        }
        sk.joints.erase(sk.joints.begin());
        for (Joint& joint : sk.joints) joint.parent = joint.parent <= 0 ? -1 : joint.parent - 1;
        fixed.joint.parent =
            sk.static_roots.empty() ? -1 : static_cast<int>(sk.static_roots.size()) - 1;
        sk.static_roots.push_back(fixed);
        joint_varies.erase(joint_varies.begin());
        motion.root_position = std::move(root_position);
        motion.local_rotation = std::move(rotation);
        motion.local_translation = std::move(translation);
    }

    // Position channels on non-root joints replace the OFFSET: the skeleton takes the first
    // frame's translation, and per-frame translations stay only if they ever differ from it.
    if (!motion.local_translation.empty()) {
        size_t j = sk.joints.size();
        bool moving = false;
        for (size_t k = 1; k < j; ++k) sk.joints[k].offset = motion.local_translation[k];
        for (size_t t = 0; t < frames && !moving; ++t) {
            for (size_t k = 1; k < j; ++k) {
                if (norm(motion.local_translation[t * j + k] - sk.joints[k].offset) > 1e-9)
                    moving = true;
            }
        }
        if (!moving) motion.local_translation.clear();
    }
    UpAxis up = options_.up == UpAxis::kAuto ? detect_up_axis(motion) : options_.up;
    info_->up = up;
    info_->up_detected = options_.up == UpAxis::kAuto;
    if (up != UpAxis::kY) {
        // Turn the world: only the root's transform changes (offsets are local to the parents).
        Quat to_y_up = rotation_to_y_up(up);
        size_t j = sk.joints.size();
        for (size_t t = 0; t < frames; ++t) {
            motion.root_position[t] = rotate(to_y_up, motion.root_position[t]);
            motion.local_rotation[t * j] = normalized(to_y_up * motion.local_rotation[t * j]);
        }
        sk.file_up = up;
    }
    make_sign_continuous(motion);
    Status valid = motion.validate();
    if (!valid.ok()) return valid.with_prefix(name_);
    return motion;
}

Result<Motion> Parser::parse() {
    SB_RETURN_IF_ERROR(parse_hierarchy());
    SB_RETURN_IF_ERROR(parse_motion());
    return build();
}

Result<BvhHeader> Parser::parse_header() {
    SB_RETURN_IF_ERROR(parse_hierarchy());
    SB_RETURN_IF_ERROR(parse_motion_header());
    BvhHeader header;
    header.joints = static_cast<int>(joints_.size());
    for (const ParsedJoint& j : joints_) {
        header.joint_names.push_back(j.joint.name);
        header.joint_parents.push_back(j.joint.parent);
    }
    header.channels = channel_count_;
    header.frames_declared = frames_declared_;
    header.fps = fps_of_frame_time(frame_time_);
    // The lines parse_motion() would read as frames: every non-blank one.
    std::string_view line;
    while (lines_.next(line)) {
        if (trim(line).empty()) continue;
        SB_RETURN_IF_ERROR(check_frame_line(header.frame_lines + 1));
        ++header.frame_lines;
    }
    if (!lines_.error().ok()) return source_error();
    SB_RETURN_IF_ERROR(check_frame_count(header.frame_lines));
    return header;
}

// ---- the writer ----------------------------------------------------------------------------

void append_number(std::string& out, double value) {
    if (std::fabs(value) < 5e-7) value = 0;  // no "-0.000000"
    // %.6f of the largest double is 316 characters; a motion built in code (a decoded model
    // output) may hold anything finite.
    char buffer[400];
    int n = std::snprintf(buffer, sizeof(buffer), "%.6f", value);
    if (n > 0) out.append(buffer, std::min(static_cast<size_t>(n), sizeof(buffer) - 1));
}

// The channels a joint is written with: its own when they can hold its motion, completed
// otherwise (missing position channels, missing rotation axes).
struct WrittenJoint {
    std::vector<Channel> channels;
    EulerOrder order = EulerOrder::kZXY;  // of the three rotation axes used to compute angles
    int rotation_channels = 0;            // how many of the order's angles are written (1..3, or 0)
};

EulerOrder completed_order(const std::vector<Axis>& present) {
    std::array<Axis, 3> axes{};
    size_t n = 0;
    for (Axis a : present) axes[n++] = a;
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) {
        if (std::find(present.begin(), present.end(), a) == present.end()) axes[n++] = a;
    }
    return euler_order_from_axes(axes).value();
}

// The motion as the file holds it: the root in the file's axes (its up axis) and relative to the
// static roots, every other joint as the motion has it.
class FileFrames {
public:
    explicit FileFrames(const Motion& motion)
        : motion_(motion), joints_(static_cast<size_t>(motion.skeleton.size())) {
        // The static roots' combined transform, to express the root relative to them.
        Quat static_rotation;
        for (const StaticRoot& s : motion.skeleton.static_roots) {
            static_translation_ = static_translation_ + rotate(static_rotation, s.translation);
            static_rotation = normalized(static_rotation * s.rotation);
        }
        static_inverse_ = conjugate(static_rotation);
        to_file_ = conjugate(rotation_to_y_up(motion.skeleton.file_up));
    }

    Vec3 translation(size_t t, size_t k) const {
        if (k != 0) return motion_.translation(static_cast<int>(t), static_cast<int>(k));
        return rotate(static_inverse_,
                      rotate(to_file_, motion_.root_position[t]) - static_translation_);
    }
    Quat rotation(size_t t, size_t k) const {
        if (k != 0) return motion_.local_rotation[t * joints_ + k];
        return normalized(static_inverse_ * to_file_ * motion_.local_rotation[t * joints_]);
    }

private:
    const Motion& motion_;
    size_t joints_;
    Vec3 static_translation_;
    Quat static_inverse_;
    Quat to_file_;
};

// The frame values follow the order joints appear in the hierarchy text: depth first.
Status check_preorder(const Skeleton& sk) {
    for (size_t i = 1; i < static_cast<size_t>(sk.size()); ++i) {
        int p = sk.joints[i].parent;
        int a = static_cast<int>(i) - 1;
        while (a >= 0 && a != p) a = sk.joints[static_cast<size_t>(a)].parent;
        if (a != p) {
            return Status::invalid_argument("write_bvh: joint '" + sk.joints[i].name +
                                            "' is not in depth-first order after its parent '" +
                                            sk.joints[static_cast<size_t>(p)].name + "'");
        }
    }
    return {};
}

// Joint k's channels: keep the joint's position channels if the other components never leave
// the offset, else write all three; keep its rotation axes if the missing angles stay zero, else
// write all three of the completed order.
WrittenJoint written_joint(const Motion& motion, const FileFrames& file, size_t k) {
    const Joint& joint = motion.skeleton.joints[k];
    const size_t frames = static_cast<size_t>(motion.frames());
    WrittenJoint w;
    std::array<bool, 3> has_position{false, false, false};
    std::vector<Axis> rotation_axes;
    for (Channel c : joint.channels) {
        if (is_position(c))
            has_position[static_cast<size_t>(channel_axis(c))] = true;
        else
            rotation_axes.push_back(channel_axis(c));
    }
    bool positions_fit = true;
    for (size_t t = 0; t < frames && positions_fit; ++t) {
        Vec3 p = file.translation(t, k);
        for (int a = 0; a < 3; ++a) {
            if (!has_position[static_cast<size_t>(a)] && std::fabs(p[a] - joint.offset[a]) > 1e-9) {
                positions_fit = false;
            }
        }
    }
    w.order = completed_order(rotation_axes);
    bool rotations_fit = true;
    if (rotation_axes.size() < 3) {
        for (size_t t = 0; t < frames && rotations_fit; ++t) {
            auto angles = euler_from_quat(w.order, file.rotation(t, k));
            for (size_t a = rotation_axes.size(); a < 3; ++a) {
                if (std::fabs(angles[a]) > 1e-9) rotations_fit = false;
            }
        }
    }
    if (positions_fit && rotations_fit) {
        w.channels = joint.channels;
        w.rotation_channels = static_cast<int>(rotation_axes.size());
        return w;
    }
    if (!positions_fit) {
        w.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition};
    } else {
        for (Channel c : joint.channels) {
            if (is_position(c)) w.channels.push_back(c);
        }
    }
    if (!rotations_fit) {
        auto axes = euler_axes(w.order);
        rotation_axes.assign(axes.begin(), axes.end());
    }
    for (Axis a : rotation_axes) {
        w.channels.push_back(
            static_cast<Channel>(static_cast<int>(Channel::kXrotation) + static_cast<int>(a)));
    }
    w.rotation_channels = static_cast<int>(rotation_axes.size());
    return w;
}

// Appends the HIERARCHY section: the static roots, then the joints in preorder with the
// channels they are written with.
class HierarchyWriter {
public:
    HierarchyWriter(std::string& out, double unit) : out_(out), unit_(unit) {}

    void append(const Skeleton& sk, const std::vector<WrittenJoint>& written) {
        out_ += "HIERARCHY\n";
        size_t depth = 0;
        for (const StaticRoot& s : sk.static_roots) {
            open_joint(depth, depth == 0 ? "ROOT " : "JOINT ", s.joint.name);
            offset(depth + 1, s.joint.offset);
            channels(depth + 1, s.joint.channels);
            ++depth;
        }
        // Joints in preorder; close braces when the next joint is not a descendant.
        std::vector<int> open;
        for (size_t k = 0; k < static_cast<size_t>(sk.size()); ++k) {
            const Joint& joint = sk.joints[k];
            while (!open.empty() && open.back() != joint.parent) {
                close_joint(depth + open.size() - 1, sk.joints[static_cast<size_t>(open.back())]);
                open.pop_back();
            }
            size_t d = depth + open.size();
            open_joint(d, k == 0 && depth == 0 ? "ROOT " : "JOINT ", joint.name);
            offset(d + 1, joint.offset);
            channels(d + 1, written[k].channels);
            open.push_back(static_cast<int>(k));
        }
        while (!open.empty()) {
            close_joint(depth + open.size() - 1, sk.joints[static_cast<size_t>(open.back())]);
            open.pop_back();
        }
        while (depth > 0) {
            --depth;
            indent(depth);
            out_ += "}\n";
        }
    }

private:
    void indent(size_t depth) { out_.append(depth, '\t'); }
    void open_joint(size_t depth, const char* keyword, const std::string& name) {
        indent(depth);
        out_ += keyword + name + "\n";
        indent(depth);
        out_ += "{\n";
    }
    void offset(size_t depth, const Vec3& value) {
        indent(depth);
        out_ += "OFFSET";
        for (int a = 0; a < 3; ++a) {
            out_ += ' ';
            append_number(out_, value[a] / unit_);
        }
        out_ += '\n';
    }
    void channels(size_t depth, const std::vector<Channel>& list) {
        indent(depth);
        out_ += "CHANNELS " + std::to_string(list.size());
        for (Channel c : list) {
            out_ += ' ';
            out_ += channel_name(c);
        }
        out_ += '\n';
    }
    // The closing brace of `joint` at `depth`, after its end site if it has one.
    void close_joint(size_t depth, const Joint& joint) {
        if (joint.end_site) {
            indent(depth + 1);
            out_ += "End Site\n";
            indent(depth + 1);
            out_ += "{\n";
            offset(depth + 2, *joint.end_site);
            indent(depth + 1);
            out_ += "}\n";
        }
        indent(depth);
        out_ += "}\n";
    }

    std::string& out_;
    double unit_;  // metres per file unit
};

// Appends one joint's values of one frame in the order of `channels`.
void append_joint_values(std::string& out, double unit, const std::vector<Channel>& channels,
                         const Vec3& translation, const std::array<double, 3>& angles,
                         EulerOrder order) {
    auto axes = euler_axes(order);
    for (Channel c : channels) {
        if (!out.empty() && out.back() != '\n') out += ' ';
        if (is_position(c)) {
            append_number(out, translation[static_cast<int>(channel_axis(c))] / unit);
        } else {
            size_t a = static_cast<size_t>(std::find(axes.begin(), axes.end(), channel_axis(c)) -
                                           axes.begin());
            append_number(out, degrees(angles[a]));
        }
    }
}

// Appends the MOTION section. Angles are unwrapped frame to frame, so a joint turning past 180
// degrees does not jump by 360.
void append_motion(std::string& out, const Motion& motion, const FileFrames& file,
                   const std::vector<WrittenJoint>& written) {
    const Skeleton& sk = motion.skeleton;
    const size_t j = static_cast<size_t>(sk.size());
    const size_t frames = static_cast<size_t>(motion.frames());
    const double unit = sk.file_unit_in_metres;
    out += "MOTION\nFrames: " + std::to_string(frames) + "\n";
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), "Frame Time: %.10g\n", 1 / motion.fps);
    out += buffer;

    std::vector<std::array<double, 3>> previous(j);
    std::vector<EulerOrder> static_orders;
    for (const StaticRoot& s : sk.static_roots) {
        std::vector<Axis> axes;
        for (Channel c : s.joint.channels) {
            if (!is_position(c)) axes.push_back(channel_axis(c));
        }
        static_orders.push_back(completed_order(axes));
    }
    for (size_t t = 0; t < frames; ++t) {
        for (size_t s = 0; s < sk.static_roots.size(); ++s) {
            const StaticRoot& fixed = sk.static_roots[s];
            append_joint_values(out, unit, fixed.joint.channels, fixed.translation,
                                euler_from_quat(static_orders[s], fixed.rotation),
                                static_orders[s]);
        }
        for (size_t k = 0; k < j; ++k) {
            const WrittenJoint& w = written[k];
            Quat q = file.rotation(t, k);
            std::array<double, 3> angles;
            if (t == 0) {
                angles = euler_from_quat(w.order, q);
            } else if (w.rotation_channels == 3) {
                angles = euler_near(w.order, q, previous[k]);
            } else {
                // Fewer than three axes: only 2*pi shifts keep the unwritten angles at zero.
                angles = euler_from_quat(w.order, q);
                for (size_t a = 0; a < 3; ++a)
                    angles[a] = previous[k][a] + wrap_angle(angles[a] - previous[k][a]);
            }
            previous[k] = angles;
            append_joint_values(out, unit, w.channels, file.translation(t, k), angles, w.order);
        }
        out += '\n';
    }
}

}  // namespace

double metres_per_unit(LengthUnit unit) {
    switch (unit) {
        case LengthUnit::kAuto:
            return 0;
        case LengthUnit::kMetres:
            return 1.0;
        case LengthUnit::kCentimetres:
            return 0.01;
        case LengthUnit::kMillimetres:
            return 0.001;
        case LengthUnit::kInches:
            return 0.0254;
        case LengthUnit::kCmu:
            return kCmuUnitInMetres;
    }
    return 0;
}

std::string_view length_unit_name(LengthUnit unit) {
    switch (unit) {
        case LengthUnit::kAuto:
            return "auto";
        case LengthUnit::kMetres:
            return "m";
        case LengthUnit::kCentimetres:
            return "cm";
        case LengthUnit::kMillimetres:
            return "mm";
        case LengthUnit::kInches:
            return "in";
        case LengthUnit::kCmu:
            return "cmu";
    }
    return "?";
}

LengthUnit length_unit_from_metres(double metres) {
    for (LengthUnit u : {LengthUnit::kMetres, LengthUnit::kCentimetres, LengthUnit::kMillimetres,
                         LengthUnit::kInches, LengthUnit::kCmu}) {
        if (std::fabs(metres - metres_per_unit(u)) <= 1e-9 * metres_per_unit(u)) return u;
    }
    return LengthUnit::kAuto;
}

Result<LengthUnit> parse_length_unit(std::string_view text) {
    static const std::pair<const char*, LengthUnit> kNames[] = {
        {"auto", LengthUnit::kAuto},
        {"m", LengthUnit::kMetres},
        {"metres", LengthUnit::kMetres},
        {"meters", LengthUnit::kMetres},
        {"cm", LengthUnit::kCentimetres},
        {"centimetres", LengthUnit::kCentimetres},
        {"centimeters", LengthUnit::kCentimetres},
        {"mm", LengthUnit::kMillimetres},
        {"millimetres", LengthUnit::kMillimetres},
        {"millimeters", LengthUnit::kMillimetres},
        {"in", LengthUnit::kInches},
        {"inches", LengthUnit::kInches},
        {"cmu", LengthUnit::kCmu}};
    std::string key = lower(text);
    for (const auto& [name, unit] : kNames) {
        if (key == name) return unit;
    }
    return Status::invalid_argument("length unit '" + std::string(text) +
                                    "' is not one of auto, m, cm, mm, in, cmu (CMU mocap units, "
                                    "1/0.45 inch)");
}

namespace {

// The whole text's bound, before any line is read.
Status check_bvh_size(std::string_view text, std::string_view name_for_errors,
                      const BvhReadOptions& options) {
    if (text.size() <= options.max_bytes) return {};
    return Status::invalid_argument(std::string(name_for_errors) + ": " + size_text(text.size()) +
                                    " is more than the " + size_text(options.max_bytes) +
                                    " limit for a BVH file (split the take into shorter files)");
}

}  // namespace

Result<Motion> parse_bvh(std::string_view text, std::string_view name_for_errors,
                         const BvhReadOptions& options, BvhReadInfo* info) {
    SB_RETURN_IF_ERROR(check_bvh_size(text, name_for_errors, options));
    TextLines lines(text, options);
    Parser parser(lines, name_for_errors, options, info);
    return parser.parse();
}

Result<BvhHeader> read_bvh_header(std::string_view text, std::string_view name_for_errors,
                                  const BvhReadOptions& options) {
    SB_RETURN_IF_ERROR(check_bvh_size(text, name_for_errors, options));
    TextLines lines(text, options);
    Parser parser(lines, name_for_errors, options, nullptr);
    return parser.parse_header();
}

namespace {

using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

// The file, open for reading, once it is a regular file within options.max_bytes.
Result<File> open_bvh_file(const std::filesystem::path& path, const BvhReadOptions& options) {
    std::string name = path.string();
    std::error_code ec;
    auto status = std::filesystem::status(path, ec);
    if (ec || !std::filesystem::exists(status)) return Status::not_found(name + ": no such file");
    if (!std::filesystem::is_regular_file(status)) {
        return Status::invalid_argument(name + ": not a regular file");
    }
    uint64_t size = std::filesystem::file_size(path, ec);
    if (ec) return Status::io_error(name + ": cannot read its size: " + ec.message());
    if (size > options.max_bytes) {
        return Status::invalid_argument(
            name + ": " + size_text(size) + " is more than the " + size_text(options.max_bytes) +
            " limit for a BVH file (split the take into shorter files)");
    }
    File file(std::fopen(path.c_str(), "rb"), &std::fclose);
    if (!file) return Status::io_error(name + ": cannot open: " + std::strerror(errno));
    return file;
}

}  // namespace

Result<Motion> read_bvh(const std::filesystem::path& path, const BvhReadOptions& options,
                        BvhReadInfo* info) {
    SB_ASSIGN_OR_RETURN(File file, open_bvh_file(path, options));
    FileLines lines(file.get(), options);
    Parser parser(lines, path.string(), options, info);
    return parser.parse();
}

Result<BvhHeader> read_bvh_header(const std::filesystem::path& path,
                                  const BvhReadOptions& options) {
    SB_ASSIGN_OR_RETURN(File file, open_bvh_file(path, options));
    FileLines lines(file.get(), options);
    Parser parser(lines, path.string(), options, nullptr);
    return parser.parse_header();
}

Status check_header_skeleton(const BvhHeader& header, const Skeleton& skeleton,
                             std::string_view in_model) {
    const std::string model(in_model);
    const int joints = skeleton.size();
    const int extra = header.joints - joints;
    if (header.joint_names.size() != static_cast<size_t>(header.joints) ||
        header.joint_parents.size() != static_cast<size_t>(header.joints)) {
        return Status::internal("check_header_skeleton: a header without its joints");
    }
    if (extra < 0) {
        return Status::invalid_argument("the motion has " + std::to_string(header.joints) +
                                        " joints, " + model + " " + std::to_string(joints) +
                                        " (the motion must be on the model's skeleton)");
    }
    // The joints above the model's root must be a chain the parser can fold: each the only child
    // of the one before, with only the next joint as its child.
    for (int i = 0; i < extra; ++i) {
        int children = 0;
        for (int j = 0; j < header.joints; ++j) {
            if (header.joint_parents[static_cast<size_t>(j)] == i) ++children;
        }
        if (header.joint_parents[static_cast<size_t>(i)] != i - 1 || children != 1) {
            return Status::invalid_argument(
                "the motion has " + std::to_string(header.joints) + " joints, " + model + " " +
                std::to_string(joints) + " (joint '" + header.joint_names[static_cast<size_t>(i)] +
                "' is not a constant root above the model's skeleton; the motion must be on the "
                "model's skeleton)");
        }
    }
    for (int k = 0; k < joints; ++k) {
        const size_t h = static_cast<size_t>(k + extra);
        const Joint& joint = skeleton.joints[static_cast<size_t>(k)];
        const std::string& name = header.joint_names[h];
        if (!same_joint_name(name, joint.name)) {
            return Status::invalid_argument("joint " + std::to_string(k) + " of the motion is '" +
                                            name + "', of " + model + " '" + joint.name +
                                            "' (the motion must be on the model's skeleton)");
        }
        const int parent = header.joint_parents[h] < extra ? -1 : header.joint_parents[h] - extra;
        if (parent != joint.parent) {
            auto parent_name = [](int p, const std::string& text) {
                return p < 0 ? std::string("none (the root)") : "'" + text + "'";
            };
            return Status::invalid_argument(
                "joint '" + name + "' of the motion has parent " +
                parent_name(parent, parent < 0
                                        ? ""
                                        : header.joint_names[static_cast<size_t>(parent + extra)]) +
                ", in " + model + " " +
                parent_name(joint.parent,
                            joint.parent < 0
                                ? ""
                                : skeleton.joints[static_cast<size_t>(joint.parent)].name) +
                " (the motion must be on the model's skeleton)");
        }
    }
    return {};
}

Result<std::string> format_bvh(const Motion& motion) {
    SB_RETURN_IF_ERROR(motion.validate());
    if (motion.frames() == 0)
        return Status::invalid_argument("write_bvh: the motion has no frames");
    SB_RETURN_IF_ERROR(check_preorder(motion.skeleton));
    const FileFrames file(motion);
    std::vector<WrittenJoint> written;
    for (size_t k = 0; k < static_cast<size_t>(motion.skeleton.size()); ++k) {
        written.push_back(written_joint(motion, file, k));
    }
    std::string out;
    HierarchyWriter(out, motion.skeleton.file_unit_in_metres).append(motion.skeleton, written);
    append_motion(out, motion, file, written);
    return out;
}

Status write_bvh(const std::filesystem::path& path, const Motion& motion, util::FileAccess access) {
    auto text = format_bvh(motion);
    if (!text.ok()) return text.status().with_prefix(path.string());
    return util::write_file_atomic(path, *text, access);
}

}  // namespace sb::motion

#include "common/motion/features.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>

#include "common/motion/joint_names.h"

namespace sb::motion {

namespace {

constexpr int kMaxJoints = 4096;
// Rest-pose tolerance between actors of one rig (describe_skeleton_difference).
constexpr double kBoneLengthRatio = 1.5;
constexpr double kBoneDirectionDegrees = 25;
constexpr double kShortBone = 0.02;  // metres

std::string format_double(double v, const char* format = "%.3g") {
    char buffer[64];
    std::snprintf(buffer, sizeof(buffer), format, v);
    return buffer;
}

// ---- foot joints by name -----------------------------------------------------------------

// Lower-case words of a joint name: namespace dropped ("mixamorig:LeftFoot" -> LeftFoot), split
// at separators and camel-case boundaries ("LFootIK" -> l, foot, ik; "lToe" -> l, toe).
std::vector<std::string> name_words(std::string_view name) {
    size_t cut = name.find_last_of(":|");
    if (cut != std::string_view::npos) name = name.substr(cut + 1);
    std::vector<std::string> words;
    std::string word;
    auto flush = [&] {
        if (!word.empty()) words.push_back(word);
        word.clear();
    };
    for (size_t i = 0; i < name.size(); ++i) {
        unsigned char c = static_cast<unsigned char>(name[i]);
        if (!std::isalnum(c)) {
            flush();
            continue;
        }
        if (std::isupper(c) && !word.empty()) {
            unsigned char prev = static_cast<unsigned char>(name[i - 1]);
            bool next_lower =
                i + 1 < name.size() && std::islower(static_cast<unsigned char>(name[i + 1]));
            // "leftFoot" -> left|Foot; "LFoot" -> L|Foot; "IK" stays together.
            if (std::islower(prev) || std::isdigit(prev) || (std::isupper(prev) && next_lower))
                flush();
        }
        word += static_cast<char>(std::tolower(c));
    }
    flush();
    return words;
}

enum class Side { kNone, kLeft, kRight };
enum class Part { kNone, kFoot, kToe };

bool is_foot_word(std::string_view w) {
    return w == "foot" || w == "feet" || w.substr(0, 5) == "ankle";
}
bool is_toe_word(std::string_view w) { return w.substr(0, 3) == "toe"; }

struct NameClass {
    Side side = Side::kNone;
    Part part = Part::kNone;
};

NameClass classify(std::string_view name) {
    NameClass out;
    bool toe = false, foot = false;
    for (const std::string& w : name_words(name)) {
        std::string_view rest = w;
        Side side = Side::kNone;
        if (w == "left" || w == "l" || w == "lft") side = Side::kLeft;
        if (w == "right" || w == "r" || w == "rt" || w == "rgt") side = Side::kRight;
        // Glued side prefixes: "leftfoot", "lfoot", "rtoe".
        for (auto [prefix, s] : {std::pair<std::string_view, Side>{"left", Side::kLeft},
                                 {"right", Side::kRight},
                                 {"l", Side::kLeft},
                                 {"r", Side::kRight}}) {
            if (side == Side::kNone && w.size() > prefix.size() &&
                w.substr(0, prefix.size()) == prefix) {
                std::string_view tail = std::string_view(w).substr(prefix.size());
                if (is_foot_word(tail) || is_toe_word(tail)) {
                    side = s;
                    rest = tail;
                }
            }
        }
        if (side != Side::kNone && out.side == Side::kNone) out.side = side;
        if (is_toe_word(rest))
            toe = true;
        else if (is_foot_word(rest))
            foot = true;
    }
    out.part = toe ? Part::kToe : (foot ? Part::kFoot : Part::kNone);
    return out;
}

// ---- channel ranges ------------------------------------------------------------------------

void make_ranges(int joints, int contacts, std::vector<ChannelRange>& features,
                 std::vector<ChannelRange>& condition) {
    int rotations_end = 7 + 6 * (joints - 1);
    features = {{"root_height", 0, 1, false, "m"},
                {"root_tilt_6d", 1, 7, false, "6d"},
                {"joint_rotation_6d", 7, rotations_end, false, "6d"},
                {"foot_contact", rotations_end, rotations_end + contacts, true, "flag"}};
    condition = {{"root_velocity", 0, 2, false, "m/s"}, {"yaw_rate", 2, 3, false, "rad/s"}};
}

std::string topology_difference(const Skeleton& a, const Skeleton& b, const std::string& in_a,
                                const std::string& in_b) {
    size_t n = std::min(a.joints.size(), b.joints.size());
    for (size_t i = 0; i < n; ++i) {
        if (!same_joint_name(a.joints[i].name, b.joints[i].name)) {
            return "joint " + std::to_string(i) + " is '" + a.joints[i].name + "' in " + in_a +
                   " and '" + b.joints[i].name + "' in " + in_b;
        }
    }
    if (a.joints.size() != b.joints.size()) {
        const Skeleton& longer = a.joints.size() > b.joints.size() ? a : b;
        return in_a + " has " + std::to_string(a.joints.size()) + " joints and " + in_b + " has " +
               std::to_string(b.joints.size()) + " (first extra joint: '" + longer.joints[n].name +
               "')";
    }
    for (size_t i = 0; i < n; ++i) {
        if (a.joints[i].parent != b.joints[i].parent) {
            auto parent_name = [](const Skeleton& s, size_t j) {
                int p = s.joints[j].parent;
                return p < 0 ? std::string("none (root)")
                             : "'" + s.joints[static_cast<size_t>(p)].name + "'";
            };
            return "joint " + std::to_string(i) + " '" + a.joints[i].name + "' has parent " +
                   parent_name(a, i) + " in " + in_a + " and " + parent_name(b, i) + " in " + in_b;
        }
    }
    return "";
}

// Per-frame world positions of the given joints: [T * K].
std::vector<Vec3> joint_positions(const Motion& motion, const std::vector<int>& joints) {
    std::vector<Vec3> all = forward_kinematics(motion);
    size_t j = static_cast<size_t>(motion.joints());
    std::vector<Vec3> out;
    out.reserve(static_cast<size_t>(motion.frames()) * joints.size());
    for (size_t t = 0; t < static_cast<size_t>(motion.frames()); ++t) {
        for (int k : joints) out.push_back(all[t * j + static_cast<size_t>(k)]);
    }
    return out;
}

json::Value vec_json(const Vec3& v) { return json::Array{v.x, v.y, v.z}; }

Result<Vec3> vec_from_json(const json::Object& object, std::string_view key,
                           const std::string& where) {
    SB_ASSIGN_OR_RETURN(const json::Array* a, json::get_array(object, key, 3));
    if (a->size() != 3)
        return Status::invalid_argument(where + ": '" + std::string(key) + "' must hold 3 numbers");
    Vec3 v;
    for (int i = 0; i < 3; ++i) {
        const json::Value& x = (*a)[static_cast<size_t>(i)];
        if (!x.is_number() || !std::isfinite(x.as_double())) {
            return Status::invalid_argument(where + ": '" + std::string(key) +
                                            "' must hold 3 finite numbers");
        }
        v[i] = x.as_double();
    }
    return v;
}

json::Value range_json(const ChannelRange& r) {
    json::Object o;
    o["name"] = r.name;
    o["begin"] = r.begin;
    o["end"] = r.end;
    o["contact"] = r.contact;
    o["unit"] = r.unit;
    return o;
}

Result<std::vector<ChannelRange>> ranges_from_json(const json::Object& object,
                                                   std::string_view key) {
    SB_ASSIGN_OR_RETURN(const json::Array* a, json::get_array(object, key, 64));
    std::vector<ChannelRange> out;
    for (const json::Value& v : *a) {
        std::string where = "layout " + std::string(key);
        if (!v.is_object()) return Status::invalid_argument(where + ": entries must be objects");
        const json::Object& o = v.as_object();
        SB_RETURN_IF_ERROR(json::only_keys(o, {"name", "begin", "end", "contact", "unit"}, where));
        ChannelRange r;
        SB_ASSIGN_OR_RETURN(r.name, json::get_string(o, "name", 64));
        SB_ASSIGN_OR_RETURN(int64_t begin, json::get_int(o, "begin", 0, 1 << 20));
        SB_ASSIGN_OR_RETURN(int64_t end, json::get_int(o, "end", 0, 1 << 20));
        SB_ASSIGN_OR_RETURN(r.contact, json::get_bool(o, "contact"));
        SB_ASSIGN_OR_RETURN(r.unit, json::get_string(o, "unit", 16));
        r.begin = static_cast<int>(begin);
        r.end = static_cast<int>(end);
        out.push_back(std::move(r));
    }
    return out;
}

Result<Channel> channel_from_name(std::string_view name) {
    for (Channel c : {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                      Channel::kXrotation, Channel::kYrotation, Channel::kZrotation}) {
        if (channel_name(c) == name) return c;
    }
    return Status::invalid_argument("unknown channel '" + std::string(name) + "'");
}

}  // namespace

// ---- FeatureLayout -------------------------------------------------------------------------

int FeatureLayout::feature_dim() const { return features.empty() ? 0 : features.back().end; }
int FeatureLayout::condition_dim() const { return condition.empty() ? 0 : condition.back().end; }

std::vector<int> FeatureLayout::contact_indices() const {
    std::vector<int> out;
    for (const std::string& name : contact_joints) out.push_back(skeleton.find(name));
    return out;
}

std::vector<bool> FeatureLayout::contact_mask() const {
    std::vector<bool> mask(static_cast<size_t>(feature_dim()), false);
    for (const ChannelRange& r : features) {
        for (int i = r.begin; i < r.end; ++i) mask[static_cast<size_t>(i)] = r.contact;
    }
    return mask;
}

const ChannelRange* FeatureLayout::find_range(std::string_view name) const {
    for (const ChannelRange& r : features) {
        if (r.name == name) return &r;
    }
    for (const ChannelRange& r : condition) {
        if (r.name == name) return &r;
    }
    return nullptr;
}

json::Value FeatureLayout::to_json() const {
    json::Array joints;
    for (const Joint& j : skeleton.joints) {
        json::Object o;
        o["name"] = j.name;
        o["parent"] = j.parent;
        o["offset"] = vec_json(j.offset);
        json::Array channels;
        for (Channel c : j.channels) channels.emplace_back(std::string(channel_name(c)));
        o["channels"] = std::move(channels);
        if (j.end_site) o["end_site"] = vec_json(*j.end_site);
        joints.emplace_back(std::move(o));
    }
    json::Object sk;
    sk["joints"] = std::move(joints);
    sk["file_unit_in_metres"] = skeleton.file_unit_in_metres;
    // Only when the files were not Y up, so the layouts of Y-up data read as they always did.
    if (skeleton.file_up != UpAxis::kY) sk["file_up"] = std::string(up_axis_name(skeleton.file_up));
    json::Array contacts;
    for (const std::string& c : contact_joints) contacts.emplace_back(c);
    json::Array feature_ranges, condition_ranges;
    for (const ChannelRange& r : features) feature_ranges.push_back(range_json(r));
    for (const ChannelRange& r : condition) condition_ranges.push_back(range_json(r));
    json::Object o;
    o["version"] = version;
    o["fps"] = fps;
    o["up_axis"] = "Y";
    o["skeleton"] = std::move(sk);
    o["contact_joints"] = std::move(contacts);
    o["contact_speed"] = contact_speed;
    o["contact_height"] = contact_height;
    o["features"] = std::move(feature_ranges);
    o["condition"] = std::move(condition_ranges);
    o["feature_dim"] = feature_dim();
    o["condition_dim"] = condition_dim();
    return o;
}

Result<FeatureLayout> FeatureLayout::from_json(const json::Value& value) {
    if (!value.is_object()) return Status::invalid_argument("layout must be a JSON object");
    const json::Object& o = value.as_object();
    SB_RETURN_IF_ERROR(
        json::only_keys(o,
                        {"version", "fps", "up_axis", "skeleton", "contact_joints", "contact_speed",
                         "contact_height", "features", "condition", "feature_dim", "condition_dim"},
                        "layout"));
    FeatureLayout layout;
    SB_ASSIGN_OR_RETURN(int64_t version, json::get_int(o, "version", 1, 1000));
    if (version != kFeatureLayoutVersion) {
        return Status::invalid_argument("layout version " + std::to_string(version) +
                                        " is not supported (this build reads version " +
                                        std::to_string(kFeatureLayoutVersion) + ")");
    }
    SB_ASSIGN_OR_RETURN(layout.fps, json::get_double(o, "fps"));
    if (!(layout.fps > 0 && layout.fps <= 2000)) {
        return Status::invalid_argument("layout fps must be in (0, 2000]");
    }
    SB_ASSIGN_OR_RETURN(std::string up, json::get_string(o, "up_axis", 4));
    if (up != "Y")
        return Status::invalid_argument("layout up_axis must be \"Y\", got \"" + up + "\"");

    SB_ASSIGN_OR_RETURN(const json::Object* sk, json::get_object(o, "skeleton"));
    SB_RETURN_IF_ERROR(
        json::only_keys(*sk, {"joints", "file_unit_in_metres", "file_up"}, "layout skeleton"));
    SB_ASSIGN_OR_RETURN(layout.skeleton.file_unit_in_metres,
                        json::get_double(*sk, "file_unit_in_metres"));
    if (sk->find("file_up") != sk->end()) {
        SB_ASSIGN_OR_RETURN(std::string up_text, json::get_string(*sk, "file_up", 4));
        auto file_up = parse_up_axis(up_text);
        if (!file_up.ok() || *file_up == UpAxis::kAuto) {
            return Status::invalid_argument(
                "layout skeleton file_up must be one of Y, Z, -Y, -Z, X, -X, got \"" + up_text +
                "\"");
        }
        layout.skeleton.file_up = *file_up;
    }
    SB_ASSIGN_OR_RETURN(const json::Array* joints, json::get_array(*sk, "joints", kMaxJoints));
    for (size_t i = 0; i < joints->size(); ++i) {
        std::string where = "layout joint " + std::to_string(i);
        const json::Value& jv = (*joints)[i];
        if (!jv.is_object()) return Status::invalid_argument(where + " must be an object");
        const json::Object& jo = jv.as_object();
        SB_RETURN_IF_ERROR(
            json::only_keys(jo, {"name", "parent", "offset", "channels", "end_site"}, where));
        Joint joint;
        SB_ASSIGN_OR_RETURN(joint.name, json::get_string(jo, "name", 256));
        SB_RETURN_IF_ERROR(check_joint_name(joint.name).with_prefix(where));
        SB_ASSIGN_OR_RETURN(int64_t parent, json::get_int(jo, "parent", -1, kMaxJoints));
        joint.parent = static_cast<int>(parent);
        SB_ASSIGN_OR_RETURN(joint.offset, vec_from_json(jo, "offset", where));
        SB_ASSIGN_OR_RETURN(const json::Array* channels, json::get_array(jo, "channels", 6));
        for (const json::Value& c : *channels) {
            if (!c.is_string())
                return Status::invalid_argument(where + ": channels must be strings");
            auto channel = channel_from_name(c.as_string());
            if (!channel.ok()) return channel.status().with_prefix(where);
            joint.channels.push_back(*channel);
        }
        if (jo.find("end_site") != jo.end()) {
            SB_ASSIGN_OR_RETURN(joint.end_site, vec_from_json(jo, "end_site", where));
        }
        layout.skeleton.joints.push_back(std::move(joint));
    }
    Status valid = layout.skeleton.validate();
    if (!valid.ok()) return valid.with_prefix("layout");

    SB_ASSIGN_OR_RETURN(const json::Array* contacts, json::get_array(o, "contact_joints", 64));
    for (const json::Value& c : *contacts) {
        if (!c.is_string())
            return Status::invalid_argument("layout contact_joints must be strings");
        if (layout.skeleton.find(c.as_string()) < 0) {
            return Status::invalid_argument("layout contact joint '" + c.as_string() +
                                            "' is not a joint of the skeleton");
        }
        layout.contact_joints.push_back(c.as_string());
    }
    SB_ASSIGN_OR_RETURN(layout.contact_speed, json::get_double(o, "contact_speed"));
    SB_ASSIGN_OR_RETURN(layout.contact_height, json::get_double(o, "contact_height"));
    if (!(layout.contact_speed > 0) || !(layout.contact_height > 0) ||
        !std::isfinite(layout.contact_speed) || !std::isfinite(layout.contact_height)) {
        return Status::invalid_argument("layout contact thresholds must be positive");
    }
    SB_ASSIGN_OR_RETURN(layout.features, ranges_from_json(o, "features"));
    SB_ASSIGN_OR_RETURN(layout.condition, ranges_from_json(o, "condition"));
    // The ranges follow from the skeleton and contacts; anything else is a corrupt layout.
    std::vector<ChannelRange> features, condition;
    make_ranges(layout.skeleton.size(), static_cast<int>(layout.contact_joints.size()), features,
                condition);
    if (features != layout.features || condition != layout.condition) {
        return Status::invalid_argument(
            "layout channel ranges do not match its skeleton and contact joints (corrupt or from "
            "another version)");
    }
    SB_ASSIGN_OR_RETURN(int64_t f, json::get_int(o, "feature_dim", 0, 1 << 20));
    SB_ASSIGN_OR_RETURN(int64_t c, json::get_int(o, "condition_dim", 0, 1 << 20));
    if (f != layout.feature_dim() || c != layout.condition_dim()) {
        return Status::invalid_argument("layout feature_dim/condition_dim (" + std::to_string(f) +
                                        "/" + std::to_string(c) + ") do not match its ranges (" +
                                        std::to_string(layout.feature_dim()) + "/" +
                                        std::to_string(layout.condition_dim()) + ")");
    }
    return layout;
}

std::string describe_skeleton_difference(const Skeleton& a, const Skeleton& b,
                                         const std::string& in_a, const std::string& in_b) {
    std::string topology = topology_difference(a, b, in_a, in_b);
    if (!topology.empty()) return topology;
    for (size_t i = 1; i < a.joints.size(); ++i) {
        const Vec3& oa = a.joints[i].offset;
        const Vec3& ob = b.joints[i].offset;
        double la = norm(oa), lb = norm(ob);
        const std::string& name = a.joints[i].name;
        if (std::max(la, lb) < kShortBone) continue;
        if (std::min(la, lb) < kShortBone) {
            if (norm(oa - ob) < kShortBone) continue;
            return "joint '" + name + "' has offset length " + format_double(la) + " m in " + in_a +
                   " and " + format_double(lb) + " m in " + in_b + " (a different rig?)";
        }
        if (std::max(la, lb) / std::min(la, lb) > kBoneLengthRatio) {
            return "joint '" + name + "' has bone length " + format_double(la) + " m in " + in_a +
                   " and " + format_double(lb) + " m in " + in_b + " (more than a factor " +
                   format_double(kBoneLengthRatio) + " apart: a different rig or unit?)";
        }
        double angle = degrees(std::acos(std::clamp(dot(oa, ob) / (la * lb), -1.0, 1.0)));
        if (angle > kBoneDirectionDegrees) {
            return "joint '" + name + "' rest direction differs by " +
                   format_double(angle, "%.0f") + " degrees between " + in_a + " and " + in_b +
                   " (another rest pose, e.g. T-pose vs A-pose?)";
        }
    }
    return "";
}

std::string describe_difference(const FeatureLayout& a, const FeatureLayout& b,
                                const std::string& in_a, const std::string& in_b) {
    if (a.version != b.version) {
        return "layout version " + std::to_string(a.version) + " in " + in_a + " and " +
               std::to_string(b.version) + " in " + in_b;
    }
    if (std::fabs(a.fps - b.fps) > 1e-9 * a.fps) {
        return "features at " + format_double(a.fps, "%g") + " fps in " + in_a + " and " +
               format_double(b.fps, "%g") + " fps in " + in_b;
    }
    std::string skeleton = describe_skeleton_difference(a.skeleton, b.skeleton, in_a, in_b);
    if (!skeleton.empty()) return "skeleton: " + skeleton;
    bool same_contacts = a.contact_joints.size() == b.contact_joints.size();
    for (size_t k = 0; same_contacts && k < a.contact_joints.size(); ++k) {
        same_contacts = same_joint_name(a.contact_joints[k], b.contact_joints[k]);
    }
    if (!same_contacts) {
        auto list = [](const std::vector<std::string>& names) {
            std::string out;
            for (const std::string& n : names) out += (out.empty() ? "'" : ", '") + n + "'";
            return out.empty() ? std::string("none") : out;
        };
        return "contact joints are " + list(a.contact_joints) + " in " + in_a + " and " +
               list(b.contact_joints) + " in " + in_b;
    }
    if (a.contact_speed != b.contact_speed || a.contact_height != b.contact_height) {
        return "contact thresholds differ (" + in_a + ": " + format_double(a.contact_speed) +
               " m/s, " + format_double(a.contact_height) + " m; " + in_b + ": " +
               format_double(b.contact_speed) + " m/s, " + format_double(b.contact_height) + " m)";
    }
    if (a.features != b.features || a.condition != b.condition) {
        return "feature channels differ (F = " + std::to_string(a.feature_dim()) +
               ", C = " + std::to_string(a.condition_dim()) + " in " + in_a +
               "; F = " + std::to_string(b.feature_dim()) +
               ", C = " + std::to_string(b.condition_dim()) + " in " + in_b + ")";
    }
    return "";
}

// ---- making a layout -----------------------------------------------------------------------

Status FeatureOptions::validate() const {
    if (!(fps > 0 && fps <= 2000))
        return Status::invalid_argument("features: fps must be in (0, 2000]");
    if (!(contact_speed > 0) || !std::isfinite(contact_speed)) {
        return Status::invalid_argument("features: contact speed must be positive (m/s)");
    }
    if (!(contact_height > 0) || !std::isfinite(contact_height)) {
        return Status::invalid_argument("features: contact height must be positive (m)");
    }
    return {};
}

Result<std::vector<int>> find_contact_joints(const Skeleton& skeleton) {
    int foot[2] = {-1, -1}, toe[2] = {-1, -1};
    auto descends_from = [&](int joint, int ancestor) {
        for (int a = skeleton.joints[static_cast<size_t>(joint)].parent; a >= 0;
             a = skeleton.joints[static_cast<size_t>(a)].parent) {
            if (a == ancestor) return true;
        }
        return false;
    };
    for (int i = 0; i < skeleton.size(); ++i) {
        NameClass c = classify(skeleton.joints[static_cast<size_t>(i)].name);
        if (c.side == Side::kNone || c.part == Part::kNone) continue;
        int s = c.side == Side::kLeft ? 0 : 1;
        int* slot = c.part == Part::kFoot ? &foot[s] : &toe[s];
        if (*slot < 0) {
            *slot = i;
        } else if (c.part == Part::kFoot && toe[s] < 0 && descends_from(i, foot[s])) {
            // A second foot joint below the first is its ball (SMPL: left_ankle -> left_foot).
            toe[s] = i;
        }
    }
    if ((foot[0] < 0 && toe[0] < 0) || (foot[1] < 0 && toe[1] < 0)) {
        std::string names;
        for (const Joint& j : skeleton.joints) {
            if (names.size() > 300) {
                names += ", ...";
                break;
            }
            names += (names.empty() ? "" : ", ") + j.name;
        }
        const char* missing = (foot[0] < 0 && toe[0] < 0) ? "left" : "right";
        return Status::invalid_argument(
            std::string("no ") + missing +
            " foot joint found by name (looked for left/right + foot, ankle or toe, e.g. LeftFoot, "
            "l_ankle, lToe, mixamorig:RightToeBase); joints: " +
            names + " (name the contact joints explicitly in the feature options)");
    }
    std::vector<int> out;
    for (int s = 0; s < 2; ++s) {
        if (foot[s] >= 0) out.push_back(foot[s]);
        if (toe[s] >= 0) out.push_back(toe[s]);
    }
    return out;
}

Result<FeatureLayout> make_layout(const Skeleton& skeleton, const FeatureOptions& options) {
    SB_RETURN_IF_ERROR(options.validate());
    SB_RETURN_IF_ERROR(skeleton.validate());
    FeatureLayout layout;
    layout.fps = options.fps;
    layout.skeleton = skeleton;
    layout.skeleton.static_roots.clear();
    // The names the model will publish (joint_names.h): each checked, none twice.
    std::map<std::string, std::string> published;  // published name -> the file's
    for (Joint& joint : layout.skeleton.joints) {
        std::string name = published_joint_name(joint.name);
        SB_RETURN_IF_ERROR(check_joint_name(name));
        auto [other, added] = published.emplace(name, joint.name);
        if (!added) {
            return Status::invalid_argument("joints '" + other->second + "' and '" + joint.name +
                                            "' would both be published as '" + name +
                                            "' (rename one of them in every training file)");
        }
        joint.name = std::move(name);
    }
    layout.contact_speed = options.contact_speed;
    layout.contact_height = options.contact_height;
    if (options.contact_joints.empty()) {
        SB_ASSIGN_OR_RETURN(std::vector<int> contacts, find_contact_joints(skeleton));
        for (int c : contacts)
            layout.contact_joints.push_back(layout.skeleton.joints[static_cast<size_t>(c)].name);
    } else {
        for (const std::string& name : options.contact_joints) {
            const int found = layout.skeleton.find(published_joint_name(name));
            if (found < 0) {
                return Status::invalid_argument("contact joint '" + name +
                                                "' is not in the skeleton");
            }
            layout.contact_joints.push_back(
                layout.skeleton.joints[static_cast<size_t>(found)].name);
        }
    }
    make_ranges(skeleton.size(), static_cast<int>(layout.contact_joints.size()), layout.features,
                layout.condition);
    return layout;
}

// ---- encode / decode -----------------------------------------------------------------------

Result<EncodedMotion> encode_motion(const FeatureLayout& layout, const Motion& motion) {
    SB_RETURN_IF_ERROR(motion.validate());
    std::string topology =
        topology_difference(layout.skeleton, motion.skeleton, "the layout", "the motion");
    if (!topology.empty()) {
        return Status::invalid_argument(
            "the motion's skeleton differs from the feature layout's: " + topology);
    }
    if (std::fabs(motion.fps - layout.fps) > 1e-6 * layout.fps) {
        return Status::invalid_argument(
            "motion is at " + format_double(motion.fps, "%g") + " fps but the features are at " +
            format_double(layout.fps, "%g") + " fps (resample it first)");
    }
    const size_t t_count = static_cast<size_t>(motion.frames());
    const size_t j_count = static_cast<size_t>(motion.joints());
    const size_t f_dim = static_cast<size_t>(layout.feature_dim());
    const size_t c_dim = static_cast<size_t>(layout.condition_dim());
    EncodedMotion out;
    out.frames = motion.frames();
    out.features.assign(t_count * f_dim, 0.0f);
    out.condition.assign(t_count * c_dim, 0.0f);
    if (t_count == 0) return out;

    std::vector<double> heading(t_count);
    for (size_t t = 0; t < t_count; ++t) {
        HeadingSplit split = split_heading(motion.local_rotation[t * j_count]);
        heading[t] = split.heading;
        float* x = &out.features[t * f_dim];
        x[0] = static_cast<float>(motion.root_position[t].y);
        Rot6 tilt = rot6_from_quat(split.tilt);
        for (size_t i = 0; i < 6; ++i) x[1 + i] = static_cast<float>(tilt[i]);
        for (size_t j = 1; j < j_count; ++j) {
            Rot6 r = rot6_from_quat(motion.local_rotation[t * j_count + j]);
            for (size_t i = 0; i < 6; ++i) x[7 + 6 * (j - 1) + i] = static_cast<float>(r[i]);
        }
    }
    // Condition: planar velocity in the heading frame, yaw rate; per second.
    for (size_t t = 0; t + 1 < t_count; ++t) {
        Vec3 step = motion.root_position[t + 1] - motion.root_position[t];
        step.y = 0;
        Vec3 local = rotate(quat_from_heading(-heading[t]), step) * motion.fps;
        float* c = &out.condition[t * c_dim];
        c[0] = static_cast<float>(local.x);
        c[1] = static_cast<float>(local.z);
        c[2] = static_cast<float>(wrap_angle(heading[t + 1] - heading[t]) * motion.fps);
    }
    if (t_count > 1) {
        std::copy_n(&out.condition[(t_count - 2) * c_dim], c_dim,
                    &out.condition[(t_count - 1) * c_dim]);
    }
    // Contacts: slow and near the joint's lowest height in this motion.
    std::vector<int> contacts = layout.contact_indices();
    if (!contacts.empty()) {
        std::vector<Vec3> p = joint_positions(motion, contacts);
        size_t k_count = contacts.size();
        size_t first_contact = f_dim - k_count;
        for (size_t k = 0; k < k_count; ++k) {
            double floor = 1e300;
            for (size_t t = 0; t < t_count; ++t) floor = std::min(floor, p[t * k_count + k].y);
            for (size_t t = 0; t < t_count; ++t) {
                size_t a = t == 0 ? 0 : t - 1;
                size_t b = std::min(t + 1, t_count - 1);
                double speed = b > a ? norm(p[b * k_count + k] - p[a * k_count + k]) * motion.fps /
                                           static_cast<double>(b - a)
                                     : 0.0;
                bool contact = speed < layout.contact_speed &&
                               p[t * k_count + k].y - floor < layout.contact_height;
                out.features[t * f_dim + first_contact + k] = contact ? 1.0f : 0.0f;
            }
        }
    }
    out.start = {motion.root_position[0].x, motion.root_position[0].z, heading[0]};
    return out;
}

Result<Motion> decode_motion(const FeatureLayout& layout, const EncodedMotion& encoded,
                             const Skeleton& skeleton) {
    std::string topology =
        topology_difference(layout.skeleton, skeleton, "the layout", "the skeleton");
    if (!topology.empty()) {
        return Status::invalid_argument("decode: the skeleton differs from the feature layout's: " +
                                        topology);
    }
    const size_t t_count = static_cast<size_t>(std::max(encoded.frames, 0));
    const size_t j_count = static_cast<size_t>(skeleton.size());
    const size_t f_dim = static_cast<size_t>(layout.feature_dim());
    const size_t c_dim = static_cast<size_t>(layout.condition_dim());
    if (encoded.features.size() != t_count * f_dim || encoded.condition.size() != t_count * c_dim) {
        return Status::invalid_argument("decode: " + std::to_string(encoded.features.size()) +
                                        " feature and " + std::to_string(encoded.condition.size()) +
                                        " condition values for " + std::to_string(t_count) +
                                        " frames (expected " + std::to_string(t_count * f_dim) +
                                        " and " + std::to_string(t_count * c_dim) + ")");
    }
    for (float v : encoded.features) {
        if (!std::isfinite(v))
            return Status::invalid_argument("decode: a feature value is not finite");
    }
    for (float v : encoded.condition) {
        if (!std::isfinite(v))
            return Status::invalid_argument("decode: a condition value is not finite");
    }
    Motion motion;
    motion.skeleton = skeleton;
    motion.fps = layout.fps;
    motion.root_position.reserve(t_count);
    motion.local_rotation.reserve(t_count * j_count);
    double x = encoded.start.x, z = encoded.start.z, heading = encoded.start.heading;
    auto six_at = [](const float* p) { return Rot6{p[0], p[1], p[2], p[3], p[4], p[5]}; };
    for (size_t t = 0; t < t_count; ++t) {
        const float* f = &encoded.features[t * f_dim];
        motion.root_position.push_back({x, static_cast<double>(f[0]), z});
        motion.local_rotation.push_back(
            normalized(quat_from_heading(heading) * quat_from_rot6(six_at(f + 1))));
        for (size_t j = 1; j < j_count; ++j) {
            motion.local_rotation.push_back(quat_from_rot6(six_at(f + 7 + 6 * (j - 1))));
        }
        const float* c = &encoded.condition[t * c_dim];
        Vec3 step = rotate(quat_from_heading(heading), Vec3{c[0], 0, c[1]}) / layout.fps;
        x += step.x;
        z += step.z;
        heading = wrap_angle(heading + c[2] / layout.fps);
    }
    make_sign_continuous(motion);
    return motion;
}

Result<Motion> decode_motion(const FeatureLayout& layout, const EncodedMotion& encoded) {
    return decode_motion(layout, encoded, layout.skeleton);
}

}  // namespace sb::motion

// The defaults that `site_trainer train --help`, `site_trainer pretrain --help` and
// docs/training.md state, held to the code's: each option's starting value (what
// cli::Command::declared records when the flag is added) and, for an adapter, the values
// resolve_train_defaults gives when a flag is not on the command line. A default changed in the
// code, or a new row in a table, fails here until the text says the same.
#include <catch2/catch.hpp>
#include <charconv>
#include <cmath>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "common/model/config.h"
#include "common/util/cli.h"
#include "common/util/fs.h"
#include "common/util/transfer_limits.h"
#include "site_trainer/pretrain_command.h"
#include "site_trainer/train_command.h"

using namespace sb;

namespace {

// Some options start at a value that means something else; the texts write that meaning.
// {flag, starting value in the code, how help and docs write it}.
struct Sentinel {
    std::string_view flag;
    std::string_view code;
    std::string_view text;
};
constexpr Sentinel kSentinels[] = {
    {"--styles", "", "all"},              // pretrain: no list given is every style of ROOT
    {"--dropout", "-1", "the preset's"},  // pretrain: negative is the preset's dropout
};

bool parse_number(std::string_view text, double& value) {
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
    return error == std::errc() && end == text.data() + text.size();
}

// Whether a default as a text writes it ("4e-4", "small", "off") is the code's value as
// cli::Command or the test renders it ("0.0004", "small", "off"): numbers by value.
bool same_value(std::string_view flag, std::string_view written, std::string_view code) {
    for (const Sentinel& s : kSentinels) {
        if (s.flag == flag && s.code == code) return written == s.text;
    }
    double a = 0, b = 0;
    if (parse_number(written, a) && parse_number(code, b)) {
        return a == b || std::abs(a - b) <= 1e-12 * std::max(std::abs(a), std::abs(b));
    }
    return written == code;
}

// A number as cli::Command records it: the shortest text that reads back the same.
std::string number_text(double value) { return transfer_limits::RealRange::format(value); }

// The word after `marker` in `text`, up to a space or one of ";),:" (a colon right after the
// marker is skipped: "(default: all)"); empty when `marker` is absent.
std::string word_after(std::string_view text, std::string_view marker) {
    const size_t at = text.find(marker);
    if (at == std::string_view::npos) return {};
    size_t begin = at + marker.size();
    if (begin < text.size() && text[begin] == ':') ++begin;
    while (begin < text.size() && text[begin] == ' ') ++begin;
    // "the preset's" is the one default of more than one word.
    if (text.substr(begin).starts_with("the preset's")) return "the preset's";
    size_t end = begin;
    while (end < text.size() && std::string_view(" ;),:").find(text[end]) == std::string::npos) {
        ++end;
    }
    return std::string(text.substr(begin, end - begin));
}

std::map<std::string, std::string> starting_values(const cli::Command& command) {
    std::map<std::string, std::string> out;
    for (const auto& option : command.declared()) out[option.flag] = option.initial;
    return out;
}

// Every "(default X" in the help texts of `command` against the option's starting value;
// returns how many were checked.
int check_help_defaults(const cli::Command& command) {
    int checked = 0;
    for (const auto& option : command.declared()) {
        const std::string written = word_after(option.help, "(default");
        if (written.empty()) continue;
        INFO(option.flag << ": help says \"" << option.help << "\", the code starts at '"
                         << option.initial << "'");
        CHECK(same_value(option.flag, written, option.initial));
        ++checked;
    }
    return checked;
}

// The rows of the table whose header's first cell is `first_cell`: flag -> default cell.
std::map<std::string, std::string> table(const std::string& text, std::string_view first_cell) {
    std::map<std::string, std::string> rows;
    std::istringstream lines(text);
    bool inside = false;
    const std::string header = "| " + std::string(first_cell) + " | default |";
    for (std::string line; std::getline(lines, line);) {
        if (line.starts_with(header)) {
            inside = true;
            continue;
        }
        if (!inside || line.starts_with("|---")) continue;
        if (!line.starts_with("| `--")) break;
        const size_t flag_end = line.find("` | ");
        REQUIRE(flag_end != std::string::npos);
        const size_t cell_end = line.find(" | ", flag_end + 4);
        REQUIRE(cell_end != std::string::npos);
        rows[line.substr(3, flag_end - 3)] = line.substr(flag_end + 4, cell_end - flag_end - 4);
    }
    return rows;
}

std::string training_md() {
    auto text = util::read_file(std::string(SB_SOURCE_DIR) + "/docs/training.md", 1 << 20);
    REQUIRE(text.ok());
    return *text;
}

// A cell's first word: "0.1 (the preset's)" -> "0.1", "off" -> "off".
std::string first_word(std::string_view cell) {
    if (cell.starts_with("0.1 (the preset's)")) return "0.1";
    return std::string(cell.substr(0, cell.find(' ')));
}

// `site_trainer train` parsed from `args` and resolved as the command does before it validates.
site::TrainOptions resolved_train(std::vector<std::string> args) {
    site::TrainOptions options;
    bool json = false;
    cli::Command command = site::train_command_line(options, json);
    for (std::string word : {"--data", "d", "--style", "s", "--out", "o"}) args.push_back(word);
    REQUIRE(command.parse(args).ok());
    site::resolve_train_defaults(command, options);
    return options;
}

// What an adapter run resolves each documented flag to, as text.
const std::map<std::string, std::function<std::string(const site::TrainOptions&)>> kAdapterValues =
    {
        {"--adapter", [](const site::TrainOptions& o) { return o.adapter; }},
        {"--steps", [](const site::TrainOptions& o) { return std::to_string(o.steps); }},
        {"--lr", [](const site::TrainOptions& o) { return number_text(o.trainer.lr); }},
        {"--batch", [](const site::TrainOptions& o) { return std::to_string(o.trainer.batch); }},
        {"--dp-clip", [](const site::TrainOptions& o) { return number_text(o.dp_clip); }},
        {"--dp-noise-draws",
         [](const site::TrainOptions& o) { return std::to_string(o.dp_noise_draws); }},
        {"--dp-unit-clips",
         [](const site::TrainOptions& o) { return std::to_string(o.dp_unit_clips); }},
        {"--dp-choice-noise",
         [](const site::TrainOptions& o) { return number_text(o.dp_choice_noise); }},
};

}  // namespace

TEST_CASE("defaults: every default that train's and pretrain's help states is the code's",
          "[site][docs]") {
    site::TrainOptions train;
    bool json = false;
    const cli::Command train_command = site::train_command_line(train, json);
    CHECK(check_help_defaults(train_command) >= 15);
    site::PretrainArgs pretrain;
    const cli::Command pretrain_command = site::pretrain_command_line(pretrain);
    CHECK(check_help_defaults(pretrain_command) >= 14);

    // An adapter's own defaults, as the help writes them: "with --base V" and
    // "with --base and DP V".
    const site::TrainOptions plain = resolved_train({"--base", "b"});
    const site::TrainOptions dp = resolved_train({"--base", "b", "--dp-epsilon", "10"});
    int adapter_checked = 0;
    for (const auto& option : train_command.declared()) {
        INFO(option.flag << ": " << option.help);
        const std::string with_base = word_after(option.help, "with --base ");
        const std::string with_dp = word_after(option.help, "with --base and DP ");
        if (with_base.empty() && with_dp.empty()) continue;
        REQUIRE(kAdapterValues.count(option.flag) == 1);
        const auto& value = kAdapterValues.at(option.flag);
        // "with --base and DP" also contains "with --base " followed by "and".
        if (!with_base.empty() && with_base != "and") {
            CHECK(same_value(option.flag, with_base, value(plain)));
            ++adapter_checked;
        }
        if (!with_dp.empty()) {
            CHECK(same_value(option.flag, with_dp, value(dp)));
            ++adapter_checked;
        }
    }
    CHECK(adapter_checked >= 6);
}

TEST_CASE("defaults: docs/training.md's tables of train and pretrain state the code's defaults",
          "[site][docs]") {
    const std::string text = training_md();

    site::TrainOptions train;
    bool json = false;
    const auto train_values = starting_values(site::train_command_line(train, json));
    const auto train_rows = table(text, "flag");
    CHECK(train_rows.size() >= 11);
    for (const auto& [flag, cell] : train_rows) {
        INFO("train " << flag << ": the table says '" << cell << "'");
        REQUIRE(train_values.count(flag) == 1);
        CHECK(same_value(flag, first_word(cell), train_values.at(flag)));
    }

    site::PretrainArgs pretrain;
    const auto pretrain_values = starting_values(site::pretrain_command_line(pretrain));
    const auto pretrain_rows = table(text, "`pretrain` flag");
    CHECK(pretrain_rows.size() >= 9);
    for (const auto& [flag, cell] : pretrain_rows) {
        INFO("pretrain " << flag << ": the table says '" << cell << "'");
        REQUIRE(pretrain_values.count(flag) == 1);
        if (cell.ends_with("(the preset's)")) {
            // The sentinel, and the number beside it is the default preset's.
            CHECK(pretrain_values.at(flag) == "-1");
            CHECK(pretrain.options.preset == "tiny");
            const auto tiny = model::preset_config("tiny", 1, 1);
            REQUIRE(tiny.ok());
            CHECK(same_value(flag, first_word(cell), number_text(tiny->dropout)));
            continue;
        }
        CHECK(same_value(flag, first_word(cell), pretrain_values.at(flag)));
    }

    // The prose's DP-SGD defaults: "(`--dp-epsilon`, `--dp-delta` 1e-5, ..., `--dp-stats-noise`
    // 4)".
    const size_t prose = text.find("The DP-SGD options (");
    REQUIRE(prose != std::string::npos);
    const std::string_view list(text.data() + prose, text.find(')', prose) - prose);
    int prose_checked = 0;
    for (size_t at = list.find("`--"); at != std::string_view::npos;
         at = list.find("`--", at + 1)) {
        const size_t flag_end = list.find('`', at + 1);
        const std::string flag(list.substr(at + 1, flag_end - at - 1));
        const std::string written = word_after(list.substr(flag_end + 1), "");
        if (written.empty()) continue;  // a flag without a default (--dp-epsilon, --dp-noise)
        INFO("train " << flag << ": the prose says '" << written << "'");
        REQUIRE(train_values.count(flag) == 1);
        CHECK(same_value(flag, written, train_values.at(flag)));
        ++prose_checked;
    }
    CHECK(prose_checked >= 5);
}

TEST_CASE("defaults: docs/training.md's table of train --base states what an adapter run uses",
          "[site][docs]") {
    const auto rows = table(training_md(), "`train --base` flag");
    CHECK(rows.size() >= 8);
    const site::TrainOptions plain = resolved_train({"--base", "b"});
    const site::TrainOptions dp = resolved_train({"--base", "b", "--dp-epsilon", "10"});
    REQUIRE(dp.dp_requested);
    for (const auto& [flag, cell] : rows) {
        INFO("train --base " << flag << ": the table says '" << cell << "'");
        REQUIRE(kAdapterValues.count(flag) == 1);
        const auto& value = kAdapterValues.at(flag);
        // "600; with DP 100", "with DP 0.1" (a DP-only option) or "film" (both).
        const size_t dp_at = cell.find("with DP ");
        const std::string both = cell.substr(0, cell.find(';'));
        if (dp_at != 0) CHECK(same_value(flag, first_word(both), value(plain)));
        const std::string with_dp =
            dp_at == std::string::npos ? first_word(both) : first_word(cell.substr(dp_at + 8));
        CHECK(same_value(flag, with_dp, value(dp)));
    }
}

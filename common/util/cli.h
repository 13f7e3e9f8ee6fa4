#pragma once

#include <charconv>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "common/util/status.h"

// Command-line parsing shared by both executables, so every command behaves the same way:
// `--help`, `--name value` or `--name=value`, exit 0 on success, 1 on a runtime error, 2 on a
// usage error, errors on stderr as one line.
namespace sb::cli {

constexpr int kExitOk = 0;
constexpr int kExitRuntimeError = 1;
constexpr int kExitUsageError = 2;

// One command's options. Targets are written as options are parsed, so config structs keep
// their defaults for options that are not given.
class Command {
public:
    Command(std::string usage_line, std::string summary)
        : usage_line_(std::move(usage_line)), summary_(std::move(summary)) {}

    Command& add_string(std::string flag, std::string metavar, std::string help, std::string* out,
                        bool required = false);
    Command& add_flag(std::string flag, std::string help, bool* out);
    // An option that may be given several times; each value is appended to `out`.
    Command& add_string_list(std::string flag, std::string metavar, std::string help,
                             std::vector<std::string>* out);
    // An option whose value `set` parses and stores (an error from it is a usage error).
    Command& add_value(std::string flag, std::string metavar, std::string help,
                       std::function<Status(std::string_view)> set);
    Command& add_double(std::string flag, std::string metavar, std::string help, double* out,
                        double min = -std::numeric_limits<double>::infinity(),
                        double max = std::numeric_limits<double>::infinity());

    template <typename I>
    requires std::is_integral_v<I> Command& add_int(std::string flag, std::string metavar,
                                                    std::string help, I* out,
                                                    I min = std::numeric_limits<I>::min(),
                                                    I max = std::numeric_limits<I>::max()) {
        std::string name = flag;
        add_option(std::move(flag), std::move(metavar), std::move(help), false,
                   std::to_string(*out), [out, min, max, name](std::string_view text) -> Status {
                       I value{};
                       auto [ptr, ec] =
                           std::from_chars(text.data(), text.data() + text.size(), value);
                       if (ec != std::errc() || ptr != text.data() + text.size()) {
                           return Status::invalid_argument(name + ": expected an integer, got '" +
                                                           std::string(text) + "'");
                       }
                       if (value < min || value > max) {
                           return Status::invalid_argument(name + ": " + std::string(text) +
                                                           " is outside [" + std::to_string(min) +
                                                           ", " + std::to_string(max) + "]");
                       }
                       *out = value;
                       return {};
                   });
        return *this;
    }

    // Parses `args` (the words after the command name). Fails on unknown options, missing
    // values, bad numbers and missing required options. `--help` anywhere sets help_requested().
    Status parse(const std::vector<std::string>& args);
    bool help_requested() const { return help_requested_; }
    // Whether an option was given on the command line.
    bool given(std::string_view flag) const;
    std::string help() const;

    // An option as it was added: its flag, its help, and the value its target held then, which
    // is its default ("off" for a flag, a number in its shortest form, a string as is; empty for
    // add_value and a list). Tests hold the defaults that help texts and docs state to these.
    struct Declared {
        std::string flag;
        std::string help;
        std::string initial;
    };
    std::vector<Declared> declared() const;

private:
    struct Option {
        std::string flag;
        std::string metavar;  // empty for boolean flags
        std::string help;
        bool required = false;
        std::string initial;  // the target's value when the option was added
        bool given = false;
        std::function<Status(std::string_view)> set;
    };
    void add_option(std::string flag, std::string metavar, std::string help, bool required,
                    std::string initial, std::function<Status(std::string_view)> set);

    std::string usage_line_;
    std::string summary_;
    std::vector<Option> options_;
    bool help_requested_ = false;
};

// Runs one command: parse, print help if asked, `validate` (a failure is a usage error, exit 2),
// then `body` (a failure is a runtime error, exit 1). Errors go to stderr as one line
// "<program>: error: <message>". Exceptions from `body` are caught and reported the same way.
int run(std::string_view program, Command& command, const std::vector<std::string>& args,
        const std::function<Status()>& validate, const std::function<Status()>& body);

struct Subcommand {
    std::string name;     // "train", or "sites add" for a two-word command
    std::string summary;  // one line for the program's help
    std::function<int(const std::vector<std::string>& args)> run;  // gets the words after name
};

// Picks the subcommand from argv and runs it; prints the program's help for `--help` or no
// arguments (exit 0 or 2), and a usage error for an unknown subcommand.
int dispatch(std::string_view program, std::string_view about, int argc, char** argv,
             const std::vector<Subcommand>& subcommands);

}  // namespace sb::cli

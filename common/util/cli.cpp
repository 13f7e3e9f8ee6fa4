#include "common/util/cli.h"

#include <charconv>
#include <cstdio>
#include <exception>
#include <iostream>

#include "common/util/transfer_limits.h"

namespace sb::cli {

void Command::add_option(std::string flag, std::string metavar, std::string help, bool required,
                         std::string initial, std::function<Status(std::string_view)> set) {
    options_.push_back(Option{std::move(flag), std::move(metavar), std::move(help), required,
                              std::move(initial), false, std::move(set)});
}

std::vector<Command::Declared> Command::declared() const {
    std::vector<Declared> out;
    out.reserve(options_.size());
    for (const Option& o : options_) out.push_back({o.flag, o.help, o.initial});
    return out;
}

Command& Command::add_string(std::string flag, std::string metavar, std::string help,
                             std::string* out, bool required) {
    add_option(std::move(flag), std::move(metavar), std::move(help), required, *out,
               [out](std::string_view text) -> Status {
                   *out = std::string(text);
                   return {};
               });
    return *this;
}

Command& Command::add_string_list(std::string flag, std::string metavar, std::string help,
                                  std::vector<std::string>* out) {
    add_option(std::move(flag), std::move(metavar), std::move(help) + " (repeatable)", false, "",
               [out](std::string_view text) -> Status {
                   out->emplace_back(text);
                   return {};
               });
    return *this;
}

Command& Command::add_value(std::string flag, std::string metavar, std::string help,
                            std::function<Status(std::string_view)> set) {
    add_option(std::move(flag), std::move(metavar), std::move(help), false, "", std::move(set));
    return *this;
}

Command& Command::add_flag(std::string flag, std::string help, bool* out) {
    add_option(std::move(flag), "", std::move(help), false, *out ? "on" : "off",
               [out](std::string_view) -> Status {
                   *out = true;
                   return {};
               });
    return *this;
}

Command& Command::add_double(std::string flag, std::string metavar, std::string help, double* out,
                             double min, double max) {
    std::string name = flag;
    add_option(std::move(flag), std::move(metavar), std::move(help), false,
               transfer_limits::RealRange::format(*out),
               [out, min, max, name](std::string_view text) -> Status {
                   double value = 0;
                   auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
                   if (ec != std::errc() || ptr != text.data() + text.size()) {
                       return Status::invalid_argument(name + ": expected a number, got '" +
                                                       std::string(text) + "'");
                   }
                   if (!(value >= min && value <= max)) {
                       return Status::invalid_argument(name + ": " + std::string(text) +
                                                       " is outside [" + std::to_string(min) +
                                                       ", " + std::to_string(max) + "]");
                   }
                   *out = value;
                   return {};
               });
    return *this;
}

Status Command::parse(const std::vector<std::string>& args) {
    for (const std::string& a : args) {
        if (a == "--help" || a == "-h") {
            help_requested_ = true;
            return {};
        }
    }
    for (size_t i = 0; i < args.size(); ++i) {
        std::string_view word = args[i];
        if (word.substr(0, 2) != "--") {
            return Status::invalid_argument("unexpected argument '" + std::string(word) +
                                            "' (options start with --; see --help)");
        }
        std::string_view name = word;
        std::string_view inline_value;
        bool has_inline = false;
        if (auto eq = word.find('='); eq != std::string_view::npos) {
            name = word.substr(0, eq);
            inline_value = word.substr(eq + 1);
            has_inline = true;
        }
        Option* option = nullptr;
        for (Option& o : options_) {
            if (o.flag == name) option = &o;
        }
        if (option == nullptr) {
            return Status::invalid_argument("unknown option '" + std::string(name) +
                                            "' (see --help)");
        }
        std::string_view value;
        if (option->metavar.empty()) {
            if (has_inline) {
                return Status::invalid_argument(std::string(name) + " takes no value");
            }
        } else if (has_inline) {
            value = inline_value;
        } else {
            if (i + 1 >= args.size()) {
                return Status::invalid_argument(std::string(name) + " needs a value " +
                                                option->metavar);
            }
            value = args[++i];
        }
        SB_RETURN_IF_ERROR(option->set(value));
        option->given = true;
    }
    for (const Option& o : options_) {
        if (o.required && !o.given) {
            return Status::invalid_argument("missing required option " + o.flag + " " + o.metavar);
        }
    }
    return {};
}

bool Command::given(std::string_view flag) const {
    for (const Option& o : options_) {
        if (o.flag == flag) return o.given;
    }
    return false;
}

std::string Command::help() const {
    std::string out = "usage: " + usage_line_ + "\n\n" + summary_ + "\n";
    if (!options_.empty()) out += "\noptions:\n";
    for (const Option& o : options_) {
        std::string left = "  " + o.flag + (o.metavar.empty() ? "" : " " + o.metavar);
        if (left.size() < 28)
            left.resize(28, ' ');
        else
            left += "  ";
        out += left + o.help + (o.required ? " (required)" : "") + "\n";
    }
    out += "  --help                    show this help\n";
    return out;
}

int run(std::string_view program, Command& command, const std::vector<std::string>& args,
        const std::function<Status()>& validate, const std::function<Status()>& body) {
    Status parsed = command.parse(args);
    if (!parsed.ok()) {
        std::cerr << program << ": error: " << parsed.message() << "\n";
        return kExitUsageError;
    }
    if (command.help_requested()) {
        std::cout << command.help();
        return kExitOk;
    }
    if (validate) {
        Status valid = validate();
        if (!valid.ok()) {
            std::cerr << program << ": error: " << valid.message() << "\n";
            return kExitUsageError;
        }
    }
    try {
        Status done = body();
        if (!done.ok()) {
            std::cerr << program << ": error: " << done.message() << "\n";
            return kExitRuntimeError;
        }
    } catch (const std::exception& e) {
        std::cerr << program << ": error: " << e.what() << "\n";
        return kExitRuntimeError;
    }
    return kExitOk;
}

int dispatch(std::string_view program, std::string_view about, int argc, char** argv,
             const std::vector<Subcommand>& subcommands) {
    std::vector<std::string> words(argv + 1, argv + argc);
    auto print_help = [&](std::ostream& os) {
        os << "usage: " << program << " <command> [options]\n\n" << about << "\n\ncommands:\n";
        for (const Subcommand& s : subcommands) {
            std::string left = "  " + s.name;
            if (left.size() < 20)
                left.resize(20, ' ');
            else
                left += "  ";
            os << left << s.summary << "\n";
        }
        os << "\nRun '" << program << " <command> --help' for a command's options.\n";
    };
    if (words.empty()) {
        print_help(std::cerr);
        return kExitUsageError;
    }
    if (words[0] == "--help" || words[0] == "-h" || words[0] == "help") {
        print_help(std::cout);
        return kExitOk;
    }
    // Longest match first, so "sites add" wins over a hypothetical "sites".
    const Subcommand* best = nullptr;
    size_t best_words = 0;
    for (const Subcommand& s : subcommands) {
        std::vector<std::string> parts;
        size_t start = 0;
        while (start <= s.name.size()) {
            size_t space = s.name.find(' ', start);
            if (space == std::string::npos) space = s.name.size();
            parts.push_back(s.name.substr(start, space - start));
            start = space + 1;
        }
        if (parts.size() > words.size()) continue;
        bool match = true;
        for (size_t i = 0; i < parts.size(); ++i) match = match && parts[i] == words[i];
        if (match && parts.size() > best_words) {
            best = &s;
            best_words = parts.size();
        }
    }
    if (best == nullptr) {
        std::cerr << program << ": error: unknown command '" << words[0] << "' (see " << program
                  << " --help)\n";
        return kExitUsageError;
    }
    std::vector<std::string> rest(words.begin() + static_cast<std::ptrdiff_t>(best_words),
                                  words.end());
    return best->run(rest);
}

}  // namespace sb::cli

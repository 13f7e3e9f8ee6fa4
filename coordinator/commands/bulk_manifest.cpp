#include "coordinator/commands/bulk_manifest.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <map>
#include <optional>

#include "common/diffusion/transfer.h"
#include "common/util/fs.h"
#include "coordinator/store/model_store.h"

namespace sb::coord {
namespace fs = std::filesystem;
namespace {

constexpr uint64_t kMaxManifestBytes = uint64_t{256} << 20;
constexpr size_t kMaxOutputNameBytes = 200;
constexpr std::string_view kColumnsHelp = "input,from,to[,method][,output]";

enum Column { kInput, kFrom, kTo, kMethod, kOutput, kColumnCount };
constexpr std::array<std::string_view, kColumnCount> kColumnNames = {"input", "from", "to",
                                                                     "method", "output"};

bool is_blank(char c) { return c == ' ' || c == '\t'; }

std::string_view trim(std::string_view text) {
    while (!text.empty() && is_blank(text.front())) text.remove_prefix(1);
    while (!text.empty() && is_blank(text.back())) text.remove_suffix(1);
    return text;
}

std::string lower(std::string_view text) {
    std::string out(text);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return out;
}

// One CSV line into its fields (RFC 4180 quoting, blanks around fields dropped).
Result<std::vector<std::string>> split_fields(std::string_view line) {
    std::vector<std::string> fields;
    size_t i = 0;
    while (true) {
        while (i < line.size() && is_blank(line[i])) ++i;
        std::string field;
        if (i < line.size() && line[i] == '"') {
            ++i;
            bool closed = false;
            while (i < line.size()) {
                if (line[i] == '"') {
                    if (i + 1 < line.size() && line[i + 1] == '"') {
                        field += '"';
                        i += 2;
                        continue;
                    }
                    closed = true;
                    ++i;
                    break;
                }
                field += line[i++];
            }
            if (!closed) {
                return Status::invalid_argument(
                    "field " + std::to_string(fields.size() + 1) +
                    ": a quoted field has no closing quote (a field cannot span lines)");
            }
            while (i < line.size() && is_blank(line[i])) ++i;
            if (i < line.size() && line[i] != ',') {
                return Status::invalid_argument(
                    "field " + std::to_string(fields.size() + 1) + ": '" + std::string(1, line[i]) +
                    "' after a closing quote (write \"\" for a quote inside a quoted field)");
            }
        } else {
            const size_t end = std::min(line.find(',', i), line.size());
            const std::string_view raw = trim(line.substr(i, end - i));
            if (raw.find('"') != std::string_view::npos) {
                return Status::invalid_argument(
                    "field " + std::to_string(fields.size() + 1) +
                    ": a quote inside an unquoted field (quote the whole field and write \"\" "
                    "for the quote)");
            }
            field = std::string(raw);
            i = end;
        }
        fields.push_back(std::move(field));
        if (i >= line.size()) return fields;
        ++i;  // the comma; a comma at the end of the line gives an empty last field
    }
}

Status check_output_name(const std::string& name) {
    if (name.size() > kMaxOutputNameBytes) {
        return Status::invalid_argument("output name is " + std::to_string(name.size()) +
                                        " bytes; at most " + std::to_string(kMaxOutputNameBytes));
    }
    if (name.find('/') != std::string::npos || name.find('\\') != std::string::npos ||
        name.front() == '.') {
        return Status::invalid_argument("output '" + name +
                                        "' must be a plain file name in --out (no directories, "
                                        "not starting with '.')");
    }
    if (name.size() <= 4 || lower(name.substr(name.size() - 4)) != ".bvh") {
        return Status::invalid_argument("output '" + name + "' must end in .bvh");
    }
    if (std::any_of(name.begin(), name.end(),
                    [](unsigned char c) { return c < 0x20 || c == 0x7f; })) {
        return Status::invalid_argument("output name has a control character");
    }
    return {};
}

// The header's columns: position of each known column, or nullopt when it is absent.
using ColumnPositions = std::array<std::optional<size_t>, kColumnCount>;

Status parse_header(const std::vector<std::string>& fields, ColumnPositions* positions) {
    for (size_t i = 0; i < fields.size(); ++i) {
        const std::string name = lower(fields[i]);
        const auto known = std::find(kColumnNames.begin(), kColumnNames.end(), name);
        if (known == kColumnNames.end()) {
            return Status::invalid_argument("header: unknown column '" + fields[i] +
                                            "' (columns: " + std::string(kColumnsHelp) +
                                            "; the first line that is not blank or '#' is the "
                                            "header)");
        }
        auto& slot = (*positions)[static_cast<size_t>(known - kColumnNames.begin())];
        if (slot) return Status::invalid_argument("header: column '" + name + "' appears twice");
        slot = i;
    }
    for (Column required : {kInput, kFrom, kTo}) {
        if (!(*positions)[required]) {
            return Status::invalid_argument("header: no '" + std::string(kColumnNames[required]) +
                                            "' column (columns: " + std::string(kColumnsHelp) +
                                            ")");
        }
    }
    return {};
}

std::string header_text(const std::vector<std::string>& header) {
    std::string out;
    for (const auto& name : header) {
        if (!out.empty()) out += ',';
        out += lower(name);
    }
    return out;
}

Result<ManifestRow> parse_row(const std::vector<std::string>& fields,
                              const std::vector<std::string>& header,
                              const ColumnPositions& positions, const fs::path& base_dir) {
    if (fields.size() != header.size()) {
        return Status::invalid_argument("expected " + std::to_string(header.size()) + " fields (" +
                                        header_text(header) + "), found " +
                                        std::to_string(fields.size()));
    }
    auto field = [&](Column column) -> const std::string& {
        static const std::string kAbsent;
        return positions[column] ? fields[*positions[column]] : kAbsent;
    };
    ManifestRow row;
    row.input_text = field(kInput);
    if (row.input_text.empty()) return Status::invalid_argument("empty input");
    const fs::path input(row.input_text);
    row.input = input.is_absolute() ? input : base_dir / input;
    row.from_style = field(kFrom);
    row.to_style = field(kTo);
    SB_RETURN_IF_ERROR(check_style_name(row.from_style).with_prefix("from"));
    SB_RETURN_IF_ERROR(check_style_name(row.to_style).with_prefix("to"));
    row.method = field(kMethod);
    if (!row.method.empty()) {
        SB_RETURN_IF_ERROR(diffusion::parse_transfer_method(row.method).status());
    }
    row.output = field(kOutput);
    if (row.output.empty()) {
        row.output = default_output_name(row.input, row.from_style, row.to_style);
    }
    SB_RETURN_IF_ERROR(check_output_name(row.output));
    return row;
}

}  // namespace

std::string default_output_name(const fs::path& input, std::string_view from_style,
                                std::string_view to_style) {
    return input.stem().string() + "." + std::string(from_style) + "-to-" + std::string(to_style) +
           ".bvh";
}

BulkManifest parse_bulk_manifest(std::string_view text, const std::string& name,
                                 const fs::path& base_dir) {
    BulkManifest manifest;
    manifest.name = name;
    if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // UTF-8 BOM
    auto fail = [&](int line, const std::string& cause) {
        manifest.errors.push_back(name + ":" + std::to_string(line) + ": " + cause);
    };

    std::vector<std::string> header;
    ColumnPositions positions;
    std::map<std::string, int> output_lines;  // output name -> line that claimed it
    int line_number = 0;
    int64_t index = 0;
    size_t begin = 0;
    while (begin < text.size()) {
        const size_t end = std::min(text.find('\n', begin), text.size());
        std::string_view line = text.substr(begin, end - begin);
        begin = end + 1;
        ++line_number;
        if (line.ends_with('\r')) line.remove_suffix(1);
        const std::string_view content = trim(line);
        if (content.empty() || content.front() == '#') continue;

        auto fields = split_fields(line);
        if (!fields.ok()) {
            fail(line_number, fields.status().message());
            if (header.empty()) return manifest;
            ++index;
            continue;
        }
        if (header.empty()) {
            header = *fields;
            const Status header_ok = parse_header(header, &positions);
            if (!header_ok.ok()) {
                fail(line_number, header_ok.message());
                return manifest;  // without its columns no row can be read
            }
            continue;
        }
        auto row = parse_row(*fields, header, positions, base_dir);
        if (!row.ok()) {
            fail(line_number, row.status().message());
            ++index;
            continue;
        }
        row->index = index++;
        row->line = line_number;
        const auto [claimed, inserted] = output_lines.emplace(row->output, line_number);
        if (!inserted) {
            fail(line_number, "output '" + row->output + "' is also line " +
                                  std::to_string(claimed->second) +
                                  "'s (a repeated row, or two inputs with the same file name: "
                                  "name the outputs in an 'output' column)");
            continue;
        }
        manifest.rows.push_back(std::move(*row));
    }
    if (header.empty()) {
        manifest.errors.push_back(name + ": no header line (expected " + std::string(kColumnsHelp) +
                                  ")");
    } else if (index == 0) {
        manifest.errors.push_back(name + ": no rows after the header (one motion per line: " +
                                  std::string(kColumnsHelp) + ")");
    }
    return manifest;
}

Result<BulkManifest> read_bulk_manifest(const fs::path& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) {
        return Status::not_found(path.string() +
                                 ": no such manifest file (--batch takes a CSV "
                                 "file: " +
                                 std::string(kColumnsHelp) + ")");
    }
    SB_ASSIGN_OR_RETURN(std::string text, util::read_file(path, kMaxManifestBytes));
    return parse_bulk_manifest(text, path.string(), path.parent_path());
}

}  // namespace sb::coord

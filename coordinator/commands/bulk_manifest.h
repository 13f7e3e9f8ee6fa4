#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/status.h"

// The manifest of a bulk transfer (`coordinator transfer --batch MANIFEST.csv`): which motions to
// restyle, from and to which style, and under which output name.
//
// Format: CSV (RFC 4180 quoting: a field in double quotes may hold commas, "" is a quote; no line
// breaks inside a field), UTF-8, LF or CRLF line ends. The first line that is not blank and does
// not start with '#' is the header; blank lines and '#' lines are skipped everywhere. Columns, in
// any order, named in the header (any letter case):
//   input   required  the BVH file; a relative path is relative to the manifest's directory
//   from    required  the input's style
//   to      required  the style to transfer to
//   method  optional  vanilla, projection or kmcg; empty = the command's --method
//   output  optional  the output file name in --out (a plain name ending in .bvh);
//                     empty = "<input stem>.<from>-to-<to>.bvh"
// Every data line is one row; rows are numbered from 0 in file order (what --shard I/N selects
// by). Two rows with the same output name are refused: the outputs are keyed by row.
namespace sb::coord {

struct ManifestRow {
    int64_t index = 0;            // 0-based among the data rows
    int line = 0;                 // 1-based line of the file, for messages
    std::string input_text;       // the input column as written
    std::filesystem::path input;  // resolved against the manifest's directory
    std::string from_style;
    std::string to_style;
    std::string method;  // a valid method name, or empty for the command's default
    std::string output;  // the output's file name in the output directory
};

struct BulkManifest {
    std::string name;               // the manifest, as messages name it
    std::vector<ManifestRow> rows;  // the well-formed rows
    // One "<name>:<line>: <cause>" per malformed line (every one, so that one pass fixes them
    // all); a manifest with errors must not be run.
    std::vector<std::string> errors;
};

// Parses manifest text. `name` prefixes the messages; relative inputs resolve against `base_dir`.
BulkManifest parse_bulk_manifest(std::string_view text, const std::string& name,
                                 const std::filesystem::path& base_dir);

// Reads and parses a manifest file (NotFound / IoError for the file itself; malformed lines are
// in BulkManifest::errors).
Result<BulkManifest> read_bulk_manifest(const std::filesystem::path& path);

// The output name of a row without an output column: "<input stem>.<from>-to-<to>.bvh".
std::string default_output_name(const std::filesystem::path& input, std::string_view from_style,
                                std::string_view to_style);

}  // namespace sb::coord

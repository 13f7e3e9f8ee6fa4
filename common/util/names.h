#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "common/util/status.h"

// The one rule for style and site names, which become directory names in a coordinator store and
// travel in manifests and on the wire: 1 to 64 of a-z, 0-9, '_' and '-', starting with a letter
// or a digit (so never "", "..", "a/b", "-x" or "Walk").
namespace sb::util {

constexpr size_t kMaxNameLength = 64;

bool is_valid_name(std::string_view name);

// Ok when `name` is valid; else InvalidArgument with the one message for every caller:
//   <what> "<name>" is not a valid name (1 to 64 of a-z, 0-9, '_' and '-', starting with a
//   letter or digit)
// `what` says which name it is: "--style", "style", "site name", "field 'site'".
Status check_name(std::string_view name, std::string_view what);

// A bounded, printable rendering of a string someone else chose (a peer, a file), for error
// messages: in double quotes, at most `max_length` characters then "...", bytes outside printable
// ASCII (and '"', '\') as \xNN.
std::string quote_untrusted(std::string_view text, size_t max_length = 64);

}  // namespace sb::util

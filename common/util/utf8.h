#pragma once

#include <cstddef>
#include <string_view>

namespace sb::util {

// Length of the well-formed UTF-8 sequence at text[pos] (1 for ASCII), or 0 when the bytes there
// are not one (a stray continuation byte, an overlong form, a surrogate, a cut sequence, or pos
// past the end). RFC 3629 section 4.
size_t utf8_sequence_length(std::string_view text, size_t pos);

}  // namespace sb::util

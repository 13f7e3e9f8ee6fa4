#pragma once

#include <cstdarg>
#include <cstdio>
#include <string>

namespace sb::site {

// printf-style formatting into a string of any length: the text reports of the commands
// (print(report, out)) keep their printf formats ("%.4f", "%-9s") on any std::ostream.
__attribute__((format(printf, 1, 2))) inline std::string format_text(const char* format, ...) {
    va_list args;
    va_start(args, format);
    va_list copy;
    va_copy(copy, args);
    const int size = std::vsnprintf(nullptr, 0, format, copy);
    va_end(copy);
    std::string text(size > 0 ? static_cast<size_t>(size) : 0, '\0');
    if (size > 0) std::vsnprintf(text.data(), text.size() + 1, format, args);
    va_end(args);
    return text;
}

}  // namespace sb::site

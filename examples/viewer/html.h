#pragma once

#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "common/util/json.h"
#include "common/util/status.h"

// Small pieces the generated pages are made of: escaping for HTML and for JSON inside a
// <script> element, base64, and filling a page template.
namespace sb::viewer {

// Text with & < > " ' replaced by character references, for element content and attributes.
std::string escape_html(std::string_view text);

// The canonical JSON of `value` with every '<' written as \u003c, so that no "</script>" or
// "<!--" can end the <script type="application/json"> element it is put in (JSON.parse reads
// it back unchanged).
std::string json_for_script(const json::Value& value);

// Standard base64 (RFC 4648, with padding) of `bytes`.
std::string base64(std::span<const unsigned char> bytes);

// `page` with each "@NAME@" of `fields` replaced by its text, in one pass over the template (a
// field's text is never searched for placeholders). InvalidArgument naming a placeholder that
// the template lacks, or an "@...@" of the template no field fills.
Result<std::string> fill_template(std::string_view page,
                                  const std::vector<std::pair<std::string, std::string>>& fields);

}  // namespace sb::viewer

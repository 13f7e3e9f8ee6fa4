// Fuzzes the strict safetensors reader: it must never crash, read out of bounds or allocate
// without bound, and whatever it accepts must satisfy its own contract (contiguous tensors that
// cover the data exactly, sizes that match shapes) and re-serialize to a file it accepts again
// with the same tensors.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <string>
#include <string_view>

#include "common/io/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string_view file(reinterpret_cast<const char*>(data), size);
    auto header = sb::bundle::parse_safetensors(file);
    if (!header.ok()) return 0;

    // The header alone (what an upload's first bytes give) says the same.
    auto head_only = sb::bundle::parse_safetensors_header(file.substr(0, header->data_start), size);
    if (!head_only.ok() || !(head_only->tensors == header->tensors)) std::abort();

    uint64_t position = 0;
    std::map<std::string, sb::bundle::TensorBytes> tensors;
    for (const auto& t : header->tensors) {
        if (t.begin != position) std::abort();
        position = t.end;
        std::string_view bytes = sb::bundle::tensor_bytes(file, *header, t);
        if (bytes.size() != t.byte_size()) std::abort();
        tensors[t.name] = {t.dtype, t.shape, bytes};
    }
    if (header->data_start + position != size) std::abort();

    auto rewritten = sb::bundle::write_safetensors(tensors, header->metadata);
    if (!rewritten.ok()) std::abort();
    auto again = sb::bundle::parse_safetensors(*rewritten);
    if (!again.ok() || again->tensors.size() != header->tensors.size() ||
        again->metadata != header->metadata) {
        std::abort();
    }
    for (const auto& t : again->tensors) {
        const auto* original = header->find(t.name);
        if (original == nullptr || original->shape != t.shape || original->dtype != t.dtype ||
            sb::bundle::tensor_bytes(*rewritten, *again, t) !=
                sb::bundle::tensor_bytes(file, *header, *original)) {
            std::abort();
        }
    }
    return 0;
}

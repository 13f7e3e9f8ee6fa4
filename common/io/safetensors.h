#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/util/status.h"

// The safetensors weights format, without LibTorch (the coordinator and the fuzz build use it on
// bytes that arrive from peers; conversion to tensors is in safetensors_torch.h).
//
// Ref: https://github.com/huggingface/safetensors (format section of its README). A file is
//   [8 bytes: header length N, little-endian u64]
//   [N bytes: JSON object {"<name>": {"dtype": "F32", "shape": [2, 3], "data_offsets": [b, e]},
//              ..., "__metadata__": {"<key>": "<string>"}}, padded with spaces to a multiple
//              of 8 so the data that follows is aligned]
//   [data: tensor bytes, little-endian, row-major; offsets are relative to the data start]
namespace sb::bundle {

enum class DType { kBool, kU8, kI8, kI16, kI32, kI64, kF16, kBF16, kF32, kF64 };

// "F32", "I64", ... as the format spells them.
std::string_view dtype_name(DType dtype);
std::optional<DType> dtype_from_name(std::string_view name);
// Bytes per element.
size_t dtype_size(DType dtype);

// One tensor as the header describes it.
struct TensorInfo {
    std::string name;
    DType dtype = DType::kF32;
    std::vector<int64_t> shape;  // row-major; empty for a scalar
    uint64_t begin = 0;          // byte offset of the first element, relative to the data start
    uint64_t end = 0;            // one past the last byte

    uint64_t byte_size() const { return end - begin; }
    bool operator==(const TensorInfo&) const = default;
};

// A validated file: its tensors in data order (which is also name order for files we write),
// its metadata, and where the data section starts in the file.
struct SafetensorsHeader {
    std::vector<TensorInfo> tensors;
    std::map<std::string, std::string> metadata;
    uint64_t data_start = 0;  // 8 + header length

    // The tensor called `name`, or nullptr.
    const TensorInfo* find(std::string_view name) const;
};

// Bounds that hold for every file the reader accepts. The defaults allow the paper preset
// (~30 M parameters) with room to spare while refusing absurd headers outright.
struct SafetensorsLimits {
    uint64_t max_header_bytes = 1u << 20;  // header JSON length N
    uint64_t max_data_bytes = 1ull << 31;  // sum of all tensors' bytes (2 GiB)
    size_t max_tensors = 4096;
    size_t max_rank = 8;
    size_t max_name_bytes = 256;  // names are [A-Za-z0-9_.-]+
    size_t max_metadata_entries = 64;
    size_t max_metadata_value_bytes = 4096;
};

// Validates a whole file held in memory (header and data), trusting nothing it says:
//   - header length within limits and within the file; header is a JSON object (strict
//     parser: no duplicate names), possibly followed by space padding;
//   - every tensor entry has exactly dtype / shape / data_offsets, a known dtype, a bounded
//     rank with non-negative dimensions, and shape product x dtype size == end - begin
//     (overflow-checked);
//   - offsets sorted, starting at 0, with no gap and no overlap, and the last tensor ends
//     exactly at the end of the file;
//   - names are bounded, of a safe charset; "__metadata__" (optional) maps strings to strings.
// Errors are kCorrupt with a message naming the tensor or field.
Result<SafetensorsHeader> parse_safetensors(std::string_view file_bytes,
                                            const SafetensorsLimits& limits = {});

// The same checks when only the start of the file is at hand (a file on disk, an upload being
// received): `head` holds at least the first 8 + N bytes (more is ignored) and `file_size` is
// the size of the whole file. Tensor data is neither read nor needed.
Result<SafetensorsHeader> parse_safetensors_header(std::string_view head, uint64_t file_size,
                                                   const SafetensorsLimits& limits = {});
// 8 + N from the first 8 bytes of a file (N refused above limits.max_header_bytes): how much of
// the file parse_safetensors_header needs.
Result<uint64_t> safetensors_head_size(std::string_view first_bytes,
                                       const SafetensorsLimits& limits = {});

// The bytes of one tensor of a validated file (a view into `file_bytes`).
std::string_view tensor_bytes(std::string_view file_bytes, const SafetensorsHeader& header,
                              const TensorInfo& tensor);

// A tensor to write: its raw little-endian bytes (a view the caller keeps alive).
struct TensorBytes {
    DType dtype = DType::kF32;
    std::vector<int64_t> shape;
    std::string_view data;
};

// Serializes tensors in name order (std::map) so identical weights give identical bytes.
// Refuses names outside the reader's charset and data whose size does not match the shape.
Result<std::string> write_safetensors(const std::map<std::string, TensorBytes>& tensors,
                                      const std::map<std::string, std::string>& metadata = {});

}  // namespace sb::bundle

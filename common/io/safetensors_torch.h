#pragma once

#include <ATen/core/Tensor.h>

#include <filesystem>
#include <map>
#include <string>
#include <string_view>

#include "common/io/safetensors.h"
#include "common/util/fs.h"
#include "common/util/status.h"

// LibTorch side of the safetensors format: tensors <-> bytes. The parsing and every check of
// untrusted bytes live in safetensors.h (torch-free); this only copies validated bytes.
namespace sb::bundle {

// Name -> tensor, in name order.
using TensorMap = std::map<std::string, at::Tensor>;

// Serializes CPU tensors of a supported dtype (float32/64, int8..64, uint8, bool, half, bfloat16)
// in name order; identical tensors give identical bytes.
Result<std::string> serialize_tensors(const TensorMap& tensors,
                                      const std::map<std::string, std::string>& metadata = {});

// Parses and validates `file_bytes` (see parse_safetensors) and copies every tensor out.
Result<TensorMap> deserialize_tensors(std::string_view file_bytes,
                                      const SafetensorsLimits& limits = {});

// The torch dtype of a safetensors dtype.
at::ScalarType to_scalar_type(DType dtype);

// Writes `tensors` to `path` atomically (temporary file, fsync, rename), readable as `access`
// says (a model's weights as the umask allows, a training checkpoint by its owner alone).
Status save_tensors(const std::filesystem::path& path, const TensorMap& tensors,
                    const std::map<std::string, std::string>& metadata = {},
                    util::FileAccess access = util::FileAccess::kUmask);
// Reads and validates a file of at most limits.max_header_bytes + limits.max_data_bytes + 8.
Result<TensorMap> load_tensors(const std::filesystem::path& path,
                               const SafetensorsLimits& limits = {});

}  // namespace sb::bundle

#include "common/io/safetensors_torch.h"

#include <torch/torch.h>

#include <cstring>

#include "common/util/fs.h"

namespace sb::bundle {

namespace {

std::optional<DType> from_scalar_type(at::ScalarType type) {
    switch (type) {
        case at::kBool:
            return DType::kBool;
        case at::kByte:
            return DType::kU8;
        case at::kChar:
            return DType::kI8;
        case at::kShort:
            return DType::kI16;
        case at::kInt:
            return DType::kI32;
        case at::kLong:
            return DType::kI64;
        case at::kHalf:
            return DType::kF16;
        case at::kBFloat16:
            return DType::kBF16;
        case at::kFloat:
            return DType::kF32;
        case at::kDouble:
            return DType::kF64;
        default:
            return std::nullopt;
    }
}

}  // namespace

at::ScalarType to_scalar_type(DType dtype) {
    switch (dtype) {
        case DType::kBool:
            return at::kBool;
        case DType::kU8:
            return at::kByte;
        case DType::kI8:
            return at::kChar;
        case DType::kI16:
            return at::kShort;
        case DType::kI32:
            return at::kInt;
        case DType::kI64:
            return at::kLong;
        case DType::kF16:
            return at::kHalf;
        case DType::kBF16:
            return at::kBFloat16;
        case DType::kF32:
            return at::kFloat;
        case DType::kF64:
            return at::kDouble;
    }
    return at::kFloat;
}

Result<std::string> serialize_tensors(const TensorMap& tensors,
                                      const std::map<std::string, std::string>& metadata) {
    std::map<std::string, at::Tensor> contiguous;  // keeps the bytes alive while writing
    std::map<std::string, TensorBytes> views;
    for (const auto& [name, tensor] : tensors) {
        if (!tensor.defined() || !tensor.device().is_cpu()) {
            return Status::invalid_argument("safetensors: tensor '" + name +
                                            "' must be a defined CPU tensor");
        }
        auto dtype = from_scalar_type(tensor.scalar_type());
        if (!dtype) {
            return Status::invalid_argument("safetensors: tensor '" + name + "' has dtype " +
                                            std::string(c10::toString(tensor.scalar_type())) +
                                            ", which the format cannot hold");
        }
        at::Tensor c = tensor.detach().contiguous();
        TensorBytes view;
        view.dtype = *dtype;
        view.shape.assign(c.sizes().begin(), c.sizes().end());
        view.data = std::string_view(static_cast<const char*>(c.data_ptr()), c.nbytes());
        contiguous.emplace(name, std::move(c));
        views.emplace(name, view);
    }
    return write_safetensors(views, metadata);
}

Result<TensorMap> deserialize_tensors(std::string_view file_bytes,
                                      const SafetensorsLimits& limits) {
    SB_ASSIGN_OR_RETURN(SafetensorsHeader header, parse_safetensors(file_bytes, limits));
    TensorMap tensors;
    for (const TensorInfo& info : header.tensors) {
        at::Tensor t =
            torch::empty(info.shape, torch::TensorOptions().dtype(to_scalar_type(info.dtype)));
        std::string_view bytes = tensor_bytes(file_bytes, header, info);
        if (!bytes.empty()) std::memcpy(t.data_ptr(), bytes.data(), bytes.size());
        tensors.emplace(info.name, std::move(t));
    }
    return tensors;
}

Status save_tensors(const std::filesystem::path& path, const TensorMap& tensors,
                    const std::map<std::string, std::string>& metadata, util::FileAccess access) {
    SB_ASSIGN_OR_RETURN(std::string bytes, serialize_tensors(tensors, metadata));
    return util::write_file_atomic(path, bytes, access);
}

Result<TensorMap> load_tensors(const std::filesystem::path& path, const SafetensorsLimits& limits) {
    SB_ASSIGN_OR_RETURN(std::string bytes,
                        util::read_file(path, 8 + limits.max_header_bytes + limits.max_data_bytes));
    auto tensors = deserialize_tensors(bytes, limits);
    if (!tensors.ok()) return tensors.status().with_prefix(path.string());
    return tensors;
}

}  // namespace sb::bundle

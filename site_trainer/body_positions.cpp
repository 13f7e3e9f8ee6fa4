#include "site_trainer/body_positions.h"

#include <torch/torch.h>

#include <string>

namespace sb::site {

at::Tensor matrices_from_rot6(const at::Tensor& six) {
    const at::Tensor a = six.narrow(-1, 0, 3);
    const at::Tensor b = six.narrow(-1, 3, 3);
    const at::Tensor r0 = a / a.norm(2, -1, true).clamp_min(1e-8);
    const at::Tensor along = (r0 * b).sum(-1, true);
    const at::Tensor c = b - r0 * along;
    const at::Tensor r1 = c / c.norm(2, -1, true).clamp_min(1e-8);
    const at::Tensor r2 = torch::cross(r0, r1, -1);
    return torch::stack({r0, r1, r2}, -2);
}

Result<BodyPositions> BodyPositions::make(const motion::FeatureLayout& layout,
                                          const motion::Standardization& standardization) {
    auto range = [&](const char* name, int width) -> Result<int> {
        const motion::ChannelRange* r = layout.find_range(name);
        if (r == nullptr) {
            return Status::invalid_argument(std::string("body positions: the layout has no ") +
                                            name + " channels");
        }
        if (r->end - r->begin != width) {
            return Status::invalid_argument(std::string("body positions: ") + name + " has " +
                                            std::to_string(r->end - r->begin) +
                                            " channels, expected " + std::to_string(width));
        }
        return r->begin;
    };
    const int joints = layout.joints();
    if (joints < 1) return Status::invalid_argument("body positions: the skeleton is empty");
    BodyPositions out;
    SB_ASSIGN_OR_RETURN(out.height_, range("root_height", 1));
    SB_ASSIGN_OR_RETURN(out.tilt_, range("root_tilt_6d", 6));
    SB_ASSIGN_OR_RETURN(out.rotations_, range("joint_rotation_6d", 6 * (joints - 1)));
    const auto features = static_cast<size_t>(layout.feature_dim());
    if (standardization.feature_mean.size() != features ||
        standardization.feature_std.size() != features) {
        return Status::invalid_argument("body positions: the standardization has " +
                                        std::to_string(standardization.feature_mean.size()) +
                                        " feature channels, the layout " +
                                        std::to_string(features));
    }
    out.mean_ = torch::tensor(standardization.feature_mean, torch::kFloat);
    out.std_ = torch::tensor(standardization.feature_std, torch::kFloat);
    std::vector<float> offsets;
    for (const motion::Joint& j : layout.skeleton.joints) {
        const bool root = out.parents_.empty();
        if ((root && j.parent != -1) || (!root && j.parent < 0) ||
            j.parent >= static_cast<int>(out.parents_.size())) {
            return Status::invalid_argument("body positions: joint '" + j.name +
                                            "' is not the only root or comes before its parent");
        }
        out.parents_.push_back(j.parent);
        for (double v : {j.offset.x, j.offset.y, j.offset.z})
            offsets.push_back(static_cast<float>(v));
    }
    out.offsets_ = torch::tensor(offsets, torch::kFloat).view({joints, 3});
    return out;
}

at::Tensor BodyPositions::operator()(const at::Tensor& standardized) const {
    TORCH_CHECK(standardized.dim() == 3 && standardized.size(2) == mean_.size(0),
                "body positions: expected features [B, T, ", mean_.size(0), "], got ",
                standardized.sizes());
    const at::Tensor raw = standardized * std_ + mean_;
    const int joints = this->joints();
    const at::Tensor height = raw.narrow(-1, height_, 1);
    const at::Tensor zero = torch::zeros_like(height);
    std::vector<at::Tensor> rotation(static_cast<size_t>(joints));
    std::vector<at::Tensor> position(static_cast<size_t>(joints));
    rotation[0] = matrices_from_rot6(raw.narrow(-1, tilt_, 6));
    position[0] = torch::cat({zero, height, zero}, -1);
    if (joints > 1) {
        const at::Tensor local = matrices_from_rot6(
            raw.narrow(-1, rotations_, 6 * (joints - 1))
                .reshape({raw.size(0), raw.size(1), joints - 1, 6}));  // [B, T, J-1, 3, 3]
        for (int j = 1; j < joints; ++j) {
            const auto p = static_cast<size_t>(parents_[static_cast<size_t>(j)]);
            const at::Tensor offset = offsets_[j];  // [3]
            position[static_cast<size_t>(j)] =
                position[p] + torch::matmul(rotation[p], offset.unsqueeze(-1)).squeeze(-1);
            rotation[static_cast<size_t>(j)] = torch::matmul(rotation[p], local.select(2, j - 1));
        }
    }
    return torch::stack(position, 2);
}

}  // namespace sb::site

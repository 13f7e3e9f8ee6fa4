#pragma once

#include <ATen/core/Tensor.h>

#include <vector>

#include "common/motion/dataset.h"
#include "common/motion/features.h"
#include "common/util/status.h"

// Differentiable forward kinematics of a model's features: what a training loss on joint
// positions needs. A loss on the features alone weighs a wrist's rotation like a hip's, although
// an error at the hip moves the whole leg and one at the end of a chain moves only the hand;
// and it says nothing of how smoothly the hands and feet move (measured on real walks, the tiny
// models' excess acceleration is in the end effectors: docs/transfer-quality.md).
namespace sb::site {

class BodyPositions {
public:
    // Needs the layout's root_height, root_tilt_6d and joint_rotation_6d ranges and its
    // reference skeleton; `standardization` is the training set's (the features arrive
    // standardized). InvalidArgument when a range is missing or of the wrong width.
    static Result<BodyPositions> make(const motion::FeatureLayout& layout,
                                      const motion::Standardization& standardization);

    // standardized: [B, T, F] -> [B, T, J, 3] joint positions in metres in the body frame: the
    // root at (0, root height, 0) with its tilt, the heading and the planar path removed, the
    // layout's skeleton's offsets. Differentiable in `standardized`.
    at::Tensor operator()(const at::Tensor& standardized) const;

    int joints() const { return static_cast<int>(parents_.size()); }

private:
    BodyPositions() = default;

    at::Tensor mean_, std_;  // [F]
    at::Tensor offsets_;     // [J, 3], metres
    std::vector<int> parents_;
    int height_ = 0;     // channel of root_height
    int tilt_ = 0;       // first channel of root_tilt_6d
    int rotations_ = 0;  // first channel of joint_rotation_6d
};

// Rotation matrices [..., 3, 3] from 6D rows [..., 6] (the first two rows, Gram-Schmidt, third
// row their cross product), as motion::matrix_from_rot6.
at::Tensor matrices_from_rot6(const at::Tensor& six);

}  // namespace sb::site

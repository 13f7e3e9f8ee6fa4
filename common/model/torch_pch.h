#pragma once

// Precompiled header of the targets that use LibTorch (sb_torch_pch, common/CMakeLists.txt).
// Never include it directly: sources include what they use; this only makes <torch/torch.h> cheap.
#include <torch/torch.h>

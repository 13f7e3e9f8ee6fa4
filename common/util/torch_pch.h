#pragma once

// Precompiled header of the project's targets (see common/CMakeLists.txt). Never include it
// directly: sources include what they use; this only makes <torch/torch.h> cheap.
#include <torch/torch.h>

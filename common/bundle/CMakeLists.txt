# Signed bundle checks (what the coordinator accepts): above the model's manifest and the
# weights file, beside net. Nothing here uses LibTorch.
sb_add_library(sb_bundle SOURCES bundle_check.cpp PUBLIC sb_crypto sb_model_spec PRIVATE sb_io)

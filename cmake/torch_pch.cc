// The owner of the precompiled <torch/torch.h> (dcm_torch_sources in
// cmake/DcmHelpers.cmake); it compiles nothing of its own.

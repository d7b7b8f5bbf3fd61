// How the binaries that run LibTorch allocate (dcm-server, dcm-train,
// dcm-bench call TuneAllocatorForTensors() first thing in main).
//
// glibc's malloc serves blocks above its mmap threshold (dynamic, at most
// 32 MiB) with fresh mmaps and gives the top of the heap back to the kernel
// once 128 KiB+ of it is free, so the megabyte temporaries of every forward
// and backward pass are page-faulted in again on every call. This keeps
// glibc (no extra dependency; the measurements behind the choice are in
// docs/serving.md, "Latency") and turns the mmap path off (mallopt cannot raise
// the threshold above 32 MiB, and training has larger temporaries): every
// block comes from an arena heap, and a heap keeps up to kTrimThreshold of
// free memory for the next call. The cost is resident memory: after a
// peak (a large image upload, a big batch) up to kTrimThreshold per arena
// stays resident.
//
// DCM_MALLOC=glibc in the environment leaves glibc's defaults (and any
// MALLOC_* variables) alone, for A/B measurements.
#ifndef DCM_COMMON_ALLOCATOR_H_
#define DCM_COMMON_ALLOCATOR_H_

#include <cstddef>
#include <string>

namespace dcm {

inline constexpr size_t kTrimThreshold = size_t{1} << 30;  // 1 GiB
inline constexpr size_t kTopPad = size_t{64} << 20;        // 64 MiB

// Applies the settings above (unless DCM_MALLOC=glibc); returns what it did,
// one line for the start-up log.
std::string TuneAllocatorForTensors();

}  // namespace dcm

#endif  // DCM_COMMON_ALLOCATOR_H_

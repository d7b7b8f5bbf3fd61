// Eight-float vectors for the hand-written inference kernels (LstmKernel,
// GeneratorKernel, MapDecoder_P's pixelwise layers), as GCC vector
// extensions: GCC lowers the type to whatever the function's target has (two
// SSE registers by default, one AVX2 register in an x86-64-v3 clone, picked
// at load time by target_clones).
#ifndef DCM_PREDICTOR_VECTOR8_H_
#define DCM_PREDICTOR_VECTOR8_H_

#include <cstdint>
#include <cstring>

namespace dcm::predictor::vec {

typedef float V8 __attribute__((vector_size(32)));
typedef int32_t V8i __attribute__((vector_size(32)));
constexpr int64_t kLanes = 8;

__attribute__((always_inline)) inline V8 Splat(float v) { return V8{} + v; }

__attribute__((always_inline)) inline V8 Load(const float* p) {
  V8 v;
  std::memcpy(&v, p, sizeof(V8));
  return v;
}

__attribute__((always_inline)) inline void Store(float* p, V8 v) {
  std::memcpy(p, &v, sizeof(V8));
}

}  // namespace dcm::predictor::vec

// DCM_KERNEL_CLONES(targets...) marks a kernel for target_clones. The
// ThreadSanitizer runtime instruments the clones' ifunc resolver, which the
// dynamic loader runs before the runtime exists (a crash at start): a TSan
// build keeps the default clone only.
#if defined(__SANITIZE_THREAD__)
#define DCM_KERNEL_NO_CLONES 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define DCM_KERNEL_NO_CLONES 1
#endif
#endif
#ifdef DCM_KERNEL_NO_CLONES
#define DCM_KERNEL_CLONES(...)
#else
#define DCM_KERNEL_CLONES(...) __attribute__((target_clones(__VA_ARGS__)))
#endif

#endif  // DCM_PREDICTOR_VECTOR8_H_

// LibTorch's pickles (the data.pkl of its archives) run on a model of
// LibTorch 1.13's Unpickler, for predictor/torch_archive.cc. Internal: use
// torch_archive.h.
#ifndef DCM_PREDICTOR_TORCH_PICKLE_H_
#define DCM_PREDICTOR_TORCH_PICKLE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "predictor/torch_archive.h"

namespace dcm::predictor::internal {

enum class PickleKind {
  kInt,
  kFloat,
  kBool,
  kNone,
  kString,
  kTuple,
  kList,  // mutable: filled by APPENDS while on the stack
  kDict,  // mutable: filled by SETITEMS while on the stack
  kGlobal,
  kStorageType,  // "torch FloatStorage"
  kStorage,      // what BINPERSID made
  kTensor,       // what _rebuild_tensor_v2 made
  kObject,       // what any other REDUCE or BUILD made
};

struct PickleValue {
  PickleKind kind = PickleKind::kNone;
  // kInt: the value; kStorageType: the element size; kStorage: numel.
  int64_t number = 0;
  // kString: the text (short ones only); kGlobal: "module name";
  // kStorageType: the type ("Float"); kStorage: the record's key;
  // kObject: the class global that made it.
  std::string text;
  // kTuple: the items; kDict: keys and values alternating; kObject: its
  // state (a dict's) if BUILD gave it one. Only a dict's is ever changed,
  // while the dict is on the stack and cannot be reached by a GET.
  std::shared_ptr<std::vector<PickleValue>> items;
  // kStorage: the element type and size; kTensor: the whole description.
  std::shared_ptr<const TensorSpec> tensor;
  int depth = 0;
};

// Runs `pickle` as CheckTorchPickle describes; on success `*root` (if not
// null) is the one value STOP leaves.
absl::Status RunTorchPickle(absl::string_view pickle,
                            const StorageRecordSize& record_size,
                            absl::string_view what, const ArchiveLimits& limits,
                            PickleValue* root);

}  // namespace dcm::predictor::internal

#endif  // DCM_PREDICTOR_TORCH_PICKLE_H_

// Reading LibTorch archives (the zip + pickle files that
// torch::serialize::OutputArchive and torch::save write) without trusting
// them. LibTorch 1.13's own reader checks no CRC (a corrupted tensor loads
// as garbage), allocates what a record's header declares, lets its
// unpickler allocate what the pickle declares (a 4-byte string length, a
// memo index) and index its stacks unchecked, and compiles the archive's
// code/*.py with the TorchScript compiler, which a mutated file crashes
// (fuzz/README.md, "Findings"). So:
// - CheckTorchArchive refuses any archive LibTorch's writer could not have
//   produced, before LibTorch reads it (the trainer's optimizer states);
// - ReadTensorArchive reads a module of tensors (the model's weights and
//   maps) itself, so LibTorch's reader never runs on them.
// Both read at most the file's own bytes and fail with DATA_LOSS naming the
// file and the record (NOT_FOUND if the file cannot be opened).
#ifndef DCM_PREDICTOR_TORCH_ARCHIVE_H_
#define DCM_PREDICTOR_TORCH_ARCHIVE_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace dcm::predictor {

// Limits on what an accepted archive may hold. Ours hold a few dozen
// records, pickles of a few KB and code files of a few KB.
struct ArchiveLimits {
  int64_t max_records = 100000;
  // The model of the unpickler keeps ~100 bytes per opcode (LibTorch ~16)
  // and copies short strings on a GET: this bounds what a hostile pickle
  // can make it hold to a few hundred MB. Ours are 2-50 KB.
  int64_t max_pickle_bytes = 1 << 20;
  // A deflated record (LibTorch deflates only its code/*.py files).
  int64_t max_deflated_bytes = 4 << 20;
  // Nesting of tuples, lists, dicts and objects in a pickle: LibTorch
  // frees and walks its values recursively.
  int max_depth = 64;
};

// Checks `file`:
// - the zip: consistent local and central headers (libzip's ZIP_CHECKCONS),
//   no duplicate names, no encryption, every record stored or deflated, a
//   stored record's size equal to its compressed size, a deflated one at
//   most `max_deflated_bytes`; every record read in full, its CRC checked;
// - every *.pkl record with CheckTorchPickle, its storages resolved in the
//   records under the pickle's name without ".pkl" (data.pkl: data/KEY).
absl::Status CheckTorchArchive(const std::string& file,
                               const ArchiveLimits& limits = {});

// One tensor of a module archive as its pickle describes it: a strided
// view of `storage`, whose elements are `dtype` ("Float", "Long", ...:
// LibTorch's storage name without "Storage") of `item_size` bytes. The
// view lies inside the storage (checked).
struct TensorSpec {
  std::string dtype;
  int64_t item_size = 0;
  std::shared_ptr<const std::string> storage;
  int64_t offset = 0;
  std::vector<int64_t> sizes;
  std::vector<int64_t> strides;
};

// Checks `file` as CheckTorchArchive does and returns the tensors of the
// module it holds, by attribute name. The archive must be what
// OutputArchive writes for a module whose attributes are all tensors:
// "<top>/data.pkl" holding one object whose state is a dict of string keys
// and tensors.
absl::StatusOr<std::map<std::string, TensorSpec>> ReadTensorArchive(
    const std::string& file, const ArchiveLimits& limits = {});

// The size of the record that storage `key` names, or -1 if none.
using StorageRecordSize = std::function<int64_t(absl::string_view key)>;

// Checks one pickle as LibTorch's Unpickler would run it, on a model of
// its stacks: protocol 2 first; only the opcodes that Unpickler runs and
// the globals LibTorch's pickler writes; every argument inside the bytes;
// memo indices dense (a put at most one past the last, a get of an
// existing entry and never of a dict or list, so no container can hold
// itself); every pop, mark and REDUCE operand present; nesting at most
// `max_depth`; every storage ('storage', type, key, location, numel)
// naming a record of at least numel * itemsize bytes, each key once;
// every tensor (_rebuild_tensor_v2) a view inside its storage; STOP with
// one value left. Failures are DATA_LOSS "what: ... at byte N".
absl::Status CheckTorchPickle(absl::string_view pickle,
                              const StorageRecordSize& record_size,
                              absl::string_view what,
                              const ArchiveLimits& limits = {});

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_TORCH_ARCHIVE_H_

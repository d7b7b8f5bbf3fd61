// Small file-system helpers returning absl::Status.
#ifndef DCM_COMMON_FILE_H_
#define DCM_COMMON_FILE_H_

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dcm {

// Returns the whole content of `path`. NOT_FOUND if it cannot be opened.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);

// Writes `contents` to `path` atomically: a temporary file in the same
// directory is written, fsynced and renamed over `path`, and the directory is
// fsynced. A reader sees either the old file or the whole new one.
absl::Status WriteFileAtomically(const std::string& path,
                                 std::string_view contents);

// Writes `contents` to `path` (created or truncated), checking every
// write(2): a full file system or a file-size limit (ENOSPC, EDQUOT, EFBIG)
// is RESOURCE_EXHAUSTED, other errors INTERNAL; the message names the file
// and the errno text. Not atomic (writers into a staging directory need not
// be). LibTorch's own file writers cannot be used where a disk may fill:
// a failed write throws again from PyTorchStreamWriter's destructor, which
// terminates the process (found by scripts/publish-soak); serialise to
// memory and write with this instead.
absl::Status WriteFile(const std::string& path, std::string_view contents);

// Copies `from` to `to` (created or truncated; parent directories created)
// with the same error rules as WriteFile. std::filesystem::copy_file
// reported a full disk as "Input/output error".
absl::Status CopyFile(const std::string& from, const std::string& to);

// Creates `dir` and its missing parents. OK if it already exists.
absl::Status MakeDirectories(const std::string& dir);

}  // namespace dcm

#endif  // DCM_COMMON_FILE_H_

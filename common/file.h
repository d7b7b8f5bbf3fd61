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

// Creates `dir` and its missing parents. OK if it already exists.
absl::Status MakeDirectories(const std::string& dir);

}  // namespace dcm

#endif  // DCM_COMMON_FILE_H_

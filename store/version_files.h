// The two walks over a version's files: hashing and fsyncing them before a
// commit, and checking them against the manifest when a version is opened.
// Internal to dcm::store (used by store.cc).
#ifndef DCM_STORE_VERSION_FILES_H_
#define DCM_STORE_VERSION_FILES_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "store/manifest.h"

namespace dcm::store::internal {

// Returns every regular file under the staging directory `dir`, hashed and
// fsynced, sorted by path, after fsyncing every subdirectory. A top-level
// manifest.json is skipped if `skip_manifest` (ours, from an earlier
// attempt) and INVALID_ARGUMENT otherwise. INVALID_ARGUMENT for symlinks or
// special files and for a tree without files.
absl::StatusOr<std::vector<FileEntry>> HashAndSyncFiles(const std::string& dir,
                                                        bool skip_manifest);

// Returns OK if the tree under the version directory `dir` holds exactly the
// files of `manifest` (plus manifest.json and the directories leading to
// them), with the listed sizes and sha256. DATA_LOSS naming the first
// difference: missing, unexpected, truncated, grown or corrupt file. Sizes
// are checked for every file before any file is hashed.
absl::Status VerifyFiles(const std::string& dir, const Manifest& manifest);

}  // namespace dcm::store::internal

#endif  // DCM_STORE_VERSION_FILES_H_

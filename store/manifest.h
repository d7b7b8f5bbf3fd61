// The manifest of one checkpoint version: what a version directory holds and
// where it came from. Written by VersionWriter::Commit() as
// `<version dir>/manifest.json`; schema in docs/store.md.
#ifndef DCM_STORE_MANIFEST_H_
#define DCM_STORE_MANIFEST_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/time/time.h"

namespace dcm::store {

// What a version holds: network weights (one series per store) or the
// context maps of one scene (one series per scene).
enum class Kind { kWeights, kMap };

// Returns "weights" or "map" (the manifest's `kind` field).
absl::string_view KindName(Kind kind);

// Returns the Kind named "weights" or "map"; INVALID_ARGUMENT otherwise.
absl::StatusOr<Kind> ParseKind(absl::string_view name);

// Returns whether `scene` may name a map series: 1 to 64 characters from
// [A-Za-z0-9_.-], starting with a letter or digit (so never hidden, never
// "." or "..", never a path).
bool IsValidSceneName(absl::string_view scene);

// The file name of the manifest inside a version directory. Reserved: a
// caller cannot write a file with this name at the top of a version.
inline constexpr absl::string_view kManifestFileName = "manifest.json";

// One file of a version.
struct FileEntry {
  // Relative to the version directory, '/'-separated, no "." or ".."
  // components, never absolute.
  std::string path;
  uint64_t size = 0;
  // 64 lowercase hexadecimal characters.
  std::string sha256;

  friend bool operator==(const FileEntry& a, const FileEntry& b) {
    return a.path == b.path && a.size == b.size && a.sha256 == b.sha256;
  }
};

struct Manifest {
  // The schema version this code writes and the newest it reads.
  static constexpr int kFormatVersion = 1;

  int format_version = kFormatVersion;
  Kind kind = Kind::kWeights;
  // The scene of a map version; empty for weights.
  std::string scene;
  // The version number (>= 1); equals the directory name.
  int64_t version = 0;
  // When the version was committed, UTC, whole seconds.
  absl::Time created = absl::UnixEpoch();
  // Every file of the version except the manifest, sorted by path.
  std::vector<FileEntry> files;
  // Free-form JSON object filled by the writer: model configuration,
  // training data and its hash, source commit, validation metrics.
  nlohmann::json metadata = nlohmann::json::object();
};

// Returns the JSON form of `manifest`. `created` is RFC 3339 UTC
// ("2026-12-12T09:47:00Z"); `scene` is written for maps only.
nlohmann::json ManifestToJson(const Manifest& manifest);

// Returns the manifest in `json`, validated: every field present with the
// right type, kind/scene consistent, version >= 1, file paths relative and
// unique, sizes non-negative, sha256 64 lowercase hex characters, metadata an
// object. Unknown top-level fields are ignored. INVALID_ARGUMENT naming the
// field on any violation (e.g. "files[2].sha256: expected 64 lowercase hex
// characters"); FAILED_PRECONDITION if format_version is newer than
// kFormatVersion.
absl::StatusOr<Manifest> ManifestFromJson(const nlohmann::json& json);

// Returns the manifest file text: ManifestToJson indented by 2, plus '\n'.
// INVALID_ARGUMENT if a string in it (a path, the metadata) is not UTF-8.
absl::StatusOr<std::string> SerializeManifest(const Manifest& manifest);

// Parses manifest file text. INVALID_ARGUMENT if it is not JSON (with the
// parser's byte offset), otherwise as ManifestFromJson.
absl::StatusOr<Manifest> ParseManifest(absl::string_view text);

}  // namespace dcm::store

#endif  // DCM_STORE_MANIFEST_H_

#include "store/manifest.h"

#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace dcm::store {
namespace {

constexpr char kTimeFormat[] = "%Y-%m-%d%ET%H:%M:%SZ";

absl::Status FieldError(absl::string_view field, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

bool IsLowerHex(absl::string_view s) {
  for (const char c : s) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

// Returns OK if `path` is a clean relative path below the version directory.
absl::Status CheckRelativePath(absl::string_view field,
                               absl::string_view path) {
  if (path.empty()) return FieldError(field, "empty path");
  if (path.front() == '/') {
    return FieldError(field, absl::StrCat("'", path, "' is absolute"));
  }
  if (path.find('\0') != absl::string_view::npos) {
    return FieldError(field, "path contains a NUL byte");
  }
  for (const absl::string_view part : absl::StrSplit(path, '/')) {
    if (part.empty() || part == "." || part == "..") {
      return FieldError(field, absl::StrCat("'", path,
                                            "' has an empty, '.' or '..' "
                                            "component"));
    }
  }
  if (path == kManifestFileName) {
    return FieldError(field, absl::StrCat("'", path, "' is reserved"));
  }
  return absl::OkStatus();
}

// Returns json[key] if it exists and passes `check`; INVALID_ARGUMENT naming
// `field` otherwise.
template <typename Check>
absl::StatusOr<const nlohmann::json*> Get(const nlohmann::json& json,
                                          const char* key,
                                          absl::string_view field, Check check,
                                          absl::string_view expected) {
  const auto it = json.find(key);
  if (it == json.end()) return FieldError(field, "missing");
  if (!check(*it))
    return FieldError(field, absl::StrCat("expected ", expected));
  return &*it;
}

bool IsString(const nlohmann::json& j) { return j.is_string(); }
bool IsNonNegativeInt(const nlohmann::json& j) {
  return j.is_number_unsigned() ||
         (j.is_number_integer() && j.get<int64_t>() >= 0);
}
bool IsPositiveInt(const nlohmann::json& j) {
  if (j.is_number_unsigned()) {
    return j.get<uint64_t>() >= 1 && j.get<uint64_t>() <= uint64_t{INT64_MAX};
  }
  return j.is_number_integer() && j.get<int64_t>() >= 1;
}

absl::StatusOr<FileEntry> FileFromJson(const nlohmann::json& json,
                                       const std::string& field) {
  if (!json.is_object()) return FieldError(field, "expected an object");
  FileEntry file;
  const std::string path_field = field + ".path";
  auto path = Get(json, "path", path_field, IsString, "a string");
  if (!path.ok()) return path.status();
  file.path = (*path)->get<std::string>();
  if (absl::Status s = CheckRelativePath(path_field, file.path); !s.ok()) {
    return s;
  }
  auto size = Get(json, "size", field + ".size", IsNonNegativeInt,
                  "a non-negative integer");
  if (!size.ok()) return size.status();
  file.size = (*size)->get<uint64_t>();
  auto sha = Get(json, "sha256", field + ".sha256", IsString, "a string");
  if (!sha.ok()) return sha.status();
  file.sha256 = (*sha)->get<std::string>();
  if (file.sha256.size() != 64 || !IsLowerHex(file.sha256)) {
    return FieldError(field + ".sha256",
                      "expected 64 lowercase hexadecimal characters");
  }
  return file;
}

}  // namespace

absl::string_view KindName(Kind kind) {
  return kind == Kind::kWeights ? "weights" : "map";
}

absl::StatusOr<Kind> ParseKind(absl::string_view name) {
  if (name == "weights") return Kind::kWeights;
  if (name == "map") return Kind::kMap;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown kind '", name, "' (expected weights or map)"));
}

bool IsValidSceneName(absl::string_view scene) {
  if (scene.empty() || scene.size() > 64) return false;
  if (!absl::ascii_isalnum(static_cast<unsigned char>(scene.front()))) {
    return false;
  }
  for (const char c : scene) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '_' &&
        c != '-' && c != '.') {
      return false;
    }
  }
  return true;
}

nlohmann::json ManifestToJson(const Manifest& manifest) {
  nlohmann::json json = nlohmann::json::object();
  json["format_version"] = manifest.format_version;
  json["kind"] = std::string(KindName(manifest.kind));
  if (manifest.kind == Kind::kMap) json["scene"] = manifest.scene;
  json["version"] = manifest.version;
  json["created"] =
      absl::FormatTime(kTimeFormat, manifest.created, absl::UTCTimeZone());
  nlohmann::json files = nlohmann::json::array();
  for (const FileEntry& f : manifest.files) {
    files.push_back({{"path", f.path}, {"size", f.size}, {"sha256", f.sha256}});
  }
  json["files"] = std::move(files);
  json["metadata"] = manifest.metadata;
  return json;
}

absl::StatusOr<Manifest> ManifestFromJson(const nlohmann::json& json) {
  if (!json.is_object()) return FieldError("manifest", "expected an object");
  Manifest m;

  auto format = Get(json, "format_version", "format_version", IsPositiveInt,
                    "a positive integer");
  if (!format.ok()) return format.status();
  if ((*format)->get<int64_t>() > Manifest::kFormatVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat("format_version: ", (*format)->get<int64_t>(),
                     " is newer than this reader supports (",
                     Manifest::kFormatVersion, ")"));
  }
  m.format_version = (*format)->get<int>();

  auto kind = Get(json, "kind", "kind", IsString, "a string");
  if (!kind.ok()) return kind.status();
  auto parsed_kind = ParseKind((*kind)->get<std::string>());
  if (!parsed_kind.ok()) {
    return FieldError("kind", parsed_kind.status().message());
  }
  m.kind = *parsed_kind;

  const auto scene = json.find("scene");
  if (m.kind == Kind::kMap) {
    if (scene == json.end()) return FieldError("scene", "missing");
    if (!scene->is_string() || !IsValidSceneName(scene->get<std::string>())) {
      return FieldError("scene",
                        "expected a scene name ([A-Za-z0-9_.-]{1,64})");
    }
    m.scene = scene->get<std::string>();
  } else if (scene != json.end() &&
             !(scene->is_string() && scene->get<std::string>().empty())) {
    return FieldError("scene", "must be absent for kind weights");
  }

  auto version =
      Get(json, "version", "version", IsPositiveInt, "a positive integer");
  if (!version.ok()) return version.status();
  m.version = (*version)->get<int64_t>();

  auto created = Get(json, "created", "created", IsString, "a string");
  if (!created.ok()) return created.status();
  std::string error;
  const std::string created_text = (*created)->get<std::string>();
  if (created_text.empty() || created_text.back() != 'Z' ||
      !absl::ParseTime(absl::RFC3339_full, created_text, &m.created, &error)) {
    return FieldError("created", absl::StrCat("expected RFC 3339 UTC time like "
                                              "2026-12-12T09:47:00Z, got '",
                                              created_text, "'"));
  }

  auto files = Get(
      json, "files", "files",
      [](const nlohmann::json& j) { return j.is_array(); }, "an array");
  if (!files.ok()) return files.status();
  std::set<std::string> seen;
  for (size_t i = 0; i < (*files)->size(); ++i) {
    const std::string field = absl::StrCat("files[", i, "]");
    auto file = FileFromJson((**files)[i], field);
    if (!file.ok()) return file.status();
    if (!seen.insert(file->path).second) {
      return FieldError(field + ".path",
                        absl::StrCat("'", file->path, "' listed twice"));
    }
    m.files.push_back(*std::move(file));
  }

  auto metadata = Get(
      json, "metadata", "metadata",
      [](const nlohmann::json& j) { return j.is_object(); }, "an object");
  if (!metadata.ok()) return metadata.status();
  m.metadata = **metadata;
  return m;
}

absl::StatusOr<std::string> SerializeManifest(const Manifest& manifest) {
  try {
    return ManifestToJson(manifest).dump(2) + "\n";
  } catch (const nlohmann::json::type_error& e) {
    // dump() refuses strings that are not valid UTF-8.
    return absl::InvalidArgumentError(
        absl::StrCat("manifest cannot be written as JSON: ", e.what()));
  }
}

absl::StatusOr<Manifest> ParseManifest(absl::string_view text) {
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::parse_error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("not valid JSON at byte ", e.byte, ": ", e.what()));
  } catch (const nlohmann::json::exception& e) {
    // Not only parse_error: a number beyond double ("1e400") throws
    // out_of_range (found by fuzz/manifest_fuzzer.cc; it terminated the
    // process that scanned such a manifest).
    return absl::InvalidArgumentError(
        absl::StrCat("not valid JSON: ", e.what()));
  }
  return ManifestFromJson(json);
}

}  // namespace dcm::store

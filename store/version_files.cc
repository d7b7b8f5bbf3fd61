#include "store/version_files.h"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <set>

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "store/fs_util.h"
#include "store/sha256.h"

namespace dcm::store::internal {
namespace {

std::string Join(absl::string_view dir, absl::string_view name) {
  return absl::StrCat(dir, "/", name);
}

// The content of a directory tree, as '/'-separated paths relative to it.
struct Tree {
  std::vector<std::string> files;  // Regular files, sorted.
  std::vector<std::string> dirs;   // Subdirectories (not the top), sorted.
  std::vector<std::string> other;  // Symlinks, sockets, devices, ...
};

absl::Status WalkInto(const std::string& top, const std::string& relative,
                      Tree& tree) {
  const std::string dir = relative.empty() ? top : Join(top, relative);
  ASSIGN_OR_RETURN(const std::vector<DirEntry> entries, ListDirectory(dir));
  for (const DirEntry& e : entries) {
    const std::string path = relative.empty() ? e.name : Join(relative, e.name);
    switch (e.type) {
      case DirEntry::Type::kRegular:
        tree.files.push_back(path);
        break;
      case DirEntry::Type::kDirectory:
        tree.dirs.push_back(path);
        RETURN_IF_ERROR(WalkInto(top, path, tree));
        break;
      default:
        tree.other.push_back(path);
        break;
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Tree> WalkTree(const std::string& top) {
  Tree tree;
  RETURN_IF_ERROR(WalkInto(top, "", tree));
  std::sort(tree.files.begin(), tree.files.end());
  std::sort(tree.dirs.begin(), tree.dirs.end());
  return tree;
}

}  // namespace

absl::StatusOr<std::vector<FileEntry>> HashAndSyncFiles(const std::string& dir,
                                                        bool skip_manifest) {
  ASSIGN_OR_RETURN(const Tree tree, WalkTree(dir));
  if (!tree.other.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(Join(dir, tree.other.front()),
                     ": not a regular file or directory (symlinks are not "
                     "allowed in a version)"));
  }
  std::vector<FileEntry> files;
  for (const std::string& path : tree.files) {
    if (path == kManifestFileName) {
      if (skip_manifest) continue;
      return absl::InvalidArgumentError(
          absl::StrCat(Join(dir, path), ": the name ", kManifestFileName,
                       " is reserved for the store at the top of a version"));
    }
    const std::string full = Join(dir, path);
    ASSIGN_OR_RETURN(const FileDigest digest, Sha256File(full));
    RETURN_IF_ERROR(FsyncPath(full));
    files.push_back(FileEntry{path, digest.size, digest.sha256});
  }
  if (files.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": no files to publish"));
  }
  for (const std::string& sub : tree.dirs) {
    RETURN_IF_ERROR(FsyncPath(Join(dir, sub)));
  }
  return files;
}

absl::Status VerifyFiles(const std::string& dir, const Manifest& manifest) {
  ASSIGN_OR_RETURN(const Tree tree, WalkTree(dir));
  std::set<std::string> listed;
  std::set<std::string> needed_dirs;
  for (const FileEntry& f : manifest.files) {
    listed.insert(f.path);
    for (size_t slash = f.path.find('/'); slash != std::string::npos;
         slash = f.path.find('/', slash + 1)) {
      needed_dirs.insert(f.path.substr(0, slash));
    }
  }
  const std::set<std::string> present(tree.files.begin(), tree.files.end());
  for (const FileEntry& f : manifest.files) {
    if (present.count(f.path) == 0) {
      return absl::DataLossError(absl::StrCat(
          Join(dir, f.path), ": listed in the manifest but missing",
          std::find(tree.other.begin(), tree.other.end(), f.path) !=
                  tree.other.end()
              ? " (not a regular file)"
              : ""));
    }
  }
  for (const std::string& path : tree.files) {
    if (path != kManifestFileName && listed.count(path) == 0) {
      return absl::DataLossError(absl::StrCat(
          Join(dir, path), ": unexpected file, not in the manifest"));
    }
  }
  if (!tree.other.empty()) {
    return absl::DataLossError(absl::StrCat(
        Join(dir, tree.other.front()), ": unexpected symlink or special file"));
  }
  for (const std::string& path : tree.dirs) {
    if (needed_dirs.count(path) == 0) {
      return absl::DataLossError(absl::StrCat(
          Join(dir, path), ": unexpected directory, not in the manifest"));
    }
  }
  // Sizes first: a truncated copy is found without hashing anything.
  for (const FileEntry& f : manifest.files) {
    const std::string full = Join(dir, f.path);
    struct stat st;
    if (::lstat(full.c_str(), &st) != 0) {
      return ErrnoStatus(errno, "lstat", full);
    }
    const uint64_t size = static_cast<uint64_t>(st.st_size);
    if (size != f.size) {
      return absl::DataLossError(
          absl::StrCat(full, ": ", size < f.size ? "truncated" : "grown", ": ",
                       size, " bytes, manifest says ", f.size));
    }
  }
  for (const FileEntry& f : manifest.files) {
    const std::string full = Join(dir, f.path);
    ASSIGN_OR_RETURN(const FileDigest digest, Sha256File(full));
    if (digest.size != f.size) {
      return absl::DataLossError(
          absl::StrCat(full, ": changed while read: ", digest.size,
                       " bytes, manifest says ", f.size));
    }
    if (digest.sha256 != f.sha256) {
      return absl::DataLossError(absl::StrCat(full, ": corrupt: sha256 ",
                                              digest.sha256, ", manifest says ",
                                              f.sha256));
    }
  }
  return absl::OkStatus();
}

}  // namespace dcm::store::internal

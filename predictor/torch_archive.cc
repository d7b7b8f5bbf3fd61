// The zip is read with libzip (Debian libzip-dev), which checks the headers'
// consistency and every record's CRC; the pickles run on
// predictor/torch_pickle.h's model of LibTorch's unpickler.
#include "predictor/torch_archive.h"

#include <zip.h>

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "predictor/torch_pickle.h"

namespace dcm::predictor {
namespace {

using internal::PickleKind;
using internal::PickleValue;

struct ZipCloser {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct ZipFileCloser {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};

std::string ZipError(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string message = zip_error_strerror(&error);
  zip_error_fini(&error);
  return message;
}

// What one pass over an archive's records keeps.
struct Scan {
  std::map<std::string, int64_t, std::less<>> sizes;  // every record
  std::vector<std::pair<std::string, std::string>> pickles;
  // Stored records under "<dir>/data/", if asked for.
  std::map<std::string, std::shared_ptr<const std::string>, std::less<>> data;
};

// Reads every record of `file` in full (libzip checks each CRC as the read
// reaches the end) and keeps what `out` asks for.
absl::Status ScanZip(const std::string& file, const ArchiveLimits& limits,
                     bool keep_data, Scan* out) {
  int code = 0;
  std::unique_ptr<zip_t, ZipCloser> zip(
      zip_open(file.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code));
  if (zip == nullptr) {
    if (code == ZIP_ER_NOENT || code == ZIP_ER_OPEN) {
      return absl::NotFoundError(absl::StrCat(file, ": ", ZipError(code)));
    }
    return absl::DataLossError(
        absl::StrCat(file, ": not a LibTorch archive: ", ZipError(code)));
  }
  const zip_int64_t count = zip_get_num_entries(zip.get(), 0);
  if (count <= 0 || count > limits.max_records) {
    return absl::DataLossError(
        absl::StrCat(file, ": ", count, " records (1 to ", limits.max_records, ")"));
  }
  std::vector<char> buffer(1 << 16);
  for (zip_int64_t i = 0; i < count; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    constexpr zip_uint64_t kNeeded = ZIP_STAT_NAME | ZIP_STAT_SIZE |
                                     ZIP_STAT_COMP_SIZE | ZIP_STAT_COMP_METHOD |
                                     ZIP_STAT_ENCRYPTION_METHOD;
    if (zip_stat_index(zip.get(), i, 0, &st) != 0 || (st.valid & kNeeded) != kNeeded) {
      return absl::DataLossError(absl::StrCat(file, ": record ", i, " is unreadable"));
    }
    const std::string name = st.name;
    const std::string what = absl::StrCat(file, ": record ", name);
    if (st.encryption_method != ZIP_EM_NONE)
      return absl::DataLossError(absl::StrCat(what, " is encrypted"));
    if (st.comp_method == ZIP_CM_STORE) {
      if (st.size != st.comp_size)
        return absl::DataLossError(absl::StrCat(
            what, " is stored with size ", st.size, " != ", st.comp_size));
    } else if (st.comp_method == ZIP_CM_DEFLATE) {
      if (st.size > static_cast<zip_uint64_t>(limits.max_deflated_bytes))
        return absl::DataLossError(absl::StrCat(what, " inflates to ", st.size,
                                                " bytes (limit ", limits.max_deflated_bytes, ")"));
    } else {
      return absl::DataLossError(
          absl::StrCat(what, " uses compression method ", st.comp_method));
    }
    const bool is_pickle = absl::EndsWith(name, ".pkl");
    if (is_pickle && st.size > static_cast<zip_uint64_t>(limits.max_pickle_bytes))
      return absl::DataLossError(absl::StrCat(what, " is a pickle of ", st.size,
                                              " bytes (limit ", limits.max_pickle_bytes, ")"));
    if (!out->sizes.emplace(name, static_cast<int64_t>(st.size)).second)
      return absl::DataLossError(absl::StrCat(what, " appears twice"));
    // A stored record's size is bounded by the file's: keeping it costs at
    // most the file's bytes.
    const bool keep = is_pickle || (keep_data && st.comp_method == ZIP_CM_STORE &&
                                    absl::StrContains(name, "/data/"));

    std::unique_ptr<zip_file_t, ZipFileCloser> in(zip_fopen_index(zip.get(), i, 0));
    if (in == nullptr) {
      return absl::DataLossError(
          absl::StrCat(what, ": ", zip_strerror(zip.get())));
    }
    std::string content;
    if (keep) content.reserve(st.size);
    zip_uint64_t total = 0;
    while (true) {
      const zip_int64_t got = zip_fread(in.get(), buffer.data(), buffer.size());
      if (got < 0)
        return absl::DataLossError(absl::StrCat(what, ": ", zip_file_strerror(in.get())));
      if (got == 0) break;
      total += static_cast<zip_uint64_t>(got);
      if (total > st.size)
        return absl::DataLossError(absl::StrCat(what, " holds more than its ", st.size, " bytes"));
      if (keep) content.append(buffer.data(), static_cast<size_t>(got));
    }
    if (total != st.size) {
      return absl::DataLossError(
          absl::StrCat(what, " holds ", total, " of its ", st.size, " bytes"));
    }
    if (is_pickle) {
      out->pickles.emplace_back(name, std::move(content));
    } else if (keep) {
      out->data.emplace(name, std::make_shared<const std::string>(std::move(content)));
    }
  }
  return absl::OkStatus();
}

// LibTorch reads "<dir>/<archive>.pkl" with its storages in
// "<dir>/<archive>/<key>".
std::string StoragePrefix(absl::string_view pickle_name) {
  return absl::StrCat(pickle_name.substr(0, pickle_name.size() - 4), "/");
}

// Runs every pickle of `scan`; `root_of` (if not null) names one whose
// final value goes to `root`.
absl::Status CheckPickles(const std::string& file, const Scan& scan,
                          const ArchiveLimits& limits,
                          absl::string_view root_of, PickleValue* root) {
  for (const auto& [name, pickle] : scan.pickles) {
    const std::string prefix = StoragePrefix(name);
    const StorageRecordSize record_size = [&](absl::string_view key) -> int64_t {
      const auto it = scan.sizes.find(absl::StrCat(prefix, key));
      return it == scan.sizes.end() ? -1 : it->second;
    };
    absl::Status s = internal::RunTorchPickle(
        pickle, record_size, absl::StrCat(file, ": record ", name), limits,
        name == root_of ? root : nullptr);
    if (!s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckTorchArchive(const std::string& file,
                               const ArchiveLimits& limits) {
  Scan scan;
  if (absl::Status s = ScanZip(file, limits, /*keep_data=*/false, &scan); !s.ok())
    return s;
  return CheckPickles(file, scan, limits, "", nullptr);
}

absl::StatusOr<std::map<std::string, TensorSpec>> ReadTensorArchive(
    const std::string& file, const ArchiveLimits& limits) {
  Scan scan;
  if (absl::Status s = ScanZip(file, limits, /*keep_data=*/true, &scan); !s.ok())
    return s;
  // OutputArchive writes every record under one top directory ("archive/",
  // or the name torch::save gives it).
  const std::string& first = scan.sizes.begin()->first;
  const std::string top = first.substr(0, first.find('/'));
  const std::string data_pkl = absl::StrCat(top, "/data.pkl");
  if (scan.sizes.count(data_pkl) == 0)
    return absl::DataLossError(absl::StrCat(file, ": no record ", data_pkl));
  PickleValue root;
  if (absl::Status s = CheckPickles(file, scan, limits, data_pkl, &root); !s.ok())
    return s;
  const std::string what = absl::StrCat(file, ": record ", data_pkl);
  if (root.kind != PickleKind::kObject || root.items == nullptr) {
    return absl::DataLossError(
        absl::StrCat(what, " does not hold a module with a state dict"));
  }
  std::map<std::string, TensorSpec> tensors;
  const std::string prefix = StoragePrefix(data_pkl);
  const std::vector<PickleValue>& items = *root.items;
  for (size_t i = 0; i + 1 < items.size(); i += 2) {
    const PickleValue& key = items[i];
    const PickleValue& value = items[i + 1];
    if (key.kind != PickleKind::kString || key.text.empty() || value.kind != PickleKind::kTensor) {
      return absl::DataLossError(absl::StrCat(
          what, ": attribute ", i / 2, " is not a named tensor"));
    }
    TensorSpec spec = *value.tensor;
    if (value.number > 0) {
      const auto it = scan.data.find(absl::StrCat(prefix, value.text));
      if (it == scan.data.end()) {
        return absl::DataLossError(absl::StrCat(what, ": attribute '", key.text,
                                                "' has no stored record"));
      }
      spec.storage = it->second;
    } else {
      spec.storage = std::make_shared<const std::string>();
    }
    if (!tensors.emplace(key.text, std::move(spec)).second) {
      return absl::DataLossError(
          absl::StrCat(what, ": attribute '", key.text, "' appears twice"));
    }
  }
  return tensors;
}
}  // namespace dcm::predictor

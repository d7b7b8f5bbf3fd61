// The one way LibTorch exceptions become absl::Status values at a module
// boundary (STYLE.md item 5). Header-only; includes no LibTorch header of its
// own beyond c10's exception type.
#ifndef DCM_PREDICTOR_TORCH_CALL_H_
#define DCM_PREDICTOR_TORCH_CALL_H_

#include <c10/util/Exception.h>

#include <exception>
#include <ostream>
#include <sstream>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/file.h"

namespace dcm::predictor {

// Runs `f`, which returns absl::Status or absl::StatusOr<T>, and turns a
// c10::Error or std::exception it throws into a `code` error "what: ...".
template <typename F>
auto TorchCall(absl::string_view what, F&& f,
               absl::StatusCode code = absl::StatusCode::kInternal)
    -> decltype(f()) {
  try {
    return f();
  } catch (const c10::Error& e) {
    return absl::Status(code,
                        absl::StrCat(what, ": ", e.what_without_backtrace()));
  } catch (const std::exception& e) {
    return absl::Status(code, absl::StrCat(what, ": ", e.what()));
  }
}

// Writes what `save(std::ostream&)` serialises (torch::save(value, out),
// OutputArchive::save_to(out)) to `file`: into memory first, then to disk
// with dcm::WriteFile, so a full disk is a RESOURCE_EXHAUSTED status naming
// the file. Writing through LibTorch's file writer instead terminates the
// process on a failed write (common/file.h WriteFile).
template <typename Save>
absl::Status SaveToFile(const std::string& file, Save&& save) {
  std::ostringstream out;
  absl::Status s = TorchCall(file, [&]() -> absl::Status {
    save(out);
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return WriteFile(file, out.str());
}

}  // namespace dcm::predictor

#endif  // DCM_PREDICTOR_TORCH_CALL_H_

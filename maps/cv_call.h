// Internal to dcm_maps: the one place where OpenCV exceptions become
// absl::Status (STYLE.md section 5). Not part of the public API.
#ifndef DCM_MAPS_CV_CALL_H_
#define DCM_MAPS_CV_CALL_H_

#include <exception>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace dcm::maps::internal {

// Runs `f` (returning absl::Status or absl::StatusOr<T>) and turns a
// cv::Exception or other std::exception thrown by it into INTERNAL, prefixed
// with `what`.
template <typename F>
auto CvCall(absl::string_view what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const cv::Exception& e) {
    return absl::InternalError(
        absl::StrCat(what, ": OpenCV error in ", e.func, ": ", e.err));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(what, ": ", e.what()));
  }
}

}  // namespace dcm::maps::internal

#endif  // DCM_MAPS_CV_CALL_H_

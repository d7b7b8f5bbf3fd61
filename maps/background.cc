#include "maps/background.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <system_error>
#include <utility>
#if DCM_HAVE_VIDEOIO
#include <opencv2/videoio.hpp>
#endif

#include "absl/strings/str_cat.h"
#include "common/status.h"
#include "maps/cv_call.h"

namespace dcm::maps {
namespace {

namespace fs = std::filesystem;

std::string SizeString(const cv::Mat& m) {
  return absl::StrCat(m.cols, "x", m.rows, "x", m.channels());
}

// Returns min(n, k) indices in [0, n): the middle of k equal slices.
std::vector<int> SampleIndices(int n, int k) {
  std::vector<int> out;
  if (n <= k) {
    for (int i = 0; i < n; ++i) out.push_back(i);
    return out;
  }
  for (int j = 0; j < k; ++j) {
    out.push_back(static_cast<int>((2LL * j + 1) * n / (2LL * k)));
  }
  return out;
}

absl::Status CheckOptions(const BackgroundOptions& options) {
  if (options.max_frames < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_frames must be >= 1, got ", options.max_frames));
  }
  return absl::OkStatus();
}

// Median of all of `frames`, which are known to be non-empty, 8-bit and of
// one size and type.
cv::Mat MedianUnchecked(const std::vector<cv::Mat>& frames) {
  const int n = static_cast<int>(frames.size());
  const int rows = frames[0].rows;
  const int row_len = frames[0].cols * frames[0].channels();
  const int rank = (n - 1) / 2;  // Lower median for even n.
  cv::Mat out(frames[0].size(), frames[0].type());
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    std::vector<uchar> values(n);
    std::vector<const uchar*> in(n);
    for (int r = range.start; r < range.end; ++r) {
      for (int i = 0; i < n; ++i) in[i] = frames[i].ptr<uchar>(r);
      uchar* dst = out.ptr<uchar>(r);
      for (int e = 0; e < row_len; ++e) {
        for (int i = 0; i < n; ++i) values[i] = in[i][e];
        std::nth_element(values.begin(), values.begin() + rank, values.end());
        dst[e] = values[rank];
      }
    }
  });
  return out;
}

bool IsFrameFileName(const std::string& name) {
  static const std::set<std::string> kExtensions = {".png", ".jpg", ".jpeg",
                                                    ".bmp", ".tif", ".tiff",
                                                    ".ppm", ".pgm", ".webp"};
  if (name.empty() || name[0] == '.') return false;
  std::string ext = fs::path(name).extension().string();
  for (char& c : ext)
    c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return kExtensions.count(ext) > 0;
}

absl::StatusOr<std::vector<std::string>> ListFrameFiles(
    const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrCat("frame folder not found: ", dir));
  }
  std::vector<std::string> names;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end;
       it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    std::string name = it->path().filename().string();
    if (IsFrameFileName(name)) names.push_back(std::move(name));
  }
  if (ec) {
    return absl::InternalError(
        absl::StrCat("cannot list ", dir, ": ", ec.message()));
  }
  std::sort(names.begin(), names.end());
  if (names.empty()) {
    return absl::NotFoundError(absl::StrCat("no image files in ", dir));
  }
  return names;
}

absl::StatusOr<cv::Mat> MedianOfFolderImpl(const std::string& dir,
                                           const BackgroundOptions& options) {
  ASSIGN_OR_RETURN(std::vector<std::string> names, ListFrameFiles(dir));
  const std::vector<int> picked =
      SampleIndices(static_cast<int>(names.size()), options.max_frames);
  std::vector<cv::Mat> frames;
  frames.reserve(picked.size());
  for (int index : picked) {
    const std::string path = (fs::path(dir) / names[index]).string();
    cv::Mat frame = cv::imread(path, cv::IMREAD_COLOR);
    if (frame.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot decode image ", path));
    }
    if (!frames.empty() && frame.size() != frames[0].size()) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", path, " is ", SizeString(frame), " but ",
                       (fs::path(dir) / names[picked[0]]).string(), " is ",
                       SizeString(frames[0])));
    }
    frames.push_back(std::move(frame));
    if (options.progress) {
      options.progress(static_cast<int>(frames.size()),
                       static_cast<int>(picked.size()));
    }
  }
  return MedianUnchecked(frames);
}

#if DCM_HAVE_VIDEOIO
absl::StatusOr<cv::Mat> MedianOfVideoImpl(const std::string& path,
                                          const BackgroundOptions& options) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("video not found: ", path));
  }
  cv::VideoCapture capture(path);
  if (!capture.isOpened()) {
    return absl::NotFoundError(absl::StrCat("cannot open video ", path));
  }
  int count = static_cast<int>(capture.get(cv::CAP_PROP_FRAME_COUNT));
  if (count <= 0) {  // The container does not say: count in a first pass.
    count = 0;
    while (capture.grab()) ++count;
    capture.release();
    if (!capture.open(path)) {
      return absl::NotFoundError(absl::StrCat("cannot reopen video ", path));
    }
  }
  const std::vector<int> picked = SampleIndices(count, options.max_frames);
  std::vector<cv::Mat> frames;
  frames.reserve(picked.size());
  size_t next = 0;
  for (int index = 0; next < picked.size() && capture.grab(); ++index) {
    if (index != picked[next]) continue;
    ++next;
    cv::Mat frame;
    if (!capture.retrieve(frame) || frame.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("cannot decode frame ", index, " of ", path));
    }
    if (frame.depth() != CV_8U ||
        (!frames.empty() && (frame.size() != frames[0].size() ||
                             frame.type() != frames[0].type()))) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", index, " of ", path, " is ", SizeString(frame),
                       frames.empty() ? " and not 8-bit" : " unlike frame 0"));
    }
    frames.push_back(frame.clone());  // retrieve() may reuse its buffer.
    if (options.progress) {
      options.progress(static_cast<int>(frames.size()),
                       static_cast<int>(picked.size()));
    }
  }
  if (frames.empty()) {
    return absl::NotFoundError(absl::StrCat("no frames in video ", path));
  }
  return MedianUnchecked(frames);
}
#endif

}  // namespace

absl::StatusOr<cv::Mat> MedianOfFrames(const std::vector<cv::Mat>& frames,
                                       const BackgroundOptions& options) {
  RETURN_IF_ERROR(CheckOptions(options));
  if (frames.empty()) return absl::InvalidArgumentError("no frames");
  for (size_t i = 0; i < frames.size(); ++i) {
    const cv::Mat& f = frames[i];
    if (f.empty() || f.depth() != CV_8U || f.dims != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", i, " is empty or not an 8-bit 2-D image"));
    }
    if (f.size() != frames[0].size() || f.type() != frames[0].type()) {
      return absl::InvalidArgumentError(
          absl::StrCat("frame ", i, " is ", SizeString(f), " but frame 0 is ",
                       SizeString(frames[0])));
    }
  }
  return internal::CvCall("MedianOfFrames", [&]() -> absl::StatusOr<cv::Mat> {
    std::vector<cv::Mat> picked;
    for (int i :
         SampleIndices(static_cast<int>(frames.size()), options.max_frames)) {
      picked.push_back(frames[i]);  // Shallow: shares the pixels.
    }
    return MedianUnchecked(picked);
  });
}

absl::StatusOr<cv::Mat> MedianOfFolder(const std::string& dir,
                                       const BackgroundOptions& options) {
  RETURN_IF_ERROR(CheckOptions(options));
  return internal::CvCall(absl::StrCat("MedianOfFolder(", dir, ")"),
                          [&] { return MedianOfFolderImpl(dir, options); });
}

absl::StatusOr<cv::Mat> MedianOfVideo(const std::string& path,
                                      const BackgroundOptions& options) {
  RETURN_IF_ERROR(CheckOptions(options));
#if DCM_HAVE_VIDEOIO
  return internal::CvCall(absl::StrCat("MedianOfVideo(", path, ")"),
                          [&] { return MedianOfVideoImpl(path, options); });
#else
  return absl::UnimplementedError(
      absl::StrCat("cannot read ", path, ": built without OpenCV videoio"));
#endif
}

bool HaveVideoSupport() {
#if DCM_HAVE_VIDEOIO
  return true;
#else
  return false;
#endif
}

}  // namespace dcm::maps

#include "maps/background.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#if DCM_HAVE_VIDEOIO
#include <opencv2/videoio.hpp>
#endif

#include "absl/strings/str_format.h"
#include "common/rng.h"
#include "maps/test_util.h"

namespace dcm::maps {
namespace {

using ::testing::HasSubstr;

constexpr int kWidth = 96;
constexpr int kHeight = 80;
constexpr int kFrames = 15;
constexpr int kBlobRadius = 6;

// A static BGR background: smooth gradients plus a checker pattern.
cv::Mat Background() {
  cv::Mat bg(kHeight, kWidth, CV_8UC3);
  for (int r = 0; r < kHeight; ++r) {
    for (int c = 0; c < kWidth; ++c) {
      const int checker = ((r / 8 + c / 8) % 2) * 60;
      bg.at<cv::Vec3b>(r, c) = cv::Vec3b(40 + c, 40 + 2 * r, 70 + checker);
    }
  }
  return bg;
}

// Centre of blob `k` in frame `f`: three blobs crossing the image on their own
// rows / diagonals, 8 px per frame, so no pixel is covered in half the frames.
cv::Point BlobCentre(int k, int f) {
  const int x = -10 + 8 * f;
  switch (k) {
    case 0:
      return {x, 15};
    case 1:
      return {kWidth - x, 40};
    default:
      return {x, 10 + (x * 3) / 5};
  }
}

// Frames of the background with moving blobs and +-`noise` per-pixel noise.
// `coverage`, if not null, receives per pixel the number of frames a blob hid.
std::vector<cv::Mat> Frames(int noise, cv::Mat* coverage = nullptr) {
  const cv::Mat bg = Background();
  Rng rng(7);
  std::vector<cv::Mat> frames;
  if (coverage != nullptr) *coverage = cv::Mat::zeros(bg.size(), CV_32S);
  for (int f = 0; f < kFrames; ++f) {
    cv::Mat frame = bg.clone();
    for (int r = 0; r < kHeight; ++r) {
      for (int c = 0; c < kWidth; ++c) {
        for (int ch = 0; ch < 3; ++ch) {
          const int delta =
              static_cast<int>(rng.UniformInt(2 * noise + 1)) - noise;
          frame.at<cv::Vec3b>(r, c)[ch] =
              cv::saturate_cast<uchar>(frame.at<cv::Vec3b>(r, c)[ch] + delta);
        }
      }
    }
    cv::Mat hidden = cv::Mat::zeros(bg.size(), CV_8U);
    for (int k = 0; k < 3; ++k) {
      const cv::Scalar colour(250 - 80 * k, 30 * k, 200);
      cv::circle(frame, BlobCentre(k, f), kBlobRadius, colour, cv::FILLED);
      cv::circle(hidden, BlobCentre(k, f), kBlobRadius, cv::Scalar(1),
                 cv::FILLED);
    }
    if (coverage != nullptr)
      cv::add(*coverage, hidden, *coverage, cv::noArray(), CV_32S);
    frames.push_back(frame);
  }
  return frames;
}

double MaxAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  return cv::norm(a, b, cv::NORM_INF);
}

TEST(MedianOfFramesTest, RemovesMovingBlobs) {
  cv::Mat coverage;
  const std::vector<cv::Mat> frames = Frames(/*noise=*/2, &coverage);
  double most_hidden = 0;
  cv::minMaxLoc(coverage, nullptr, &most_hidden);
  ASSERT_LT(most_hidden, kFrames / 2.0)
      << "test setup: a pixel is hidden too often";
  ASSERT_GT(most_hidden, 0);

  const absl::StatusOr<cv::Mat> median = MedianOfFrames(frames);
  ASSERT_TRUE(median.ok()) << median.status();
  EXPECT_EQ(median->type(), CV_8UC3);
  EXPECT_LE(MaxAbsDiff(*median, Background()), 2.0);

  // The mean, by contrast, keeps ghosts of the blobs.
  cv::Mat sum = cv::Mat::zeros(frames[0].size(), CV_32FC3);
  for (const cv::Mat& f : frames) cv::accumulate(f, sum);
  cv::Mat mean;
  sum.convertTo(mean, CV_8UC3, 1.0 / frames.size());
  EXPECT_GT(MaxAbsDiff(mean, Background()), 20.0);
}

TEST(MedianOfFramesTest, EvenCountTakesLowerMedian) {
  std::vector<cv::Mat> frames;
  for (int v : {40, 10, 30, 20})
    frames.push_back(cv::Mat(2, 3, CV_8UC1, cv::Scalar(v)));
  const absl::StatusOr<cv::Mat> median = MedianOfFrames(frames);
  ASSERT_TRUE(median.ok()) << median.status();
  EXPECT_EQ(cv::countNonZero(*median != 20), 0);
}

TEST(MedianOfFramesTest, SamplesAtMostMaxFramesEvenly) {
  std::vector<cv::Mat> frames;
  for (int v = 0; v < 10; ++v)
    frames.push_back(cv::Mat(2, 2, CV_8UC1, cv::Scalar(v)));
  // Slices of 10 / 3: indices 1, 5, 8; their median is 5.
  const absl::StatusOr<cv::Mat> median =
      MedianOfFrames(frames, {.max_frames = 3});
  ASSERT_TRUE(median.ok()) << median.status();
  EXPECT_EQ(median->at<uchar>(0, 0), 5);
}

TEST(MedianOfFramesTest, RefusesBadInput) {
  EXPECT_EQ(MedianOfFrames({}).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<cv::Mat> frames(3, cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3)));
  frames[2] = cv::Mat(4, 5, CV_8UC3);
  absl::Status status = MedianOfFrames(frames).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("frame 2"));
  frames[2] = cv::Mat(4, 4, CV_32FC3);
  EXPECT_EQ(MedianOfFrames(frames).status().code(),
            absl::StatusCode::kInvalidArgument);
  frames.pop_back();
  EXPECT_EQ(MedianOfFrames(frames, {.max_frames = 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(MedianOfFolderTest, ReadsSortedImagesAndIgnoresOtherFiles) {
  const testing_util::TestDir tmp;
  const std::string& dir = tmp.path();
  const std::vector<cv::Mat> frames = Frames(/*noise=*/0);
  for (size_t i = 0; i < frames.size(); ++i) {
    ASSERT_TRUE(
        cv::imwrite(absl::StrFormat("%s/frame_%03d.png", dir, i), frames[i]));
  }
  std::ofstream(dir + "/README.txt") << "not a frame";
  std::ofstream(dir + "/.hidden.png") << "not a frame either";
  std::filesystem::create_directory(dir + "/sub.png");

  int calls = 0;
  int last_total = 0;
  BackgroundOptions options;
  options.progress = [&](int done, int total) {
    ++calls;
    EXPECT_EQ(done, calls);
    last_total = total;
  };
  const absl::StatusOr<cv::Mat> median = MedianOfFolder(dir, options);
  ASSERT_TRUE(median.ok()) << median.status();
  EXPECT_EQ(MaxAbsDiff(*median, Background()), 0.0);
  EXPECT_EQ(calls, kFrames);
  EXPECT_EQ(last_total, kFrames);
}

TEST(MedianOfFolderTest, NamesTheFileOfAnotherSize) {
  const testing_util::TestDir tmp;
  const std::string& dir = tmp.path();
  const cv::Mat frame(8, 8, CV_8UC3, cv::Scalar(1, 2, 3));
  ASSERT_TRUE(cv::imwrite(dir + "/a.png", frame));
  ASSERT_TRUE(
      cv::imwrite(dir + "/b.png", cv::Mat(8, 9, CV_8UC3, cv::Scalar(0))));
  const absl::Status status = MedianOfFolder(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("b.png"));

  std::ofstream(dir + "/c.png") << "garbage";
  std::filesystem::remove(dir + "/b.png");
  EXPECT_THAT(MedianOfFolder(dir).status().message(), HasSubstr("c.png"));
}

TEST(MedianOfFolderTest, MissingOrEmptyFolderIsNotFound) {
  const testing_util::TestDir tmp;
  const std::string& dir = tmp.path();
  EXPECT_EQ(MedianOfFolder(dir + "/nope").status().code(),
            absl::StatusCode::kNotFound);
  std::ofstream(dir + "/notes.txt") << "x";
  EXPECT_EQ(MedianOfFolder(dir).status().code(), absl::StatusCode::kNotFound);
}

TEST(MedianOfVideoTest, ReadsMjpgAvi) {
  if (!HaveVideoSupport()) GTEST_SKIP() << "built without OpenCV videoio";
#if DCM_HAVE_VIDEOIO
  const testing_util::TestDir tmp;
  const std::string path = tmp.path() + "/scene.avi";
  {
    cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'),
                           10.0, cv::Size(kWidth, kHeight));
    if (!writer.isOpened())
      GTEST_SKIP() << "this OpenCV cannot write MJPG .avi";
    writer.set(cv::VIDEOWRITER_PROP_QUALITY, 100);
    for (const cv::Mat& frame : Frames(/*noise=*/0)) writer.write(frame);
  }
  int calls = 0;
  BackgroundOptions options{.max_frames = 64,
                            .progress = [&](int, int) { ++calls; }};
  const absl::StatusOr<cv::Mat> median = MedianOfVideo(path, options);
  ASSERT_TRUE(median.ok()) << median.status();
  EXPECT_EQ(calls, kFrames);
  ASSERT_EQ(median->size(), cv::Size(kWidth, kHeight));
  // JPEG is lossy (about 13 at the checker edges here, 3 on average), but a
  // blob left over would differ from the background by 100 or more.
  EXPECT_LE(MaxAbsDiff(*median, Background()), 25.0);
  cv::Mat diff;
  cv::absdiff(*median, Background(), diff);
  const cv::Scalar mean_diff = cv::mean(diff);
  EXPECT_LE((mean_diff[0] + mean_diff[1] + mean_diff[2]) / 3, 5.0);
  EXPECT_EQ(MedianOfVideo(path + ".missing").status().code(),
            absl::StatusCode::kNotFound);
#endif
}

}  // namespace
}  // namespace dcm::maps

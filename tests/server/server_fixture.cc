// The only torch-including file of server_e2e_test.
#include "tests/server/server_fixture.h"

#include <grpcpp/client_context.h>

#include <chrono>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "common/geometry.h"  // serving/test_util.h uses Point2
#include "serving/test_util.h"

namespace dcm::testing {

void SaveTinyModel(const std::string& dir, uint64_t seed, bool use_labels) {
  predictor::ModelConfig config = serving::testing::TinyConfig();
  config.use_labels = use_labels;
  serving::testing::SaveTinyModel(dir, seed, config);
}

void WriteZeroMap(const std::string& file, int64_t features, int64_t height,
                  int64_t width) {
  serving::testing::WriteMapFile(file, features, height, width);
}

void UseOneTorchThread() { at::set_num_threads(1); }

std::unique_ptr<grpc::ClientContext> Context(double seconds) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() +
                  std::chrono::milliseconds(static_cast<int>(seconds * 1000)));
  return c;
}

std::string RandomPngBytes(int height, int width, int type) {
  cv::Mat image(height, width, type);
  cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
  std::vector<uchar> png;
  cv::imencode(".png", image, png);
  return std::string(png.begin(), png.end());
}

}  // namespace dcm::testing

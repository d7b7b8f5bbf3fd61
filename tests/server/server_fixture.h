// Helpers shared by the dcm-server end-to-end tests: those that need
// LibTorch (a tiny model saved in the trainer's best-dir layout) behind a
// header without torch so the test bodies compile fast, and the small gRPC
// and image helpers every test file used to define for itself (a unity
// build compiles them into one unit). Implemented in server_fixture.cc.
#ifndef DCM_TESTS_SERVER_SERVER_FIXTURE_H_
#define DCM_TESTS_SERVER_SERVER_FIXTURE_H_

#include <opencv2/core/hal/interface.h>  // CV_8UC3, without OpenCV's core

#include <cstdint>
#include <memory>
#include <string>

namespace grpc {
class ClientContext;
}  // namespace grpc

namespace dcm::testing {

// Saves a freshly initialised tiny model (seed `seed`; scenes "alpha" 64x80
// with a homography of 0.05 m/px offset (1, 2), "beta" 64x64 without) in
// `dir` as Train()'s best dir: networks, maps/<i>/map.pt, model.json.
// use_labels = false: the model of a row trained without labels.
void SaveTinyModel(const std::string& dir, uint64_t seed,
                   bool use_labels = true);

// Writes a map tensor file [features, height, width] of zeros.
void WriteZeroMap(const std::string& file, int64_t features, int64_t height,
                  int64_t width);

// Sets LibTorch to one thread.
void UseOneTorchThread();

// The PNG encoding of a height x width image of uniform random pixels of
// OpenCV type `type`.
std::string RandomPngBytes(int height, int width, int type = CV_8UC3);

// A client context whose deadline is `seconds` from now.
std::unique_ptr<grpc::ClientContext> Context(double seconds = 20);

}  // namespace dcm::testing

#endif  // DCM_TESTS_SERVER_SERVER_FIXTURE_H_

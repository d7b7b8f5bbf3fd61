// See fuzz_server.h.
#include "fuzz/fuzz_server.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>
#include <stdlib.h>

#include <cstdio>
#include <cstdlib>

#include "bench/publish_random.h"
#include "google/protobuf/stubs/logging.h"
#include "server/server.h"

namespace dcm::fuzz {
namespace {

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "fuzz server: %s\n", what.c_str());
  std::abort();
}

bool IsExpectedCode(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::NOT_FOUND:
    case grpc::StatusCode::FAILED_PRECONDITION:
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
    case grpc::StatusCode::OUT_OF_RANGE:
    case grpc::StatusCode::ALREADY_EXISTS:
      return true;
    default:
      return false;
  }
}

}  // namespace

FuzzServer& GetFuzzServer() {
  static FuzzServer* const fuzz = [] {
    // The server logs every refused request, protobuf every non-UTF-8
    // string (ReachesHandlers): millions of lines here.
    spdlog::set_level(spdlog::level::err);
    google::protobuf::SetLogHandler(nullptr);
    auto* f = new FuzzServer;
    // One store per process under /dev/shm (no disk I/O); left behind on
    // exit like libFuzzer's own artifacts: it names the process.
    char root[] = "/dev/shm/dcm-fuzz-store-XXXXXX";
    if (::mkdtemp(root) == nullptr) Die("mkdtemp");
    f->store_root = root;
    bench::RandomModelOptions options;
    options.store_root = f->store_root + "/store";
    options.model_dir = f->store_root + "/model";
    options.config.resnet_base_width = 8;
    options.config.pool_hidden = 64;
    options.config.mlp_dim = 32;
    bench::RandomScene alpha;
    alpha.name = "alpha";
    alpha.height = 64;
    alpha.width = 80;
    alpha.scale = 20;
    alpha.world_from_pixel = std::array<double, 9>{0.05, 0, 1, 0, 0.05, 2, 0, 0, 1};
    bench::RandomScene beta;
    beta.name = "beta";
    beta.height = 48;
    beta.width = 64;
    beta.scale = 16;
    options.scenes = {alpha, beta};
    const auto published = bench::PublishRandomModel(options);
    if (!published.ok()) Die(published.status().ToString());
    server::ServerOptions so;
    so.store_root = options.store_root;
    so.address = "127.0.0.1:0";
    so.metrics_address = "";
    so.max_concurrent_uploads = 1;
    so.drain_grace = absl::ZeroDuration();
    auto server = server::Server::Create(so);
    if (!server.ok()) Die(server.status().ToString());
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string((*server)->port()),
                                       grpc::InsecureChannelCredentials());
    f->server = (*server).release();
    f->predict = dcm::v1::PredictionService::NewStub(channel);
    f->admin = dcm::v1::SceneAdminService::NewStub(channel);
    f->obs_len = options.config.obs_len;
    f->pred_len = options.config.pred_len;
    f->max_samples = so.limits.max_samples;
    return f;
  }();
  return *fuzz;
}

bool ReachesHandlers(const google::protobuf::Message& message) {
  std::string bytes;
  if (!message.SerializeToString(&bytes)) return false;
  std::unique_ptr<google::protobuf::Message> parsed(message.New());
  return parsed->ParseFromString(bytes);
}

bool CheckAnswer(const char* rpc, const grpc::Status& status,
                 const google::protobuf::Message& request) {
  if (!IsExpectedCode(status.error_code())) {
    std::fprintf(stderr, "%s answered %d: %s\nto: %s\n", rpc, status.error_code(),
                 status.error_message().c_str(), request.ShortDebugString().c_str());
    std::abort();
  }
  if (!status.ok() && status.error_message().empty()) {
    std::fprintf(stderr, "%s answered %d without a message\n", rpc, status.error_code());
    std::abort();
  }
  return status.ok();
}

}  // namespace dcm::fuzz

// The in-process dcm-server of the request fuzzers (predict_request_fuzzer,
// upload_stream_fuzzer): a real server::Server on a loopback port, over a
// store holding an untrained tiny model (scenes "alpha" 64x80 with a
// homography, "beta" 48x64 without), and a channel to it. Built once per
// fuzzing process, on first use.
#ifndef DCM_FUZZ_FUZZ_SERVER_H_
#define DCM_FUZZ_FUZZ_SERVER_H_

#include <memory>
#include <string>

#include <grpcpp/support/status.h>

#include "dcm/v1/dcm.grpc.pb.h"
#include "google/protobuf/message.h"

namespace dcm::server {
class Server;
}  // namespace dcm::server

namespace dcm::fuzz {

struct FuzzServer {
  // Runs until the process exits (never destroyed).
  server::Server* server = nullptr;
  std::string store_root;
  std::unique_ptr<dcm::v1::PredictionService::Stub> predict;
  std::unique_ptr<dcm::v1::SceneAdminService::Stub> admin;
  int obs_len = 0;
  int pred_len = 0;
  int max_samples = 0;
};

// Aborts when the server cannot start (a broken setup, not a finding).
FuzzServer& GetFuzzServer();

// Whether `message` reaches a handler at all: a string field with invalid
// UTF-8 serialises (protobuf only logs it) but fails to parse on the
// server, and gRPC 1.51 then answers UNIMPLEMENTED with an empty message
// before any dcm code runs (found by predict_request_fuzzer; fuzz/README.md).
bool ReachesHandlers(const google::protobuf::Message& message);

// Checks an answer of `rpc`: its code is one a handler may answer with
// (anything else, INTERNAL, UNKNOWN, DATA_LOSS, a dropped connection, is a
// finding and aborts, printing `request`) and an error has a message.
// Returns status.ok().
bool CheckAnswer(const char* rpc, const grpc::Status& status,
                 const google::protobuf::Message& request);

}  // namespace dcm::fuzz

#endif  // DCM_FUZZ_FUZZ_SERVER_H_

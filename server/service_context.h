// What the gRPC services share: the serving core, the batcher, metrics,
// limits and the server's state flags. Owned by Server; the services hold a
// pointer. Thread-safe (the pointed-to objects are; flags are atomics).
#ifndef DCM_SERVER_SERVICE_CONTEXT_H_
#define DCM_SERVER_SERVICE_CONTEXT_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>

#include "absl/time/time.h"
#include "server/auth.h"
#include "server/batcher.h"
#include "server/metrics.h"
#include "server/validation.h"
#include "serving/model_manager.h"

namespace grpc {
class CallbackServerContext;
}

namespace dcm::server {

struct ServiceContext {
  serving::ModelManager* manager = nullptr;
  Batcher* batcher = nullptr;
  Metrics* metrics = nullptr;
  RequestLimits limits;
  // Unknown scenes get the map-free constant-velocity answer.
  bool fallback = false;
  // Largest UploadScene payload (image + labels bytes).
  int64_t max_upload_bytes = 64 << 20;
  // UploadScene calls past their header at once (ServerOptions).
  int max_concurrent_uploads = 1;
  // ServerOptions::upload_commit_hook_for_testing.
  std::function<void(grpc::CallbackServerContext*)>
      upload_commit_hook_for_testing;
  TokenAuth auth{""};
  std::string store_root;
  absl::Time started = absl::Now();
  // True once the manager's first scan is done; false again while draining.
  std::atomic<bool> ready{false};
  std::atomic<bool> draining{false};
  // Sequence lengths of the newest weights seen (fallback and GetStatus
  // before any scene serves use ModelConfig's defaults).
  std::atomic<int> obs_len{10};
  std::atomic<int> pred_len{8};
};

}  // namespace dcm::server

#endif  // DCM_SERVER_SERVICE_CONTEXT_H_

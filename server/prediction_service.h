// dcm.v1.PredictionService on gRPC's callback API: Predict and
// PredictStream hand their window to the Batcher and return; the answer is
// written from the batcher's worker thread, so no gRPC thread waits for a
// batch. Thread-safe.
#ifndef DCM_SERVER_PREDICTION_SERVICE_H_
#define DCM_SERVER_PREDICTION_SERVICE_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "server/service_context.h"

namespace spdlog {
class logger;
}

namespace dcm::server {

class PredictionServiceImpl final
    : public dcm::v1::PredictionService::CallbackService {
 public:
  // `context` is not owned and must outlive the service.
  explicit PredictionServiceImpl(ServiceContext* context);

  grpc::ServerUnaryReactor* Predict(grpc::CallbackServerContext* context,
                                    const dcm::v1::PredictRequest* request,
                                    dcm::v1::PredictResponse* response) override;
  grpc::ServerBidiReactor<dcm::v1::StreamStep, dcm::v1::StreamPrediction>*
  PredictStream(grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* GetStatus(
      grpc::CallbackServerContext* context,
      const dcm::v1::GetStatusRequest* request,
      dcm::v1::GetStatusResponse* response) override;

  // Validates `request`, predicts it (through the batcher, or the fallback)
  // and fills `response`; then calls `done` exactly once, possibly before
  // returning, possibly from a batcher thread. `request` and `response` must
  // stay alive until `done` runs. `stages`, when not null, is filled
  // before `done` runs on success (and must outlive it too).
  void RunPredict(const dcm::v1::PredictRequest& request,
                  dcm::v1::PredictResponse* response, absl::Time deadline,
                  const std::string& request_id,
                  std::function<void(absl::Status)> done,
                  StageSeconds* stages = nullptr);

  ServiceContext* context() const { return context_; }

 private:
  void RunFallback(const dcm::v1::PredictRequest& request, bool meters,
                   int num_samples, absl::Time start,
                   dcm::v1::PredictResponse* response,
                   const std::function<void(absl::Status)>& done);

  ServiceContext* const context_;
  const std::shared_ptr<spdlog::logger> log_;
};

// Returns the RPC's deadline, InfiniteFuture when it has none.
absl::Time DeadlineOf(const grpc::CallbackServerContext* context);

}  // namespace dcm::server

#endif  // DCM_SERVER_PREDICTION_SERVICE_H_

// dcm.v1.SceneAdminService on gRPC's callback API. Every call first checks
// the bearer token (when the server has one). UploadScene reads its chunks
// in a reactor and checks the header and byte counts as they arrive; the
// slow parts (UploadScene's encode + publish + load, Reload's scan) run on
// the service's own threads, never on a gRPC thread.
//
// Uploads are bounded: at most ServiceContext::max_concurrent_uploads calls
// past their header at once (each holds its payload and then one encode);
// one more is RESOURCE_EXHAUSTED at its header, naming the limit. An upload
// whose call is cancelled or whose deadline passes publishes nothing: it is
// checked before the encode starts and again just before the store commit
// (store::ScopedCommitCheck); the encode itself is not interrupted.
// Thread-safe.
#ifndef DCM_SERVER_ADMIN_SERVICE_H_
#define DCM_SERVER_ADMIN_SERVICE_H_

#include <functional>
#include <memory>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "server/service_context.h"

namespace spdlog {
class logger;
}

namespace dcm::server {

class AdminServiceImpl final : public dcm::v1::SceneAdminService::CallbackService {
 public:
  // `context` is not owned and must outlive the service.
  explicit AdminServiceImpl(ServiceContext* context);
  // Finishes queued jobs and joins the worker.
  ~AdminServiceImpl() override;

  grpc::ServerReadReactor<dcm::v1::UploadSceneChunk>* UploadScene(
      grpc::CallbackServerContext* context,
      dcm::v1::UploadSceneResponse* response) override;
  grpc::ServerUnaryReactor* ListScenes(
      grpc::CallbackServerContext* context,
      const dcm::v1::ListScenesRequest* request,
      dcm::v1::ListScenesResponse* response) override;
  grpc::ServerUnaryReactor* ListVersions(
      grpc::CallbackServerContext* context,
      const dcm::v1::ListVersionsRequest* request,
      dcm::v1::ListVersionsResponse* response) override;
  grpc::ServerUnaryReactor* PinVersion(
      grpc::CallbackServerContext* context,
      const dcm::v1::PinVersionRequest* request,
      dcm::v1::PinVersionResponse* response) override;
  grpc::ServerUnaryReactor* Rollback(grpc::CallbackServerContext* context,
                                     const dcm::v1::RollbackRequest* request,
                                     dcm::v1::RollbackResponse* response) override;
  grpc::ServerUnaryReactor* Reload(grpc::CallbackServerContext* context,
                                   const dcm::v1::ReloadRequest* request,
                                   dcm::v1::ReloadResponse* response) override;

  // Checks the call's "authorization" metadata.
  absl::Status Authorize(const grpc::CallbackServerContext* context) const;
  // Runs `job` on the admin thread (FIFO; Reload).
  void RunBlocking(std::function<void()> job);
  // Runs `job` on one of the max_concurrent_uploads upload threads.
  void RunUpload(std::function<void()> job);
  // Takes one of the max_concurrent_uploads upload slots: false when all
  // are taken. Every true is matched by one EndUpload().
  bool TryStartUpload() ABSL_LOCKS_EXCLUDED(mu_);
  void EndUpload() ABSL_LOCKS_EXCLUDED(mu_);
  // Records and logs a finished call, then finishes `reactor`.
  void Finish(grpc::ServerUnaryReactor* reactor, const char* method,
              const std::string& request_id, const std::string& what,
              const absl::Status& status, absl::Time start);
  void RecordAndLog(const char* method, const std::string& request_id,
                    const std::string& what, const grpc::Status& status,
                    absl::Time start);

  ServiceContext* context() const { return context_; }

 private:
  class JobQueue;

  ServiceContext* const context_;
  const std::shared_ptr<spdlog::logger> log_;
  absl::Mutex mu_;
  int uploads_in_progress_ ABSL_GUARDED_BY(mu_) = 0;
  // Destroyed first (declared last): they finish their queued jobs, which
  // may still call EndUpload().
  std::unique_ptr<JobQueue> admin_jobs_;
  std::unique_ptr<JobQueue> upload_jobs_;
};

}  // namespace dcm::server

#endif  // DCM_SERVER_ADMIN_SERVICE_H_

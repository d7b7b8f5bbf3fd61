#include "server/admin_service.h"

#include <chrono>
#include <deque>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/status.h"
#include "server/logging.h"
#include "server/proto_convert.h"
#include "server/status_util.h"
#include "serving/image_header.h"
#include "serving/scene_upload.h"
#include "store/store.h"

namespace dcm::server {
namespace {

// Checks an upload header before any payload arrives.
absl::Status ValidateHeader(const dcm::v1::SceneHeader& header,
                            int64_t max_upload_bytes) {
  const std::string& scene = header.scene();
  if (scene.empty() || scene.size() > 64)
    return absl::InvalidArgumentError(
        "header.scene: must be 1..64 characters of [a-z0-9_-]");
  for (char c : scene) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
          c == '-')) {
      return absl::InvalidArgumentError(absl::StrCat(
          "header.scene: '", scene, "' has characters outside [a-z0-9_-]"));
    }
  }
  if (header.world_from_pixel_size() != 0 &&
      header.world_from_pixel_size() != 9) {
    return absl::InvalidArgumentError(
        absl::StrCat("header.world_from_pixel: expected 9 numbers (3x3 "
                     "row-major) or none, got ",
                     header.world_from_pixel_size()));
  }
  if (header.image_bytes() <= 0)
    return absl::InvalidArgumentError(
        "header.image_bytes: must be > 0 (the reference image is required)");
  if (header.labels_bytes() < 0)
    return absl::InvalidArgumentError("header.labels_bytes: must be >= 0");
  const bool has_labels =
      header.label_format() != dcm::v1::SceneHeader::LABEL_FORMAT_NONE;
  if (has_labels != (header.labels_bytes() > 0)) {
    return absl::InvalidArgumentError(
        "header.labels_bytes: must be > 0 exactly when label_format is set");
  }
  if (header.image_bytes() > max_upload_bytes ||
      header.labels_bytes() > max_upload_bytes - header.image_bytes()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "header.image_bytes: the upload (", header.image_bytes(),
        " + ", header.labels_bytes(), " bytes) exceeds the server's limit of ",
        max_upload_bytes, " bytes (--max-upload-bytes)"));
  }
  return absl::OkStatus();
}

// Bytes of the image after which its header is looked at while the
// payload still arrives (a PNG's is in its first 33; a JPEG's frame header
// usually within its first few KiB, after APPn segments of at most 64 KiB).
constexpr size_t kImageProbeBytes = 64 << 10;

// Refuses, before the rest of the payload arrives, an image whose first
// bytes are neither PNG nor JPEG, or whose header is readable and says a
// size PrepareUpload would refuse. Anything else (e.g. a JPEG frame header
// further in) is left to PrepareUpload, which checks everything again.
absl::Status CheckImageHeaderEarly(absl::string_view image) {
  const absl::StatusOr<serving::ImageHeader> h = serving::ReadImageHeader(image);
  if (!h.ok()) {
    const bool png = absl::StartsWith(image, "\x89PNG");
    const bool jpeg = absl::StartsWith(image, "\xff\xd8\xff");
    if (png || jpeg) return absl::OkStatus();
    return absl::InvalidArgumentError(
        absl::StrCat("image: ", h.status().message()));
  }
  if (h->width > serving::kMaxUploadSide || h->height > serving::kMaxUploadSide ||
      h->width < serving::kMinUploadSide || h->height < serving::kMinUploadSide) {
    return absl::InvalidArgumentError(absl::StrCat(
        "image: ", h->width, " x ", h->height, " px: each side must be in [",
        serving::kMinUploadSide, ", ", serving::kMaxUploadSide, "]"));
  }
  return absl::OkStatus();
}

// One UploadScene call.
class UploadReactor final
    : public grpc::ServerReadReactor<dcm::v1::UploadSceneChunk> {
 public:
  UploadReactor(AdminServiceImpl* service, grpc::CallbackServerContext* context,
                dcm::v1::UploadSceneResponse* response)
      : service_(service),
        context_(context),
        response_(response),
        request_id_(RequestId("")),
        start_(absl::Now()) {
    const absl::Status auth = service_->Authorize(context);
    if (!auth.ok()) {
      End(auth);
      return;
    }
    StartRead(&chunk_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) return Complete();
    const absl::Status status = HandleChunk();
    if (!status.ok()) return End(status);
    ++chunks_;
    StartRead(&chunk_);
  }

  void OnDone() override { delete this; }

 private:
  absl::Status HandleChunk() {
    const std::string field = absl::StrCat("chunks[", chunks_, "]");
    switch (chunk_.part_case()) {
      case dcm::v1::UploadSceneChunk::kHeader:
        if (chunks_ != 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              field, ".header: only the first chunk may carry the header"));
        }
        RETURN_IF_ERROR(ValidateHeader(
            chunk_.header(), service_->context()->max_upload_bytes));
        header_ = chunk_.header();
        if (!service_->TryStartUpload()) {
          const int limit = service_->context()->max_concurrent_uploads;
          return absl::ResourceExhaustedError(absl::StrCat(
              "header: ", limit, " scene upload", limit == 1 ? " is" : "s are",
              " already in progress, the server's limit "
              "(--max-concurrent-uploads ",
              limit, "); retry later"));
        }
        holds_slot_ = true;
        upload_.image_bytes.reserve(header_.image_bytes());
        return absl::OkStatus();
      case dcm::v1::UploadSceneChunk::kImage:
      case dcm::v1::UploadSceneChunk::kLabels: {
        if (chunks_ == 0) {
          return absl::InvalidArgumentError(
              "chunks[0]: the first chunk must carry the header");
        }
        const bool image =
            chunk_.part_case() == dcm::v1::UploadSceneChunk::kImage;
        std::string& into = image ? upload_.image_bytes : upload_.label_bytes;
        const std::string& bytes = image ? chunk_.image() : chunk_.labels();
        const int64_t limit =
            image ? header_.image_bytes() : header_.labels_bytes();
        if (static_cast<int64_t>(into.size() + bytes.size()) > limit) {
          return absl::InvalidArgumentError(absl::StrCat(
              field, image ? ".image" : ".labels", ": more bytes than header.",
              image ? "image_bytes" : "labels_bytes", " = ", limit));
        }
        into.append(bytes);
        if (image && !image_header_checked_ &&
            (into.size() >= kImageProbeBytes ||
             static_cast<int64_t>(into.size()) == limit)) {
          image_header_checked_ = true;
          return CheckImageHeaderEarly(into);
        }
        return absl::OkStatus();
      }
      default:
        return absl::InvalidArgumentError(
            absl::StrCat(field, ": empty chunk (no header, image or labels)"));
    }
  }

  // The client has sent everything: check the counts, then upload on the
  // worker thread.
  void Complete() {
    if (chunks_ == 0)
      return End(absl::InvalidArgumentError(
          "chunks[0]: the first chunk must carry the header (no chunk sent)"));
    if (static_cast<int64_t>(upload_.image_bytes.size()) !=
        header_.image_bytes()) {
      return End(absl::InvalidArgumentError(absl::StrCat(
          "image: received ", upload_.image_bytes.size(),
          " bytes, header.image_bytes says ", header_.image_bytes())));
    }
    if (static_cast<int64_t>(upload_.label_bytes.size()) !=
        header_.labels_bytes()) {
      return End(absl::InvalidArgumentError(absl::StrCat(
          "labels: received ", upload_.label_bytes.size(),
          " bytes, header.labels_bytes says ", header_.labels_bytes())));
    }
    upload_.scene = header_.scene();
    if (header_.world_from_pixel_size() == 9) {
      std::array<double, 9> m;
      for (int i = 0; i < 9; ++i) m[i] = header_.world_from_pixel(i);
      upload_.world_from_pixel = m;
    }
    upload_.scale = header_.scale();
    // The client may have given up while the chunks arrived (a cancelled
    // read also ends in OnReadDone(false)).
    if (absl::Status s = CallStatus(); !s.ok()) return End(s);
    switch (header_.label_format()) {
      case dcm::v1::SceneHeader::LABEL_FORMAT_PNG:
        upload_.label_format = serving::SceneUpload::LabelFormat::kPng;
        break;
      case dcm::v1::SceneHeader::LABEL_FORMAT_POLYGONS_JSON:
        upload_.label_format =
            serving::SceneUpload::LabelFormat::kPolygonsJson;
        break;
      default:
        upload_.label_format = serving::SceneUpload::LabelFormat::kNone;
    }
    service_->RunUpload([this] {
      // Queued behind other uploads: the call may be over by now.
      if (absl::Status s = CallStatus(); !s.ok()) return End(s);
      // Checked again just before the store commit, after the encode.
      const store::ScopedCommitCheck before_commit([this] {
        const auto& hook = service_->context()->upload_commit_hook_for_testing;
        if (hook) hook(context_);
        return CallStatus();
      });
      absl::StatusOr<serving::UploadResult> result =
          service_->context()->manager->UploadScene(upload_);
      if (!result.ok()) return End(result.status());
      response_->set_scene(result->scene);
      response_->set_map_version(result->map_version);
      response_->set_weights_version(result->weights_version);
      response_->set_height(static_cast<int32_t>(result->height));
      response_->set_width(static_cast<int32_t>(result->width));
      End(absl::OkStatus());
    });
  }

  // CANCELLED / DEADLINE_EXCEEDED once the call is over, else OK.
  absl::Status CallStatus() const {
    if (std::chrono::system_clock::now() >= context_->deadline()) {
      return absl::DeadlineExceededError(
          "upload: the call's deadline passed before the commit; nothing was "
          "published");
    }
    if (context_->IsCancelled()) {
      return absl::CancelledError(
          "upload: the call was cancelled before the commit; nothing was "
          "published");
    }
    return absl::OkStatus();
  }

  void End(const absl::Status& status) {
    if (holds_slot_) {
      holds_slot_ = false;
      service_->EndUpload();
    }
    const grpc::Status g = ToGrpcStatus(status);
    service_->RecordAndLog(
        "UploadScene", request_id_,
        absl::StrCat("scene=", header_.scene(), " bytes=",
                     upload_.image_bytes.size() + upload_.label_bytes.size(),
                     status.ok() ? absl::StrCat(" -> map v",
                                                response_->map_version())
                                 : ""),
        g, start_);
    Finish(g);
  }


  AdminServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  dcm::v1::UploadSceneResponse* const response_;
  const std::string request_id_;
  const absl::Time start_;
  int chunks_ = 0;
  // Whether this call holds one of the service's upload slots.
  bool holds_slot_ = false;
  bool image_header_checked_ = false;
  dcm::v1::UploadSceneChunk chunk_;
  dcm::v1::SceneHeader header_;
  serving::SceneUpload upload_;
};

}  // namespace

// FIFO jobs on a fixed set of threads; the destructor runs what is queued,
// then joins.
class AdminServiceImpl::JobQueue {
 public:
  explicit JobQueue(int threads) {
    for (int i = 0; i < threads; ++i)
      threads_.emplace_back([this] { Loop(); });
  }
  ~JobQueue() {
    {
      absl::MutexLock lock(&mu_);
      stopping_ = true;
    }
    for (std::thread& t : threads_) t.join();
  }
  void Push(std::function<void()> job) ABSL_LOCKS_EXCLUDED(mu_) {
    absl::MutexLock lock(&mu_);
    jobs_.push_back(std::move(job));
  }

 private:
  void Loop() ABSL_LOCKS_EXCLUDED(mu_) {
    while (true) {
      std::function<void()> job;
      {
        absl::MutexLock lock(&mu_);
        mu_.Await(absl::Condition(
            +[](JobQueue* q) ABSL_NO_THREAD_SAFETY_ANALYSIS {
              return q->stopping_ || !q->jobs_.empty();
            },
            this));
        if (jobs_.empty()) return;  // stopping
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      job();
    }
  }

  absl::Mutex mu_;
  std::deque<std::function<void()>> jobs_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

AdminServiceImpl::AdminServiceImpl(ServiceContext* context)
    : context_(context),
      log_(Logger("admin")),
      admin_jobs_(std::make_unique<JobQueue>(1)),
      upload_jobs_(std::make_unique<JobQueue>(
          std::max(1, context->max_concurrent_uploads))) {}

AdminServiceImpl::~AdminServiceImpl() {
  upload_jobs_.reset();
  admin_jobs_.reset();
}

void AdminServiceImpl::RunBlocking(std::function<void()> job) {
  admin_jobs_->Push(std::move(job));
}

void AdminServiceImpl::RunUpload(std::function<void()> job) {
  upload_jobs_->Push(std::move(job));
}

bool AdminServiceImpl::TryStartUpload() {
  absl::MutexLock lock(&mu_);
  if (uploads_in_progress_ >= context_->max_concurrent_uploads) return false;
  ++uploads_in_progress_;
  return true;
}

void AdminServiceImpl::EndUpload() {
  absl::MutexLock lock(&mu_);
  --uploads_in_progress_;
}

absl::Status AdminServiceImpl::Authorize(
    const grpc::CallbackServerContext* context) const {
  const auto& metadata = context->client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) return context_->auth.Check(nullptr);
  const std::string_view value(it->second.data(), it->second.size());
  return context_->auth.Check(&value);
}

void AdminServiceImpl::RecordAndLog(const char* method,
                                    const std::string& request_id,
                                    const std::string& what,
                                    const grpc::Status& status,
                                    absl::Time start) {
  context_->metrics->RecordRequest(method, status.error_code());
  const double ms = absl::ToDoubleMilliseconds(absl::Now() - start);
  if (status.ok()) {
    // Admin calls change what is served: worth an info line.
    log_->info("[{}] {} {} -> OK in {:.1f} ms", request_id, method, what, ms);
  } else {
    log_->warn("[{}] {} {} -> {}: {} ({:.1f} ms)", request_id, method, what,
               GrpcCodeName(status.error_code()), status.error_message(), ms);
  }
}

void AdminServiceImpl::Finish(grpc::ServerUnaryReactor* reactor,
                              const char* method,
                              const std::string& request_id,
                              const std::string& what,
                              const absl::Status& status, absl::Time start) {
  const grpc::Status g = ToGrpcStatus(status);
  RecordAndLog(method, request_id, what, g, start);
  reactor->Finish(g);
}

grpc::ServerReadReactor<dcm::v1::UploadSceneChunk>*
AdminServiceImpl::UploadScene(grpc::CallbackServerContext* context,
                              dcm::v1::UploadSceneResponse* response) {
  return new UploadReactor(this, context, response);
}

grpc::ServerUnaryReactor* AdminServiceImpl::ListScenes(
    grpc::CallbackServerContext* context, const dcm::v1::ListScenesRequest*,
    dcm::v1::ListScenesResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string id = RequestId("");
  absl::Status status = Authorize(context);
  if (status.ok()) {
    for (const serving::SceneState& s : context_->manager->GetStatus().scenes)
      ToProto(s, response->add_scenes());
  }
  Finish(reactor, "ListScenes", id, "", status, start);
  return reactor;
}

grpc::ServerUnaryReactor* AdminServiceImpl::ListVersions(
    grpc::CallbackServerContext* context,
    const dcm::v1::ListVersionsRequest* request,
    dcm::v1::ListVersionsResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string id = RequestId("");
  absl::Status status = Authorize(context);
  if (status.ok()) {
    const serving::ManagerStatus s = context_->manager->GetStatus();
    for (const serving::VersionState& v : s.weights_versions)
      ToProto(v, response->add_weights_versions());
    if (!request->scene().empty()) {
      bool found = false;
      for (const serving::SceneState& scene : s.scenes) {
        if (scene.scene != request->scene()) continue;
        found = true;
        for (const serving::VersionState& v : scene.map_versions)
          ToProto(v, response->add_map_versions());
      }
      if (!found) {
        response->Clear();
        status = absl::NotFoundError(
            absl::StrCat("scene: '", request->scene(), "' is not served"));
      }
    }
  }
  Finish(reactor, "ListVersions", id, absl::StrCat("scene=", request->scene()),
         status, start);
  return reactor;
}

grpc::ServerUnaryReactor* AdminServiceImpl::PinVersion(
    grpc::CallbackServerContext* context,
    const dcm::v1::PinVersionRequest* request,
    dcm::v1::PinVersionResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string id = RequestId("");
  absl::Status status = Authorize(context);
  if (status.ok() && request->scene().empty())
    status = absl::InvalidArgumentError("scene: required");
  if (status.ok() && request->map_version() < 0)
    status = absl::InvalidArgumentError("map_version: must be >= 0");
  if (status.ok()) {
    absl::StatusOr<serving::SceneState> scene =
        context_->manager->Pin(request->scene(), request->map_version());
    if (scene.ok()) {
      ToProto(*scene, response->mutable_scene());
    } else {
      status = scene.status();
    }
  }
  Finish(reactor, "PinVersion", id,
         absl::StrCat("scene=", request->scene(), " map_version=",
                      request->map_version()),
         status, start);
  return reactor;
}

grpc::ServerUnaryReactor* AdminServiceImpl::Rollback(
    grpc::CallbackServerContext* context,
    const dcm::v1::RollbackRequest* request,
    dcm::v1::RollbackResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string id = RequestId("");
  absl::Status status = Authorize(context);
  if (status.ok()) {
    absl::StatusOr<std::vector<serving::SceneState>> scenes =
        context_->manager->Rollback(request->scene());
    if (scenes.ok()) {
      for (const serving::SceneState& s : *scenes)
        ToProto(s, response->add_scenes());
    } else {
      status = scenes.status();
    }
  }
  Finish(reactor, "Rollback", id,
         absl::StrCat("scene=", request->scene().empty() ? "(all)"
                                                         : request->scene()),
         status, start);
  return reactor;
}

grpc::ServerUnaryReactor* AdminServiceImpl::Reload(
    grpc::CallbackServerContext* context, const dcm::v1::ReloadRequest*,
    dcm::v1::ReloadResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string id = RequestId("");
  const absl::Status status = Authorize(context);
  if (!status.ok()) {
    Finish(reactor, "Reload", id, "", status, start);
    return reactor;
  }
  RunBlocking([this, reactor, response, id, start] {
    const serving::ReloadReport report = context_->manager->Reload();
    for (const serving::ReloadEvent& e : report.events) {
      (e.ok ? response->add_loaded() : response->add_failed())
          ->assign(absl::StrCat(e.series, "/", e.version));
    }
    Finish(reactor, "Reload", id,
           absl::StrCat("loaded=[", absl::StrJoin(response->loaded(), ","),
                        "] failed=[", absl::StrJoin(response->failed(), ","),
                        "]"),
           absl::OkStatus(), start);
  });
  return reactor;
}

}  // namespace dcm::server

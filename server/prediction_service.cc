#include "server/prediction_service.h"

#include <chrono>
#include <deque>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/logging.h"
#include "server/proto_convert.h"
#include "server/status_util.h"
#include "serving/engine.h"
#include "serving/fallback.h"

namespace dcm::server {
namespace {

constexpr char kPredictor[] = "deep-context-maps";
constexpr char kFallbackPredictor[] = "constant-velocity";

double Seconds(absl::Time from, absl::Time to) {
  return absl::ToDoubleSeconds(to - from);
}

// Logs one finished RPC: debug when OK, warn otherwise.
void LogRpc(spdlog::logger& log, const std::string& request_id,
            const char* method, const std::string& what,
            const grpc::Status& status, absl::Time start) {
  const double ms = absl::ToDoubleMilliseconds(absl::Now() - start);
  if (status.ok()) {
    log.debug("[{}] {} {} -> OK in {:.3f} ms", request_id, method, what, ms);
  } else {
    log.warn("[{}] {} {} -> {}: {} ({:.3f} ms)", request_id, method, what,
             GrpcCodeName(status.error_code()), status.error_message(), ms);
  }
}

void FillSamples(const dcm::v1::PredictRequest& request,
                 const serving::WindowSamples& samples,
                 const serving::SceneInfo* scene, bool meters,
                 dcm::v1::PredictResponse* response) {
  const int agents = request.agents_size();
  for (int b = 0; b < agents; ++b) {
    dcm::v1::AgentPrediction* agent = response->add_agents();
    agent->set_id(request.agents(b).id());
    for (const auto& sample : samples) {
      dcm::v1::Trajectory* trajectory = agent->add_samples();
      for (const Point2& p : sample[b]) {
        const Point2 q =
            scene != nullptr ? PixelsToUnits(*scene, meters, p) : p;
        dcm::v1::Point* point = trajectory->add_points();
        point->set_x(q.x);
        point->set_y(q.y);
      }
    }
  }
}

}  // namespace

absl::Time DeadlineOf(const grpc::CallbackServerContext* context) {
  const auto deadline = context->deadline();
  // No deadline shows as gpr_inf_future: anything beyond a year is "none".
  if (deadline > std::chrono::system_clock::now() + std::chrono::hours(24 * 365))
    return absl::InfiniteFuture();
  return absl::FromChrono(deadline);
}

PredictionServiceImpl::PredictionServiceImpl(ServiceContext* context)
    : context_(context), log_(Logger("predict")) {}

void PredictionServiceImpl::RunPredict(const dcm::v1::PredictRequest& request,
                                       dcm::v1::PredictResponse* response,
                                       absl::Time deadline,
                                       const std::string& request_id,
                                       std::function<void(absl::Status)> done,
                                       StageSeconds* stages_out) {
  const absl::Time start = absl::Now();
  if (!context_->ready.load()) {
    return done(absl::UnavailableError(
        "server is starting: the first store scan is not done"));
  }
  if (request.scene().empty())
    return done(absl::InvalidArgumentError("scene: required"));
  const absl::StatusOr<bool> meters = IsMeters(request.units());
  if (!meters.ok()) return done(meters.status());
  const absl::StatusOr<int> num_samples =
      ValidateNumSamples(request.num_samples(), context_->limits);
  if (!num_samples.ok()) return done(num_samples.status());
  const absl::StatusOr<int> candidates = ValidateWalkableCandidates(
      request.walkable_candidates(), context_->limits);
  if (!candidates.ok()) return done(candidates.status());
  if (request.map_version() < 0 || request.weights_version() < 0) {
    return done(absl::InvalidArgumentError(
        request.map_version() < 0 ? "map_version: must be >= 0"
                                  : "weights_version: must be >= 0"));
  }

  absl::StatusOr<std::shared_ptr<const serving::Servable>> servable =
      context_->manager->Acquire(request.scene(), request.map_version(),
                                 request.weights_version());
  const absl::Time acquired = absl::Now();
  if (!servable.ok()) {
    if (servable.status().code() == absl::StatusCode::kNotFound &&
        context_->fallback && request.map_version() == 0 &&
        request.weights_version() == 0) {
      return RunFallback(request, *meters, *num_samples, start, response,
                         done);
    }
    return done(servable.status());
  }
  std::shared_ptr<const serving::Servable> s = *std::move(servable);
  context_->obs_len.store(s->obs_len);
  context_->pred_len.store(s->pred_len);
  absl::StatusOr<std::vector<std::vector<Point2>>> tracks = ValidateTracks(
      request.agents(), *meters, s->obs_len, &s->scene, context_->limits);
  if (!tracks.ok()) return done(tracks.status());
  if (*candidates > *num_samples &&
      (!s->weights->config().use_maps || !s->weights->config().use_labels)) {
    return done(absl::FailedPreconditionError(absl::StrCat(
        "walkable_candidates: scene '", s->scene.name,
        "' is served by weights v", s->weights_version,
        ", which have no decoded map to select on (",
        s->weights->config().use_maps ? "trained without labels" : "no maps",
        ")")));
  }

  BatchItem item;
  item.input.servable = s;
  item.input.observed = *std::move(tracks);
  item.input.num_samples = *num_samples;
  item.input.walkable_candidates = *candidates;
  item.input.seed = request.seed();
  item.group = s->weights.get();
  item.deadline = deadline;
  const bool in_meters = *meters;
  Metrics* const metrics = context_->metrics;
  const absl::Time validated = absl::Now();
  item.done = [&request, response, request_id, s, in_meters, start, acquired,
               validated, metrics, stages_out,
               done](absl::StatusOr<serving::WindowSamples> samples,
                     BatchTiming timing) {
    if (!samples.ok()) return done(samples.status());
    const absl::Time answered = absl::Now();
    response->set_scene(request.scene());
    response->set_units(in_meters ? dcm::v1::UNITS_METERS
                                  : dcm::v1::UNITS_PIXELS);
    response->set_weights_version(s->weights_version);
    response->set_map_version(s->map_version);
    response->set_fallback(false);
    response->set_predictor(kPredictor);
    response->set_request_id(request_id);
    response->set_obs_len(s->obs_len);
    response->set_pred_len(s->pred_len);
    FillSamples(request, *samples, &s->scene, in_meters, response);
    const absl::Time filled = absl::Now();
    StageSeconds stages;
    stages.map_lookup = Seconds(start, acquired);
    stages.queue = timing.queue_seconds;
    stages.inference = timing.inference_seconds;
    stages.total = Seconds(start, filled);
    stages.validate = Seconds(start, validated);
    stages.inputs = timing.compute.inputs;
    stages.model = timing.compute.model;
    stages.outputs = timing.compute.outputs;
    stages.response = Seconds(answered, filled);
    stages.batch_agents = timing.batch_agents;
    stages.computed_inline = timing.computed_inline;
    metrics->ObserveStages(
        {s->scene.name, s->weights_version, s->map_version}, stages);
    if (stages_out != nullptr) *stages_out = stages;
    done(absl::OkStatus());
  };
  const absl::Status queued = context_->batcher->Submit(std::move(item));
  if (!queued.ok()) done(queued);
}

void PredictionServiceImpl::RunFallback(
    const dcm::v1::PredictRequest& request, bool meters, int num_samples,
    absl::Time start, dcm::v1::PredictResponse* response,
    const std::function<void(absl::Status)>& done) {
  const int obs_len = context_->obs_len.load();
  const int pred_len = context_->pred_len.load();
  absl::StatusOr<std::vector<std::vector<Point2>>> tracks = ValidateTracks(
      request.agents(), meters, obs_len, nullptr, context_->limits);
  if (!tracks.ok()) return done(tracks.status());
  absl::StatusOr<serving::WindowSamples> samples =
      serving::PredictFallback(*tracks, num_samples, pred_len);
  if (!samples.ok()) return done(samples.status());
  response->set_scene(request.scene());
  response->set_units(meters ? dcm::v1::UNITS_METERS : dcm::v1::UNITS_PIXELS);
  response->set_weights_version(0);
  response->set_map_version(0);
  response->set_fallback(true);
  response->set_predictor(kFallbackPredictor);
  response->set_obs_len(obs_len);
  response->set_pred_len(pred_len);
  FillSamples(request, *samples, nullptr, meters, response);
  StageSeconds stages;
  stages.total = Seconds(start, absl::Now());
  context_->metrics->ObserveStages({"_fallback", 0, 0}, stages);
  done(absl::OkStatus());
}

grpc::ServerUnaryReactor* PredictionServiceImpl::Predict(
    grpc::CallbackServerContext* context,
    const dcm::v1::PredictRequest* request,
    dcm::v1::PredictResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const std::string request_id = RequestId(request->request_id());
  // The caller asked for the server's stage times (dcm-bench serve).
  std::shared_ptr<StageSeconds> stages;
  if (context->client_metadata().count(kServerTimingRequestKey) > 0)
    stages = std::make_shared<StageSeconds>();
  RunPredict(*request, response, DeadlineOf(context), request_id,
             [this, context, reactor, request, response, request_id, start,
              stages](absl::Status status) {
               if (status.ok()) response->set_request_id(request_id);
               if (status.ok() && stages != nullptr && stages->total > 0) {
                 context->AddTrailingMetadata(kServerTimingKey,
                                              ServerTimingValue(*stages));
               }
               const grpc::Status g = ToGrpcStatus(status);
               context_->metrics->RecordRequest("Predict", g.error_code());
               LogRpc(*log_, request_id, "Predict",
                      absl::StrCat("scene=", request->scene(),
                                   " agents=", request->agents_size(), " v",
                                   response->weights_version(), "/m",
                                   response->map_version()),
                      g, start);
               reactor->Finish(g);
             },
             stages.get());
  return reactor;
}

namespace {

// One PredictStream call: read a step, predict the agents with obs_len
// consecutive positions, write the answer, read the next step (one step in
// flight at a time).
class StreamReactor final
    : public grpc::ServerBidiReactor<dcm::v1::StreamStep,
                                     dcm::v1::StreamPrediction> {
 public:
  StreamReactor(PredictionServiceImpl* service,
                grpc::CallbackServerContext* context)
      : service_(service),
        context_(context),
        log_(Logger("predict")),
        stream_id_(RequestId("")),
        start_(absl::Now()) {
    StartRead(&step_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) return End(grpc::Status::OK);
    const absl::Status status = HandleStep();
    if (!status.ok()) End(ToGrpcStatus(status));
  }

  void OnWriteDone(bool ok) override {
    if (!ok) return End(grpc::Status(grpc::StatusCode::CANCELLED,
                                     "stream closed by the client"));
    ++step_index_;
    StartRead(&step_);
  }

  void OnDone() override { delete this; }

 private:
  void End(const grpc::Status& status) {
    service_->context()->metrics->RecordRequest("PredictStream",
                                                status.error_code());
    LogRpc(*log_, stream_id_, "PredictStream",
           absl::StrCat("scene=", scene_, " steps=", step_index_), status,
           start_);
    Finish(status);
  }

  absl::Status HandleStep() {
    ServiceContext* const ctx = service_->context();
    if (!ctx->ready.load())
      return absl::UnavailableError("server is starting");
    if (scene_.empty()) {
      if (step_.scene().empty())
        return absl::InvalidArgumentError(
            "scene: required on the first step");
      scene_ = step_.scene();
    } else if (!step_.scene().empty() && step_.scene() != scene_) {
      return absl::InvalidArgumentError(absl::StrCat(
          "scene: '", step_.scene(), "' differs from the stream's scene '",
          scene_, "'"));
    }
    // The scene's obs_len (or the fallback's).
    int obs_len = ctx->obs_len.load();
    absl::StatusOr<std::shared_ptr<const serving::Servable>> servable =
        ctx->manager->Acquire(scene_);
    if (servable.ok()) {
      obs_len = (*servable)->obs_len;
    } else if (!(servable.status().code() == absl::StatusCode::kNotFound &&
                 ctx->fallback)) {
      return servable.status();
    }
    if (step_.agents_size() > ctx->limits.max_agents) {
      return absl::InvalidArgumentError(
          absl::StrCat("agents: ", step_.agents_size(), " agents, at most ",
                       ctx->limits.max_agents, " per step"));
    }
    std::unordered_map<std::string, std::deque<Point2>> next;
    for (int i = 0; i < step_.agents_size(); ++i) {
      const dcm::v1::AgentObservation& a = step_.agents(i);
      if (a.id().empty())
        return absl::InvalidArgumentError(
            absl::StrCat("agents[", i, "].id: empty"));
      const Point2 p{a.position().x(), a.position().y()};
      if (!IsFinite(p)) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "agents[%d].position: coordinates must be finite, got (%g, %g)",
            i, p.x, p.y));
      }
      auto it = history_.find(a.id());
      std::deque<Point2> track;
      if (it != history_.end()) track = std::move(it->second);
      track.push_back(p);
      while (static_cast<int>(track.size()) > obs_len) track.pop_front();
      if (!next.emplace(a.id(), std::move(track)).second) {
        return absl::InvalidArgumentError(absl::StrCat(
            "agents[", i, "].id: '", a.id(), "' appears twice in the step"));
      }
    }
    history_ = std::move(next);  // agents missing from the step lose theirs

    request_.Clear();
    request_.set_scene(scene_);
    request_.set_units(step_.units());
    request_.set_num_samples(step_.num_samples());
    request_.set_walkable_candidates(step_.walkable_candidates());
    request_.set_seed(step_.seed());
    for (int i = 0; i < step_.agents_size(); ++i) {
      const std::deque<Point2>& track = history_[step_.agents(i).id()];
      if (static_cast<int>(track.size()) < obs_len) continue;
      dcm::v1::AgentTrack* agent = request_.add_agents();
      agent->set_id(step_.agents(i).id());
      for (const Point2& p : track) {
        dcm::v1::Point* point = agent->add_observed();
        point->set_x(p.x);
        point->set_y(p.y);
      }
    }
    out_.Clear();
    out_.set_step(step_index_);
    const std::string request_id = absl::StrCat(stream_id_, "/", step_index_);
    dcm::v1::PredictResponse* prediction = out_.mutable_prediction();
    if (request_.agents_size() == 0) {
      prediction->set_scene(scene_);
      prediction->set_units(step_.units() == dcm::v1::UNITS_METERS
                                ? dcm::v1::UNITS_METERS
                                : dcm::v1::UNITS_PIXELS);
      prediction->set_request_id(request_id);
      prediction->set_obs_len(obs_len);
      prediction->set_pred_len(ctx->pred_len.load());
      StartWrite(&out_);
      return absl::OkStatus();
    }
    service_->RunPredict(request_, prediction, DeadlineOf(context_),
                         request_id,
                         [this, prediction, request_id](absl::Status status) {
                           if (!status.ok()) return End(ToGrpcStatus(status));
                           prediction->set_request_id(request_id);
                           StartWrite(&out_);
                         });
    return absl::OkStatus();
  }

  PredictionServiceImpl* const service_;
  grpc::CallbackServerContext* const context_;
  const std::shared_ptr<spdlog::logger> log_;
  const std::string stream_id_;
  const absl::Time start_;
  std::string scene_;
  int64_t step_index_ = 0;
  dcm::v1::StreamStep step_;
  dcm::v1::PredictRequest request_;
  dcm::v1::StreamPrediction out_;
  std::unordered_map<std::string, std::deque<Point2>> history_;
};

}  // namespace

grpc::ServerBidiReactor<dcm::v1::StreamStep, dcm::v1::StreamPrediction>*
PredictionServiceImpl::PredictStream(grpc::CallbackServerContext* context) {
  return new StreamReactor(this, context);
}

grpc::ServerUnaryReactor* PredictionServiceImpl::GetStatus(
    grpc::CallbackServerContext* context, const dcm::v1::GetStatusRequest*,
    dcm::v1::GetStatusResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const absl::Time start = absl::Now();
  const serving::ManagerStatus status = context_->manager->GetStatus();
  context_->metrics->Refresh();
  response->set_server_version("dcm-server 0.1.0");
  response->set_store_root(context_->store_root);
  response->set_serving(context_->ready.load() && !context_->draining.load());
  for (const serving::SceneState& scene : status.scenes)
    ToProto(scene, response->add_scenes());
  for (const serving::VersionState& v : status.weights_versions)
    ToProto(v, response->add_weights_versions());
  response->set_obs_len(context_->obs_len.load());
  response->set_pred_len(context_->pred_len.load());
  response->set_reloads_ok(status.reloads_ok);
  response->set_reloads_failed(status.reloads_failed);
  response->set_last_reload_error(status.last_reload_error);
  context_->metrics->RecordRequest("GetStatus", 0);
  for (const auto& [name, count] : context_->metrics->RequestsByCode()) {
    dcm::v1::Counter* counter = response->add_requests_by_code();
    counter->set_name(name);
    counter->set_value(count);
  }
  response->set_resident_bytes(context_->metrics->resident_bytes());
  response->set_uptime_seconds(
      absl::ToDoubleSeconds(absl::Now() - context_->started));
  LogRpc(*log_, RequestId(""), "GetStatus", "", grpc::Status::OK, start);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace dcm::server

#include "client/commands.h"

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/client.h"
#include "client/draw.h"
#include "client/inputs.h"
#include "common/file.h"

namespace dcm::client {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitRpc = 1;
constexpr int kExitUsage = 2;

struct GlobalFlags {
  std::string address = "127.0.0.1:50051";
  std::string token;
  std::string token_file;
  std::string tls_ca;
  std::string tls_cert;
  std::string tls_key;
  std::string tls_server_name;
  bool tls = false;
  int deadline_ms = 10000;
  int retries = 3;
};

struct PredictFlags {
  std::string scene;
  std::string tracks;
  std::string units = "pixels";
  int samples = 1;
  int walkable_candidates = 0;
  uint64_t seed = 0;
  int64_t map_version = 0;
  int64_t weights_version = 0;
  bool json = false;
  std::string png;
  std::string image;
  std::string homography;
};

struct UploadFlags {
  std::string scene;
  std::string image;
  std::string homography;
  double scale = 0;
  std::string labels;
  std::string polygons;
};

// Prints the one-line error of a failed RPC and returns kExitRpc.
int RpcError(const std::string& command, const absl::Status& status) {
  std::fprintf(stderr, "dcm: %s: %s: %s\n", command.c_str(),
               absl::StatusCodeToString(status.code()).c_str(),
               std::string(status.message()).c_str());
  return kExitRpc;
}

// Prints a usage error (bad flag values, unreadable or malformed local
// input) and returns kExitUsage.
int UsageError(const std::string& command, absl::string_view message) {
  std::fprintf(stderr, "dcm: %s: error: %s\n", command.c_str(),
               std::string(message).c_str());
  return kExitUsage;
}

std::string ToJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  return out;
}

const char* YesNo(bool b) { return b ? "yes" : "no"; }

std::string LoadStateName(v1::LoadState state) {
  switch (state) {
    case v1::LOAD_STATE_LOADING:
      return "loading";
    case v1::LOAD_STATE_SERVING:
      return "serving";
    case v1::LOAD_STATE_FAILED:
      return "failed";
    default:
      return "unknown";
  }
}

void PrintScenes(const google::protobuf::RepeatedPtrField<v1::SceneStatus>&
                     scenes) {
  std::printf("%-20s %-8s %8s %6s %7s %11s %9s %s\n", "scene", "state",
              "weights", "map", "pinned", "size", "scale", "homography");
  for (const v1::SceneStatus& s : scenes) {
    std::printf("%-20s %-8s %8lld %6lld %7s %11s %9.3f %s\n", s.scene().c_str(),
                LoadStateName(s.state()).c_str(),
                static_cast<long long>(s.serving_weights_version()),
                static_cast<long long>(s.serving_map_version()),
                s.pinned_map_version() == 0
                    ? "-"
                    : std::to_string(s.pinned_map_version()).c_str(),
                absl::StrCat(s.height(), "x", s.width()).c_str(), s.scale(),
                YesNo(s.has_homography()));
  }
}

void PrintVersions(
    const std::string& series,
    const google::protobuf::RepeatedPtrField<v1::VersionStatus>& versions,
    bool with_weights) {
  for (const v1::VersionStatus& v : versions) {
    std::printf("%-24s %8lld %8s %7s %8s %s\n", series.c_str(),
                static_cast<long long>(v.version()),
                with_weights ? std::to_string(v.weights_version()).c_str()
                             : "-",
                YesNo(v.loaded()), YesNo(v.serving()),
                v.error().empty() ? "" : v.error().c_str());
  }
}

absl::StatusOr<std::unique_ptr<Client>> MakeClient(const GlobalFlags& g) {
  ClientOptions options;
  options.address = g.address;
  options.deadline = absl::Milliseconds(g.deadline_ms);
  options.retry.max_attempts = g.retries + 1;
  options.token = g.token;
  if (!g.token_file.empty()) {
    auto text = ReadFileToString(g.token_file);
    if (!text.ok()) return text.status();
    options.token = std::string(absl::StripAsciiWhitespace(*text));
  }
  options.tls.enabled = g.tls;
  options.tls.root_ca_file = g.tls_ca;
  options.tls.cert_file = g.tls_cert;
  options.tls.key_file = g.tls_key;
  options.tls.server_name = g.tls_server_name;
  return Client::Create(options);
}

int RunPredict(Client& client, const PredictFlags& f) {
  const std::string cmd = "predict";
  v1::Units units;
  if (f.units == "pixels") {
    units = v1::UNITS_PIXELS;
  } else if (f.units == "meters") {
    units = v1::UNITS_METERS;
  } else {
    return UsageError(cmd, "--units: expected pixels or meters");
  }
  if (f.png.empty() != f.image.empty()) {
    return UsageError(cmd, "--png and --image go together");
  }
  if (!f.png.empty() && units == v1::UNITS_METERS && f.homography.empty()) {
    return UsageError(cmd,
                      "--png with --units meters needs --homography (to draw "
                      "in pixels)");
  }
  auto tracks = ReadTracksFile(f.tracks);
  if (!tracks.ok()) return UsageError(cmd, tracks.status().message());
  v1::PredictRequest request;
  request.set_scene(f.scene);
  request.set_units(units);
  request.set_num_samples(f.samples);
  request.set_walkable_candidates(f.walkable_candidates);
  request.set_seed(f.seed);
  request.set_map_version(f.map_version);
  request.set_weights_version(f.weights_version);
  for (const Track& t : *tracks) {
    v1::AgentTrack* agent = request.add_agents();
    agent->set_id(t.id);
    for (const Point2& p : t.observed) {
      v1::Point* q = agent->add_observed();
      q->set_x(p.x);
      q->set_y(p.y);
    }
  }
  auto response = client.Predict(request);
  if (!response.ok()) return RpcError(cmd, response.status());
  if (f.json) {
    std::printf("%s\n", ToJson(*response).c_str());
  } else {
    std::printf(
        "# scene %s  weights v%lld  map v%lld  predictor %s%s  units %s  "
        "request %s\n",
        response->scene().c_str(),
        static_cast<long long>(response->weights_version()),
        static_cast<long long>(response->map_version()),
        response->predictor().c_str(),
        response->fallback() ? " (fallback)" : "", f.units.c_str(),
        response->request_id().c_str());
    std::printf("%-12s %6s %4s %12s %12s\n", "agent", "sample", "step", "x",
                "y");
    for (const v1::AgentPrediction& agent : response->agents()) {
      for (int k = 0; k < agent.samples_size(); ++k) {
        const v1::Trajectory& sample = agent.samples(k);
        for (int t = 0; t < sample.points_size(); ++t) {
          std::printf("%-12s %6d %4d %12.3f %12.3f\n", agent.id().c_str(), k,
                      t + 1, sample.points(t).x(), sample.points(t).y());
        }
      }
    }
  }
  if (!f.png.empty()) {
    std::vector<Track> observed = *tracks;
    v1::PredictResponse drawn = *response;
    if (units == v1::UNITS_METERS) {
      auto h = ReadHomographyFile(f.homography);
      if (!h.ok()) return UsageError(cmd, h.status().message());
      const std::array<double, 9> pixel_from_world = InvertHomography(*h);
      for (Track& t : observed) {
        for (Point2& p : t.observed) p = ApplyHomography(pixel_from_world, p);
      }
      for (v1::AgentPrediction& a : *drawn.mutable_agents()) {
        for (v1::Trajectory& s : *a.mutable_samples()) {
          for (v1::Point& p : *s.mutable_points()) {
            const Point2 q = ApplyHomography(pixel_from_world, {p.x(), p.y()});
            p.set_x(q.x);
            p.set_y(q.y);
          }
        }
      }
    }
    const absl::Status drawn_status =
        DrawPredictionsPng(f.image, observed, drawn, f.png);
    if (!drawn_status.ok()) return UsageError(cmd, drawn_status.message());
    std::fprintf(stderr, "dcm: predict: wrote %s\n", f.png.c_str());
  }
  return kExitOk;
}

int RunUpload(Client& client, const UploadFlags& f) {
  const std::string cmd = "upload-scene";
  if (f.homography.empty() && f.scale <= 0) {
    return UsageError(cmd, "give --homography FILE or --scale PX_PER_M");
  }
  if (!f.labels.empty() && !f.polygons.empty()) {
    return UsageError(cmd, "give --labels or --polygons, not both");
  }
  SceneUploadFiles files;
  files.scene = f.scene;
  files.image_path = f.image;
  files.scale = f.scale;
  files.labels_png_path = f.labels;
  files.polygons_json_path = f.polygons;
  if (!f.homography.empty()) {
    auto h = ReadHomographyFile(f.homography);
    if (!h.ok()) return UsageError(cmd, h.status().message());
    files.world_from_pixel = *h;
  }
  for (const std::string* path : {&f.image, &f.labels, &f.polygons}) {
    if (!path->empty() && !ReadFileToString(*path).ok()) {
      return UsageError(cmd, absl::StrCat(*path, ": cannot read"));
    }
  }
  auto response = client.UploadScene(files);
  if (!response.ok()) return RpcError(cmd, response.status());
  std::printf("scene %s: map v%lld (weights v%lld), %dx%d\n",
              response->scene().c_str(),
              static_cast<long long>(response->map_version()),
              static_cast<long long>(response->weights_version()),
              response->height(), response->width());
  return kExitOk;
}

int RunScenes(Client& client) {
  auto response = client.ListScenes();
  if (!response.ok()) return RpcError("scenes", response.status());
  PrintScenes(response->scenes());
  return kExitOk;
}

int RunVersions(Client& client, const std::string& scene) {
  auto response = client.ListVersions(scene);
  if (!response.ok()) return RpcError("versions", response.status());
  std::printf("%-24s %8s %8s %7s %8s %s\n", "series", "version", "weights",
              "loaded", "serving", "error");
  PrintVersions("weights", response->weights_versions(), false);
  if (!scene.empty()) {
    PrintVersions("maps/" + scene, response->map_versions(), true);
  }
  return kExitOk;
}

int RunPin(Client& client, const std::string& scene, int64_t version) {
  auto response = client.Pin(scene, version);
  if (!response.ok()) return RpcError("pin", response.status());
  const v1::SceneStatus& s = response->scene();
  if (s.pinned_map_version() == 0) {
    std::printf("scene %s: unpinned, serving map v%lld (weights v%lld)\n",
                s.scene().c_str(),
                static_cast<long long>(s.serving_map_version()),
                static_cast<long long>(s.serving_weights_version()));
  } else {
    std::printf("scene %s: pinned to map v%lld (weights v%lld)\n",
                s.scene().c_str(),
                static_cast<long long>(s.pinned_map_version()),
                static_cast<long long>(s.serving_weights_version()));
  }
  return kExitOk;
}

int RunRollback(Client& client, const std::string& scene) {
  auto response = client.Rollback(scene);
  if (!response.ok()) return RpcError("rollback", response.status());
  for (const v1::SceneStatus& s : response->scenes()) {
    std::printf("scene %s: serving map v%lld (weights v%lld), pinned v%lld\n",
                s.scene().c_str(),
                static_cast<long long>(s.serving_map_version()),
                static_cast<long long>(s.serving_weights_version()),
                static_cast<long long>(s.pinned_map_version()));
  }
  return kExitOk;
}

int RunReload(Client& client) {
  auto response = client.Reload();
  if (!response.ok()) return RpcError("reload", response.status());
  std::printf("loaded: %s\nfailed: %s\n",
              response->loaded().empty()
                  ? "-"
                  : absl::StrJoin(response->loaded(), " ").c_str(),
              response->failed().empty()
                  ? "-"
                  : absl::StrJoin(response->failed(), " ").c_str());
  return kExitOk;
}

int RunHealth(Client& client, const std::string& service, bool watch) {
  const auto name = [](HealthStatus s) {
    return ::grpc::health::v1::HealthCheckResponse::ServingStatus_Name(s);
  };
  if (!watch) {
    auto status = client.HealthCheck(service);
    if (!status.ok()) return RpcError("health", status.status());
    std::printf("%s\n", name(*status).c_str());
    return *status == ::grpc::health::v1::HealthCheckResponse::SERVING
               ? kExitOk
               : kExitRpc;
  }
  const absl::Status status =
      client.HealthWatch(service, [&](HealthStatus s) {
        std::printf("%s\n", name(s).c_str());
        std::fflush(stdout);
        return true;
      });
  return status.ok() ? kExitOk : RpcError("health", status);
}

int RunMetrics(const std::string& address) {
  auto text = FetchMetrics(address);
  if (!text.ok()) return RpcError("metrics", text.status());
  std::fwrite(text->data(), 1, text->size(), stdout);
  return kExitOk;
}

int RunStatus(Client& client, bool json) {
  auto s = client.GetStatus();
  if (!s.ok()) return RpcError("status", s.status());
  if (json) {
    std::printf("%s\n", ToJson(*s).c_str());
    return kExitOk;
  }
  std::printf("server %s, store %s, %s, up %.0f s\n", s->server_version().c_str(),
              s->store_root().c_str(), s->serving() ? "serving" : "NOT serving",
              s->uptime_seconds());
  std::printf("obs_len %d, pred_len %d, resident %.1f MiB\n", s->obs_len(),
              s->pred_len(), s->resident_bytes() / 1048576.0);
  std::printf("reloads ok %lld, failed %lld%s%s\n",
              static_cast<long long>(s->reloads_ok()),
              static_cast<long long>(s->reloads_failed()),
              s->last_reload_error().empty() ? "" : ", last error: ",
              s->last_reload_error().c_str());
  std::vector<std::string> codes;
  for (const v1::Counter& c : s->requests_by_code()) {
    codes.push_back(absl::StrCat(c.name(), "=", c.value()));
  }
  std::printf("requests: %s\n",
              codes.empty() ? "-" : absl::StrJoin(codes, " ").c_str());
  std::vector<std::string> weights;
  for (const v1::VersionStatus& v : s->weights_versions()) {
    weights.push_back(absl::StrCat("v", v.version(), v.serving() ? "*" : "",
                                   v.loaded() ? "" : "(not loaded)"));
  }
  std::printf("weights: %s\n",
              weights.empty() ? "-" : absl::StrJoin(weights, " ").c_str());
  PrintScenes(s->scenes());
  return kExitOk;
}

std::string EnvOr(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? std::string(v) : fallback;
}

}  // namespace

int RunCli(int argc, char** argv) {
  CLI::App app{
      "dcm: command-line client of dcm-server.\n"
      "Exit codes: 0 ok, 1 the call failed (one line: the gRPC code and "
      "message; health: not SERVING), 2 usage error."};
  app.require_subcommand(1);
  app.fallthrough();
  GlobalFlags g;
  g.address = EnvOr("DCM_ADDRESS", g.address);
  g.token = EnvOr("DCM_TOKEN", "");
  app.add_option("--address", g.address,
                 "Server host:port (env DCM_ADDRESS)")
      ->capture_default_str();
  app.add_option("--token", g.token,
                 "Bearer token for the admin calls (env DCM_TOKEN)");
  app.add_option("--token-file", g.token_file, "File holding the token")
      ->check(CLI::ExistingFile);
  app.add_flag("--tls", g.tls, "Use TLS with the system roots");
  app.add_option("--tls-ca", g.tls_ca, "CA certificate (PEM); implies TLS")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-cert", g.tls_cert, "Client certificate (PEM) for mTLS")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-key", g.tls_key, "Client key (PEM) for mTLS")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-server-name", g.tls_server_name,
                 "Name expected in the server certificate (default: host)");
  CLI::Option* deadline_opt =
      app.add_option("--deadline-ms", g.deadline_ms,
                     absl::StrCat("Deadline of each call, retries included "
                                  "(upload-scene: ",
                                  kDefaultUploadDeadlineMs, " unless given)"))
          ->capture_default_str()
          ->check(CLI::PositiveNumber);
  app.add_option("--retries", g.retries, "Retries on UNAVAILABLE")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);

  PredictFlags pf;
  CLI::App* predict = app.add_subcommand(
      "predict", "Predict the next positions of observed agents");
  predict->add_option("--scene", pf.scene, "Scene name")->required();
  predict
      ->add_option("--tracks", pf.tracks,
                   "Observed tracks: CSV rows agent_id,x,y (time order per "
                   "agent) or JSON {\"agents\":[{\"id\":..,\"observed\":[[x,y],"
                   "...]}]}")
      ->required()
      ->check(CLI::ExistingFile);
  predict->add_option("--units", pf.units, "pixels or meters")
      ->capture_default_str();
  predict->add_option("--samples", pf.samples, "Samples per agent")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  predict
      ->add_option("--walkable-candidates", pf.walkable_candidates,
                   "Keep the samples on walkable ground: draw this many per "
                   "agent, return the --samples least off the scene map's "
                   "decoded walkable ground (0 = off)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  predict->add_option("--seed", pf.seed, "0 = fresh noise")->capture_default_str();
  predict->add_option("--map-version", pf.map_version,
                      "Pin this request to a loaded map version");
  predict->add_option("--weights-version", pf.weights_version,
                      "Pin this request to a loaded weights version");
  predict->add_flag("--json", pf.json, "Print the response as JSON");
  predict->add_option("--png", pf.png,
                      "Draw observed (blue) and samples (green) over --image "
                      "into this PNG");
  predict->add_option("--image", pf.image, "The scene's reference image")
      ->check(CLI::ExistingFile);
  predict->add_option("--homography", pf.homography,
                      "world_from_pixel file, to draw a metres request")
      ->check(CLI::ExistingFile);

  UploadFlags uf;
  CLI::App* upload = app.add_subcommand(
      "upload-scene",
      "Upload a scene (image, homography or scale, optional labels); its map "
      "is encoded by the server");
  upload->add_option("--scene", uf.scene, "Scene name [a-z0-9_-]")->required();
  upload->add_option("--image", uf.image, "Reference image (PNG or JPEG)")
      ->required()
      ->check(CLI::ExistingFile);
  auto* homography = upload
      ->add_option("--homography", uf.homography,
                   "3x3 world_from_pixel text file (pixels -> metres)")
      ->check(CLI::ExistingFile);
  upload->add_option("--scale", uf.scale, "Pixels per metre")
      ->check(CLI::PositiveNumber)
      ->excludes(homography);
  auto* labels =
      upload->add_option("--labels", uf.labels,
                         "Label PNG: walkable 255, obstacle 0, unknown 128")
          ->check(CLI::ExistingFile);
  upload->add_option("--polygons", uf.polygons, "Label polygons JSON")
      ->check(CLI::ExistingFile)
      ->excludes(labels);

  app.add_subcommand("scenes", "List the scenes and what they serve");
  std::string versions_scene;
  CLI::App* versions = app.add_subcommand(
      "versions", "List weights versions (and a scene's map versions)");
  versions->add_option("--scene", versions_scene, "Scene");

  std::string pin_scene;
  int64_t pin_version = 0;
  CLI::App* pin = app.add_subcommand(
      "pin", "Serve exactly one loaded map version of a scene (0 unpins)");
  pin->add_option("--scene", pin_scene, "Scene")->required();
  pin->add_option("--version", pin_version, "Map version; 0 unpins")
      ->required()
      ->check(CLI::NonNegativeNumber);

  std::string rollback_scene;
  CLI::App* rollback = app.add_subcommand(
      "rollback", "Go back to the previous loaded map version");
  rollback->add_option("--scene", rollback_scene, "Scene (default: every scene)");

  app.add_subcommand("reload", "Scan the store now");

  std::string health_service;
  bool health_watch = false;
  CLI::App* health = app.add_subcommand(
      "health", "grpc.health.v1 status (exit 1 unless SERVING)");
  health->add_option("--service", health_service,
                     "\"\" = the server, scene/<name> = one scene");
  health->add_flag("--watch", health_watch, "Print every change until killed");

  std::string metrics_address =
      EnvOr("DCM_METRICS_ADDRESS", "127.0.0.1:9464");
  CLI::App* metrics =
      app.add_subcommand("metrics", "Print the Prometheus /metrics text");
  metrics
      ->add_option("--metrics-address", metrics_address,
                   "host:port of the metrics HTTP endpoint (env "
                   "DCM_METRICS_ADDRESS)")
      ->capture_default_str();

  bool status_json = false;
  CLI::App* status = app.add_subcommand(
      "status", "Versions, load state and counters of the server");
  status->add_flag("--json", status_json, "Print the response as JSON");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "dcm: error: %s (see --help)\n", e.what());
    return kExitUsage;
  }
  CLI::App* command = app.get_subcommands().front();
  const std::string name = command->get_name();
  if (name == "metrics") return RunMetrics(metrics_address);
  // The server encodes the map before it answers: an upload has its own
  // default deadline (server/README.md "Uploads").
  if (name == "upload-scene" && deadline_opt->count() == 0)
    g.deadline_ms = kDefaultUploadDeadlineMs;
  auto client = MakeClient(g);
  if (!client.ok()) return UsageError(name, client.status().message());
  Client& c = **client;
  if (name == "predict") return RunPredict(c, pf);
  if (name == "upload-scene") return RunUpload(c, uf);
  if (name == "scenes") return RunScenes(c);
  if (name == "versions") return RunVersions(c, versions_scene);
  if (name == "pin") return RunPin(c, pin_scene, pin_version);
  if (name == "rollback") return RunRollback(c, rollback_scene);
  if (name == "reload") return RunReload(c);
  if (name == "health") return RunHealth(c, health_service, health_watch);
  if (name == "status") return RunStatus(c, status_json);
  return UsageError(name, "unknown command");
}

}  // namespace dcm::client

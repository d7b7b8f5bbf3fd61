// Unit tests of the client library: input parsing, the retry policy, status
// conversion, and the Client's retries / token / chunking against a small
// in-process gRPC service on 127.0.0.1 (no dcm-server needed).
#include "client/client.h"

#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <thread>

#include "absl/strings/match.h"
#include "client/inputs.h"
#include "client/retry.h"

namespace dcm::client {
namespace {

using ::absl::StatusCode;

// ---------------------------------------------------------------------------
// Tracks and homography files

TEST(ParseTracksCsvTest, GroupsRowsByAgentInTimeOrder) {
  auto tracks = ParseTracksCsv(
      "agent_id,x,y\n"
      "a,1,2\n"
      "b,10,20\n"
      "a,3,4.5\n"
      "\n"
      "# comment\n"
      "b, 11 , 21\n"
      "a,5,6\n",
      "t.csv");
  ASSERT_TRUE(tracks.ok()) << tracks.status();
  ASSERT_EQ(tracks->size(), 2u);
  EXPECT_EQ((*tracks)[0].id, "a");
  ASSERT_EQ((*tracks)[0].observed.size(), 3u);
  EXPECT_EQ((*tracks)[0].observed[1], (Point2{3, 4.5}));
  EXPECT_EQ((*tracks)[0].observed[2], (Point2{5, 6}));
  EXPECT_EQ((*tracks)[1].id, "b");
  ASSERT_EQ((*tracks)[1].observed.size(), 2u);
  EXPECT_EQ((*tracks)[1].observed[1], (Point2{11, 21}));
}

TEST(ParseTracksCsvTest, WorksWithoutHeader) {
  auto tracks = ParseTracksCsv("7,1,2\n7,2,3\n", "t.csv");
  ASSERT_TRUE(tracks.ok()) << tracks.status();
  ASSERT_EQ(tracks->size(), 1u);
  EXPECT_EQ((*tracks)[0].id, "7");
  EXPECT_EQ((*tracks)[0].observed.size(), 2u);
}

TEST(ParseTracksCsvTest, ErrorsNameTheLine) {
  auto bad_count = ParseTracksCsv("a,1,2\na,1\n", "t.csv");
  EXPECT_EQ(bad_count.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(bad_count.status().message(), "t.csv:2"))
      << bad_count.status();
  auto nan = ParseTracksCsv("a,1,2\na,nan,3\n", "t.csv");
  EXPECT_EQ(nan.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(nan.status().message(), "t.csv:2: x"))
      << nan.status();
  auto text = ParseTracksCsv("a,1,2\na,1,zz\n", "t.csv");
  EXPECT_TRUE(absl::StrContains(text.status().message(), "y is not"))
      << text.status();
  auto empty_id = ParseTracksCsv(" ,1,2\n", "t.csv");
  EXPECT_TRUE(absl::StrContains(empty_id.status().message(), "empty agent_id"))
      << empty_id.status();
  EXPECT_EQ(ParseTracksCsv("agent_id,x,y\n", "t.csv").status().code(),
            StatusCode::kInvalidArgument);
}

TEST(ParseTracksJsonTest, ReadsArraysAndObjectsAndNumericIds) {
  auto tracks = ParseTracksJson(
      R"({"agents":[{"id":"p1","observed":[[1,2],[3,4]]},
                    {"id":42,"observed":[{"x":5,"y":6}]}]})",
      "t.json");
  ASSERT_TRUE(tracks.ok()) << tracks.status();
  ASSERT_EQ(tracks->size(), 2u);
  EXPECT_EQ((*tracks)[0].id, "p1");
  EXPECT_EQ((*tracks)[0].observed[1], (Point2{3, 4}));
  EXPECT_EQ((*tracks)[1].id, "42");
  EXPECT_EQ((*tracks)[1].observed[0], (Point2{5, 6}));
}

TEST(ParseTracksJsonTest, ErrorsNameThePath) {
  auto point = ParseTracksJson(
      R"({"agents":[{"id":"a","observed":[[1,2]]},{"id":"b","observed":[[1,2],[3]]}]})",
      "t.json");
  EXPECT_EQ(point.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(
      absl::StrContains(point.status().message(), "agents[1].observed[1]"))
      << point.status();
  auto id = ParseTracksJson(R"({"agents":[{"observed":[]}]})", "t.json");
  EXPECT_TRUE(absl::StrContains(id.status().message(), "agents[0].id"))
      << id.status();
  auto not_number =
      ParseTracksJson(R"({"agents":[{"id":"a","observed":[["1",2]]}]})", "t.json");
  EXPECT_TRUE(absl::StrContains(not_number.status().message(), "finite"))
      << not_number.status();
  EXPECT_EQ(ParseTracksJson("{not json", "t.json").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseTracksJson(R"({"agents":[]})", "t.json").status().code(),
            StatusCode::kInvalidArgument);
}

TEST(ReadTracksFileTest, DetectsJsonAndCsvAndMissingFiles) {
  const std::string dir = ::testing::TempDir();
  const std::string json = dir + "/client_test_tracks.json";
  const std::string csv = dir + "/client_test_tracks.txt";
  { std::ofstream(json) << "  \n{\"agents\":[{\"id\":\"a\",\"observed\":[[1,2]]}]}"; }
  { std::ofstream(csv) << "a,1,2\nb,3,4\n"; }
  auto j = ReadTracksFile(json);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->size(), 1u);
  auto c = ReadTracksFile(csv);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->size(), 2u);
  EXPECT_EQ(ReadTracksFile(dir + "/client_test_missing.csv").status().code(),
            StatusCode::kNotFound);
}

TEST(ParseHomographyTest, ReadsNineNumbersAndInverts) {
  auto h = ParseHomography("0.05 0 -1\n0 0.04 2\n0 0 1\n", "H.txt");
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_DOUBLE_EQ((*h)[0], 0.05);
  EXPECT_DOUBLE_EQ((*h)[5], 2);
  const Point2 world = ApplyHomography(*h, {100, 50});
  EXPECT_NEAR(world.x, 4.0, 1e-12);
  EXPECT_NEAR(world.y, 4.0, 1e-12);
  const Point2 back = ApplyHomography(InvertHomography(*h), world);
  EXPECT_NEAR(back.x, 100, 1e-9);
  EXPECT_NEAR(back.y, 50, 1e-9);
}

TEST(ParseHomographyTest, RefusesBadMatrices) {
  auto short_matrix = ParseHomography("1 0 0\n0 1 0\n0 0\n", "H.txt");
  EXPECT_EQ(short_matrix.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(short_matrix.status().message(), "found 8"))
      << short_matrix.status();
  EXPECT_TRUE(absl::StrContains(
      ParseHomography("1 0 0 0 1 0 0 0 1 5", "H.txt").status().message(),
      "more than 9"));
  EXPECT_TRUE(absl::StrContains(
      ParseHomography("1 0 0 0 x 0 0 0 1", "H.txt").status().message(),
      "entry 5"));
  EXPECT_TRUE(absl::StrContains(
      ParseHomography("1 2 3 2 4 6 0 0 1", "H.txt").status().message(),
      "singular"));
  EXPECT_EQ(ParseHomography("1 0 0 0 inf 0 0 0 1", "H.txt").status().code(),
            StatusCode::kInvalidArgument);
}

// ---------------------------------------------------------------------------
// Retry policy

TEST(RetryTest, OnlyUnavailableIsRetryable) {
  EXPECT_TRUE(IsRetryable(StatusCode::kUnavailable));
  for (StatusCode code :
       {StatusCode::kInvalidArgument, StatusCode::kNotFound,
        StatusCode::kDeadlineExceeded, StatusCode::kResourceExhausted,
        StatusCode::kInternal, StatusCode::kUnauthenticated,
        StatusCode::kFailedPrecondition, StatusCode::kOk}) {
    EXPECT_FALSE(IsRetryable(code)) << absl::StatusCodeToString(code);
  }
}

TEST(RetryTest, BackoffGrowsExponentiallyUpToTheCap) {
  RetryOptions o;
  o.initial_backoff = absl::Milliseconds(100);
  o.max_backoff = absl::Milliseconds(1000);
  o.multiplier = 2;
  o.jitter = 0;
  EXPECT_EQ(BackoffDelay(o, 1, 0.3), absl::Milliseconds(100));
  EXPECT_EQ(BackoffDelay(o, 2, 0.3), absl::Milliseconds(200));
  EXPECT_EQ(BackoffDelay(o, 3, 0.3), absl::Milliseconds(400));
  EXPECT_EQ(BackoffDelay(o, 4, 0.3), absl::Milliseconds(800));
  EXPECT_EQ(BackoffDelay(o, 5, 0.3), absl::Milliseconds(1000));
  EXPECT_EQ(BackoffDelay(o, 1000, 0.3), absl::Milliseconds(1000));
}

TEST(RetryTest, JitterStaysInItsBandAndUnderTheCap) {
  RetryOptions o;
  o.initial_backoff = absl::Milliseconds(100);
  o.max_backoff = absl::Milliseconds(1000);
  o.jitter = 0.2;
  EXPECT_EQ(BackoffDelay(o, 1, 0.0), absl::Milliseconds(80));
  EXPECT_EQ(BackoffDelay(o, 1, 0.5), absl::Milliseconds(100));
  EXPECT_NEAR(absl::ToDoubleMilliseconds(BackoffDelay(o, 1, 0.999999)), 120,
              1e-3);
  // At the cap, upward jitter is clipped and downward jitter is kept.
  EXPECT_EQ(BackoffDelay(o, 20, 0.999), absl::Milliseconds(1000));
  EXPECT_EQ(BackoffDelay(o, 20, 0.0), absl::Milliseconds(800));
}

TEST(RetryTest, RetriesUnavailableUntilSuccessWithGrowingWaits) {
  RetryOptions o;
  o.max_attempts = 5;
  o.initial_backoff = absl::Milliseconds(10);
  o.jitter = 0;
  int calls = 0;
  std::vector<absl::Duration> waits;
  int made = 0;
  const absl::Status s = RunWithRetries(
      o, absl::InfiniteFuture(),
      [&] {
        return ++calls < 3 ? absl::UnavailableError("down") : absl::OkStatus();
      },
      [&](absl::Duration d) { waits.push_back(d); }, [] { return 0.5; }, &made);
  EXPECT_TRUE(s.ok()) << s;
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(made, 3);
  EXPECT_EQ(waits, (std::vector<absl::Duration>{absl::Milliseconds(10),
                                                 absl::Milliseconds(20)}));
}

TEST(RetryTest, NeverRetriesOtherCodes) {
  for (StatusCode code : {StatusCode::kInvalidArgument, StatusCode::kNotFound,
                          StatusCode::kResourceExhausted,
                          StatusCode::kDeadlineExceeded}) {
    int calls = 0;
    const absl::Status s = RunWithRetries(
        RetryOptions(), absl::InfiniteFuture(),
        [&] { return ++calls, absl::Status(code, "no"); },
        [](absl::Duration) { FAIL() << "slept"; }, [] { return 0.5; });
    EXPECT_EQ(s.code(), code);
    EXPECT_EQ(calls, 1);
  }
}

TEST(RetryTest, StopsAfterMaxAttemptsWithTheLastStatus) {
  RetryOptions o;
  o.max_attempts = 3;
  int calls = 0;
  int sleeps = 0;
  const absl::Status s = RunWithRetries(
      o, absl::InfiniteFuture(),
      [&] { return absl::UnavailableError(absl::StrCat("try ", ++calls)); },
      [&](absl::Duration) { ++sleeps; }, [] { return 0.5; });
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_EQ(s.message(), "try 3");
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(sleeps, 2);
}

TEST(RetryTest, DoesNotWaitPastTheDeadline) {
  RetryOptions o;
  o.max_attempts = 10;
  o.initial_backoff = absl::Seconds(30);
  o.max_backoff = absl::Seconds(30);
  int calls = 0;
  const absl::Status s = RunWithRetries(
      o, absl::Now() + absl::Seconds(5),
      [&] { return ++calls, absl::UnavailableError("down"); },
      [](absl::Duration) { FAIL() << "slept past the deadline"; },
      [] { return 0.5; });
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_EQ(calls, 1);
}

TEST(StatusTest, FromGrpcStatusKeepsCodeAndMessage) {
  EXPECT_TRUE(FromGrpcStatus(::grpc::Status::OK).ok());
  const absl::Status s = FromGrpcStatus(
      ::grpc::Status(::grpc::StatusCode::INVALID_ARGUMENT, "agents[0]: bad"));
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "agents[0]: bad");
  EXPECT_EQ(FromGrpcStatus(::grpc::Status(::grpc::StatusCode::UNAUTHENTICATED,
                                          "x"))
                .code(),
            StatusCode::kUnauthenticated);
}

// ---------------------------------------------------------------------------
// Client against a small in-process service

// Fails the first `unavailable_before_ok` Predict calls with UNAVAILABLE,
// answers scene "bad" with INVALID_ARGUMENT, records admin metadata and
// uploads.
class FakeService final : public v1::PredictionService::Service,
                          public v1::SceneAdminService::Service {
 public:
  std::atomic<int> predict_calls{0};
  std::atomic<int> unavailable_before_ok{0};
  std::string last_predict_authorization;
  std::string last_admin_authorization;
  // The x-dcm-scene header of the last Predict, UploadScene, PredictStream.
  std::string last_predict_scene_header;
  std::string last_upload_scene_header;
  std::string last_stream_scene_header;
  v1::SceneHeader upload_header;
  std::string upload_image;
  std::string upload_labels;
  std::vector<size_t> upload_chunk_sizes;

  ::grpc::Status Predict(::grpc::ServerContext* context,
                         const v1::PredictRequest* request,
                         v1::PredictResponse* response) override {
    last_predict_authorization = Authorization(context);
    last_predict_scene_header = Header(context, "x-dcm-scene");
    if (predict_calls++ < unavailable_before_ok) {
      return {::grpc::StatusCode::UNAVAILABLE, "warming up"};
    }
    if (request->scene() == "bad") {
      return {::grpc::StatusCode::INVALID_ARGUMENT, "agents[0].observed: bad"};
    }
    response->set_scene(request->scene());
    response->add_agents()->set_id("echo");
    return ::grpc::Status::OK;
  }

  ::grpc::Status ListScenes(::grpc::ServerContext* context,
                            const v1::ListScenesRequest*,
                            v1::ListScenesResponse* response) override {
    last_admin_authorization = Authorization(context);
    response->add_scenes()->set_scene("s1");
    return ::grpc::Status::OK;
  }

  ::grpc::Status UploadScene(
      ::grpc::ServerContext* context,
      ::grpc::ServerReader<v1::UploadSceneChunk>* reader,
      v1::UploadSceneResponse* response) override {
    last_admin_authorization = Authorization(context);
    last_upload_scene_header = Header(context, "x-dcm-scene");
    v1::UploadSceneChunk chunk;
    while (reader->Read(&chunk)) {
      if (chunk.has_header()) {
        upload_header = chunk.header();
      } else if (chunk.part_case() == v1::UploadSceneChunk::kImage) {
        upload_chunk_sizes.push_back(chunk.image().size());
        upload_image += chunk.image();
      } else {
        upload_labels += chunk.labels();
      }
    }
    response->set_scene(upload_header.scene());
    response->set_map_version(7);
    return ::grpc::Status::OK;
  }

  // Answers every step with its scene.
  ::grpc::Status PredictStream(
      ::grpc::ServerContext* context,
      ::grpc::ServerReaderWriter<v1::StreamPrediction, v1::StreamStep>* stream)
      override {
    last_stream_scene_header = Header(context, "x-dcm-scene");
    v1::StreamStep step;
    int64_t index = 0;
    while (stream->Read(&step)) {
      v1::StreamPrediction out;
      out.set_step(index++);
      out.mutable_prediction()->set_scene(step.scene());
      stream->Write(out);
    }
    return ::grpc::Status::OK;
  }

 private:
  static std::string Header(::grpc::ServerContext* context, const char* key) {
    const auto& md = context->client_metadata();
    const auto it = md.find(key);
    return it == md.end() ? "" : std::string(it->second.data(), it->second.size());
  }
  static std::string Authorization(::grpc::ServerContext* context) {
    return Header(context, "authorization");
  }
};

class ClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ::grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", ::grpc::InsecureServerCredentials(),
                             &port);
    builder.RegisterService(
        static_cast<v1::PredictionService::Service*>(&service_));
    builder.RegisterService(
        static_cast<v1::SceneAdminService::Service*>(&service_));
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port, 0);
    address_ = "127.0.0.1:" + std::to_string(port);
  }
  void TearDown() override { server_->Shutdown(); }

  std::unique_ptr<Client> MakeClient(int max_attempts = 4) {
    ClientOptions options;
    options.address = address_;
    options.deadline = absl::Seconds(10);
    options.retry.max_attempts = max_attempts;
    options.retry.initial_backoff = absl::Milliseconds(1);
    options.retry.max_backoff = absl::Milliseconds(4);
    options.token = "s3cret";
    auto client = Client::Create(options);
    EXPECT_TRUE(client.ok()) << client.status();
    return std::move(client).value();
  }

  FakeService service_;
  std::unique_ptr<::grpc::Server> server_;
  std::string address_;
};

TEST_F(ClientTest, RetriesUnavailableThenSucceeds) {
  service_.unavailable_before_ok = 2;
  auto client = MakeClient();
  v1::PredictRequest request;
  request.set_scene("s1");
  auto response = client->Predict(request);
  ASSERT_TRUE(response.ok()) << response.status();
  EXPECT_EQ(response->scene(), "s1");
  EXPECT_EQ(service_.predict_calls, 3);
}

// A router in front of scene shards matches x-dcm-scene
// (deploy/k8s/sharded/haproxy.cfg): every call about one scene carries it,
// a stream too (its messages are not visible to the router).
TEST_F(ClientTest, CallsNameTheirSceneInTheRoutingHeader) {
  auto client = MakeClient();
  v1::PredictRequest request;
  request.set_scene("zara1");
  ASSERT_TRUE(client->Predict(request).ok());
  EXPECT_EQ(service_.last_predict_scene_header, "zara1");

  auto session = client->OpenPredictStream("hotel");
  ASSERT_TRUE(session.ok()) << session.status();
  v1::StreamStep step;
  step.set_scene("hotel");
  auto answer = (*session)->Step(step);
  ASSERT_TRUE(answer.ok()) << answer.status();
  EXPECT_EQ(answer->prediction().scene(), "hotel");
  ASSERT_TRUE((*session)->Finish().ok());
  EXPECT_EQ(service_.last_stream_scene_header, "hotel");

  // Without a scene (or one that is not a legal header value) no header.
  auto unnamed = client->OpenPredictStream();
  ASSERT_TRUE(unnamed.ok());
  ASSERT_TRUE((*unnamed)->Step(step).ok());
  ASSERT_TRUE((*unnamed)->Finish().ok());
  EXPECT_EQ(service_.last_stream_scene_header, "");
}

TEST_F(ClientTest, GivesUpAfterMaxAttempts) {
  service_.unavailable_before_ok = 100;
  auto client = MakeClient(/*max_attempts=*/3);
  auto response = client->Predict(v1::PredictRequest());
  EXPECT_EQ(response.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(response.status().message(), "warming up");
  EXPECT_EQ(service_.predict_calls, 3);
}

TEST_F(ClientTest, InvalidArgumentIsReturnedAtOnceWithItsMessage) {
  auto client = MakeClient();
  v1::PredictRequest request;
  request.set_scene("bad");
  auto response = client->Predict(request);
  EXPECT_EQ(response.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(response.status().message(), "agents[0].observed: bad");
  EXPECT_EQ(service_.predict_calls, 1);
}

TEST_F(ClientTest, TokenGoesOnAdminCallsOnly) {
  auto client = MakeClient();
  ASSERT_TRUE(client->Predict(v1::PredictRequest()).ok());
  auto scenes = client->ListScenes();
  ASSERT_TRUE(scenes.ok()) << scenes.status();
  EXPECT_EQ(scenes->scenes(0).scene(), "s1");
  EXPECT_EQ(service_.last_admin_authorization, "Bearer s3cret");
  EXPECT_EQ(service_.last_predict_authorization, "");
}

TEST_F(ClientTest, UploadSendsHeaderThenChunksOf64KiB) {
  const std::string dir = ::testing::TempDir();
  const std::string image_path = dir + "/client_test_image.bin";
  const std::string labels_path = dir + "/client_test_labels.json";
  std::string image(150 * 1024 + 17, '\0');
  for (size_t i = 0; i < image.size(); ++i) image[i] = static_cast<char>(i * 31);
  { std::ofstream(image_path, std::ios::binary) << image; }
  { std::ofstream(labels_path) << "{\"polygons\":[]}"; }
  auto client = MakeClient();
  SceneUploadFiles files;
  files.scene = "new_scene";
  files.image_path = image_path;
  files.scale = 12.5;
  files.polygons_json_path = labels_path;
  files.world_from_pixel = std::array<double, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1};
  auto response = client->UploadScene(files);
  ASSERT_TRUE(response.ok()) << response.status();
  EXPECT_EQ(response->map_version(), 7);
  EXPECT_EQ(service_.upload_header.scene(), "new_scene");
  EXPECT_EQ(service_.upload_header.image_bytes(),
            static_cast<int64_t>(image.size()));
  EXPECT_EQ(service_.upload_header.labels_bytes(), 15);
  EXPECT_EQ(service_.upload_header.label_format(),
            v1::SceneHeader::LABEL_FORMAT_POLYGONS_JSON);
  EXPECT_EQ(service_.upload_header.world_from_pixel_size(), 9);
  EXPECT_DOUBLE_EQ(service_.upload_header.scale(), 12.5);
  EXPECT_EQ(service_.upload_image, image);
  EXPECT_EQ(service_.upload_labels, "{\"polygons\":[]}");
  EXPECT_EQ(service_.upload_chunk_sizes,
            (std::vector<size_t>{65536, 65536, 150 * 1024 + 17 - 131072}));
  EXPECT_EQ(service_.last_admin_authorization, "Bearer s3cret");
}

TEST_F(ClientTest, UploadOfAMissingFileIsNotFound) {
  auto client = MakeClient();
  SceneUploadFiles files;
  files.scene = "x";
  files.image_path = ::testing::TempDir() + "/client_test_no_such.png";
  EXPECT_EQ(client->UploadScene(files).status().code(), StatusCode::kNotFound);
}

TEST(ClientUnreachableTest, NoServerIsUnavailableAfterRetries) {
  // Bind a port and close it so nothing listens there.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  socklen_t len = sizeof(addr);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  ClientOptions options;
  options.address = "127.0.0.1:" + std::to_string(ntohs(addr.sin_port));
  options.retry.max_attempts = 2;
  options.retry.initial_backoff = absl::Milliseconds(1);
  auto client = Client::Create(options);
  ASSERT_TRUE(client.ok());
  EXPECT_EQ((*client)->GetStatus().status().code(), StatusCode::kUnavailable);
}

TEST(ClientCreateTest, RefusesCertWithoutKeyAndMissingFiles) {
  ClientOptions options;
  options.tls.cert_file = "/etc/hostname";
  EXPECT_EQ(Client::Create(options).status().code(),
            StatusCode::kInvalidArgument);
  options.tls.cert_file.clear();
  options.tls.root_ca_file = ::testing::TempDir() + "/client_test_no_ca.pem";
  EXPECT_EQ(Client::Create(options).status().code(), StatusCode::kNotFound);
}

// ---------------------------------------------------------------------------
// FetchMetrics against a one-shot HTTP responder

class OneShotHttp {
 public:
  explicit OneShotHttp(std::string reply) : reply_(std::move(reply)) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
    ::listen(fd_, 1);
    socklen_t len = sizeof(addr);
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    thread_ = std::thread([this] {
      const int c = ::accept(fd_, nullptr, nullptr);
      if (c < 0) return;
      char buf[4096];
      std::string got;
      while (got.find("\r\n\r\n") == std::string::npos) {
        const ssize_t n = ::recv(c, buf, sizeof(buf), 0);
        if (n <= 0) break;
        got.append(buf, n);
      }
      request_ = got;
      ::send(c, reply_.data(), reply_.size(), MSG_NOSIGNAL);
      ::close(c);
    });
  }
  ~OneShotHttp() {
    Join();
    ::close(fd_);
  }
  void Join() {
    if (thread_.joinable()) thread_.join();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  // Valid after Join().
  const std::string& request() const { return request_; }

 private:
  std::string reply_;
  int fd_ = -1;
  int port_ = 0;
  std::string request_;
  std::thread thread_;
};

TEST(FetchMetricsTest, ReturnsTheBodyOf200) {
  const std::string body = "# TYPE dcm_requests_total counter\ndcm_requests_total 3\n";
  OneShotHttp http("HTTP/1.1 200 OK\r\nContent-Type: text/plain\r\n\r\n" +
                   body);
  auto text = FetchMetrics(http.address());
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(*text, body);
  http.Join();
  EXPECT_TRUE(absl::StrContains(http.request(), "GET /metrics HTTP/1.0\r\n"))
      << http.request();
}

TEST(FetchMetricsTest, DecodesChunkedBodies) {
  OneShotHttp http(
      "HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n"
      "5\r\nhello\r\n6\r\n world\r\n0\r\n\r\n");
  auto text = FetchMetrics(http.address());
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(*text, "hello world");
}

TEST(FetchMetricsTest, Non200IsAnErrorWithTheStatusLine) {
  OneShotHttp http("HTTP/1.1 404 Not Found\r\n\r\nnope");
  auto text = FetchMetrics(http.address());
  EXPECT_EQ(text.status().code(), StatusCode::kInternal);
  EXPECT_TRUE(absl::StrContains(text.status().message(), "404 Not Found"))
      << text.status();
}

TEST(FetchMetricsTest, BadAddressIsInvalidArgument) {
  EXPECT_EQ(FetchMetrics("no-port").status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::client

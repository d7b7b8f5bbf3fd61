// End-to-end tests of issue 17's serving rules, over real gRPC on loopback
// with real stores: the admin service is never unauthenticated beyond
// loopback by accident; an upload's image header is checked before any
// pixel is decoded; concurrent uploads are bounded; an upload whose call is
// cancelled or expires before the commit publishes nothing.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <functional>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "client/commands.h"
#include "common/file.h"
#include "dcm/v1/dcm.grpc.pb.h"
#include "server/server.h"
#include "serving/scene_upload.h"
#include "tests/server/server_fixture.h"
#include "tests/testing/command.h"
#include "tests/testing/temp_dir.h"
#include "trainer/publish.h"

namespace dcm::server {
namespace {

namespace fs = std::filesystem;
using dcm::v1::UploadSceneChunk;

// An address that is not loopback and that this host does not have
// (TEST-NET-1, RFC 5737): Create gets past the admin check and then fails
// to bind, so these tests never listen beyond loopback.
constexpr char kForeignAddress[] = "192.0.2.1:0";

using TempDir = dcm::testing::TempDir;

ServerOptions BaseOptions(const std::string& store) {
  ServerOptions o;
  o.store_root = store;
  o.address = "127.0.0.1:0";
  o.metrics_address = "";
  o.drain_grace = absl::ZeroDuration();
  o.shutdown_timeout = absl::Seconds(5);
  o.manager.poll_interval = absl::ZeroDuration();
  return o;
}

TEST(SecureDefaultsTest, AdminBeyondLoopbackNeedsATokenOrInsecureAdmin) {
  TempDir tmp;
  ServerOptions o = BaseOptions(tmp.path());
  o.address = kForeignAddress;
  auto refused = Server::Create(o);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(absl::StrContains(refused.status().message(),
                                "--address 192.0.2.1:0 is not loopback"))
      << refused.status();
  EXPECT_TRUE(absl::StrContains(refused.status().message(), "--insecure-admin"))
      << refused.status();
  // With a token, or with --insecure-admin, the check passes (and the bind
  // of the foreign address fails: UNAVAILABLE, not FAILED_PRECONDITION).
  o.admin_token = "tok";
  EXPECT_EQ(Server::Create(o).status().code(), absl::StatusCode::kUnavailable);
  o.admin_token = "";
  o.insecure_admin = true;
  EXPECT_EQ(Server::Create(o).status().code(), absl::StatusCode::kUnavailable);
  // Loopback needs neither.
  o = BaseOptions(tmp.path());
  EXPECT_TRUE(Server::Create(o).ok());
}

TEST(SecureDefaultsTest, BinaryRefusesWithOneLineAndDocumentsTheFlags) {
  TempDir tmp;
  const std::string server = dcm::testing::BinaryPath("dcm-server");
  const auto refused = dcm::testing::RunCommand(
      server + " --store " + tmp.path() + " --address " + kForeignAddress +
      " --metrics-address ''");
  EXPECT_EQ(refused.exit_code, 2) << refused.err;
  EXPECT_TRUE(absl::StartsWith(
      refused.err, "dcm-server: --address 192.0.2.1:0 is not loopback and no "
                   "admin token is set"))
      << refused.err;
  EXPECT_EQ(std::count(refused.err.begin(), refused.err.end(), '\n'), 1)
      << refused.err;
  const auto help = dcm::testing::RunCommand(server + " --help");
  ASSERT_EQ(help.exit_code, 0) << help.err;
  EXPECT_TRUE(absl::StrContains(help.out, "--insecure-admin ")) << help.out;
  EXPECT_TRUE(absl::StrContains(help.out, "--max-concurrent-uploads ")) << help.out;
}

// `png` with its IHDR rewritten to claim `width` x `height` pixels.
std::string Claiming(std::string png, uint32_t width, uint32_t height) {
  for (int i = 0; i < 4; ++i) {
    png[16 + i] = static_cast<char>(width >> (24 - 8 * i));
    png[20 + i] = static_cast<char>(height >> (24 - 8 * i));
  }
  return png;
}

std::vector<UploadSceneChunk> UploadChunks(const std::string& scene,
                                           const std::string& image,
                                           const std::string& labels = "") {
  UploadSceneChunk header;
  header.mutable_header()->set_scene(scene);
  header.mutable_header()->set_scale(10);
  header.mutable_header()->set_image_bytes(static_cast<int64_t>(image.size()));
  if (!labels.empty()) {
    header.mutable_header()->set_label_format(
        dcm::v1::SceneHeader::LABEL_FORMAT_PNG);
    header.mutable_header()->set_labels_bytes(static_cast<int64_t>(labels.size()));
  }
  std::vector<UploadSceneChunk> chunks = {header};
  chunks.emplace_back().set_image(image);
  if (!labels.empty()) chunks.emplace_back().set_labels(labels);
  return chunks;
}

// What the hook of the test server does with each upload before its commit.
class CommitGate {
 public:
  enum class Mode { kPass, kHoldUntilReleased, kWaitForCancel, kWaitForDeadline };

  // What was left of the last call's deadline when it reached the hook.
  absl::Duration last_time_left() {
    absl::MutexLock l(&mu_);
    return last_time_left_;
  }

  void set_mode(Mode mode) {
    absl::MutexLock l(&mu_);
    mode_ = mode;
  }
  void Release() {
    absl::MutexLock l(&mu_);
    released_ = true;
  }
  // Blocks until `n` uploads have reached the hook (at most 30 s).
  bool WaitForArrivals(int n) {
    absl::MutexLock l(&mu_);
    wanted_ = n;
    return mu_.AwaitWithTimeout(absl::Condition(this, &CommitGate::Arrived),
                                absl::Seconds(30));
  }

  // The hook: runs on the server's upload thread.
  void OnCommit(grpc::CallbackServerContext* context) {
    Mode mode;
    {
      absl::MutexLock l(&mu_);
      ++arrived_;
      mode = mode_;
      last_time_left_ = absl::FromChrono(context->deadline() -
                                         std::chrono::system_clock::now());
    }
    // Bounded waits: a broken server fails the test instead of hanging it.
    const absl::Time until = absl::Now() + absl::Seconds(30);
    switch (mode) {
      case Mode::kPass:
        return;
      case Mode::kHoldUntilReleased: {
        absl::MutexLock l(&mu_);
        mu_.AwaitWithDeadline(absl::Condition(&released_), until);
        return;
      }
      case Mode::kWaitForCancel:
        while (!context->IsCancelled() && absl::Now() < until)
          absl::SleepFor(absl::Milliseconds(5));
        return;
      case Mode::kWaitForDeadline:
        while (std::chrono::system_clock::now() < context->deadline() &&
               absl::Now() < until)
          absl::SleepFor(absl::Milliseconds(5));
        return;
    }
  }

 private:
  bool Arrived() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return arrived_ >= wanted_;
  }

  absl::Mutex mu_;
  Mode mode_ ABSL_GUARDED_BY(mu_) = Mode::kPass;
  int wanted_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Duration last_time_left_ ABSL_GUARDED_BY(mu_);
  bool released_ ABSL_GUARDED_BY(mu_) = false;
  int arrived_ ABSL_GUARDED_BY(mu_) = 0;
};

class UploadLimitsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dcm::testing::UseOneTorchThread();
    model_ = new TempDir();
    dcm::testing::SaveTinyModel(model_->path() + "/model", 1);
  }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
  }

  void SetUp() override {
    store_ = tmp_.path() + "/store";
    ASSERT_TRUE(trainer::PublishModel(model_->path() + "/model", store_, {}).ok());
  }

  void Start(int max_concurrent_uploads = 1) {
    ServerOptions o = BaseOptions(store_);
    o.max_concurrent_uploads = max_concurrent_uploads;
    o.upload_commit_hook_for_testing = [this](grpc::CallbackServerContext* c) {
      gate_.OnCommit(c);
    };
    auto server = Server::Create(std::move(o));
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    channel_ = grpc::CreateChannel(server_->address(),
                                   grpc::InsecureChannelCredentials());
    admin_ = dcm::v1::SceneAdminService::NewStub(channel_);
  }

  // One UploadScene call with `context` (a 60 s deadline unless set).
  grpc::Status Upload(const std::vector<UploadSceneChunk>& chunks,
                      grpc::ClientContext* context = nullptr) {
    grpc::ClientContext own;
    if (context == nullptr) {
      own.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
      context = &own;
    }
    dcm::v1::UploadSceneResponse response;
    auto writer = admin_->UploadScene(context, &response);
    for (const auto& chunk : chunks)
      if (!writer->Write(chunk)) break;
    writer->WritesDone();
    return writer->Finish();
  }

  // The store holds no version, and no staging entry, of `scene`.
  void ExpectNothingOf(const std::string& scene) {
    EXPECT_FALSE(fs::exists(store_ + "/maps/" + scene)) << scene;
    if (!fs::exists(store_ + "/.staging")) return;
    for (const auto& e : fs::directory_iterator(store_ + "/.staging"))
      EXPECT_FALSE(absl::StrContains(e.path().filename().string(), scene))
          << e.path();
  }

  static TempDir* model_;
  TempDir tmp_;
  std::string store_;
  CommitGate gate_;
  std::unique_ptr<Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<dcm::v1::SceneAdminService::Stub> admin_;
};

TempDir* UploadLimitsTest::model_ = nullptr;

TEST_F(UploadLimitsTest, ImageHeaderIsCheckedBeforeAnyPixelIsDecoded) {
  Start();
  const std::string png = dcm::testing::RandomPngBytes(32, 32);
  const std::string side_rule = absl::StrCat(
      "px: each side must be in [", serving::kMinUploadSide, ", ",
      serving::kMaxUploadSide, "]");
  cv::Mat bgr(40, 40, CV_8UC3, cv::Scalar::all(3));
  std::vector<uchar> bmp;
  cv::imencode(".bmp", bgr, bmp);
  struct Case {
    std::string name;
    std::vector<UploadSceneChunk> chunks;
    std::string message;  // prefix
  };
  const std::vector<Case> cases = {
      // 350 bytes claiming 60000 x 50000 px (9 GB decoded).
      {"huge claim", UploadChunks("huge", Claiming(png, 60000, 50000)),
       absl::StrCat("image: 60000 x 50000 ", side_rule)},
      {"one side over", UploadChunks("wide", Claiming(png, serving::kMaxUploadSide + 1, 32)),
       absl::StrCat("image: ", serving::kMaxUploadSide + 1, " x 32 ", side_rule)},
      {"too small", UploadChunks("small", dcm::testing::RandomPngBytes(16, 40)),
       absl::StrCat("image: 40 x 16 ", side_rule)},
      {"not PNG or JPEG", UploadChunks("bmp", std::string(bmp.begin(), bmp.end())),
       "image: neither a PNG nor a JPEG"},
      {"truncated header", UploadChunks("cut", png.substr(0, 20)),
       "image: PNG truncated in its header"},
      {"header disagrees with the pixels", UploadChunks("liar", Claiming(png, 64, 64)),
       "image: cannot decode"},
      {"RGB labels", UploadChunks("rgblabels", png, dcm::testing::RandomPngBytes(32, 32)),
       "labels: expected a single-channel PNG"},
      {"labels of another size",
       UploadChunks("sizedlabels", png, dcm::testing::RandomPngBytes(32, 48, CV_8UC1)),
       "labels: image is 48 x 32, the scene 32 x 32"},
  };
  for (const Case& c : cases) {
    const grpc::Status s = Upload(c.chunks);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.name << ": " << s.error_message();
    EXPECT_TRUE(absl::StartsWith(s.error_message(), c.message))
        << c.name << ": " << s.error_message() << "\nexpected: " << c.message;
  }
  for (const char* scene : {"huge", "wide", "small", "bmp", "cut", "liar",
                            "rgblabels", "sizedlabels"})
    ExpectNothingOf(scene);
  // A good one of the same size goes through (and the gate was never hit
  // by the refused ones: they ended before any encode).
  EXPECT_TRUE(Upload(UploadChunks("good", png, dcm::testing::RandomPngBytes(32, 32, CV_8UC1))).ok());
  EXPECT_TRUE(fs::exists(store_ + "/maps/good/1"));
}

TEST_F(UploadLimitsTest, OversizedImageIsRefusedBeforeItsPayloadArrives) {
  Start();
  // A header claiming 60000 x 50000 px, announced as 60 MB: the server
  // reads the image's header from its first 64 KiB and ends the call; the
  // client cannot send the rest.
  const std::string head =
      Claiming(dcm::testing::RandomPngBytes(32, 32), 60000, 50000) + std::string(64 << 10, '\0');
  const int64_t announced = int64_t{60} << 20;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  dcm::v1::UploadSceneResponse response;
  auto writer = admin_->UploadScene(&context, &response);
  std::vector<UploadSceneChunk> header = UploadChunks("early", "");
  header[0].mutable_header()->set_image_bytes(announced);
  ASSERT_TRUE(writer->Write(header[0]));
  UploadSceneChunk chunk;
  chunk.set_image(head);
  int64_t sent = 0;
  bool refused_midway = false;
  const std::string filler(1 << 20, '\1');
  for (bool first = true; sent < announced; first = false) {
    if (!first) chunk.set_image(filler.substr(0, std::min<int64_t>(filler.size(), announced - sent)));
    if (!writer->Write(chunk)) {
      refused_midway = true;
      break;
    }
    sent += static_cast<int64_t>(chunk.image().size());
  }
  writer->WritesDone();
  const grpc::Status s = writer->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_TRUE(absl::StartsWith(s.error_message(), "image: 60000 x 50000 px"))
      << s.error_message();
  EXPECT_TRUE(refused_midway) << "the whole payload was accepted, " << sent << " bytes";
  ExpectNothingOf("early");
}

TEST_F(UploadLimitsTest, UploadsBeyondTheLimitGetResourceExhaustedNamingIt) {
  Start(/*max_concurrent_uploads=*/1);
  gate_.set_mode(CommitGate::Mode::kHoldUntilReleased);
  const std::string png = dcm::testing::RandomPngBytes(32, 32);
  grpc::Status first;
  std::thread holder([&] { first = Upload(UploadChunks("first", png)); });
  ASSERT_TRUE(gate_.WaitForArrivals(1));
  // The slot is taken: refused at its header, before its payload is read.
  const grpc::Status second = Upload(UploadChunks("second", png));
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << second.error_message();
  EXPECT_EQ(second.error_message(),
            "header: 1 scene upload is already in progress, the server's "
            "limit (--max-concurrent-uploads 1); retry later");
  gate_.Release();
  holder.join();
  EXPECT_TRUE(first.ok()) << first.error_message();
  ExpectNothingOf("second");
  // The slot is free again.
  gate_.set_mode(CommitGate::Mode::kPass);
  EXPECT_TRUE(Upload(UploadChunks("third", png)).ok());
}

TEST_F(UploadLimitsTest, TwoSlotsRunTwoUploadsAtOnceAndRefuseTheThird) {
  Start(/*max_concurrent_uploads=*/2);
  gate_.set_mode(CommitGate::Mode::kHoldUntilReleased);
  const std::string png = dcm::testing::RandomPngBytes(32, 32);
  grpc::Status a, b;
  std::thread ta([&] { a = Upload(UploadChunks("ua", png)); });
  std::thread tb([&] { b = Upload(UploadChunks("ub", png)); });
  ASSERT_TRUE(gate_.WaitForArrivals(2));  // both encoded, both at the commit
  const grpc::Status c = Upload(UploadChunks("uc", png));
  EXPECT_EQ(c.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(absl::StrContains(c.error_message(), "(--max-concurrent-uploads 2)"))
      << c.error_message();
  gate_.Release();
  ta.join();
  tb.join();
  EXPECT_TRUE(a.ok()) << a.error_message();
  EXPECT_TRUE(b.ok()) << b.error_message();
}

// Calls `upload` until it is not RESOURCE_EXHAUSTED (at most 30 s): the
// earlier call may hold its slot a moment after its client saw the end.
grpc::Status UploadWhenFree(const std::function<grpc::Status()>& upload) {
  grpc::Status s;
  const absl::Time until = absl::Now() + absl::Seconds(30);
  do {
    s = upload();
    if (s.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
    absl::SleepFor(absl::Milliseconds(10));
  } while (absl::Now() < until);
  return s;
}

TEST_F(UploadLimitsTest, CancelledUploadPublishesNothing) {
  Start();
  gate_.set_mode(CommitGate::Mode::kWaitForCancel);
  const std::string png = dcm::testing::RandomPngBytes(32, 32);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  grpc::Status cancelled;
  std::thread client([&] { cancelled = Upload(UploadChunks("gone", png), &context); });
  // Encoded and at the commit: the client gives up now.
  ASSERT_TRUE(gate_.WaitForArrivals(1));
  context.TryCancel();
  client.join();
  EXPECT_EQ(cancelled.error_code(), grpc::StatusCode::CANCELLED);
  // Once the server is done with it (its slot is free again), the store
  // has nothing of it and the next upload works.
  gate_.set_mode(CommitGate::Mode::kPass);
  const grpc::Status next =
      UploadWhenFree([&] { return Upload(UploadChunks("after", png)); });
  EXPECT_TRUE(next.ok()) << next.error_message();
  ExpectNothingOf("gone");
  EXPECT_TRUE(fs::exists(store_ + "/maps/after/1"));
}

TEST_F(UploadLimitsTest, UploadWhoseDeadlinePassesBeforeTheCommitPublishesNothing) {
  Start();
  gate_.set_mode(CommitGate::Mode::kWaitForDeadline);
  const std::string png = dcm::testing::RandomPngBytes(32, 32);
  grpc::ClientContext context;
  // Long enough for the payload to arrive; the gate then outlasts it.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
  const grpc::Status late = Upload(UploadChunks("late", png), &context);
  EXPECT_EQ(late.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
      << late.error_message();
  ASSERT_TRUE(gate_.WaitForArrivals(1));
  gate_.set_mode(CommitGate::Mode::kPass);
  const grpc::Status next =
      UploadWhenFree([&] { return Upload(UploadChunks("after", png)); });
  EXPECT_TRUE(next.ok()) << next.error_message();
  ExpectNothingOf("late");
}

TEST_F(UploadLimitsTest, CliUploadsWithItsOwnDefaultDeadline) {
  Start();
  const std::string image = tmp_.path() + "/scene.png";
  ASSERT_TRUE(WriteFileAtomically(image, dcm::testing::RandomPngBytes(32, 32)).ok());
  const std::string dcm = dcm::testing::BinaryPath("dcm") + " --address " +
                          server_->address() + " upload-scene --scale 10 --image " +
                          image;
  auto r = dcm::testing::RunCommand(dcm + " --scene clidefault");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Not the 10 s of the other commands: what commands.h documents (less
  // what the call took to reach the commit).
  const absl::Duration left = gate_.last_time_left();
  EXPECT_GT(left, absl::Milliseconds(client::kDefaultUploadDeadlineMs) -
                      absl::Seconds(10))
      << left;
  EXPECT_LE(left, absl::Milliseconds(client::kDefaultUploadDeadlineMs));
  // --deadline-ms still overrides it.
  r = dcm::testing::RunCommand(dcm + " --scene cligiven --deadline-ms 5000");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LE(gate_.last_time_left(), absl::Seconds(5));
}

}  // namespace
}  // namespace dcm::server

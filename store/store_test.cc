#include "store/store.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "store/sha256.h"

namespace dcm::store {
namespace {

namespace fs = std::filesystem;
using ::absl::StatusCode;

void WriteFile(const std::string& path, const std::string& content) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path, std::ios::binary | std::ios::trunc) << content;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Everything under `root`: path -> type, size, mtime and content. Equal
// snapshots mean nothing was written, removed or touched.
std::map<std::string, std::string> Snapshot(const std::string& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    struct stat st;
    ::lstat(e.path().c_str(), &st);
    std::string& v = out[fs::relative(e.path(), root).string()];
    v = std::to_string(st.st_mode) + " " + std::to_string(st.st_size) + " " +
        std::to_string(st.st_mtim.tv_sec) + "." +
        std::to_string(st.st_mtim.tv_nsec);
    if (S_ISREG(st.st_mode)) v += " " + ReadAll(e.path());
  }
  return out;
}

// Sets the modification time of `path` and everything below it to `age` ago.
void Backdate(const std::string& path, absl::Duration age) {
  const timespec when = absl::ToTimespec(absl::Now() - age);
  const timespec times[2] = {when, when};
  std::vector<std::string> paths = {path};
  if (fs::is_directory(path)) {
    for (const auto& e : fs::recursive_directory_iterator(path)) {
      paths.push_back(e.path().string());
    }
  }
  for (const std::string& p : paths) {
    ASSERT_EQ(::utimensat(AT_FDCWD, p.c_str(), times, AT_SYMLINK_NOFOLLOW), 0)
        << p;
  }
}

int CountEntries(const std::string& dir) {
  if (!fs::exists(dir)) return 0;
  return std::distance(fs::directory_iterator(dir), fs::directory_iterator());
}

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    root_ = (fs::path(::testing::TempDir()) /
             ("dcm_store_" + std::to_string(::getpid()) + "_" + info->name()))
                .string();
    fs::remove_all(root_);
    auto store =
        CheckpointStore::Create({.root = root_, .create_if_missing = true});
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
  }
  void TearDown() override { fs::remove_all(root_); }

  // Publishes `files` (relative path -> content) and returns the version.
  int64_t Publish(Kind kind, const std::string& scene,
                  const std::map<std::string, std::string>& files,
                  nlohmann::json metadata = nlohmann::json::object()) {
    auto writer = store_->BeginVersion(kind, scene);
    EXPECT_TRUE(writer.ok()) << writer.status();
    if (!writer.ok()) return -1;
    for (const auto& [path, content] : files) {
      WriteFile((*writer)->dir() + "/" + path, content);
    }
    auto version = (*writer)->Commit(std::move(metadata));
    EXPECT_TRUE(version.ok()) << version.status();
    return version.ok() ? *version : -1;
  }

  int64_t PublishWeights(const std::string& content = "weights") {
    return Publish(Kind::kWeights, "", {{"model.pt", content}});
  }

  // Expects OpenVersion(weights, version) to fail with `code` and a message
  // containing `needle`, without changing anything in the store.
  void ExpectOpenFails(int64_t version, StatusCode code,
                       const std::string& needle) {
    const auto before = Snapshot(root_);
    auto got = store_->OpenVersion(Kind::kWeights, "", version);
    ASSERT_FALSE(got.ok());
    EXPECT_EQ(got.status().code(), code) << got.status();
    EXPECT_NE(got.status().message().find(needle), absl::string_view::npos)
        << got.status() << "\nexpected to mention: " << needle;
    EXPECT_EQ(Snapshot(root_), before) << "OpenVersion changed the store";
  }

  std::string WeightsFile(int64_t version, const std::string& name) {
    return store_->VersionDir(Kind::kWeights, "", version) + "/" + name;
  }

  std::string root_;
  std::unique_ptr<CheckpointStore> store_;
};

TEST_F(StoreTest, CommitPublishesAVersionThatOpensAndReadsBack) {
  auto writer = store_->BeginVersion(Kind::kWeights);
  ASSERT_TRUE(writer.ok()) << writer.status();
  const std::string staging = (*writer)->dir();
  EXPECT_EQ(staging.rfind(root_ + "/.staging/weights-", 0), 0u) << staging;
  WriteFile(staging + "/model.pt", "tensor bytes");
  WriteFile(staging + "/config/net.json", "{\"hidden\": 64}");
  const nlohmann::json metadata = {
      {"model_config", {{"hidden", 64}}},
      {"training_data", {{"root", "ethucy"}, {"sha256", "ab12"}}},
      {"source_commit", "1c7097a"},
      {"validation", {{"ade_px", 12.1}}}};
  auto version = (*writer)->Commit(metadata);
  ASSERT_TRUE(version.ok()) << version.status();
  EXPECT_EQ(*version, 1);
  EXPECT_FALSE(fs::exists(staging));
  EXPECT_EQ(CountEntries(root_ + "/.staging"), 0);

  EXPECT_EQ(*store_->ListVersions(Kind::kWeights), std::vector<int64_t>{1});
  auto got = store_->OpenVersion(Kind::kWeights, "", 1);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->dir, root_ + "/weights/1");
  EXPECT_EQ(got->manifest.kind, Kind::kWeights);
  EXPECT_EQ(got->manifest.version, 1);
  EXPECT_EQ(got->manifest.metadata, metadata);
  EXPECT_LE(absl::Now() - got->manifest.created, absl::Minutes(1));
  ASSERT_EQ(got->manifest.files.size(), 2u);
  EXPECT_EQ(got->manifest.files[0].path, "config/net.json");
  EXPECT_EQ(got->manifest.files[1],
            (FileEntry{"model.pt", 12, Sha256Hex("tensor bytes")}));
  EXPECT_EQ(ReadAll(got->files.at("model.pt")), "tensor bytes");
  EXPECT_EQ(ReadAll(got->files.at("config/net.json")), "{\"hidden\": 64}");
  EXPECT_EQ(got->manifest_sha256,
            Sha256Hex(ReadAll(got->dir + "/manifest.json")));
}

TEST_F(StoreTest, VersionsIncreaseAndSeriesAreIndependent) {
  EXPECT_TRUE(store_->ListVersions(Kind::kWeights)->empty());
  EXPECT_EQ(store_->LatestVersion(Kind::kWeights).status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(PublishWeights("a"), 1);
  EXPECT_EQ(PublishWeights("b"), 2);
  EXPECT_EQ(PublishWeights("c"), 3);
  EXPECT_EQ(*store_->ListVersions(Kind::kWeights),
            (std::vector<int64_t>{1, 2, 3}));
  EXPECT_EQ(*store_->LatestVersion(Kind::kWeights), 3);

  EXPECT_EQ(Publish(Kind::kMap, "hotel", {{"map.pt", "h"}}), 1);
  EXPECT_EQ(Publish(Kind::kMap, "eth", {{"map.pt", "e1"}}), 1);
  EXPECT_EQ(Publish(Kind::kMap, "eth", {{"map.pt", "e2"}}), 2);
  EXPECT_EQ(*store_->ListScenes(), (std::vector<std::string>{"eth", "hotel"}));
  EXPECT_EQ(*store_->LatestVersion(Kind::kMap, "eth"), 2);
  auto map = store_->OpenVersion(Kind::kMap, "eth", 2);
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->manifest.scene, "eth");
  EXPECT_EQ(ReadAll(map->files.at("map.pt")), "e2");
}

TEST_F(StoreTest, RequestedVersionIsUsedOnlyIfFreeAndAboveTheLatest) {
  auto writer = store_->BeginVersion(Kind::kWeights);
  ASSERT_TRUE(writer.ok());
  WriteFile((*writer)->dir() + "/model.pt", "x");
  EXPECT_EQ(*(*writer)->Commit({}, 10), 10);
  EXPECT_EQ(PublishWeights(), 11);

  auto second = store_->BeginVersion(Kind::kWeights);
  ASSERT_TRUE(second.ok());
  WriteFile((*second)->dir() + "/model.pt", "y");
  EXPECT_EQ((*second)->Commit({}, 11).status().code(),
            StatusCode::kAlreadyExists);
  EXPECT_EQ((*second)->Commit({}, 5).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ((*second)->Commit({}, 0).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      (*second)->Commit({}, int64_t{1'000'000'000'000'000'000}).status().code(),
      StatusCode::kInvalidArgument);
  // A failed Commit keeps the staging directory; the writer can retry.
  EXPECT_TRUE(fs::exists((*second)->dir() + "/model.pt"));
  EXPECT_EQ(*(*second)->Commit({}, 20), 20);
  EXPECT_EQ(*store_->ListVersions(Kind::kWeights),
            (std::vector<int64_t>{10, 11, 20}));
  EXPECT_TRUE(store_->OpenVersion(Kind::kWeights, "", 20).ok());
}

TEST_F(StoreTest, ListingIgnoresStagingJunkAndNonVersionNames) {
  EXPECT_EQ(PublishWeights(), 1);
  EXPECT_EQ(PublishWeights(), 2);
  for (const char* junk : {"007", "v2", "-1", "+4", "3.tmp", "0", " 5"}) {
    fs::create_directories(root_ + "/weights/" + junk);
  }
  WriteFile(root_ + "/weights/9", "a file, not a version");
  fs::create_directory_symlink(root_ + "/weights/1", root_ + "/weights/8");
  auto leftover = store_->BeginVersion(Kind::kWeights);  // Never committed.
  ASSERT_TRUE(leftover.ok());
  WriteFile((*leftover)->dir() + "/model.pt", "half");
  fs::create_directories(root_ + "/maps/.hidden");
  fs::create_directories(root_ + "/maps/bad name");

  EXPECT_EQ(*store_->ListVersions(Kind::kWeights),
            (std::vector<int64_t>{1, 2}));
  EXPECT_TRUE(store_->ListScenes()->empty());
  // Squatted numbers (the file "9", the symlink "8") are skipped, not hit.
  EXPECT_EQ(PublishWeights(), 3);
}

TEST_F(StoreTest, TruncatedFileIsDataLoss) {
  ASSERT_EQ(PublishWeights("0123456789"), 1);
  fs::resize_file(WeightsFile(1, "model.pt"), 4);
  ExpectOpenFails(
      1, StatusCode::kDataLoss,
      WeightsFile(1, "model.pt") + ": truncated: 4 bytes, manifest says 10");
}

TEST_F(StoreTest, FlippedByteIsDataLoss) {
  ASSERT_EQ(PublishWeights("0123456789"), 1);
  WriteFile(WeightsFile(1, "model.pt"), "0123X56789");
  ExpectOpenFails(1, StatusCode::kDataLoss,
                  WeightsFile(1, "model.pt") + ": corrupt: sha256 " +
                      Sha256Hex("0123X56789") + ", manifest says " +
                      Sha256Hex("0123456789"));
}

TEST_F(StoreTest, MissingFileIsDataLoss) {
  ASSERT_EQ(Publish(Kind::kWeights, "", {{"a.pt", "a"}, {"sub/b.pt", "b"}}), 1);
  fs::remove(WeightsFile(1, "sub/b.pt"));
  ExpectOpenFails(
      1, StatusCode::kDataLoss,
      WeightsFile(1, "sub/b.pt") + ": listed in the manifest but missing");
}

TEST_F(StoreTest, ExtraFileOrDirectoryIsDataLoss) {
  ASSERT_EQ(PublishWeights(), 1);
  WriteFile(WeightsFile(1, ".model.pt.swp"), "editor");
  ExpectOpenFails(1, StatusCode::kDataLoss,
                  WeightsFile(1, ".model.pt.swp") + ": unexpected file");
  fs::remove(WeightsFile(1, ".model.pt.swp"));
  fs::create_directory(WeightsFile(1, "extra"));
  ExpectOpenFails(1, StatusCode::kDataLoss,
                  WeightsFile(1, "extra") + ": unexpected directory");
  fs::remove(WeightsFile(1, "extra"));
  EXPECT_TRUE(store_->OpenVersion(Kind::kWeights, "", 1).ok());
}

TEST_F(StoreTest, MissingManifestIsDataLoss) {
  ASSERT_EQ(PublishWeights(), 1);
  fs::remove(WeightsFile(1, "manifest.json"));
  ExpectOpenFails(1, StatusCode::kDataLoss,
                  WeightsFile(1, "manifest.json") + ": missing");
}

TEST_F(StoreTest, MalformedManifestIsFailedPrecondition) {
  ASSERT_EQ(PublishWeights(), 1);
  const std::string path = WeightsFile(1, "manifest.json");
  const std::string good = ReadAll(path);
  WriteFile(path, good.substr(0, good.size() / 2));
  ExpectOpenFails(1, StatusCode::kFailedPrecondition,
                  path + ": not valid JSON");

  nlohmann::json json = nlohmann::json::parse(good);
  json["files"][0]["size"] = "ten";
  WriteFile(path, json.dump());
  ExpectOpenFails(1, StatusCode::kFailedPrecondition,
                  path + ": files[0].size: expected a non-negative integer");

  // A version directory copied by hand to another number.
  WriteFile(path, good);
  fs::copy(WeightsFile(1, ""), WeightsFile(7, ""), fs::copy_options::recursive);
  ExpectOpenFails(7, StatusCode::kFailedPrecondition,
                  "describes weights '' version 1, not weights '' version 7");
}

TEST_F(StoreTest, OpenRejectsBadArgumentsAndMissingVersions) {
  ASSERT_EQ(PublishWeights(), 1);
  ExpectOpenFails(2, StatusCode::kNotFound, root_ + "/weights/2");
  EXPECT_EQ(store_->OpenVersion(Kind::kWeights, "", 0).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->OpenVersion(Kind::kMap, "../weights", 1).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->OpenVersion(Kind::kMap, "eth", 1).status().code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->BeginVersion(Kind::kMap, "").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->BeginVersion(Kind::kWeights, "eth").status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(StoreTest, AbortAndDestructionRemoveTheStagingDirectory) {
  std::string dir;
  {
    auto writer = store_->BeginVersion(Kind::kMap, "eth");
    ASSERT_TRUE(writer.ok());
    dir = (*writer)->dir();
    WriteFile(dir + "/map.pt", "m");
    EXPECT_TRUE(fs::exists(dir));
  }
  EXPECT_FALSE(fs::exists(dir));

  auto writer = store_->BeginVersion(Kind::kWeights);
  ASSERT_TRUE(writer.ok());
  WriteFile((*writer)->dir() + "/sub/model.pt", "w");
  EXPECT_TRUE((*writer)->Abort().ok());
  EXPECT_FALSE(fs::exists((*writer)->dir()));
  EXPECT_TRUE((*writer)->Abort().ok());
  EXPECT_EQ((*writer)->Commit({}).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(CountEntries(root_ + "/.staging"), 0);
  EXPECT_TRUE(store_->ListVersions(Kind::kWeights)->empty());
}

TEST_F(StoreTest, CommitRefusesBadContentAndPublishesNothing) {
  auto writer = store_->BeginVersion(Kind::kWeights);
  ASSERT_TRUE(writer.ok());
  const std::string dir = (*writer)->dir();
  EXPECT_EQ((*writer)->Commit({}).status().code(),
            StatusCode::kInvalidArgument);  // No files.
  WriteFile(dir + "/model.pt", "w");
  EXPECT_EQ((*writer)->Commit(nlohmann::json::array()).status().code(),
            StatusCode::kInvalidArgument);
  WriteFile(dir + "/manifest.json", "{}");
  EXPECT_EQ((*writer)->Commit({}).status().code(),
            StatusCode::kInvalidArgument);
  fs::remove(dir + "/manifest.json");
  fs::create_symlink("/etc/passwd", dir + "/link");
  auto linked = (*writer)->Commit({});
  EXPECT_EQ(linked.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(linked.status().message().find(dir + "/link"), std::string::npos);
  EXPECT_TRUE(store_->ListVersions(Kind::kWeights)->empty());
  EXPECT_FALSE(fs::exists(root_ + "/weights/1"));
}

TEST_F(StoreTest, CommitCheckVetoesThePublishOnItsThreadOnly) {
  const int64_t v1 = PublishWeights();
  auto writer = store_->BeginVersion(Kind::kMap, "lobby");
  ASSERT_TRUE(writer.ok()) << writer.status();
  WriteFile((*writer)->dir() + "/map.pt", "map bytes");
  int calls = 0;
  {
    ScopedCommitCheck outer([] { return absl::InternalError("outer"); });
    ScopedCommitCheck check([&calls] {
      ++calls;
      return absl::CancelledError("upload: the call was cancelled");
    });
    auto refused = (*writer)->Commit({});
    EXPECT_EQ(refused.status().code(), StatusCode::kCancelled)
        << refused.status();
    EXPECT_EQ(refused.status().message(), "upload: the call was cancelled");
    EXPECT_EQ(calls, 1);
    // Not even the series directory was created.
    EXPECT_FALSE(fs::exists(root_ + "/maps/lobby"));
    auto listed = store_->ListVersions(Kind::kMap, "lobby");
    EXPECT_TRUE(!listed.ok() || listed->empty());
    // Another thread's commit does not see this thread's check.
    std::thread other([&] { EXPECT_EQ(PublishWeights("w2"), v1 + 1); });
    other.join();
  }
  // Out of the scopes, the same writer publishes.
  auto published = (*writer)->Commit({});
  ASSERT_TRUE(published.ok()) << published.status();
  EXPECT_EQ(*published, 1);
  EXPECT_EQ(calls, 1);
  // Inside a passing check's scope it is called twice: before the series
  // directory is made and just before the rename.
  auto again = store_->BeginVersion(Kind::kMap, "lobby");
  ASSERT_TRUE(again.ok()) << again.status();
  WriteFile((*again)->dir() + "/map.pt", "map bytes 2");
  int passes = 0;
  {
    ScopedCommitCheck check([&passes] {
      ++passes;
      return absl::OkStatus();
    });
    EXPECT_EQ(*(*again)->Commit({}), 2);
  }
  EXPECT_EQ(passes, 2);
  EXPECT_TRUE(store_->OpenVersion(Kind::kMap, "lobby", 1).ok());
}

TEST_F(StoreTest, ConcurrentThreadsGetDistinctVersionsThatAllVerify) {
  constexpr int kThreads = 4, kCommitsEach = 5;
  std::vector<std::vector<int64_t>> got(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kCommitsEach; ++i) {
        auto writer = store_->BeginVersion(Kind::kMap, "zara1");
        if (!writer.ok()) return;
        const std::string tag = std::to_string(t) + "/" + std::to_string(i);
        WriteFile((*writer)->dir() + "/map.pt", "map from " + tag);
        auto v = (*writer)->Commit({{"tag", tag}});
        if (v.ok()) got[t].push_back(*v);
      }
    });
  }
  for (auto& th : threads) th.join();
  std::set<int64_t> all;
  for (const auto& versions : got) {
    EXPECT_EQ(versions.size(), static_cast<size_t>(kCommitsEach));
    all.insert(versions.begin(), versions.end());
  }
  ASSERT_EQ(all.size(), static_cast<size_t>(kThreads * kCommitsEach));
  EXPECT_EQ(*all.begin(), 1);
  EXPECT_EQ(*all.rbegin(), kThreads * kCommitsEach);
  for (const int64_t v : all) {
    auto version = store_->OpenVersion(Kind::kMap, "zara1", v);
    ASSERT_TRUE(version.ok()) << version.status();
    EXPECT_EQ(
        ReadAll(version->files.at("map.pt")),
        "map from " + version->manifest.metadata["tag"].get<std::string>());
  }
}

TEST_F(StoreTest, ConcurrentProcessesGetDistinctVersionsThatAllVerify) {
  constexpr int kProcesses = 3, kCommitsEach = 6;
  std::vector<pid_t> children;
  for (int p = 0; p < kProcesses; ++p) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      // Child: its own store object over the same root; no gtest here.
      auto store = CheckpointStore::Create({.root = root_});
      if (!store.ok()) ::_exit(2);
      for (int i = 0; i < kCommitsEach; ++i) {
        auto writer = (*store)->BeginVersion(Kind::kWeights);
        if (!writer.ok()) ::_exit(3);
        const std::string tag = std::to_string(p) + "/" + std::to_string(i);
        WriteFile((*writer)->dir() + "/model.pt", "weights from " + tag);
        if (!(*writer)->Commit({{"tag", tag}}).ok()) ::_exit(4);
      }
      ::_exit(0);
    }
    children.push_back(pid);
  }
  for (const pid_t pid : children) {
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  }
  const auto versions = *store_->ListVersions(Kind::kWeights);
  ASSERT_EQ(versions.size(), static_cast<size_t>(kProcesses * kCommitsEach));
  std::set<std::string> tags;
  for (size_t i = 0; i < versions.size(); ++i) {
    EXPECT_EQ(versions[i], static_cast<int64_t>(i + 1));
    auto version = store_->OpenVersion(Kind::kWeights, "", versions[i]);
    ASSERT_TRUE(version.ok()) << version.status();
    const std::string tag = version->manifest.metadata["tag"];
    EXPECT_EQ(ReadAll(version->files.at("model.pt")), "weights from " + tag);
    tags.insert(tag);
  }
  EXPECT_EQ(tags.size(), versions.size());
  EXPECT_EQ(CountEntries(root_ + "/.staging"), 0);
}

TEST_F(StoreTest, CleanStaleStagingRemovesOnlyOldUnlockedStagingEntries) {
  ASSERT_EQ(PublishWeights(), 1);
  Backdate(root_ + "/weights", absl::Hours(48));

  // A trainer killed mid-write: its process dies, its lock with it.
  int pipe_fds[2];
  ASSERT_EQ(::pipe(pipe_fds), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    auto store = CheckpointStore::Create({.root = root_});
    if (!store.ok()) ::_exit(2);
    auto writer = (*store)->BeginVersion(Kind::kWeights);
    if (!writer.ok()) ::_exit(3);
    WriteFile((*writer)->dir() + "/model.pt", "half written");
    const std::string dir = (*writer)->dir();
    (void)!::write(pipe_fds[1], dir.data(), dir.size());
    ::close(pipe_fds[1]);
    ::raise(SIGKILL);
  }
  ::close(pipe_fds[1]);
  char buf[4096];
  const ssize_t n = ::read(pipe_fds[0], buf, sizeof(buf));
  ::close(pipe_fds[0]);
  ASSERT_GT(n, 0);
  const std::string killed(buf, static_cast<size_t>(n));
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status));
  ASSERT_TRUE(fs::exists(killed + "/model.pt"));
  EXPECT_EQ(*store_->ListVersions(Kind::kWeights), std::vector<int64_t>{1});
  Backdate(killed, absl::Hours(2));

  // A live writer that has not written for hours: locked, so kept.
  auto live = store_->BeginVersion(Kind::kMap, "eth");
  ASSERT_TRUE(live.ok());
  WriteFile((*live)->dir() + "/map.pt", "slow");
  Backdate((*live)->dir(), absl::Hours(2));
  // A recent leftover: younger than the threshold, so kept.
  const std::string fresh = root_ + "/.staging/weights-1-fresh";
  WriteFile(fresh + "/model.pt", "recent");

  const auto published = Snapshot(root_ + "/weights");
  auto removed = store_->CleanStaleStaging(absl::Hours(1));
  ASSERT_TRUE(removed.ok()) << removed.status();
  EXPECT_EQ(*removed, 1);
  EXPECT_FALSE(fs::exists(killed));
  EXPECT_TRUE(fs::exists((*live)->dir() + "/map.pt"));
  EXPECT_TRUE(fs::exists(fresh + "/model.pt"));
  EXPECT_EQ(Snapshot(root_ + "/weights"), published);
  EXPECT_EQ(*(*live)->Commit({}), 1);
  EXPECT_TRUE(store_->OpenVersion(Kind::kMap, "eth", 1).ok());
  EXPECT_TRUE(store_->OpenVersion(Kind::kWeights, "", 1).ok());
}

TEST_F(StoreTest, RemoveVersionKeepsTheLatestSoNumbersAreNotReused) {
  ASSERT_EQ(PublishWeights("1"), 1);
  ASSERT_EQ(PublishWeights("2"), 2);
  ASSERT_EQ(PublishWeights("3"), 3);
  EXPECT_TRUE(store_->RemoveVersion(Kind::kWeights, "", 1).ok());
  EXPECT_EQ(*store_->ListVersions(Kind::kWeights),
            (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(store_->RemoveVersion(Kind::kWeights, "", 1).code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->RemoveVersion(Kind::kWeights, "", 3).code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(CountEntries(root_ + "/.staging"), 0);
  EXPECT_EQ(PublishWeights("4"), 4);
  EXPECT_TRUE(store_->OpenVersion(Kind::kWeights, "", 2).ok());
}

TEST(CheckpointStoreCreateTest, RootMustExistUnlessCreated) {
  const std::string root = (fs::path(::testing::TempDir()) /
                            ("dcm_store_create_" + std::to_string(::getpid())))
                               .string();
  fs::remove_all(root);
  EXPECT_EQ(CheckpointStore::Create({.root = root}).status().code(),
            StatusCode::kNotFound);
  EXPECT_FALSE(fs::exists(root));
  EXPECT_EQ(CheckpointStore::Create({}).status().code(),
            StatusCode::kInvalidArgument);
  auto store = CheckpointStore::Create(
      {.root = root + "/a/", .create_if_missing = true});
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ((*store)->root(), root + "/a");
  WriteFile(root + "/file", "x");
  EXPECT_EQ(CheckpointStore::Create({.root = root + "/file"}).status().code(),
            StatusCode::kFailedPrecondition);

  // A root reached through a symlink works like the directory.
  fs::create_directory_symlink(root + "/a", root + "/link");
  auto linked = CheckpointStore::Create({.root = root + "/link"});
  ASSERT_TRUE(linked.ok()) << linked.status();
  EXPECT_TRUE((*linked)->ListVersions(Kind::kWeights)->empty());

  // A vanished root (unmounted volume) is UNAVAILABLE, not "no versions".
  fs::remove_all(root + "/a");
  EXPECT_EQ((*store)->ListVersions(Kind::kWeights).status().code(),
            StatusCode::kUnavailable);
  EXPECT_EQ((*store)->ListScenes().status().code(), StatusCode::kUnavailable);
  fs::remove_all(root);
}

}  // namespace
}  // namespace dcm::store

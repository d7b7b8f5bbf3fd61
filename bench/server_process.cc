#include "bench/server_process.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/file.h"

extern char** environ;

namespace dcm::bench {
namespace {

std::string ReadOrEmpty(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFileToString(path);
  return text.ok() ? *std::move(text) : std::string();
}

}  // namespace

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Spawn(
    ServerProcessOptions options) {
  std::unique_ptr<ServerProcess> p(new ServerProcess());
  p->options_ = std::move(options);
  const ServerProcessOptions& o = p->options_;
  const std::string out = o.log_prefix + ".out";
  const std::string err = o.log_prefix + ".err";
  std::vector<std::string> args = {o.binary,
                                   "--store",
                                   o.store,
                                   "--address",
                                   "127.0.0.1:0",
                                   "--port-file",
                                   o.log_prefix + ".port",
                                   "--metrics-address",
                                   "127.0.0.1:0",
                                   "--drain-grace",
                                   absl::StrCat(o.drain_grace_s)};
  args.insert(args.end(), o.flags.begin(), o.flags.end());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  // A port file left by an earlier run must not be taken for this one's.
  ::unlink((o.log_prefix + ".port").c_str());
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, out.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&actions, 2, err.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  p->spawned_ = absl::Now();
  const int rc = posix_spawn(&p->pid_, o.binary.c_str(), &actions, nullptr,
                             argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    p->pid_ = -1;
    return absl::NotFoundError(
        absl::StrCat("cannot start ", o.binary, ": ", std::strerror(rc)));
  }
  return p;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    ServerProcessOptions options, absl::Duration timeout) {
  absl::StatusOr<std::unique_ptr<ServerProcess>> p = Spawn(std::move(options));
  if (!p.ok()) return p;
  absl::Status serving = (*p)->WaitUntilServing(timeout);
  if (!serving.ok()) return serving;
  return p;
}

ServerProcess::~ServerProcess() { Stop(); }

absl::Status ServerProcess::WaitUntilServing(absl::Duration timeout) {
  const absl::Time until = absl::Now() + timeout;
  for (;;) {
    if (!Running()) {
      return absl::InternalError(
          absl::StrCat("dcm-server exited during start: ", Log()));
    }
    // The port file is written whole (the line ends in '\n') once gRPC has
    // bound; "metrics on HOST:PORT/metrics" is logged once /metrics has.
    const std::string port = ReadOrEmpty(options_.log_prefix + ".port");
    const std::string out = ReadOrEmpty(options_.log_prefix + ".out");
    const size_t at = out.find("metrics on ");
    int number = 0;
    if (!port.empty() && port.back() == '\n' && at != std::string::npos &&
        absl::SimpleAtoi(absl::StripAsciiWhitespace(port), &number)) {
      port_ = number;
      address_ = absl::StrCat("127.0.0.1:", number);
      const size_t end = out.find("/metrics", at);
      metrics_address_ = out.substr(at + 11, end - at - 11);
      startup_s_ = absl::ToDoubleSeconds(absl::Now() - spawned_);
      return absl::OkStatus();
    }
    if (absl::Now() >= until) {
      return absl::DeadlineExceededError(
          absl::StrCat("dcm-server did not start within ",
                       absl::FormatDuration(timeout), ": ", Log()));
    }
    absl::SleepFor(absl::Milliseconds(20));
  }
}

std::optional<int> ServerProcess::WaitForExit(absl::Duration timeout) {
  if (pid_ <= 0) return std::nullopt;
  const absl::Time until = absl::Now() + timeout;
  for (;;) {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return status;
    }
    if (absl::Now() >= until) return std::nullopt;
    absl::SleepFor(absl::Milliseconds(10));
  }
}

bool ServerProcess::Running() {
  if (pid_ <= 0) return false;
  int status = 0;
  if (::waitpid(pid_, &status, WNOHANG) == pid_) {
    pid_ = -1;
    return false;
  }
  return true;
}

void ServerProcess::Stop(absl::Duration grace) {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGTERM);
  if (WaitForExit(grace).has_value()) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

int64_t ServerProcess::RssBytes() const {
  std::ifstream status(absl::StrCat("/proc/", pid_, "/status"));
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      int64_t kb = 0;
      std::istringstream(line.substr(6)) >> kb;
      return kb * 1024;
    }
  }
  return 0;
}

std::string ServerProcess::Log() const {
  return ReadOrEmpty(options_.log_prefix + ".out") +
         ReadOrEmpty(options_.log_prefix + ".err");
}

}  // namespace dcm::bench

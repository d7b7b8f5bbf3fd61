#include "server/metrics.h"

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <thread>

#include "absl/strings/match.h"
#include "absl/time/clock.h"
#include "server/metrics_http.h"

namespace dcm::server {
namespace {

TEST(MetricsTest, CountsRequestsByCodeAndExposesFamilies) {
  Metrics metrics;
  metrics.RecordRequest("Predict", 0);
  metrics.RecordRequest("Predict", 0);
  metrics.RecordRequest("Predict", 3);
  const auto by_code = metrics.RequestsByCode();
  ASSERT_EQ(by_code.size(), 2u);
  EXPECT_EQ(by_code[0], std::make_pair(std::string("OK"), int64_t{2}));
  EXPECT_EQ(by_code[1],
            std::make_pair(std::string("INVALID_ARGUMENT"), int64_t{1}));
  metrics.ObserveStages({"plaza", 2, 5}, {0.001, 0.0001, 0.002, 0.004});
  metrics.ObserveReload("maps/plaza", false, "checksum", 0.2);
  metrics.ObserveBatch(12);
  metrics.ObserveExpired(2);
  metrics.ObserveExpired(1);
  EXPECT_EQ(metrics.dropped_expired(), 3);
  const std::string text = metrics.SerializeText();
  EXPECT_TRUE(absl::StrContains(text, "dcm_dropped_expired_total 3")) << text;
  EXPECT_TRUE(absl::StrContains(
      text, "dcm_requests_total{code=\"INVALID_ARGUMENT\",method=\"Predict\"} 1"))
      << text;
  EXPECT_TRUE(absl::StrContains(text, "dcm_stage_seconds_count{map_version=\"5\","
                                      "scene=\"plaza\",stage=\"inference\","
                                      "weights_version=\"2\"} 1"))
      << text;
  EXPECT_TRUE(absl::StrContains(
      text, "dcm_reloads_total{reason=\"checksum\",result=\"failed\","
            "series_kind=\"maps\"} 1"))
      << text;
  EXPECT_TRUE(absl::StrContains(text, "dcm_batch_agents_count 1")) << text;
  EXPECT_GT(metrics.resident_bytes(), 0);  // refreshed by the scrape
}

TEST(MetricsTest, PruneDropsVersionsThatAreNoLongerLoaded) {
  Metrics metrics;
  metrics.ObserveStages({"plaza", 1, 1}, {});
  metrics.ObserveStages({"plaza", 2, 2}, {});
  metrics.ObserveStages({"_fallback", 0, 0}, {});
  metrics.Prune({{"plaza", 2, 2}});
  const std::string text = metrics.SerializeText();
  EXPECT_FALSE(absl::StrContains(text, "weights_version=\"1\"")) << text;
  EXPECT_TRUE(absl::StrContains(text, "weights_version=\"2\"")) << text;
  EXPECT_TRUE(absl::StrContains(text, "scene=\"_fallback\"")) << text;
}

TEST(MetricsTest, RefresherRunsOnEveryScrape) {
  Metrics metrics;
  int calls = 0;
  metrics.SetRefresher([&calls](Metrics& m) {
    ++calls;
    m.SetQueueDepth(7);
  });
  const std::string text = metrics.SerializeText();
  EXPECT_EQ(calls, 1);
  EXPECT_TRUE(absl::StrContains(text, "dcm_queue_depth 7")) << text;
}

}  // namespace
}  // namespace dcm::server

namespace dcm::server {
namespace {

// Sends `request` to 127.0.0.1:port and returns the whole answer.
std::string HttpGet(int port, const std::string& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return "";
  }
  (void)!::write(fd, request.data(), request.size());
  std::string out;
  char buffer[4096];
  ssize_t n;
  while ((n = ::read(fd, buffer, sizeof(buffer))) > 0) out.append(buffer, n);
  ::close(fd);
  return out;
}

TEST(MetricsHttpServerTest, RequestLineMustBeGetOfMetrics) {
  for (const char* yes :
       {"GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n", "GET /metrics\n\n",
        "GET /metrics?name[]=up HTTP/1.0\r\n", "GET /metrics"}) {
    EXPECT_TRUE(IsMetricsRequest(yes)) << yes;
  }
  for (const char* no :
       {"", "GET", "GET ", "GET /", "GET /metricsX HTTP/1.1\r\n",
        "get /metrics HTTP/1.1\r\n", "POST /metrics HTTP/1.1\r\n",
        "GET  /metrics HTTP/1.1\r\n", "\r\nGET /metrics HTTP/1.1\r\n",
        "GET /other /metrics\r\n", "GET /metric\r\n"}) {
    EXPECT_FALSE(IsMetricsRequest(no)) << no;
  }
  EXPECT_FALSE(IsMetricsRequest(absl::string_view("GET /metrics\0x", 14)));
}

TEST(MetricsHttpServerTest, ATricklingClientDoesNotHoldTheEndpoint) {
  auto http = MetricsHttpServer::Start("127.0.0.1:0", [] { return "up 1\n"; });
  ASSERT_TRUE(http.ok()) << http.status();
  // Client A sends its head a byte at a time, 0.2 s apart, for 6 s: each
  // read arrives in time, the whole head does not (the limit is 2 s).
  const int a = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>((*http)->port()));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(a, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  std::atomic<bool> b_done{false};
  std::thread trickle([&] {
    const std::string head = "GET /metrics HTTP/1.1\r\nX: yyyyyyyy\r\n\r\n";
    for (size_t i = 0; i < 30 && !b_done.load(); ++i) {
      if (::send(a, head.data() + i, 1, MSG_NOSIGNAL) != 1) break;
      absl::SleepFor(absl::Milliseconds(200));
    }
  });
  absl::SleepFor(absl::Milliseconds(100));
  // Client B is served once A's 2 s are up, while A is still trickling.
  const std::string b = HttpGet((*http)->port(), "GET /metrics HTTP/1.0\r\n\r\n");
  const bool a_still_trickling = !b_done.exchange(true);
  trickle.join();
  ::close(a);
  EXPECT_TRUE(absl::StrContains(b, "up 1")) << b;
  EXPECT_TRUE(a_still_trickling);
}

TEST(MetricsHttpServerTest, ServesTheBodyAtMetricsOnly) {
  Metrics metrics;
  metrics.RecordRequest("Predict", 5);
  auto http = MetricsHttpServer::Start(
      "127.0.0.1:0", [&metrics] { return metrics.SerializeText(); });
  ASSERT_TRUE(http.ok()) << http.status();
  ASSERT_GT((*http)->port(), 0);
  const std::string ok =
      HttpGet((*http)->port(), "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_TRUE(absl::StartsWith(ok, "HTTP/1.0 200 OK\r\n")) << ok;
  EXPECT_TRUE(absl::StrContains(ok, "text/plain; version=0.0.4")) << ok;
  EXPECT_TRUE(absl::StrContains(
      ok, "dcm_requests_total{code=\"NOT_FOUND\",method=\"Predict\"} 1"))
      << ok;
  const std::string missing =
      HttpGet((*http)->port(), "GET /other HTTP/1.1\r\n\r\n");
  EXPECT_TRUE(absl::StartsWith(missing, "HTTP/1.0 404")) << missing;
  EXPECT_EQ(MetricsHttpServer::Start("127.0.0.1:notaport", [] { return ""; })
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dcm::server

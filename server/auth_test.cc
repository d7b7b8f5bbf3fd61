#include "server/auth.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

namespace dcm::server {
namespace {

TEST(AuthTest, NoTokenAllowsEverything) {
  TokenAuth auth("");
  EXPECT_FALSE(auth.enabled());
  EXPECT_TRUE(auth.Check(nullptr).ok());
}

TEST(AuthTest, MissingOrMalformedIsUnauthenticatedWrongIsDenied) {
  TokenAuth auth("s3cret");
  EXPECT_EQ(auth.Check(nullptr).code(), absl::StatusCode::kUnauthenticated);
  std::string_view basic = "Basic abc";
  EXPECT_EQ(auth.Check(&basic).code(), absl::StatusCode::kUnauthenticated);
  std::string_view wrong = "Bearer s3cres";
  EXPECT_EQ(auth.Check(&wrong).code(), absl::StatusCode::kPermissionDenied);
  std::string_view longer = "Bearer s3cret2";
  EXPECT_EQ(auth.Check(&longer).code(), absl::StatusCode::kPermissionDenied);
  std::string_view good = "Bearer s3cret";
  EXPECT_TRUE(auth.Check(&good).ok());
}

TEST(AuthTest, ConstantTimeEquals) {
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "ab"));
  EXPECT_FALSE(ConstantTimeEquals("", "a"));
  EXPECT_TRUE(ConstantTimeEquals("", ""));
}

TEST(AuthTest, LoopbackAddresses) {
  for (const char* a : {"127.0.0.1:50051", "127.0.0.1:0", "127.4.5.6:1",
                        "localhost:50051", "LOCALHOST:1", "[::1]:50051",
                        "[::ffff:127.0.0.1]:2", "unix:/run/dcm.sock",
                        "unix-abstract:dcm"}) {
    EXPECT_TRUE(IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", "10.0.0.3:50051",
                        "128.0.0.1:1", "[::2]:1", "[::ffff:10.0.0.1]:2",
                        "dcm.example.com:50051", "localhost.evil.com:1",
                        ":50051", "127.0.0.1", "", "[::1:1", "::1:50051"}) {
    EXPECT_FALSE(IsLoopbackAddress(a)) << a;
  }
}

TEST(AuthTest, TokenFile) {
  const std::string path = ::testing::TempDir() + "/dcm_token";
  std::ofstream(path) << "  tok-123 \nignored\n";
  EXPECT_EQ(*ReadTokenFile(path), "tok-123");
  std::ofstream(path) << "\n";
  EXPECT_EQ(ReadTokenFile(path).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ReadTokenFile(path + ".missing").status().code(),
            absl::StatusCode::kNotFound);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace dcm::server

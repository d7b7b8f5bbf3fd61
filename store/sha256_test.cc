#include "store/sha256.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace dcm::store {
namespace {

// FIPS 180-2, appendix B, and the empty message.
TEST(Sha256Test, FipsVectors) {
  EXPECT_EQ(Sha256Hex(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(
      Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
      "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256Test, MillionAsStreamedInOddPieces) {
  Sha256 h;
  const std::string piece(997, 'a');  // Not a multiple of the 64-byte block.
  size_t left = 1000000;
  while (left > 0) {
    const size_t n = std::min(left, piece.size());
    h.Update(piece.data(), n);
    left -= n;
  }
  EXPECT_EQ(h.HexFinal(),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256Test, SplitPointsDoNotMatterAndFinalResets) {
  std::string message;
  for (int i = 0; i < 300; ++i) message.push_back(static_cast<char>(i * 7));
  const std::string whole = Sha256Hex(message);
  for (size_t cut : {0, 1, 55, 56, 63, 64, 65, 128, 299, 300}) {
    Sha256 h;
    h.Update(absl::string_view(message).substr(0, cut));
    h.Update(absl::string_view(message).substr(cut));
    EXPECT_EQ(h.HexFinal(), whole) << "cut at " << cut;
    // After Final the object hashes a new message.
    h.Update("abc");
    EXPECT_EQ(h.HexFinal(), Sha256Hex("abc"));
  }
}

TEST(Sha256Test, FileOfSeveralChunksMatchesInMemoryHash) {
  const std::string path = (std::filesystem::path(::testing::TempDir()) /
                            ("dcm_sha256_" + std::to_string(::getpid())))
                               .string();
  std::string content(3 * (1 << 20) + 17, '\0');
  for (size_t i = 0; i < content.size(); ++i) {
    content[i] = static_cast<char>((i * 2654435761u) >> 13);
  }
  std::ofstream(path, std::ios::binary) << content;
  auto digest = Sha256File(path);
  ASSERT_TRUE(digest.ok()) << digest.status();
  EXPECT_EQ(digest->size, content.size());
  EXPECT_EQ(digest->sha256, Sha256Hex(content));
  std::filesystem::remove(path);
}

TEST(Sha256Test, MissingFileIsNotFoundAndNamesThePath) {
  auto digest = Sha256File("/nonexistent/dcm/weights.pt");
  EXPECT_EQ(digest.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(digest.status().message().find("/nonexistent/dcm/weights.pt"),
            absl::string_view::npos);
}

}  // namespace
}  // namespace dcm::store

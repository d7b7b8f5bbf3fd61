// SHA-256 (FIPS 180-4) through OpenSSL's libcrypto (EVP_Digest*), which
// picks the CPU's SHA extensions or SIMD code at run time. Used to checksum
// every file of a checkpoint version.
#ifndef DCM_STORE_SHA256_H_
#define DCM_STORE_SHA256_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

struct evp_md_ctx_st;  // OpenSSL's EVP_MD_CTX, kept out of this header.

namespace dcm::store {

// Streaming SHA-256.
//
//   Sha256 h;
//   h.Update("ab");
//   h.Update("c");
//   std::string hex = h.HexFinal();  // "ba7816bf..."
//
// Not thread-safe: one object hashes one message at a time (distinct objects
// may be used from distinct threads). Aborts if libcrypto cannot set up a
// SHA-256 context (out of memory, or a FIPS provider without SHA-256): the
// store cannot work without it, and no input can cause it.
class Sha256 {
 public:
  static constexpr size_t kDigestSize = 32;
  using Digest = std::array<uint8_t, kDigestSize>;

  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  // Appends `data` to the message. Any number of calls, of any length.
  void Update(absl::string_view data);
  void Update(const void* data, size_t size);

  // Returns the digest of everything passed to Update() since construction
  // or the last Final(), and resets the object to hash a new message.
  Digest Final();
  // As Final(), as 64 lowercase hexadecimal characters.
  std::string HexFinal();

 private:
  void Reset();

  evp_md_ctx_st* const ctx_;  // Owned.
};

// Returns the digest as 64 lowercase hexadecimal characters.
std::string ToHex(const Sha256::Digest& digest);

// Returns the lowercase hex SHA-256 of `data`.
std::string Sha256Hex(absl::string_view data);

// What Sha256File read.
struct FileDigest {
  uint64_t size = 0;   // Bytes read.
  std::string sha256;  // 64 lowercase hex characters.
};

// Hashes the file at `path`, reading it in 1 MiB chunks (memory use does not
// grow with the file). Errors: NOT_FOUND if it does not exist,
// PERMISSION_DENIED if it cannot be opened for reading, INTERNAL for other
// I/O errors. The message names the path.
absl::StatusOr<FileDigest> Sha256File(const std::string& path);

}  // namespace dcm::store

#endif  // DCM_STORE_SHA256_H_

#include "store/sha256.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "store/fs_util.h"

namespace dcm::store {
namespace {

constexpr size_t kFileChunkBytes = 1 << 20;

// libcrypto only fails here on allocation failure or a provider without
// SHA-256; neither depends on the data, so there is nothing to return.
void CheckOk(int ok, const char* what) {
  if (ok == 1) return;
  std::fprintf(stderr, "dcm::store::Sha256: %s failed\n", what);
  std::abort();
}

EVP_MD_CTX* NewContext() {
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  if (ctx == nullptr) CheckOk(0, "EVP_MD_CTX_new");
  return ctx;
}

}  // namespace

Sha256::Sha256() : ctx_(NewContext()) { Reset(); }

Sha256::~Sha256() { EVP_MD_CTX_free(ctx_); }

void Sha256::Reset() {
  CheckOk(EVP_DigestInit_ex(ctx_, EVP_sha256(), nullptr), "EVP_DigestInit_ex");
}

void Sha256::Update(absl::string_view data) {
  Update(data.data(), data.size());
}

void Sha256::Update(const void* data, size_t size) {
  if (size == 0) return;
  CheckOk(EVP_DigestUpdate(ctx_, data, size), "EVP_DigestUpdate");
}

Sha256::Digest Sha256::Final() {
  Digest digest;
  unsigned int length = 0;
  CheckOk(EVP_DigestFinal_ex(ctx_, digest.data(), &length),
          "EVP_DigestFinal_ex");
  if (length != kDigestSize) CheckOk(0, "EVP_DigestFinal_ex (length)");
  Reset();
  return digest;
}

std::string Sha256::HexFinal() { return ToHex(Final()); }

std::string ToHex(const Sha256::Digest& digest) {
  static constexpr char kHexDigits[] = "0123456789abcdef";
  std::string hex(2 * digest.size(), '0');
  for (size_t i = 0; i < digest.size(); ++i) {
    hex[2 * i] = kHexDigits[digest[i] >> 4];
    hex[2 * i + 1] = kHexDigits[digest[i] & 0xf];
  }
  return hex;
}

std::string Sha256Hex(absl::string_view data) {
  Sha256 h;
  h.Update(data);
  return h.HexFinal();
}

absl::StatusOr<FileDigest> Sha256File(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return internal::ErrnoStatus(errno, "open", path);
  std::vector<char> chunk(kFileChunkBytes);
  Sha256 h;
  FileDigest out;
  while (true) {
    const ssize_t n = ::read(fd, chunk.data(), chunk.size());
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      return internal::ErrnoStatus(err, "read", path);
    }
    h.Update(chunk.data(), static_cast<size_t>(n));
    out.size += static_cast<uint64_t>(n);
  }
  ::close(fd);
  out.sha256 = h.HexFinal();
  return out;
}

}  // namespace dcm::store

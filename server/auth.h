// Bearer-token check of the admin plane.
#ifndef DCM_SERVER_AUTH_H_
#define DCM_SERVER_AUTH_H_

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dcm::server {

// Thread-safe for concurrent Check calls.
class TokenAuth {
 public:
  // An empty token disables the check (every call is allowed).
  explicit TokenAuth(std::string token) : token_(std::move(token)) {}

  bool enabled() const { return !token_.empty(); }

  // Checks the value of the "authorization" metadata (null = absent).
  // UNAUTHENTICATED when absent or not "Bearer <token>", PERMISSION_DENIED
  // when the token differs. The comparison takes the same time wherever the
  // tokens differ.
  absl::Status Check(const std::string_view* authorization) const;

 private:
  std::string token_;  // empty = no check
};

// Reads a token file: its first line without surrounding whitespace.
// NOT_FOUND / INVALID_ARGUMENT (empty) naming the file.
absl::StatusOr<std::string> ReadTokenFile(const std::string& path);

// Compares two strings in time depending only on their lengths.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

// Returns whether the gRPC listening address `address` ("host:port") only
// accepts connections from this host: an IPv4 address in 127.0.0.0/8,
// "[::1]" (or an IPv4-mapped 127.x address), "localhost", or a "unix:" /
// "unix-abstract:" socket. Everything else is false, also host names that
// may resolve to loopback and the wildcards "0.0.0.0" / "[::]".
bool IsLoopbackAddress(std::string_view address);

}  // namespace dcm::server

#endif  // DCM_SERVER_AUTH_H_

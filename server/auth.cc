#include "server/auth.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace dcm::server {

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  // Always walks the longer string so the time does not reveal a prefix.
  const size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? a[i] : 0;
    const unsigned char y = i < b.size() ? b[i] : 0;
    diff |= x ^ y;
  }
  return diff == 0;
}

absl::Status TokenAuth::Check(const std::string_view* authorization) const {
  if (!enabled()) return absl::OkStatus();
  if (authorization == nullptr) {
    return absl::UnauthenticatedError(
        "authorization: admin calls need metadata 'authorization: Bearer "
        "<token>'");
  }
  constexpr std::string_view kPrefix = "Bearer ";
  if (authorization->size() < kPrefix.size() ||
      !absl::EqualsIgnoreCase(
          absl::string_view(authorization->data(), kPrefix.size()),
          absl::string_view(kPrefix.data(), kPrefix.size()))) {
    return absl::UnauthenticatedError(
        "authorization: expected 'Bearer <token>'");
  }
  const absl::string_view token = absl::StripAsciiWhitespace(absl::string_view(
      authorization->data() + kPrefix.size(),
      authorization->size() - kPrefix.size()));
  if (!ConstantTimeEquals(std::string_view(token.data(), token.size()),
                          token_))
    return absl::PermissionDeniedError("authorization: wrong admin token");
  return absl::OkStatus();
}

bool IsLoopbackAddress(std::string_view address) {
  const absl::string_view a(address.data(), address.size());
  if (absl::StartsWith(a, "unix:") || absl::StartsWith(a, "unix-abstract:"))
    return true;
  const size_t colon = a.rfind(':');
  if (colon == absl::string_view::npos) return false;
  absl::string_view host = a.substr(0, colon);
  if (absl::EqualsIgnoreCase(host, "localhost")) return true;
  const std::string h(host);
  in_addr v4;
  if (::inet_pton(AF_INET, h.c_str(), &v4) == 1)
    return (ntohl(v4.s_addr) >> 24) == 127;
  if (host.size() < 2 || host.front() != '[' || host.back() != ']')
    return false;
  const std::string inner(host.substr(1, host.size() - 2));
  in6_addr v6;
  if (::inet_pton(AF_INET6, inner.c_str(), &v6) != 1) return false;
  if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
  return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
}

absl::StatusOr<std::string> ReadTokenFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::string line;
  std::getline(in, line);
  std::string token(absl::StripAsciiWhitespace(line));
  if (token.empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": empty token"));
  return token;
}

}  // namespace dcm::server

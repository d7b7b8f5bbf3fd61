// Status helpers shared by every dcm library. Errors cross module boundaries
// as absl::Status / absl::StatusOr<T>; these macros keep call sites short.
#ifndef DCM_COMMON_STATUS_H_
#define DCM_COMMON_STATUS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define DCM_STATUS_CONCAT_INNER_(a, b) a##b
#define DCM_STATUS_CONCAT_(a, b) DCM_STATUS_CONCAT_INNER_(a, b)

// Returns from the enclosing function if `expr` (an absl::Status) is not OK.
#define RETURN_IF_ERROR(expr)                  \
  do {                                         \
    const ::absl::Status dcm_status_ = (expr); \
    if (!dcm_status_.ok()) return dcm_status_; \
  } while (false)

// `ASSIGN_OR_RETURN(auto x, F());` assigns the value of an absl::StatusOr or
// returns its error from the enclosing function.
#define ASSIGN_OR_RETURN(lhs, expr)                                            \
  DCM_ASSIGN_OR_RETURN_IMPL_(DCM_STATUS_CONCAT_(dcm_statusor_, __LINE__), lhs, \
                             expr)
#define DCM_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                               \
  if (!tmp.ok()) return tmp.status();              \
  lhs = std::move(tmp).value()

#endif  // DCM_COMMON_STATUS_H_

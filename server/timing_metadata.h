// The metadata keys of a Predict's stage times (header only, no
// dependencies, so clients such as dcm-bench use the server's names): a
// call whose metadata carries kServerTimingRequestKey (any value) gets
// kServerTimingKey in its trailing metadata, formatted by
// ServerTimingValue (server/metrics.h) and parsed by
// bench/server_timing.h.
#ifndef DCM_SERVER_TIMING_METADATA_H_
#define DCM_SERVER_TIMING_METADATA_H_

namespace dcm::server {

inline constexpr char kServerTimingRequestKey[] = "x-dcm-timing";
inline constexpr char kServerTimingKey[] = "x-dcm-server-timing";

}  // namespace dcm::server

#endif  // DCM_SERVER_TIMING_METADATA_H_

// PredictionService.Predict through the real handlers of an in-process
// dcm-server (fuzz_server.h) on loopback gRPC: validation, the batcher, the
// model. The input is either a serialised PredictRequest (first byte even)
// or, to reach past validation more often, a request assembled field by
// field from the bytes (scene from the served ones or arbitrary, agent and
// point counts near the valid ones, coordinates that are sometimes NaN,
// infinite or huge). Properties: the server answers every request with one
// of the codes CheckAnswer accepts, and an OK answer has one prediction per
// agent, in order, with num_samples trajectories of pred_len finite points.
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cmath>
#include <string>

#include "fuzz/byte_reader.h"
#include "fuzz/fuzz_server.h"
#include "fuzz/fuzz_util.h"

namespace {

double Coordinate(dcm::fuzz::ByteReader& in) {
  switch (in.InRange<int>(0, 9)) {
    case 0:
      return std::nan("");
    case 1:
      return in.Bool() ? INFINITY : -INFINITY;
    case 2:
      return in.AnyDouble();
    default:
      return in.DoubleInRange(-20.0, 100.0);
  }
}

dcm::v1::PredictRequest Assemble(dcm::fuzz::ByteReader& in, const dcm::fuzz::FuzzServer& s) {
  dcm::v1::PredictRequest r;
  switch (in.InRange<int>(0, 3)) {
    case 0:
      r.set_scene("beta");
      break;
    case 1:
      r.set_scene(in.String(80));
      break;
    default:
      r.set_scene("alpha");
  }
  const int agents = in.InRange<int>(0, 12);
  for (int a = 0; a < agents; ++a) {
    auto* agent = r.add_agents();
    agent->set_id(in.Bool() ? in.String(8) : std::to_string(a));
    const int points = in.Bool() ? s.obs_len
                                        : in.InRange<int>(0, 2 * s.obs_len);
    double x = in.DoubleInRange(0, 80);
    double y = in.DoubleInRange(0, 64);
    for (int p = 0; p < points; ++p) {
      auto* point = agent->add_observed();
      if (in.InRange<int>(0, 15) == 0) {
        point->set_x(Coordinate(in));
        point->set_y(Coordinate(in));
      } else {
        x += in.DoubleInRange(-3, 3);
        y += in.DoubleInRange(-3, 3);
        point->set_x(x);
        point->set_y(y);
      }
    }
  }
  r.set_units(static_cast<dcm::v1::Units>(in.InRange<int>(-1, 3)));
  r.set_num_samples(in.Bool() ? in.InRange<int>(0, s.max_samples)
                                     : in.Integral<int32_t>());
  if (in.InRange<int>(0, 7) == 0) r.set_map_version(in.Integral<int64_t>());
  if (in.InRange<int>(0, 7) == 0)
    r.set_weights_version(in.Integral<int64_t>());
  r.set_seed(in.Integral<uint64_t>());
  if (in.Bool()) r.set_request_id(in.String(300));
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  dcm::fuzz::FuzzServer& server = dcm::fuzz::GetFuzzServer();
  dcm::v1::PredictRequest request;
  if (size > 0 && data[0] % 2 == 0) {
    if (!request.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
  } else {
    dcm::fuzz::ByteReader in(data, size);
    in.Integral<uint8_t>();
    request = Assemble(in, server);
  }
  if (!dcm::fuzz::ReachesHandlers(request)) return 0;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  dcm::v1::PredictResponse response;
  const grpc::Status status = server.predict->Predict(&context, request, &response);
  if (!dcm::fuzz::CheckAnswer("Predict", status, request)) return 0;
  DCM_FUZZ_CHECK(response.agents_size() == request.agents_size());
  const int samples = request.num_samples() == 0 ? 1 : request.num_samples();
  for (int a = 0; a < response.agents_size(); ++a) {
    const auto& agent = response.agents(a);
    DCM_FUZZ_CHECK(agent.id() == request.agents(a).id());
    DCM_FUZZ_CHECK(agent.samples_size() == samples);
    for (const auto& trajectory : agent.samples()) {
      DCM_FUZZ_CHECK(trajectory.points_size() == server.pred_len);
      for (const auto& p : trajectory.points()) {
        DCM_FUZZ_CHECK(std::isfinite(p.x()) && std::isfinite(p.y()));
      }
    }
  }
  return 0;
}

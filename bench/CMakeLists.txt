# bench: dcm-bench (results are written to bench/results/ and quoted in the README).
#   model  training throughput and predict latency of the model (LibTorch)
#   serve  open-loop load, hot reload and memory of dcm-server (gRPC)
#   distributed  epoch time of data-parallel training, 1 vs 2 ranks
#   predict  where serving::PredictWindows spends its time (no gRPC)
# dcm-server as a child process: for serve_bench and the end-to-end tests of
# the binaries (no LibTorch, no gRPC).
add_library(dcm_server_process server_process.cc)
add_library(dcm::server_process ALIAS dcm_server_process)
target_include_directories(dcm_server_process PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_server_process PUBLIC dcm::common absl::status absl::statusor
  absl::time absl::strings)
dcm_target_warnings(dcm_server_process)

add_library(dcm_bench
  distributed_bench.cc
  model_bench.cc
  predict_bench.cc
  publish_random.cc
  histogram.cc
  load_generator.cc
  serve_bench.cc
  serve_common.cc
  serve_load.cc
  server_timing.cc
  cpu_affinity.cc
)
add_library(dcm::bench ALIAS dcm_bench)
target_include_directories(dcm_bench PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_bench PUBLIC dcm::trainer dcm::model dcm::serving dcm::client
  dcm::proto dcm::server_process gRPC::grpc++ nlohmann_json::nlohmann_json absl::str_format)
dcm_target_warnings(dcm_bench)
dcm_torch_sources(dcm_bench model_bench.cc predict_bench.cc publish_random.cc)

add_executable(dcm-bench bench_main.cc)
target_link_libraries(dcm-bench PRIVATE dcm::bench CLI11::CLI11)

if(DCM_BUILD_TESTS)
  # The histogram and the timing breakdown: no LibTorch or gRPC here.
  dcm_add_test(NAME bench_test
    SOURCES histogram_test.cc histogram.cc server_timing_test.cc server_timing.cc
    DEPS absl::strings absl::str_format)
endif()

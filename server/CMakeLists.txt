# server: dcm-server, the gRPC prediction service (see README.md).
# dcm_server_core holds the parts that need no model (batching, request
# validation, metrics, auth), so its unit tests link no LibTorch code;
# dcm_server adds the services and the Server object on top of dcm::serving.
add_library(dcm_server_core
  auth.cc
  batcher.cc
  health_service.cc
  idle_spin.cc
  logging.cc
  metrics.cc
  metrics_http.cc
  validation.cc
)
target_include_directories(dcm_server_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_server_core PUBLIC
  dcm::common dcm::proto gRPC::grpc++ prometheus-cpp::core
  absl::status absl::statusor absl::strings absl::str_format absl::synchronization
  absl::time absl::span spdlog::spdlog Threads::Threads)
dcm_target_warnings(dcm_server_core)

add_library(dcm_server
  admin_service.cc
  prediction_service.cc
  proto_convert.cc
  server.cc
)
add_library(dcm::server ALIAS dcm_server)
target_include_directories(dcm_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_server PUBLIC
  dcm_server_core dcm::proto dcm::serving dcm_image_header dcm::predictor
  prometheus-cpp::core spdlog::spdlog
  gRPC::grpc++ gRPC::grpc++_reflection absl::status absl::statusor absl::strings
  absl::synchronization absl::time absl::random_random)
dcm_target_warnings(dcm_server)

add_executable(dcm-server server_main.cc)
target_link_libraries(dcm-server PRIVATE dcm::server CLI11::CLI11)

if(DCM_BUILD_TESTS)
  dcm_add_test(NAME server_test
    SOURCES auth_test.cc batcher_test.cc health_service_test.cc metrics_test.cc
            validation_test.cc
    DEPS dcm_server_core)
endif()

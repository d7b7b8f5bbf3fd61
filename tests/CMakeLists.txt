# End-to-end tests: the real data (skipped when ../shared/data/ethucy is
# absent) and the dcm-train binary driven as a user would.
dcm_add_test(NAME real_data_test PER_SUITE
  SOURCES real_data_test.cc
  DEPS dcm::trainer dcm::opencv)

dcm_add_test(NAME dcm_train_cli_test
  SOURCES dcm_train_cli_test.cc
  DEPS dcm::opencv nlohmann_json::nlohmann_json)
add_dependencies(dcm_train_cli_test dcm-train dcm-bench)

# Data-parallel training: 2 ranks of dcm-train on 127.0.0.1 against 1 process.
dcm_add_test(NAME distributed_train_test
  SOURCES distributed_train_test.cc
  DEPS dcm::model nlohmann_json::nlohmann_json)
dcm_torch_sources(distributed_train_test distributed_train_test.cc)
add_dependencies(distributed_train_test dcm-train)

# deploy/ checked without a Docker engine or a cluster (issue #5): YAML,
# Kubernetes probes/resources/shards, Envoy routes vs the shard hash,
# promtool, systemd-analyze, the Dockerfile's scripts on the host. Parts that
# need dcm-server/dcm built skip until they are. One ctest test per TestCase.
foreach(_case YamlTest KubernetesTest ShardRoutingTest PrometheusTest SystemdTest DockerTest)
  add_test(NAME deploy.${_case}
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/deploy_test.py
            ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR} ${_case})
  set_tests_properties(deploy.${_case} PROPERTIES TIMEOUT 300 LABELS deploy)
endforeach()

# dcm-server end to end (issue #4): real gRPC on 127.0.0.1, real stores, tiny
# published models. One executable for every torch-linking server test; only
# server_fixture.cc includes torch.
dcm_add_test(NAME server_e2e_test PER_SUITE
  SOURCES server/server_e2e_test.cc server/upload_limits_e2e_test.cc
          server/loo_e2e_test.cc server/server_fixture.cc
  DEPS dcm::server dcm::serving dcm::trainer dcm::store dcm::opencv
       dcm::server_process nlohmann_json::nlohmann_json)
dcm_torch_sources(server_e2e_test server/server_fixture.cc)
add_dependencies(server_e2e_test dcm-server dcm)

# dcm-test-publish: publishes an untrained model into a store in the
# trainer's layout (no training run), for the client end-to-end tests.
add_executable(dcm-test-publish testing/publish_tiny_model.cc)
target_link_libraries(dcm-test-publish PRIVATE dcm::bench CLI11::CLI11)

# The `dcm` CLI against a real dcm-server on 127.0.0.1.
dcm_add_test(NAME dcm_cli_test
  SOURCES dcm_cli_test.cc
  DEPS dcm::opencv dcm::server_process nlohmann_json::nlohmann_json)
add_dependencies(dcm_cli_test dcm dcm-server dcm-test-publish)

# The Python client package (client/python, issue #18). The fixture builds it
# (an sdist, then a wheel from that sdist, stubs generated from proto/) with
# Debian's /usr/bin/python3 (not a python3 on PATH) and installs it into a
# fresh virtual environment; python_client_test then runs with that
# environment's python against real dcm-servers on 127.0.0.1.
add_test(NAME python_client.install
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_client/install_package.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/python_client)
set_tests_properties(python_client.install PROPERTIES
  TIMEOUT 180 FIXTURES_SETUP dcm_client_package)
add_test(NAME python_client_test
  COMMAND ${CMAKE_BINARY_DIR}/python_client/venv/bin/python
          ${CMAKE_CURRENT_SOURCE_DIR}/python_client/dcm_client_test.py
          --bin-dir ${CMAKE_BINARY_DIR}/bin --source-dir ${PROJECT_SOURCE_DIR})
set_tests_properties(python_client_test PROPERTIES
  TIMEOUT 300 FIXTURES_REQUIRED dcm_client_package)

# Publishing under faults (scripts/publish-soak): a few SIGKILLed
# publishes and uploads and full disks while a server serves Predict calls
# 5 ms apart; the kill delays come from one unkilled run of each kind. The
# full soak (100 + 50 + 10 + 10 faults, back-to-back load, medians of 3) is
# run by hand (README "Hardening").
add_test(NAME publish_soak.short
  COMMAND ${CMAKE_BINARY_DIR}/python_client/venv/bin/python
          ${PROJECT_SOURCE_DIR}/scripts/publish-soak --build-dir ${CMAKE_BINARY_DIR}
          --publish-kills 6 --upload-kills 4 --disk-full 2 --seed 7
          --window-runs 1 --load-interval 0.005)
set_tests_properties(publish_soak.short PROPERTIES
  TIMEOUT 300 FIXTURES_REQUIRED dcm_client_package LABELS soak)

# The torch-free inference kernels compile with clang-14, as the sanitizer
# builds (scripts/test --asan / --tsan) need: clang checks the vector ABI of
# calls made directly in target_clones functions, where g++ does not.
find_program(DCM_CLANGXX clang++-14)
if(DCM_CLANGXX)
  foreach(_kernel lstm_kernel generator_kernel)
    add_test(NAME build.ClangCompiles.${_kernel}
      COMMAND ${DCM_CLANGXX} -std=gnu++17 -O1 -Wall -Wextra -Wno-sign-compare
              -Wno-psabi -Werror -I${PROJECT_SOURCE_DIR}
              -c ${PROJECT_SOURCE_DIR}/predictor/${_kernel}.cc
              -o ${CMAKE_CURRENT_BINARY_DIR}/${_kernel}.clang.o)
    set_tests_properties(build.ClangCompiles.${_kernel} PROPERTIES TIMEOUT 120)
  endforeach()
endif()

# scripts/serve-windows (issue #16): its table of the serving targets over
# windows, on hand-made dcm-bench serve files.
add_test(NAME scripts.ServeWindowsTest
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/serve_windows_test.py
          ${PROJECT_SOURCE_DIR})
set_tests_properties(scripts.ServeWindowsTest PROPERTIES TIMEOUT 60)

# deploy/grafana (issue #18): the dashboard's JSON, its PromQL against a live
# server's /metrics and promtool, the compose provisioning.
add_test(NAME deploy.GrafanaTest
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/grafana_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(deploy.GrafanaTest PROPERTIES TIMEOUT 300 LABELS deploy)

# deploy/ on a real container engine (issue #19): deploy/k8s played with
# podman kube play (single; 3 shards behind the HAProxy router) in images of
# the built binaries, checked with the dcm CLI and the Python client. Skips
# (77) when podman cannot run here. scripts/deploy-check runs all of deploy/.
add_test(NAME deploy.PodmanTest
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/podman_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(deploy.PodmanTest PROPERTIES
  TIMEOUT 600 LABELS deploy SKIP_RETURN_CODE 77 RESOURCE_LOCK podman
  FIXTURES_REQUIRED dcm_client_package)

# bench: dcm-bench (results are written to bench/results/ and quoted in the README).
add_library(dcm_bench model_bench.cc)
add_library(dcm::bench ALIAS dcm_bench)
target_include_directories(dcm_bench PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dcm_bench PUBLIC dcm::trainer dcm::predictor nlohmann_json::nlohmann_json)
dcm_target_warnings(dcm_bench)

add_executable(dcm-bench bench_main.cc)
target_link_libraries(dcm-bench PRIVATE dcm::bench CLI11::CLI11)

# End-to-end tests: the real data (skipped when ../shared/data/ethucy is
# absent) and the dcm-train binary driven as a user would.
dcm_add_test(NAME real_data_test
  SOURCES real_data_test.cc
  DEPS dcm::trainer dcm::opencv)

dcm_add_test(NAME dcm_train_cli_test
  SOURCES dcm_train_cli_test.cc
  DEPS dcm::opencv nlohmann_json::nlohmann_json)
add_dependencies(dcm_train_cli_test dcm-train dcm-bench)

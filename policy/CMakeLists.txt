# The edge runtime of the policy model: the native model file, the fp32
# and int8 graph, int8 quantization and the two-rate executor. Eigen and the standard library only.
add_library(seereach_policy
  model_config.cc
  model_file.cc
  runtime.cc
  quantize.cc
  two_rate.cc
  bench.cc
  harvest_adapter.cc)
target_include_directories(seereach_policy PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(seereach_policy PUBLIC Eigen3::Eigen Threads::Threads PRIVATE nlohmann_json::nlohmann_json)

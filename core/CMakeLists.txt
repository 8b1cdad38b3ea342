add_library(seereach_core
  error.cc
  executable_path.cc
  blas_threads.cc
  atomic_file.cc
  json.cc
  config_file.cc
  log.cc
  progress.cc
  rng.cc
  camera_model.cc
  synthetic.cc
  sha256.cc
  session.cc
  session_validate.cc
  session_info.cc
  image_io.cc
)
seereach_embed_schemas(seereach_core)
target_include_directories(seereach_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(seereach_core
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt Threads::Threads
         ${OpenCV_LIBS}
  PRIVATE OpenSSL::Crypto valijson yaml-cpp)
target_compile_definitions(seereach_core PUBLIC SEEREACH_VERSION="${SEEREACH_VERSION_STRING}")

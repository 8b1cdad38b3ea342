# Helpers every test folder shares: running a process and capturing its
# output (subprocess.h), temporary directories (temp_dir.h), the third-party
# fixtures' location (fixtures.h).
add_library(seereach_test_subprocess STATIC subprocess.cc)
target_include_directories(seereach_test_subprocess PUBLIC ${PROJECT_SOURCE_DIR})
add_executable(write_synthetic_session write_synthetic_session.cc)
target_link_libraries(write_synthetic_session PRIVATE seereach_core CLI11::CLI11)

# `cmake --install` into a temporary prefix, then the installed binary run
# from there (it needs the install rules of the top-level CMakeLists.txt).
seereach_add_test(install_test NEEDS_BINARY SOURCES install_test.cc LIBS seereach_test_subprocess)
target_compile_definitions(install_test PRIVATE SEEREACH_CMAKE_COMMAND="${CMAKE_COMMAND}"
                                                SEEREACH_BUILD_DIR="${PROJECT_BINARY_DIR}")

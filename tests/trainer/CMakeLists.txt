# libtorch's thread pools are sized once, in a global test environment.
add_library(seereach_test_torch_env OBJECT torch_environment.cc)
target_link_libraries(seereach_test_torch_env PRIVATE GTest::gtest torch)
seereach_add_test(trainer_model_test SOURCES model_test.cc $<TARGET_OBJECTS:seereach_test_torch_env>
                  LIBS seereach_trainer torch)
target_include_directories(trainer_model_test PRIVATE ${PROJECT_SOURCE_DIR})
seereach_add_test(trainer_train_test NEEDS_BINARY SOURCES train_test.cc $<TARGET_OBJECTS:seereach_test_torch_env>
                  LIBS seereach_trainer torch seereach_test_subprocess)
target_include_directories(trainer_train_test PRIVATE ${PROJECT_SOURCE_DIR})

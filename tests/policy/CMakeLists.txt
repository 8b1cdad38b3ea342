# Tests of the edge runtime (policy/).
seereach_add_test(policy_runtime_test SOURCES runtime_test.cc LIBS seereach_policy)
seereach_add_test(policy_int8_test SOURCES int8_test.cc LIBS seereach_policy)
seereach_add_test(policy_model_file_test SOURCES model_file_test.cc LIBS seereach_policy)
# Own binary: it replaces the global allocation functions to count them.
# Not under a sanitizer, which replaces malloc and operator new itself (the
# two replacements crash the binary before main).
if(NOT SEEREACH_SANITIZER)
  seereach_add_test(policy_no_alloc_test SOURCES no_alloc_test.cc LIBS seereach_policy)
endif()
seereach_add_test(policy_two_rate_test SOURCES two_rate_test.cc LIBS seereach_policy)
seereach_add_test(policy_harvest_adapter_test SOURCES harvest_adapter_test.cc LIBS seereach_policy seereach_sim)
add_executable(write_random_model write_random_model.cc)
target_link_libraries(write_random_model PRIVATE seereach_policy seereach_policy_onnx CLI11::CLI11)
# The tests below link the trainer (libtorch).
if(SEEREACH_TORCH)
  # libtorch parity of the exported native file.
  seereach_add_test(policy_export_parity_test NEEDS_BINARY SOURCES export_parity_test.cc
                    LIBS seereach_policy seereach_policy_export seereach_trainer torch seereach_test_subprocess)
  # int8 vs fp32 and fp32 vs libtorch on a checkpoint trained in the test.
  seereach_add_test(policy_trained_parity_test NEEDS_BINARY SOURCES trained_parity_test.cc
                    $<TARGET_OBJECTS:seereach_test_torch_env>
                    LIBS seereach_policy seereach_policy_export seereach_trainer seereach_core torch seereach_test_subprocess)
  # The ONNX graphs: python3-onnx's checker and shape inference, OpenCV DNN vs the native runtime.
  seereach_add_test(policy_onnx_test SOURCES onnx_test.cc $<TARGET_OBJECTS:seereach_test_torch_env>
                    LIBS seereach_policy seereach_policy_export seereach_trainer seereach_core torch seereach_test_subprocess)
  target_compile_definitions(policy_onnx_test PRIVATE SEEREACH_DEBIAN_PYTHON="${SEEREACH_DEBIAN_PYTHON}")
endif()

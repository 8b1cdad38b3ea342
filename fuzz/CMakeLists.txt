# libFuzzer targets for the input parsers (docs/validation.md, "Fuzzing").
# Configure with clang and SEEREACH_FUZZ=ON (scripts/fuzz does): every
# translation unit gets -fsanitize=fuzzer-no-link plus ASan/UBSan, the
# targets link the fuzzer's main.
set(SEEREACH_FUZZ_TARGETS fuzz_colmap_text fuzz_colmap_binary fuzz_cvat_xml fuzz_label_studio fuzz_ros2 fuzz_session
                           fuzz_coco)
foreach(target ${SEEREACH_FUZZ_TARGETS})
  add_executable(${target} ${target}.cc fuzz_support.cc)
  target_link_libraries(${target} PRIVATE seereach_core)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
# The policy model loader links only the edge runtime.
add_executable(fuzz_policy_model fuzz_policy_model.cc)
target_link_libraries(fuzz_policy_model PRIVATE seereach_policy)
target_link_options(fuzz_policy_model PRIVATE -fsanitize=fuzzer)

# libFuzzer targets for the input parsers (docs/validation.md, "Fuzzing").
# Configure with clang and SEEREACH_FUZZ=ON (scripts/fuzz does): every
# translation unit gets -fsanitize=fuzzer-no-link plus ASan/UBSan, the
# targets link the fuzzer's main.
set(SEEREACH_FUZZ_TARGETS fuzz_colmap_text fuzz_colmap_binary fuzz_cvat_xml fuzz_label_studio fuzz_ros2 fuzz_session
                           fuzz_coco)
foreach(target ${SEEREACH_FUZZ_TARGETS})
  add_executable(${target} ${target}.cc fuzz_support.cc)
  target_link_libraries(${target} PRIVATE seereach_io)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
# The policy model loader links only the edge runtime.
add_executable(fuzz_policy_model fuzz_policy_model.cc)
target_link_libraries(fuzz_policy_model PRIVATE seereach_policy)
target_link_options(fuzz_policy_model PRIVATE -fsanitize=fuzzer)
# The belief and pipeline configuration readers sit above core (labeling,
# the batch runner): building them pulls reconstruction's Ceres and PCL code.
add_executable(fuzz_belief fuzz_belief.cc fuzz_support.cc)
target_link_libraries(fuzz_belief PRIVATE seereach_labeling)
target_link_options(fuzz_belief PRIVATE -fsanitize=fuzzer)
add_executable(fuzz_belief_samples fuzz_belief_samples.cc)
target_link_libraries(fuzz_belief_samples PRIVATE seereach_labeling)
target_link_options(fuzz_belief_samples PRIVATE -fsanitize=fuzzer)
add_executable(fuzz_pipeline_config fuzz_pipeline_config.cc fuzz_support.cc)
target_link_libraries(fuzz_pipeline_config PRIVATE seereach_batch)
target_link_options(fuzz_pipeline_config PRIVATE -fsanitize=fuzzer)

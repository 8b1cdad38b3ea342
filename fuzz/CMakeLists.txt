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
# The belief and pipeline configuration readers live in libraries above
# reconstruction (labeling, the batch runner). Their sources are compiled
# here on their own, over core and io, so that fuzzing them does not build
# the Ceres and PCL code under the sanitizers (docs/testing.md).
add_library(seereach_fuzz_belief_files OBJECT ${PROJECT_SOURCE_DIR}/labeling/belief_io.cc
                                              ${PROJECT_SOURCE_DIR}/labeling/leaf_shape.cc)
target_link_libraries(seereach_fuzz_belief_files PUBLIC seereach_io)
foreach(target fuzz_belief fuzz_belief_samples)
  add_executable(${target} ${target}.cc fuzz_support.cc)
  target_link_libraries(${target} PRIVATE seereach_fuzz_belief_files)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
add_executable(fuzz_pipeline_config fuzz_pipeline_config.cc fuzz_support.cc ${PROJECT_SOURCE_DIR}/pipeline/run_config.cc)
target_link_libraries(fuzz_pipeline_config PRIVATE seereach_core)
target_link_options(fuzz_pipeline_config PRIVATE -fsanitize=fuzzer)

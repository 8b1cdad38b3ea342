seereach_add_test(dataset_test NEEDS_BINARY SOURCES dataset_test.cc LIBS seereach_dataset seereach_policy seereach_test_subprocess)

# The h5py test: Debian's python3 with h5py and numpy reads a built file
# without seereach's code; tools/dataset_replay_tool re-simulates a demo.
if(SEEREACH_DEBIAN_PYTHON)
  add_test(NAME dataset_h5py_test
           COMMAND ${SEEREACH_DEBIAN_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/h5py_test.py
                   --seereach $<TARGET_FILE:seereach> --replay $<TARGET_FILE:dataset_replay_tool>
                   --config ${PROJECT_SOURCE_DIR}/experiments/smoke-dataset.yaml)
  set_tests_properties(dataset_h5py_test PROPERTIES TIMEOUT 600)
endif()

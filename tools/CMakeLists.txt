# Developer tools: measurements and helpers that are not tests. They link
# the libraries they use and are built with the rest.

# Re-simulates a stored demo of a dataset (used by the h5py test,
# tests/dataset/h5py_test.py).
add_executable(dataset_replay_tool dataset_replay_tool.cc)
target_link_libraries(dataset_replay_tool PRIVATE seereach_dataset)

# Association precision and recall on a simulated session
# (docs/association.md).
add_executable(association_measure association_measure.cc)
target_link_libraries(association_measure PRIVATE seereach_reconstruction)

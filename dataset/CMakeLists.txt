# Training datasets (HDF5): expert episodes with sign targets.
add_library(seereach_dataset dataset_config.cc dataset_build.cc dataset_hdf5.cc dataset_show.cc reconstruction_targets.cc)
target_link_libraries(seereach_dataset PUBLIC seereach_sim PRIVATE seereach_policy ${HDF5_C_LIBRARIES})
# HDF5's headers are private: only this library's .cc files include them.
target_include_directories(seereach_dataset PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_compile_definitions(seereach_dataset PRIVATE ${HDF5_C_DEFINITIONS})

# The policy trainer (libtorch, CPU). libtorch's headers stay inside this
# folder's .cc files, except policy_model.h / losses.h, which the exporter
# and the tests include.
add_library(seereach_trainer model_config.cc policy_model.cc losses.cc dataset_reader.cc train_config.cc train.cc)
# torch is PRIVATE so that its compile flags do not reach the targets that
# link the trainer through train.h only (the CLI): what includes
# policy_model.h or losses.h links `torch` itself.
target_link_libraries(seereach_trainer PUBLIC seereach_core PRIVATE torch seereach_dataset
                      ${HDF5_C_LIBRARIES} fmt::fmt)
target_include_directories(seereach_trainer PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_compile_definitions(seereach_trainer PRIVATE ${HDF5_C_DEFINITIONS})

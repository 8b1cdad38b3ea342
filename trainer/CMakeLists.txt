# The policy trainer (libtorch, CPU). libtorch's headers stay inside this
# folder's .cc files, except policy_model.h, which the exporter includes.
find_package(Torch REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
add_library(seereach_trainer model_config.cc policy_model.cc)
target_link_libraries(seereach_trainer PUBLIC seereach_core ${TORCH_LIBRARIES} PRIVATE fmt::fmt)
target_include_directories(seereach_trainer PRIVATE ${HDF5_C_INCLUDE_DIRS})

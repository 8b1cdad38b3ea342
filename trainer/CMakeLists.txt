# The policy trainer (libtorch, CPU). libtorch's headers stay inside this
# folder's .cc files, except policy_model.h, which the exporter includes.
# GLOBAL: the imported torch targets are linked from other folders (pipeline, tests).
find_package(Torch REQUIRED GLOBAL)
add_library(seereach_trainer model_config.cc policy_model.cc)
target_link_libraries(seereach_trainer PUBLIC seereach_core torch PRIVATE fmt::fmt)

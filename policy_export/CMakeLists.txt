# Export of trainer checkpoints for the edge runtime (links libtorch through
# seereach_trainer; the runtime in policy/ does not).
find_package(Torch REQUIRED)
add_library(seereach_policy_export export_model.cc)
target_link_libraries(seereach_policy_export PUBLIC seereach_core PRIVATE seereach_policy seereach_trainer fmt::fmt)

add_library(seereach_pipeline
  cli.cc
  command_validate.cc
  command_info.cc
  command_triangulate.cc
  command_sim.cc
  command_evaluate.cc
  evaluate.cc
  command_import.cc
  command_export.cc
  command_belief.cc
  command_label.cc
  command_sample.cc
  command_audit.cc
  command_harvest.cc
  command_dataset.cc
  command_train.cc
  command_policy.cc)
# `seereach run` / merge / slurm: the batch runner and its stage table.
add_library(seereach_batch run_hash.cc run_config.cc run_stages.cc run.cc merge.cc slurm.cc)
# Below dataset/, which reads its YAML configuration through the batch
# runner's YamlToJson (pipeline/run_config.h).
seereach_set_layer(seereach_batch batch)
target_link_libraries(seereach_batch PUBLIC seereach_core seereach_reconstruction seereach_labeling PRIVATE yaml-cpp)
target_sources(seereach_pipeline PRIVATE run_flags.cc command_run.cc command_merge.cc command_slurm.cc)
target_link_libraries(seereach_pipeline PUBLIC seereach_batch)
target_link_libraries(seereach_pipeline PUBLIC seereach_core seereach_reconstruction seereach_sim seereach_dataset
                      seereach_trainer CLI11::CLI11)
target_link_libraries(seereach_pipeline PUBLIC seereach_policy seereach_policy_export)
target_sources(seereach_pipeline PRIVATE command_experiment.cc)
target_link_libraries(seereach_pipeline PUBLIC seereach_experiment)

add_executable(seereach main.cc)
target_link_libraries(seereach PRIVATE seereach_pipeline)
set_target_properties(seereach PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
target_link_libraries(seereach_pipeline PUBLIC seereach_planner)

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
add_library(seereach_batch run_hash.cc run_config.cc stage_options.cc run_stages.cc run.cc merge.cc slurm.cc)
seereach_set_layer(seereach_batch batch)
target_link_libraries(seereach_batch PUBLIC seereach_core seereach_reconstruction seereach_labeling)
target_sources(seereach_pipeline PRIVATE run_flags.cc command_run.cc command_merge.cc command_slurm.cc)
target_link_libraries(seereach_pipeline PUBLIC seereach_batch)
target_sources(seereach_pipeline PRIVATE command_experiment.cc)
# Nothing here links libtorch (install_test checks that seereach does not load it).
target_link_libraries(seereach_pipeline PUBLIC seereach_core seereach_io seereach_reconstruction seereach_sim seereach_dataset
                      seereach_policy seereach_policy_onnx seereach_planner CLI11::CLI11)

# `seereach` forwards the libtorch commands to `seereach-torch` beside it.
add_executable(seereach main.cc)
target_link_libraries(seereach PRIVATE seereach_pipeline)
set_target_properties(seereach PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
if(SEEREACH_TORCH)
  # train, export model and experiment run in process here (torch_commands.h).
  add_library(seereach_pipeline_torch torch_commands.cc)
  target_link_libraries(seereach_pipeline_torch PUBLIC seereach_pipeline
                        PRIVATE seereach_trainer seereach_policy_export seereach_experiment seereach_dataset)
  add_executable(seereach-torch torch_main.cc)
  target_link_libraries(seereach-torch PRIVATE seereach_pipeline_torch)
  set_target_properties(seereach-torch PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
  # Building `seereach` builds both, so `build/bin` always holds a working pair.
  add_dependencies(seereach seereach-torch)
endif()

# The experiment runner (`seereach experiment`): the train -> export ->
# evaluate chain of an EXPERIMENTS.yaml, its cache, statistics and report.
# Through the trainer's and exporter's libtorch-free headers only.
add_library(seereach_experiment config.cc policy_table.cc stats.cc runner.cc report.cc)
target_link_libraries(seereach_experiment PUBLIC seereach_core seereach_sim seereach_dataset seereach_policy
                      seereach_planner
                      PRIVATE seereach_trainer seereach_policy_export fmt::fmt)

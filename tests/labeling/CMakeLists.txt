add_library(seereach_criterion_study STATIC criterion_study.cc)
target_link_libraries(seereach_criterion_study PUBLIC seereach_labeling)

add_executable(criterion_check criterion_check.cc)
target_link_libraries(criterion_check PRIVATE seereach_criterion_study CLI11::CLI11)

seereach_add_test(labeling_criterion_test SOURCES criterion_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_leaf_shape_test SOURCES leaf_shape_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_calibration_test SOURCES calibration_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_audit_test SOURCES audit_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_sample_plan_test SOURCES sample_plan_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_belief_test SOURCES belief_test.cc LIBS seereach_labeling seereach_sim)
seereach_add_test(labeling_soft_label_test SOURCES soft_label_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_disk_raycast_test SOURCES disk_raycast_test.cc LIBS seereach_labeling)
seereach_add_test(labeling_criterion_raycast_test
  SOURCES criterion_raycast_test.cc LIBS seereach_criterion_study)

if(SEEREACH_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(criterion_benchmark criterion_benchmark.cc)
    target_link_libraries(criterion_benchmark PRIVATE seereach_labeling benchmark::benchmark)
  endif()
endif()

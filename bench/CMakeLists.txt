# Google Benchmark binaries. bench_render: one 640x480 RGB-D view of a
# synthetic 20-bunch canopy (see docs/renderer.md for the measured numbers).
add_executable(bench_render bench_render.cc)
target_link_libraries(bench_render PRIVATE seereach_sim seereach_mesh_shapes benchmark::benchmark)

# bench_triangulate: triangulation + BA + covariances of a 100-bunch,
# 800-view session on 2 threads (docs/BENCHMARKS.md, "Triangulation").
add_executable(bench_triangulate bench_triangulate.cc)
target_link_libraries(bench_triangulate PRIVATE seereach_reconstruction benchmark::benchmark)

# bench_belief: belief samples (one (B, r_B, P, r_L) draw through the
# criterion) per second on 1 and 2 threads (docs/BENCHMARKS.md, "Belief").
add_executable(bench_belief bench_belief.cc)
target_link_libraries(bench_belief PRIVATE seereach_labeling benchmark::benchmark)

# bench_depth_fusion: FuseDepth of a session on disk, one thread, time per
# view and per phase (docs/BENCHMARKS.md, "Depth fusion").
add_executable(bench_depth_fusion bench_depth_fusion.cc)
target_link_libraries(bench_depth_fusion PRIVATE seereach_reconstruction benchmark::benchmark)

# Each benchmark runs its cheapest case once, so a benchmark that no longer
# runs (bench_belief aborted for a day after the belief's default changed)
# fails the suite; nothing here asserts a time.
if(SEEREACH_BUILD_TESTS)
  add_test(NAME bench_render_runs COMMAND bench_render --benchmark_min_time=0.01
                                          --benchmark_filter=threads:1/packet:16/instanced:1)
  add_test(NAME bench_triangulate_runs COMMAND bench_triangulate --benchmark_filter=schur)
  add_test(NAME bench_belief_runs COMMAND bench_belief --benchmark_min_time=0.01 --benchmark_filter=BM_BeliefSamples/1)
  add_test(NAME bench_depth_fusion_runs COMMAND bench_depth_fusion --session=${PROJECT_SOURCE_DIR}/data/sample_session
                                                --benchmark_min_time=0.01)
  set_tests_properties(bench_render_runs bench_triangulate_runs bench_belief_runs bench_depth_fusion_runs
                       PROPERTIES TIMEOUT 300 LABELS bench)
endif()

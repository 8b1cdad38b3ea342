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

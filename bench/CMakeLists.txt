# Google Benchmark binaries. bench_render: one 640x480 RGB-D view of a
# synthetic 20-bunch canopy (see docs/renderer.md for the measured numbers).
find_package(benchmark REQUIRED)

add_executable(bench_render bench_render.cc)
target_link_libraries(bench_render PRIVATE seereach_sim seereach_mesh_shapes benchmark::benchmark)

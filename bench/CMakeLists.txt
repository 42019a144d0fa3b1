# Google Benchmark programs. Run them, never time unit tests: quote medians and ratios
# (e.g. --benchmark_repetitions=5 --benchmark_report_aggregates_only=true).
find_package(benchmark REQUIRED)
add_executable(bench_mesh bench_mesh.cpp)
target_link_libraries(bench_mesh PRIVATE cleave::cleave benchmark::benchmark)
target_compile_definitions(bench_mesh PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}")
add_executable(bench_shatter bench_shatter.cpp)
target_link_libraries(bench_shatter PRIVATE cleave::cleave benchmark::benchmark)
target_compile_definitions(bench_shatter PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}"
                                                 CLEAVE_ASSIMP_MODELS="${CLEAVE_ASSIMP_MODELS}")
add_executable(bench_pd bench_pd.cpp)
target_link_libraries(bench_pd PRIVATE cleave::sim benchmark::benchmark TBB::tbb)
add_executable(bench_render bench_render.cpp)
target_link_libraries(bench_render PRIVATE cleave::cleave benchmark::benchmark)
target_compile_definitions(bench_render PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}")
# The independent reference of bench/assets.sh (not a Google Benchmark program).
add_executable(winding_volume winding_volume.cpp)
target_link_libraries(winding_volume PRIVATE cleave::mesh TBB::tbb)

# Google Benchmark kernels (not run by ctest: timings belong in docs/benchmarks.md, never in test assertions).
find_package(benchmark REQUIRED)
add_executable(map_package_bench map_package_bench.cc)
target_link_libraries(map_package_bench PRIVATE geoloc::map_package geoloc::descriptor_index benchmark::benchmark)
geoloc_set_warnings(map_package_bench)
add_executable(overhead_bench overhead_bench.cc)
target_link_libraries(overhead_bench PRIVATE geoloc::overhead_localizer benchmark::benchmark)
geoloc_set_warnings(overhead_bench)

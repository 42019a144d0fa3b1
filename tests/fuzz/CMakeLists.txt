# Fuzz targets (libFuzzer, Clang only): the mesh readers and the two scene parsers. Built with
# -DCLEAVE_FUZZ=ON, which also instruments every library for coverage; bench/fuzz.sh runs them.
function(cleave_fuzz name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE cleave::cleave)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_compile_definitions(${name} PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}")
endfunction()

cleave_fuzz(fuzz_mesh fuzz_mesh.cpp)
cleave_fuzz(fuzz_scene fuzz_scene.cpp)
cleave_fuzz(fuzz_pd_scene fuzz_pd_scene.cpp)

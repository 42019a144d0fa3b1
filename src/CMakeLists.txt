# cleave::cleave: the pipeline API (scene in, result out), rendering, exports; and the cleave CLI.
add_library(cleave_cleave lib/inspect.cpp lib/data_paths.cpp lib/shatterer.cpp lib/shatter_job.cpp lib/pd_job.cpp lib/render.cpp
                                lib/shading.cpp lib/staged_folder.cpp lib/fragment_files.cpp lib/textures.cpp lib/gltf.cpp lib/scene.cpp lib/scene_run.cpp lib/scene_output.cpp)
add_library(cleave::cleave ALIAS cleave_cleave)
set_target_properties(cleave_cleave PROPERTIES EXPORT_NAME cleave OUTPUT_NAME cleave)
target_include_directories(cleave_cleave PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_cleave PUBLIC cleave::sim)
target_link_libraries(cleave_cleave PRIVATE nlohmann_json::nlohmann_json TBB::tbb)
# No path of the build or source tree is compiled in: the corpora are found at run time (data_paths.hpp).
# CGAL's corpus is read from its tarball with zlib.
find_package(ZLIB REQUIRED)
target_link_libraries(cleave_cleave PRIVATE ZLIB::ZLIB)
# Rendering: OSMesa (GL without a display) and stb (PNG, Perlin noise), from Debian's packages.
# OSMesa is not linked but opened by render.cpp on the first render (it drags libLLVM in, whose
# loading would otherwise cost every run, rendering or not); the path found here is tried first.
find_library(CLEAVE_OSMESA OSMesa REQUIRED)
get_filename_component(CLEAVE_OSMESA_REAL ${CLEAVE_OSMESA} REALPATH)
find_library(CLEAVE_STB stb REQUIRED)
target_include_directories(cleave_cleave PRIVATE /usr/include/stb)
target_compile_definitions(cleave_cleave PRIVATE CLEAVE_OSMESA_LIBRARY="${CLEAVE_OSMESA_REAL}")
target_link_libraries(cleave_cleave PRIVATE ${CLEAVE_STB} assimp::assimp ${CMAKE_DL_LIBS})
cleave_library(cleave_cleave)
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# The command: the library's stages, plus what only an application does: the error-against-run-time
# report (cli/report.cpp) and the child programs it and the MP4 encoder run (gnuplot, LAMMPS,
# Blender, ffmpeg). The report reads the corpora as scenes do (lib/data_paths.hpp).
add_executable(cleave_cli cli/main.cpp cli/report.cpp cli/video.cpp)
target_include_directories(cleave_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/lib)
set_target_properties(cleave_cli PROPERTIES OUTPUT_NAME cleave)
target_link_libraries(cleave_cli PRIVATE cleave::cleave CLI11::CLI11 nlohmann_json::nlohmann_json TBB::tbb)
add_dependencies(cleave_cli cleave_reader) # loadMesh runs assimp in it
install(TARGETS cleave_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# The Python module (needs pybind11-dev; skipped with a message without it, and in sanitizer builds).
option(CLEAVE_PYTHON "Build the Python module cleave (src/python)" ON)
if(CLEAVE_PYTHON AND NOT CLEAVE_SANITIZE)
  add_subdirectory(python)
endif()

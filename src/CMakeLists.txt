# cleave::cleave: the pipeline API (scene in, result out), reports; and the cleave CLI.
add_library(cleave_cleave STATIC lib/inspect.cpp lib/shatterer.cpp lib/shatter_job.cpp lib/pd_job.cpp lib/render.cpp
                                lib/shading.cpp lib/staged_folder.cpp lib/fragment_files.cpp lib/textures.cpp lib/gltf.cpp lib/scene.cpp lib/report.cpp)
add_library(cleave::cleave ALIAS cleave_cleave)
set_target_properties(cleave_cleave PROPERTIES EXPORT_NAME cleave OUTPUT_NAME cleave)
target_include_directories(cleave_cleave PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_cleave PUBLIC cleave::sim PRIVATE nlohmann_json::nlohmann_json TBB::tbb)
target_compile_definitions(cleave_cleave PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}"
                                                CLEAVE_ASSIMP_MODELS="${CLEAVE_ASSIMP_MODELS}"
                                                CLEAVE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
# Rendering: OSMesa (GL without a display) and stb (PNG, Perlin noise), from Debian's packages.
# OSMesa is not linked but opened by render.cpp on the first render (it drags libLLVM in, whose
# loading would otherwise cost every run, rendering or not); the path found here is tried first.
find_library(CLEAVE_OSMESA OSMesa REQUIRED)
get_filename_component(CLEAVE_OSMESA_REAL ${CLEAVE_OSMESA} REALPATH)
find_library(CLEAVE_STB stb REQUIRED)
target_include_directories(cleave_cleave PRIVATE /usr/include/stb)
target_compile_definitions(cleave_cleave PRIVATE CLEAVE_OSMESA_LIBRARY="${CLEAVE_OSMESA_REAL}")
target_link_libraries(cleave_cleave PRIVATE ${CLEAVE_STB} assimp::assimp ${CMAKE_DL_LIBS})
install(TARGETS cleave_cleave EXPORT cleaveTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

add_executable(cleave_cli cli/main.cpp)
set_target_properties(cleave_cli PROPERTIES OUTPUT_NAME cleave)
target_link_libraries(cleave_cli PRIVATE cleave::cleave CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(cleave_cli PRIVATE CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}")
install(TARGETS cleave_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# cleave::mesh: mesh types, IO, diagnostics, repair, mass properties Voronoi cells, BSP tree, clipping and caps.
add_library(cleave_mesh
  src/triangle_mesh.cpp
  src/attributes.cpp
  src/polygon.cpp
  src/off_reader.cpp
  src/load.cpp
  src/save.cpp
  src/diagnostics.cpp
  src/self_intersections.cpp
  src/repair.cpp
  src/mass_properties.cpp
  src/primitives.cpp
  src/convex_cell.cpp
  src/voronoi.cpp
  src/bsp.cpp
  src/clip.cpp
  src/slivers.cpp
  src/solid.cpp
  src/split_solids.cpp
  src/shell.cpp
  src/simplify.cpp
  src/impact.cpp)
add_library(cleave::mesh ALIAS cleave_mesh)
set_target_properties(cleave_mesh PROPERTIES EXPORT_NAME mesh OUTPUT_NAME cleave_mesh)
target_include_directories(cleave_mesh PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_mesh PUBLIC Eigen3::Eigen)
target_link_libraries(cleave_mesh PRIVATE assimp::assimp CGAL::CGAL TBB::tbb nlohmann_json::nlohmann_json)
cleave_library(cleave_mesh)

# cleave-reader: the helper program in which loadMesh runs assimp, a crash or a hang of the reader on a
# hostile file contained in its own process. It lives in libexec/cleave/, found by the library from its
# own location (build tree and installed prefix have the same layout).
file(RELATIVE_PATH cleave_lib_to_reader ${CMAKE_INSTALL_FULL_LIBDIR} ${CMAKE_INSTALL_FULL_LIBEXECDIR}/cleave/cleave-reader)
file(RELATIVE_PATH cleave_bin_to_reader ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBEXECDIR}/cleave/cleave-reader)
file(RELATIVE_PATH cleave_reader_to_lib ${CMAKE_INSTALL_FULL_LIBEXECDIR}/cleave ${CMAKE_INSTALL_FULL_LIBDIR})
set_source_files_properties(src/load.cpp PROPERTIES COMPILE_DEFINITIONS
  "CLEAVE_READER_FROM_LIBDIR=\"${cleave_lib_to_reader}\";CLEAVE_READER_FROM_BINDIR=\"${cleave_bin_to_reader}\"")
add_executable(cleave_reader src/reader_main.cpp)
target_link_libraries(cleave_reader PRIVATE cleave_mesh)
set_target_properties(cleave_reader PROPERTIES OUTPUT_NAME cleave-reader
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBEXECDIR}/cleave
  INSTALL_RPATH "$ORIGIN/${cleave_reader_to_lib}")
install(TARGETS cleave_reader RUNTIME DESTINATION ${CMAKE_INSTALL_LIBEXECDIR}/cleave)
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} PATTERN detail EXCLUDE) # detail/: not the interface

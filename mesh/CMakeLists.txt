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
  src/impact.cpp)
add_library(cleave::mesh ALIAS cleave_mesh)
set_target_properties(cleave_mesh PROPERTIES EXPORT_NAME mesh OUTPUT_NAME cleave_mesh)
target_include_directories(cleave_mesh PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                              $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_mesh PUBLIC Eigen3::Eigen)
target_link_libraries(cleave_mesh PRIVATE assimp::assimp CGAL::CGAL TBB::tbb nlohmann_json::nlohmann_json)
cleave_library(cleave_mesh)
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} PATTERN detail EXCLUDE) # detail/: not the interface

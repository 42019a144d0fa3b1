# cleave::volume: inside/outside and volumes winding numbers, OpenVDB level sets.
add_library(cleave_volume src/winding_number.cpp src/level_set.cpp src/shatter.cpp)
add_library(cleave::volume ALIAS cleave_volume)
set_target_properties(cleave_volume PROPERTIES EXPORT_NAME volume OUTPUT_NAME cleave_volume)
target_include_directories(cleave_volume PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                                $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_volume PUBLIC cleave::mesh)
target_link_libraries(cleave_volume PRIVATE TBB::tbb OpenVDB::openvdb)
if(CLEAVE_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  # Only this library (and its level-set test) includes OpenVDB and with it TBB's concurrent_hash_map.
  target_compile_options(cleave_volume PRIVATE -fsanitize-ignorelist=${CMAKE_SOURCE_DIR}/tests/ubsan-ignorelist.txt)
endif()
cleave_library(cleave_volume)
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

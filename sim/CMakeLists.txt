# cleave::sim: materials, fragment-count law (now); bond network, integrator, contacts and rigid phases next.
add_library(cleave_sim STATIC src/material.cpp src/fragmentation.cpp src/bonds.cpp src/bond_kernel.cpp src/rigid.cpp
                              src/pd_solver.cpp)
add_library(cleave::sim ALIAS cleave_sim)
set_target_properties(cleave_sim PROPERTIES EXPORT_NAME sim OUTPUT_NAME cleave_sim)
target_include_directories(cleave_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_sim PUBLIC cleave::volume PRIVATE TBB::tbb)
install(TARGETS cleave_sim EXPORT cleaveTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# GCC 12's AVX-512 headers start some intrinsics from _mm512_undefined_*(), which -Wmaybe-uninitialized
# reports inside the headers themselves (a known false positive); keep it quiet for this file only.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/bond_kernel.cpp PROPERTIES COMPILE_OPTIONS "-Wno-maybe-uninitialized")
endif()

# cleave::sim: materials, fragment-count law, bond network, PD integrator and contacts, rigid motion (fits and a
# Bullet-backed rigid world) and the phases of a fracture event.
add_library(cleave_sim src/material.cpp src/fragmentation.cpp src/bonds.cpp src/bond_kernel.cpp src/point_grid.cpp src/rigid.cpp
                              src/rigid_world.cpp src/support_map.cpp src/pd_solver.cpp src/event.cpp
                              src/calibration.cpp)
add_library(cleave::sim ALIAS cleave_sim)
set_target_properties(cleave_sim PROPERTIES EXPORT_NAME sim OUTPUT_NAME cleave_sim)
target_include_directories(cleave_sim PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(cleave_sim PUBLIC cleave::volume)
target_link_libraries(cleave_sim PRIVATE TBB::tbb)
# Bullet (libbullet-dev), its double-precision build, behind rigid_world.cpp only: no public header
# includes it, so its headers and BT_USE_DOUBLE_PRECISION stay out of everything else.
find_path(CLEAVE_BULLET_INCLUDE btBulletDynamicsCommon.h PATH_SUFFIXES bullet REQUIRED)
foreach(part LinearMath BulletCollision BulletDynamics)
  find_library(CLEAVE_BULLET_${part} ${part}-float64 REQUIRED)
endforeach()
set_source_files_properties(src/rigid_world.cpp PROPERTIES COMPILE_DEFINITIONS BT_USE_DOUBLE_PRECISION
                                                           COMPILE_OPTIONS "-isystem;${CLEAVE_BULLET_INCLUDE}")
target_link_libraries(cleave_sim PRIVATE ${CLEAVE_BULLET_BulletDynamics} ${CLEAVE_BULLET_BulletCollision}
                                         ${CLEAVE_BULLET_LinearMath})
cleave_library(cleave_sim)
install(DIRECTORY include/cleave DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# The force pass's roots need no errno (a negative argument gives NaN either way), so the compiler
# emits them without a library call on the side, which would make it keep the loop's sums on the stack.
set_source_files_properties(src/pd_solver.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno")
# GCC 12's AVX-512 headers start some intrinsics from _mm512_undefined_*(), which -Wmaybe-uninitialized
# reports inside the headers themselves (a known false positive); keep it quiet for this file only.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(src/bond_kernel.cpp PROPERTIES COMPILE_OPTIONS "-Wno-maybe-uninitialized")
endif()

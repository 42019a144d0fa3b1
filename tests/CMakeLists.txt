# Tests mirror the modules: tests/mesh, tests/volume, tests/sim, tests/src (pipeline and CLI).
find_package(GTest REQUIRED)
include(GoogleTest)

set(CLEAVE_TEST_TMP ${CMAKE_CURRENT_BINARY_DIR}/tmp)
# The corpus-wide tests take about a minute each; under the sanitizers about ten times as long.
if(CLEAVE_SANITIZE)
  set(CLEAVE_TEST_TIMEOUT 3600)
  # The quick report runs every table's scenes: 3,399 s under the sanitizers beside three other jobs,
  # and over 3,600 s beside four (a timeout, not a finding).
  set(CLEAVE_TIMEOUT_test_report 7200)
else()
  set(CLEAVE_TEST_TIMEOUT 600)
endif()
file(MAKE_DIRECTORY ${CLEAVE_TEST_TMP})

function(cleave_test name)
  add_executable(${name} ${ARGN} ${CMAKE_CURRENT_SOURCE_DIR}/support/environment.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  target_link_libraries(${name} PRIVATE cleave::cleave GTest::gtest_main TBB::tbb nlohmann_json::nlohmann_json)
  add_dependencies(${name} cleave_reader) # loadMesh runs assimp in it
  target_compile_definitions(${name} PRIVATE
    CLEAVE_CGAL_MESHES="${CLEAVE_CGAL_MESHES}"
    CLEAVE_ASSIMP_MODELS="${CLEAVE_ASSIMP_MODELS}"
    CLEAVE_BIN="$<TARGET_FILE:cleave_cli>"
    CLEAVE_TEST_TMP="${CLEAVE_TEST_TMP}"
    CLEAVE_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  set(timeout ${CLEAVE_TEST_TIMEOUT})
  if(DEFINED CLEAVE_TIMEOUT_${name})
    set(timeout ${CLEAVE_TIMEOUT_${name}})
  endif()
  if(CLEAVE_SANITIZE)
    # Mesa keeps a few bytes from OSMesaMakeCurrent that it never frees (lsan.supp says which).
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT ${timeout}
                         ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT ${timeout})
  endif()
endfunction()

cleave_test(test_mesh_io mesh/test_io.cpp)
target_compile_definitions(test_mesh_io PRIVATE CLEAVE_READER_BIN="$<TARGET_FILE:cleave_reader>")
cleave_test(test_mesh_diagnostics mesh/test_diagnostics.cpp)
cleave_test(test_mesh_repair mesh/test_repair.cpp)
cleave_test(test_mesh_mass_properties mesh/test_mass_properties.cpp)
cleave_test(test_mesh_corpus mesh/test_corpus.cpp)
# The corpus test checks volumes against CGAL's own reader and PMP::volume, an independent computation.
target_link_libraries(test_mesh_corpus PRIVATE CGAL::CGAL)
cleave_test(test_mesh_voronoi mesh/test_voronoi.cpp)
cleave_test(test_mesh_clip mesh/test_clip.cpp)
cleave_test(test_mesh_solid mesh/test_solid.cpp)
cleave_test(test_mesh_simplify mesh/test_simplify.cpp)
cleave_test(test_volume_winding volume/test_winding_number.cpp)
cleave_test(test_volume_level_set volume/test_level_set.cpp)
# The band is checked against CGAL's point-triangle distance.
target_link_libraries(test_volume_level_set PRIVATE OpenVDB::openvdb CGAL::CGAL)
if(CLEAVE_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  target_compile_options(test_volume_level_set PRIVATE -fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/ubsan-ignorelist.txt)
endif()
cleave_test(test_volume_shatter volume/test_shatter.cpp)
cleave_test(test_sim_material sim/test_material.cpp)
cleave_test(test_sim_pd sim/test_pd.cpp)
cleave_test(test_sim_pd_physics sim/test_pd_physics.cpp)
cleave_test(test_sim_pd_stability sim/test_pd_stability.cpp)
cleave_test(test_sim_rigid sim/test_rigid.cpp)
cleave_test(test_sim_rigid_world sim/test_rigid_world.cpp)
# The hulls' support map is internal to the sim module (sim/src/support_map.hpp).
target_include_directories(test_sim_rigid_world PRIVATE ${CMAKE_SOURCE_DIR}/sim/src)
cleave_test(test_sim_event sim/test_event.cpp)
cleave_test(test_sim_lammps sim/test_lammps.cpp)
cleave_test(test_shatter_job src/test_shatter_job.cpp)
cleave_test(test_shatterer src/test_shatterer.cpp)
cleave_test(test_assets src/test_assets.cpp)
cleave_test(test_cli src/test_cli.cpp)
cleave_test(test_render src/test_render.cpp)
cleave_test(test_gltf src/test_gltf.cpp)
# The scene test encodes its MP4 with the cleave command's own encoder (src/cli/video.cpp).
cleave_test(test_scene src/test_scene.cpp ${CMAKE_SOURCE_DIR}/src/cli/video.cpp)
target_include_directories(test_scene PRIVATE ${CMAKE_SOURCE_DIR}/src/cli)
cleave_test(test_report src/test_report.cpp)
add_dependencies(test_report cleave_cli)
target_link_libraries(test_gltf PRIVATE assimp::assimp)
target_compile_definitions(test_gltf PRIVATE CLEAVE_BINARY_DIR="${CMAKE_BINARY_DIR}")
add_dependencies(test_cli cleave_cli)

# The corpus benchmark's volume reference (bench/winding_volume) against analytic volumes.
if(CLEAVE_BUILD_BENCH)
  add_test(NAME winding_volume_reference
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench/winding_volume_check.py
                   $<TARGET_FILE:winding_volume> ${CLEAVE_TEST_TMP}/winding_volume)
  set_tests_properties(winding_volume_reference PROPERTIES TIMEOUT 120)
endif()

# find_package(cleave) from another project, against an installed copy.
add_test(NAME install_consumer
         COMMAND ${CMAKE_COMMAND} -DSOURCE=${CMAKE_SOURCE_DIR} -DBUILD=${CMAKE_BINARY_DIR}
                 -DWORK=${CMAKE_CURRENT_BINARY_DIR}/consumer-work -DGENERATOR=${CMAKE_GENERATOR}
                 -DMESH=${CLEAVE_CGAL_MESHES}/cube.off
                 -DBUNNY=${CLEAVE_CGAL_MESHES}/bunny00.off -DSANITIZE=${CLEAVE_SANITIZE}
                 -DSTATIC=$<NOT:$<BOOL:${BUILD_SHARED_LIBS}>> -DCXX=${CMAKE_CXX_COMPILER}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties(install_consumer PROPERTIES TIMEOUT 900)
# The Debian package: its contents, SONAMEs, Depends and size (dpkg-deb).
add_test(NAME package_deb
         COMMAND ${CMAKE_COMMAND} -DSOURCE=${CMAKE_SOURCE_DIR} -DBUILD=${CMAKE_BINARY_DIR}
                 -DWORK=${CMAKE_CURRENT_BINARY_DIR}/package-work -DSANITIZE=${CLEAVE_SANITIZE}
                 -DPYTHON=$<IF:$<TARGET_EXISTS:cleave_python>,${CLEAVE_PYTHON_EXECUTABLE},>
                 -DBUNNY=${CLEAVE_CGAL_MESHES}/bunny00.off -DASSIMP_MODEL=${CLEAVE_ASSIMP_MODELS}/OBJ/box.obj
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run.cmake)
set_tests_properties(package_deb PROPERTIES TIMEOUT 900)
cleave_test(test_attributes src/test_attributes.cpp)
# The picture check decodes the duck's TGA texture itself, with stb.
target_link_libraries(test_attributes PRIVATE assimp::assimp ${CLEAVE_STB})
target_include_directories(test_attributes PRIVATE /usr/include/stb)
target_compile_definitions(test_attributes PRIVATE CLEAVE_BINARY_DIR="${CMAKE_BINARY_DIR}")

# The Python module (src/python), with Python's unittest, from the build tree's package.
if(TARGET cleave_python)
  add_test(NAME python_module COMMAND ${CLEAVE_PYTHON_EXECUTABLE} -m unittest discover -v -s ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_module PROPERTIES TIMEOUT 600 WORKING_DIRECTORY ${CLEAVE_TEST_TMP}
                       ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;CLEAVE_CGAL_MESHES=${CLEAVE_CGAL_MESHES};CLEAVE_ASSIMP_MODELS=${CLEAVE_ASSIMP_MODELS}")
endif()

# The Blender add-on (src/blender/cleave_fracture), driven headless: installed from its zip, run on the
# bunny, elephant-with-holes and two textured sweethome3d-furniture models, with and without Simulate.
# Skipped (77) on a machine without blender; the bootstrap does not install it.
if(TARGET cleave_python)
  set(CLEAVE_FURNITURE_DIR ${CLEAVE_TEST_TMP}/furniture)
  add_test(NAME blender_addon
           COMMAND sh -c "command -v blender >/dev/null || { echo 'blender is not installed: skipped'; exit 77; }; \
mkdir -p ${CLEAVE_FURNITURE_DIR} ${CLEAVE_TEST_TMP}/blender-user && \
unzip -o -q /usr/share/sweethome3d/furniture/BlendSwap-CC-0.sh3f 'blendswap-cc-0/bookcase/*' 'blendswap-cc-0/JapaneseLantern/*' -d ${CLEAVE_FURNITURE_DIR} && \
exec blender -b --factory-startup --python-use-system-env --python ${CMAKE_CURRENT_SOURCE_DIR}/blender/addon_check.py -- \
${CMAKE_SOURCE_DIR}/src/blender/cleave_fracture ${CLEAVE_CGAL_MESHES} ${CLEAVE_FURNITURE_DIR}/blendswap-cc-0 ${CLEAVE_TEST_TMP}/blender-lantern.png")
  set_tests_properties(blender_addon PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77
                       ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;BLENDER_USER_SCRIPTS=${CLEAVE_TEST_TMP}/blender-user;CLEAVE_CGAL_MESHES=${CLEAVE_CGAL_MESHES}")
endif()

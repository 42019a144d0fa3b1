cmake_minimum_required(VERSION 3.25)
project(cleave VERSION 0.1.0 LANGUAGES CXX)

# cleave: brittle fracture of real triangle meshes.
# Modules and their one-way dependencies:  mesh <- volume <- sim <- src (cleave::cleave, the CLI).

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(CLEAVE_BUILD_TESTS "Build the test suite" ON)
option(CLEAVE_BUILD_BENCH "Build the Google Benchmark programs in bench/" ON)
option(CLEAVE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# Shared libraries, each with a SONAME: an application needs cleave's headers and Eigen, and no
# development package of cleave's private dependencies (CGAL, OpenVDB, assimp, TBB, Bullet, ...).
option(BUILD_SHARED_LIBS "Build cleave's libraries shared (OFF: static archives)" ON)

# Results must not depend on whether the compiler fuses a*b+c.
add_compile_options(-ffp-contract=off -Wall -Wextra)
if(CLEAVE_SANITIZE)
  # CLEAVE_SANITIZED_BUILD: wall-clock deadlines (the isolated reader's) allow for the instrumentation.
  add_compile_definitions(CLEAVE_SANITIZED_BUILD)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# libFuzzer targets for the readers and parsers (tests/fuzz, run by bench/fuzz.sh). Clang only; every
# library is instrumented for coverage, so one build serves the fuzzers and, with CLEAVE_SANITIZE, the
# sanitizer suite.
option(CLEAVE_FUZZ "Build the libFuzzer targets in tests/fuzz (needs Clang)" OFF)
if(CLEAVE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "CLEAVE_FUZZ needs Clang (CXX=clang++): GCC has no libFuzzer")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

set(CMAKE_POSITION_INDEPENDENT_CODE ON)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# The build tree is laid out like an installed prefix (bin/, lib/), and every installed file finds the
# others through a RUNPATH relative to itself, so an installed prefix can be moved as a whole.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_BINDIR})
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBDIR})
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBDIR})
file(RELATIVE_PATH cleave_bin_to_lib ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBDIR})
set(CMAKE_INSTALL_RPATH "$ORIGIN/${cleave_bin_to_lib};$ORIGIN")
if(BUILD_SHARED_LIBS)
  # Calls inside a library bind to its own functions, as they did when it was static: they can be
  # inlined and need no PLT.
  add_compile_options(-fno-semantic-interposition)
  string(APPEND CMAKE_SHARED_LINKER_FLAGS " -Wl,-Bsymbolic-functions")
endif()
# Every module library: versioned (SONAME libcleave_X.so.MAJOR.MINOR; the ABI may change with each
# minor version before 1.0) and installed into the export set.
function(cleave_library target)
  set_target_properties(${target} PROPERTIES VERSION ${PROJECT_VERSION}
                                             SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
  install(TARGETS ${target} EXPORT cleaveTargets)
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(assimp REQUIRED)
find_package(CGAL REQUIRED)
# Debian ships OpenVDB's find module, not a config package.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)

# The real meshes the tests and the demo use come from Debian packages: CGAL's data corpus ships as a
# tarball (libcgal-demo) and is unpacked into the build tree; assimp's models are plain files.
set(CLEAVE_CGAL_DATA_TARBALL "/usr/share/doc/libcgal-dev/data.tar.gz" CACHE FILEPATH "CGAL data corpus")
set(CLEAVE_ASSIMP_MODELS "/usr/share/assimp/models" CACHE PATH "assimp test models")
set(CLEAVE_CGAL_MESHES "${CMAKE_BINARY_DIR}/corpus/cgal/data/meshes")
if(EXISTS "${CLEAVE_CGAL_DATA_TARBALL}" AND NOT EXISTS "${CLEAVE_CGAL_MESHES}/bunny00.off")
  file(ARCHIVE_EXTRACT INPUT "${CLEAVE_CGAL_DATA_TARBALL}" DESTINATION "${CMAKE_BINARY_DIR}/corpus/cgal"
       PATTERNS "data/meshes/*")
endif()
if(NOT EXISTS "${CLEAVE_CGAL_MESHES}/bunny00.off")
  message(WARNING "CGAL mesh corpus not found (install libcgal-demo); corpus tests and the demo will fail")
endif()

add_subdirectory(mesh)
add_subdirectory(volume)
add_subdirectory(sim)
add_subdirectory(src)

if(CLEAVE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CLEAVE_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(CLEAVE_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# Package config so that find_package(cleave) works from another project.
install(EXPORT cleaveTargets NAMESPACE cleave:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cleave)
configure_package_config_file(src/cleaveConfig.cmake.in ${CMAKE_BINARY_DIR}/cleaveConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cleave)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/cleaveConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/cleaveConfig.cmake ${CMAKE_BINARY_DIR}/cleaveConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/cleave)
# pkg-config, for builds without CMake; its prefix is found from the .pc file's own folder.
file(RELATIVE_PATH CLEAVE_PC_TO_PREFIX ${CMAKE_INSTALL_FULL_LIBDIR}/pkgconfig ${CMAKE_INSTALL_PREFIX})
string(REGEX REPLACE "/$" "" CLEAVE_PC_TO_PREFIX "${CLEAVE_PC_TO_PREFIX}")
configure_file(src/cleave.pc.in ${CMAKE_BINARY_DIR}/cleave.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/cleave.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

include(src/package.cmake)

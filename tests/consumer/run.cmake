# Installs the build tree into a scratch prefix and moves the prefix elsewhere (an installed cleave is
# relocatable), then configures, builds and runs tests/consumer and the examples against the moved copy
# with find_package(cleave), builds the consumer again with pkg-config alone, and runs the moved command.
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD} --prefix ${WORK}/installed RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "cmake --install failed: ${rc}")
endif()
file(RENAME ${WORK}/installed ${WORK}/prefix)

# The exported targets' interfaces name cleave's own targets and Eigen only, and no file names a path
# of the source or build tree, so a consumer needs cleave's headers and Eigen (shared build). The
# consumer below configures with find_package(cleave) alone, which would fail otherwise.
file(GLOB exported ${WORK}/prefix/lib/cmake/cleave/*.cmake)
set(interfaces_seen 0)
foreach(f ${exported})
  file(READ ${f} text)
  foreach(tree ${SOURCE} ${BUILD})
    string(FIND "${text}" "${tree}" at)
    if(NOT at EQUAL -1)
      message(FATAL_ERROR "${f} holds the path ${tree}")
    endif()
  endforeach()
  string(REGEX MATCHALL "INTERFACE_LINK_LIBRARIES \"[^\"]*\"" interfaces "${text}")
  foreach(i ${interfaces})
    math(EXPR interfaces_seen "${interfaces_seen} + 1")
    string(REGEX REPLACE "(cleave::[a-z]+|Eigen3::Eigen|;)" "" rest "${i}")
    if(NOT STATIC AND NOT rest STREQUAL "INTERFACE_LINK_LIBRARIES \"\"")
      message(FATAL_ERROR "${f}: ${i} names more than cleave and Eigen")
    endif()
  endforeach()
endforeach()
if(interfaces_seen LESS 4)
  message(FATAL_ERROR "found ${interfaces_seen} INTERFACE_LINK_LIBRARIES in the exported targets, expected 4")
endif()
set(link_flags "")
if(SANITIZE)
  set(link_flags "-fsanitize=address,undefined") # the installed static libraries were built with them
endif()
# Configures and builds the outside project in `source` into `binary`, against the installed copy.
function(build_outside what source binary)
  execute_process(COMMAND ${CMAKE_COMMAND} -S ${source} -B ${binary} -G ${GENERATOR} -DCMAKE_PREFIX_PATH=${WORK}/prefix
                          "-DCMAKE_EXE_LINKER_FLAGS=${link_flags}" RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "configuring the ${what} failed: ${rc}")
  endif()
  execute_process(COMMAND ${CMAKE_COMMAND} --build ${binary} RESULT_VARIABLE rc)
  if(rc)
    message(FATAL_ERROR "building the ${what} failed: ${rc}")
  endif()
endfunction()
build_outside(consumer ${SOURCE}/tests/consumer ${WORK}/build)
execute_process(COMMAND ${WORK}/build/consumer ${MESH} RESULT_VARIABLE rc OUTPUT_VARIABLE out)
message(STATUS "consumer: ${out}")
if(rc)
  message(FATAL_ERROR "the consumer failed: ${rc}")
endif()

# The same program built by hand with pkg-config's flags (shared libraries only: a .pc file cannot
# carry the private dependencies of static archives).
if(NOT STATIC)
  set(ENV{PKG_CONFIG_PATH} ${WORK}/prefix/lib/pkgconfig)
  execute_process(COMMAND pkg-config --cflags --libs cleave RESULT_VARIABLE rc OUTPUT_VARIABLE flags
                  ERROR_VARIABLE err OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(rc)
    message(FATAL_ERROR "pkg-config --cflags --libs cleave failed: ${err}")
  endif()
  separate_arguments(flags UNIX_COMMAND "${flags}")
  execute_process(COMMAND ${CXX} -std=c++20 ${SOURCE}/tests/consumer/main.cpp -o ${WORK}/consumer-pc ${flags}
                          -Wl,-rpath,${WORK}/prefix/lib ${link_flags} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(rc)
    message(FATAL_ERROR "building the consumer with pkg-config's flags failed: ${err}")
  endif()
  execute_process(COMMAND ${WORK}/consumer-pc ${MESH} RESULT_VARIABLE rc OUTPUT_VARIABLE out_pc)
  if(rc OR NOT out_pc STREQUAL out)
    message(FATAL_ERROR "the pkg-config consumer failed (${rc}) or printed otherwise:\n${out_pc}")
  endif()
endif()

# The moved command runs, and finds its libraries beside itself.
execute_process(COMMAND ${WORK}/prefix/bin/cleave info ${MESH} --json - RESULT_VARIABLE rc OUTPUT_VARIABLE info
                ERROR_VARIABLE err)
if(rc OR NOT info MATCHES "\"triangles\"")
  message(FATAL_ERROR "the moved cleave command failed (${rc}): ${err}${info}")
endif()

# The examples (src/examples/), built against the same installed copy and run: each checks its own numbers
# and exits 1 when they are off.
build_outside(examples ${SOURCE}/src/examples ${WORK}/examples)
# Runs one example and checks that a line of its output starts with a match of `expect`.
function(run_example name expect)
  execute_process(COMMAND ${WORK}/examples/${name} ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc)
    message(FATAL_ERROR "the example ${name} failed (${rc}): ${err}${out}")
  endif()
  # Matched against the whole output, a line's start being the output's or a newline's (the output
  # may hold semicolons, CMake's list separator).
  if(out MATCHES "(^|\n)${expect}")
    message(STATUS "${name}: ${CMAKE_MATCH_0}")
    return()
  endif()
  message(FATAL_ERROR "the example ${name} printed no line matching '${expect}':\n${out}")
endfunction()
run_example(shatter_volumes "[0-9]+ fragments, volume sum [0-9.e+-]+, object [0-9.e+-]+ \\(divergence volume\\)" ${BUNNY} 25)
run_example(custom_seeds "36 seeds, 36 cells, 36 fragments, volume sum [0-9.]+ of 8, relative error" ${MESH} 3)
run_example(drop_event "landed at 0[.]4[0-9]+ s at 4[.][0-9]+ m/s; [0-9]+ fragments in [0-9]+ pieces" ${BUNNY})

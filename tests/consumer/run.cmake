# Installs the build tree into a scratch prefix, then configures, builds and runs tests/consumer
# against it with find_package(cleave).
file(REMOVE_RECURSE ${WORK})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD} --prefix ${WORK}/prefix RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "cmake --install failed: ${rc}")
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

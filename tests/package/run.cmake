# Builds the Debian package (cpack -G DEB) from the build tree and checks it as dpkg sees it:
# - its Depends name only packages that Debian's archive has (apt-cache knows each), among them the
#   libraries the binaries link and OSMesa, which render.cpp opens at run time;
# - it holds the command, the versioned shared libraries with their SONAMEs, the headers, the CMake
#   package and the pkg-config file;
# - no file in it holds the path of the tree it was built in (the corpora are found at run time);
# - its stripped shared libraries total at most 40 MB (issue 26), unless built with sanitizers.
# Arguments: BUILD (the build folder), WORK (scratch), SOURCE, SANITIZE.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
execute_process(COMMAND cpack -G DEB --config ${BUILD}/CPackConfig.cmake -B ${WORK}/out
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "cpack failed (${rc}):\n${out}${err}")
endif()
file(GLOB debs ${WORK}/out/cleave_*.deb)
list(LENGTH debs n)
if(NOT n EQUAL 1)
  message(FATAL_ERROR "expected one cleave_*.deb in ${WORK}/out, found ${n}: ${debs}\n${out}")
endif()
set(deb ${debs})
message(STATUS "package: ${deb}")

execute_process(COMMAND dpkg-deb -f ${deb} Depends OUTPUT_VARIABLE depends OUTPUT_STRIP_TRAILING_WHITESPACE)
message(STATUS "Depends: ${depends}")
foreach(needed libassimp5 libopenvdb10.0 libtbb12 libosmesa6 libeigen3-dev libstdc)
  if(NOT depends MATCHES "(^|, )${needed}")
    message(FATAL_ERROR "Depends lacks ${needed}: ${depends}")
  endif()
endforeach()
string(REPLACE "|" "," alternatives "${depends}")
string(REPLACE "," ";" entries "${alternatives}")
foreach(entry ${entries})
  string(STRIP "${entry}" entry)
  string(REGEX REPLACE " .*" "" name "${entry}")
  if(name MATCHES "cleave")
    message(FATAL_ERROR "Depends names cleave's own files: ${entry}")
  endif()
  execute_process(COMMAND apt-cache show ${name} RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(rc)
    message(FATAL_ERROR "Depends names ${name}, which Debian's archive does not have")
  endif()
endforeach()

execute_process(COMMAND dpkg-deb -c ${deb} OUTPUT_VARIABLE contents)
foreach(path ./usr/bin/cleave ./usr/libexec/cleave/cleave-reader ./usr/include/cleave/shatterer.hpp ./usr/include/cleave/mesh/io.hpp
             ./usr/lib/cmake/cleave/cleaveConfig.cmake ./usr/lib/cmake/cleave/cleaveTargets.cmake
             ./usr/lib/pkgconfig/cleave.pc)
  string(FIND "${contents}" " ${path}\n" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "the package lacks ${path}:\n${contents}")
  endif()
endforeach()

string(FIND "${contents}" "/cleave/mesh/detail" at)
if(NOT at EQUAL -1)
  message(FATAL_ERROR "the package holds cleave's internal headers (include/cleave/mesh/detail)")
endif()

execute_process(COMMAND dpkg-deb -x ${deb} ${WORK}/root RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "dpkg-deb -x failed")
endif()
set(total 0)
foreach(lib cleave cleave_sim cleave_volume cleave_mesh)
  file(GLOB real ${WORK}/root/usr/lib/lib${lib}.so.*.*.*)
  if(NOT real)
    message(FATAL_ERROR "the package lacks lib${lib}.so.MAJOR.MINOR.PATCH")
  endif()
  execute_process(COMMAND readelf -d ${real} OUTPUT_VARIABLE dyn)
  if(NOT dyn MATCHES "Library soname: \\[lib${lib}\\.so\\.[0-9]+\\.[0-9]+\\]")
    message(FATAL_ERROR "lib${lib} has no versioned SONAME:\n${dyn}")
  endif()
  string(REGEX MATCH "Library soname: \\[([^]]+)\\]" soname "${dyn}")
  if(NOT EXISTS ${WORK}/root/usr/lib/${CMAKE_MATCH_1})
    message(FATAL_ERROR "the package lacks the SONAME link ${CMAKE_MATCH_1}")
  endif()
  if(NOT EXISTS ${WORK}/root/usr/lib/lib${lib}.so)
    message(FATAL_ERROR "the package lacks the development link lib${lib}.so")
  endif()
  file(SIZE ${real} bytes)
  math(EXPR total "${total} + ${bytes}")
endforeach()
math(EXPR total_mb "${total} / 1000000")
message(STATUS "shared libraries, stripped: ${total} bytes (${total_mb} MB)")
if(NOT SANITIZE AND total GREATER 40000000)
  message(FATAL_ERROR "the stripped shared libraries total ${total} bytes, over 40 MB")
endif()

# grep -r exits 0 when it finds the string, 1 when it does not. A sanitizer build is exempt from the
# source tree's path: its instrumentation records each source file's path so that a report can name
# it (UBSan's check data, one string per file), and such a package is for testing, never shipped.
set(trees ${SOURCE} ${BUILD})
if(SANITIZE)
  set(trees ${BUILD})
endif()
foreach(tree ${trees})
  execute_process(COMMAND grep -rlF ${tree} ${WORK}/root RESULT_VARIABLE rc OUTPUT_VARIABLE hits)
  if(rc EQUAL 0)
    message(FATAL_ERROR "these packaged files hold the path ${tree}:\n${hits}")
  endif()
endforeach()

# The packaged command reads a file through assimp in the packaged reader helper, which the packaged
# library finds beside itself (usr/lib/../libexec/cleave): no note that the file was read in-process.
execute_process(COMMAND readelf -d ${WORK}/root/usr/libexec/cleave/cleave-reader OUTPUT_VARIABLE dyn)
if(NOT dyn MATCHES "RUNPATH.*\\$ORIGIN/\\.\\./\\.\\./lib")
  message(FATAL_ERROR "the reader helper's RUNPATH does not lead to usr/lib:\n${dyn}")
endif()
execute_process(COMMAND ${WORK}/root/usr/bin/cleave info ${ASSIMP_MODEL} --no-self-intersections --json -
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES "\"triangles\"" OR out MATCHES "ran in this process")
  message(FATAL_ERROR "the packaged command did not read ${ASSIMP_MODEL} through its helper (${rc}):\n${out}${err}")
endif()

# The Python module, when it was built: in the system's dist-packages, and importable from the
# unpacked root, where it finds the packaged libraries through its RUNPATH (not the build tree's).
if(PYTHON)
  file(GLOB ext ${WORK}/root/usr/lib/python3/dist-packages/cleave/_cleave*.so)
  if(NOT EXISTS ${WORK}/root/usr/share/cleave/blender/cleave_fracture/__init__.py)
    message(FATAL_ERROR "the package lacks the Blender add-on usr/share/cleave/blender/cleave_fracture")
  endif()
  foreach(path __init__.py _cleave.pyi py.typed)
    if(NOT EXISTS ${WORK}/root/usr/lib/python3/dist-packages/cleave/${path})
      message(FATAL_ERROR "the package lacks usr/lib/python3/dist-packages/cleave/${path}")
    endif()
  endforeach()
  if(NOT ext)
    message(FATAL_ERROR "the package lacks the extension usr/lib/python3/dist-packages/cleave/_cleave*.so")
  endif()
  execute_process(COMMAND readelf -d ${ext} OUTPUT_VARIABLE dyn)
  if(NOT dyn MATCHES "RUNPATH.*\\$ORIGIN/\\.\\./\\.\\./\\.\\.")
    message(FATAL_ERROR "the extension's RUNPATH does not lead to usr/lib:\n${dyn}")
  endif()
  execute_process(
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${WORK}/root/usr/lib/python3/dist-packages
            ${PYTHON} -c "import cleave, sys; m = cleave.load(sys.argv[1]); p = cleave.shatter(m, pieces=5); ref = cleave.info(m, self_intersections=False)['volume']; assert cleave.__file__.startswith(sys.argv[2]), cleave.__file__; assert abs(sum(f.volume for f in p) - ref) <= 1e-9 * ref; print(len(p), 'fragments from the packaged module')"
            ${BUNNY} ${WORK}/root
    RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "the packaged Python module does not shatter (${rc}):\n${out}${err}")
  endif()
  message(STATUS "${out}")
  execute_process(COMMAND ldd ${ext} OUTPUT_VARIABLE libs)
  string(REGEX MATCH "libcleave\\.so[^\n]*" line "${libs}")
  if(NOT line MATCHES "${WORK}/root/usr/lib/")
    message(FATAL_ERROR "the extension takes libcleave from outside the package: ${line}")
  endif()
endif()

# The Python module `cleave` (src/python/cleave: the package; module.cpp: its extension, cleave._cleave),
# with pybind11 from Debian, for the system's /usr/bin/python3 (Blender's Python on Debian 12). The build
# tree's python/ folder is importable as it is (PYTHONPATH=build/python); `install` puts the package in
# the system's dist-packages, where it finds cleave's libraries through a RUNPATH relative to itself.
# Not built with the sanitizers: a Python that did not preload their runtime cannot load it.
set(PYBIND11_FINDPYTHON ON)
if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(pybind11 2.10 CONFIG QUIET)
if(NOT pybind11_FOUND)
  message(STATUS "pybind11 not found (install pybind11-dev): no Python module")
  return()
endif()

set(CLEAVE_PYTHON_EXECUTABLE ${Python_EXECUTABLE} CACHE INTERNAL "The Python the module is built for")
set(CLEAVE_PYTHON_DIR ${CMAKE_BINARY_DIR}/python/cleave)
pybind11_add_module(cleave_python MODULE module.cpp)
set_target_properties(cleave_python PROPERTIES OUTPUT_NAME _cleave LIBRARY_OUTPUT_DIRECTORY ${CLEAVE_PYTHON_DIR})
target_link_libraries(cleave_python PRIVATE cleave::cleave)
add_dependencies(cleave_python cleave_reader) # loadMesh runs assimp in it
configure_file(cleave/__init__.py ${CLEAVE_PYTHON_DIR}/__init__.py @ONLY)
configure_file(cleave/_cleave.pyi ${CLEAVE_PYTHON_DIR}/_cleave.pyi COPYONLY)
configure_file(cleave/py.typed ${CLEAVE_PYTHON_DIR}/py.typed COPYONLY)

set(CLEAVE_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING "Where the cleave package is installed (relative to the prefix)")
file(RELATIVE_PATH cleave_python_to_lib ${CMAKE_INSTALL_PREFIX}/${CLEAVE_PYTHON_INSTALL_DIR}/cleave ${CMAKE_INSTALL_FULL_LIBDIR})
set_target_properties(cleave_python PROPERTIES INSTALL_RPATH "$ORIGIN/${cleave_python_to_lib}")
install(TARGETS cleave_python LIBRARY DESTINATION ${CLEAVE_PYTHON_INSTALL_DIR}/cleave)
install(FILES ${CLEAVE_PYTHON_DIR}/__init__.py ${CLEAVE_PYTHON_DIR}/_cleave.pyi ${CLEAVE_PYTHON_DIR}/py.typed
        DESTINATION ${CLEAVE_PYTHON_INSTALL_DIR}/cleave)
# The Blender add-on rides with the module it needs: share/cleave/blender/cleave_fracture (zip it, or put
# the folder on Blender's add-on path).
install(DIRECTORY ${CMAKE_SOURCE_DIR}/src/blender/cleave_fracture DESTINATION ${CMAKE_INSTALL_DATADIR}/cleave/blender
        PATTERN "__pycache__" EXCLUDE)

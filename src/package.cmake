# A Debian package of the installed files: `cpack -G DEB` in the build folder writes
# cleave_VERSION_ARCH.deb, which `apt-get install ./cleave_*.deb` installs with its dependencies.
# tests/package/run.cmake checks its contents and Depends; .ci/deb-clean-root installs it in a clean
# Debian 12 root made with debootstrap, builds the examples against it and runs `cleave demo`.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME cleave)
set(CPACK_PACKAGE_VENDOR cleave)
set(CPACK_PACKAGE_CONTACT "cleave maintainers <cleave@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "brittle fracture of real triangle meshes")
set(CPACK_PACKAGE_DESCRIPTION
    "cleave shatters brittle objects given as triangle meshes: exact Voronoi fragments clipped from the mesh and
checked against an OpenVDB level set, a peridynamic bond network that decides which pieces separate, rigid
motion, OSMesa frames and animated glTF. This package holds the cleave command, the shared libraries, their
headers, a CMake package (find_package(cleave)) and a pkg-config file.")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
# The libraries' own dependencies come from dpkg-shlibdeps. OSMesa is opened at run time (render.cpp),
# so it is named by hand, and the public headers need Eigen's.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libosmesa6, libeigen3-dev (>= 3.4)")
# `cleave demo` and "cgal:" scenes read CGAL's corpus, "assimp:" scenes assimp's models; MP4s need ffmpeg.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libcgal-demo, assimp-testmodels, ffmpeg, python3, python3-numpy")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "gnuplot-nox, lammps, blender")
include(CPack)

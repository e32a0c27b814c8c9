# The system dependencies as Debian 12 ships them, found the way each needs
# (included by the main build and by fuzz/CMakeLists.txt).
# Debian ships only FindOpenVDB.cmake (docs/building.md, pitfall 2). APPEND: scikit-build-core
# already sets the variable. FindOpenVDB makes TBB::tbb itself (docs/building.md, pitfall 3).
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(Threads REQUIRED)
# CONFIG: without it the old FindOpenEXR.cmake on the module path wins (docs/building.md, pitfall 4).
find_package(OpenEXR 3 CONFIG REQUIRED)
find_package(OpenImageIO CONFIG REQUIRED)
# Debian's OpenImageIO target lists /usr/include/opencv4, which does not
# exist: CMake would fail at generate time (docs/building.md, pitfall 5).
get_target_property(_oiio_inc OpenImageIO::OpenImageIO INTERFACE_INCLUDE_DIRECTORIES)
if(_oiio_inc)
  list(FILTER _oiio_inc EXCLUDE REGEX "opencv")
  set_target_properties(OpenImageIO::OpenImageIO PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_oiio_inc}")
endif()
# blosc and zlib directly, for the corrected OpenVDB chunk readers
# (src/cumulo/io/openvdb_fixes.cpp); OpenVDB links both itself.
find_path(BLOSC_INCLUDE_DIR blosc.h REQUIRED)
find_library(BLOSC_LIBRARY blosc REQUIRED)
find_package(ZLIB REQUIRED)

# Coverage-guided fuzz targets (libFuzzer) for the inputs cumulo parses in
# its own C++ code: meshes (OBJ, PLY, OFF), PLY points files, VDB files,
# deep EXRs as the compositing verbs read them, and gobo images. A project
# of its own (not an option of the main build) because every object here is compiled by clang
# with -fsanitize=fuzzer-no-link,address,undefined: the main build stays GCC.
# `make fuzz` (scripts/fuzz.sh) configures, builds and runs it.
cmake_minimum_required(VERSION 3.18)
project(cumulo_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "the fuzz targets need clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-19")
endif()
set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/..)

include(${ROOT}/cmake/CumuloDependencies.cmake)

# -O1 -g: what libFuzzer's documentation recommends (fast enough, useful
# stacks). UBSan findings abort (no-recover) so that they count as crashes.
add_compile_options(-O1 -g -fno-omit-frame-pointer)
# Debian 12's Boost (via OpenVDB's Math.h) casts -1 to an enum, which clang
# 16+ rejects by default in constant expressions; clang 19 still accepts it
# as a warning.
add_compile_options(-Wno-error=enum-constexpr-conversion -Wno-enum-constexpr-conversion)
set(FLAGS_ubsan -fsanitize=undefined -fno-sanitize-recover=undefined)
set(FLAGS_asan -fsanitize=address ${FLAGS_ubsan})

# The parsers' sources with ASan + UBSan (every target but fuzz_vdb), and
# the VDB reader's with UBSan alone (fuzz_vdb). OpenVDB's stream readers allocate what a
# block of the file claims (io::bloscFromStream): an impossible size throws
# std::bad_alloc, which read_vdb turns into an IoError naming the file
# (tests/python/test_fuzz_regressions.py), but ASan's operator new aborts on
# it instead of throwing, so under ASan every such input would be a "crash"
# in OpenVDB, and the target would find nothing else. libFuzzer's RSS limit
# still catches memory that is really used.
set(SOURCES_asan
  ${ROOT}/src/cumulo/error.cpp
  ${ROOT}/src/cumulo/memory.cpp
  ${ROOT}/src/cumulo/model/mesh_io.cpp
  ${ROOT}/src/cumulo/io/atomic_file.cpp
  ${ROOT}/src/cumulo/io/vdb_file.cpp
  ${ROOT}/src/cumulo/io/exr_attributes.cpp
  ${ROOT}/src/cumulo/io/image.cpp
  ${ROOT}/src/cumulo/io/image_io.cpp
  ${ROOT}/src/cumulo/io/deep_exr.cpp
  ${ROOT}/src/cumulo/io/color.cpp
  ${ROOT}/src/cumulo/comp/detail.cpp
  ${ROOT}/src/cumulo/comp/tidy.cpp
  ${ROOT}/src/cumulo/comp/flatten.cpp
  ${ROOT}/src/cumulo/comp/merge.cpp
  ${ROOT}/src/cumulo/comp/depth.cpp
  ${ROOT}/src/cumulo/comp/regrade.cpp
  ${ROOT}/src/cumulo/comp/files.cpp
)
set(SOURCES_ubsan
  ${ROOT}/src/cumulo/error.cpp
  ${ROOT}/src/cumulo/memory.cpp
  ${ROOT}/src/cumulo/io/atomic_file.cpp
  ${ROOT}/src/cumulo/io/vdb_file.cpp
)
foreach(kind asan ubsan)
  add_library(cumulo_fuzz_${kind} STATIC ${SOURCES_${kind}})
  target_compile_options(cumulo_fuzz_${kind} PRIVATE -fsanitize=fuzzer-no-link ${FLAGS_${kind}})
  target_include_directories(cumulo_fuzz_${kind} PUBLIC ${ROOT}/include ${ROOT}/src)
  target_link_libraries(cumulo_fuzz_${kind} PUBLIC OpenVDB::openvdb OpenEXR::OpenEXR OpenImageIO::OpenImageIO
                        Threads::Threads)
endforeach()

# One binary per input kind (each its own corpus in fuzz/corpus/<name>).
function(cumulo_fuzz_target name kind src)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer ${FLAGS_${kind}})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer ${FLAGS_${kind}})
  target_link_libraries(${name} PRIVATE cumulo_fuzz_${kind})
  target_compile_definitions(${name} PRIVATE ${ARGN})
endfunction()
cumulo_fuzz_target(fuzz_obj asan cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".obj")
cumulo_fuzz_target(fuzz_ply asan cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".ply")
cumulo_fuzz_target(fuzz_off asan cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".off")
cumulo_fuzz_target(fuzz_points_ply asan cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".ply" CUMULO_FUZZ_POINTS=1)
cumulo_fuzz_target(fuzz_deep_exr asan cpp/fuzz_deep_exr.cpp)
set(OCIO_CONFIG CUMULO_OCIO_CONFIG="${ROOT}/python/cumulo/ocio/config.ocio")
cumulo_fuzz_target(fuzz_gobo_png asan cpp/fuzz_gobo.cpp CUMULO_FUZZ_EXT=".png" ${OCIO_CONFIG})
cumulo_fuzz_target(fuzz_gobo_exr asan cpp/fuzz_gobo.cpp CUMULO_FUZZ_EXT=".exr" ${OCIO_CONFIG})
cumulo_fuzz_target(fuzz_vdb ubsan cpp/fuzz_vdb.cpp)

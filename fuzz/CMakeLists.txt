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
set(SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined
               -fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/ubsan_ignore.txt)

# The parsers' sources, compiled with ASan + UBSan for every target.
add_library(cumulo_fuzz STATIC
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
target_compile_options(cumulo_fuzz PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_include_directories(cumulo_fuzz PUBLIC ${ROOT}/include ${ROOT}/src)
target_link_libraries(cumulo_fuzz PUBLIC OpenVDB::openvdb OpenEXR::OpenEXR OpenImageIO::OpenImageIO
                      Threads::Threads)

# The corrected OpenVDB chunk readers, as in the main build: an object in
# every target (libopenvdb calls them; no archive member would be linked).
add_library(cumulo_fuzz_openvdb_fixes OBJECT ${ROOT}/src/cumulo/io/openvdb_fixes.cpp)
target_compile_options(cumulo_fuzz_openvdb_fixes PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_libraries(cumulo_fuzz_openvdb_fixes PRIVATE OpenVDB::openvdb)
target_include_directories(cumulo_fuzz_openvdb_fixes PRIVATE ${BLOSC_INCLUDE_DIR})
target_sources(cumulo_fuzz INTERFACE $<TARGET_OBJECTS:cumulo_fuzz_openvdb_fixes>)
target_link_libraries(cumulo_fuzz PUBLIC ${BLOSC_LIBRARY} ZLIB::ZLIB)

# One binary per input kind (each its own corpus in fuzz/corpus/<name>).
function(cumulo_fuzz_target name src)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer ${SANITIZERS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer ${SANITIZERS})
  target_link_libraries(${name} PRIVATE cumulo_fuzz)
  target_compile_definitions(${name} PRIVATE ${ARGN})
endfunction()
cumulo_fuzz_target(fuzz_obj cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".obj")
cumulo_fuzz_target(fuzz_ply cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".ply")
cumulo_fuzz_target(fuzz_off cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".off")
cumulo_fuzz_target(fuzz_points_ply cpp/fuzz_mesh.cpp CUMULO_FUZZ_EXT=".ply" CUMULO_FUZZ_POINTS=1)
cumulo_fuzz_target(fuzz_deep_exr cpp/fuzz_deep_exr.cpp)
set(OCIO_CONFIG CUMULO_OCIO_CONFIG="${ROOT}/python/cumulo/ocio/config.ocio")
cumulo_fuzz_target(fuzz_gobo_png cpp/fuzz_gobo.cpp CUMULO_FUZZ_EXT=".png" ${OCIO_CONFIG})
cumulo_fuzz_target(fuzz_gobo_exr cpp/fuzz_gobo.cpp CUMULO_FUZZ_EXT=".exr" ${OCIO_CONFIG})
# fuzz_vdb: ASan too, with a standard (throwing) operator new in place of
# ASan's aborting one (cpp/throwing_new.cpp): it links ASan's shared runtime
# so that the executable's operator new interposes on it for libopenvdb.so.
cumulo_fuzz_target(fuzz_vdb cpp/fuzz_vdb.cpp)
target_sources(fuzz_vdb PRIVATE cpp/throwing_new.cpp)
execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libclang_rt.asan-x86_64.so
                OUTPUT_VARIABLE ASAN_RUNTIME OUTPUT_STRIP_TRAILING_WHITESPACE)
get_filename_component(ASAN_RUNTIME_DIR ${ASAN_RUNTIME} DIRECTORY)
target_link_options(fuzz_vdb PRIVATE -shared-libasan -Wl,-rpath,${ASAN_RUNTIME_DIR})

# Unit tests (tests/cpp: all of them, ctest's suite) built from the same
# ASan + UBSan objects as the fuzz targets, with the sources they need: the
# parsers' own (images, meshes, VDB files), the deep compositing verbs, the
# camera and its EXR attributes, the noise, the phase tables, the kernels,
# the march, the renderer and its multiple scattering, the modelling. `make
# fuzz` runs them before it fuzzes, so that CI runs them under the
# sanitizers on every change (~4 min of build, ~2 min of tests here).
# pytest under the sanitizers is `make test-asan` (a GCC build of the
# modules, too long for CI beside the rest).
find_package(GTest REQUIRED)
add_executable(cumulo_asan_tests
  ${ROOT}/tests/cpp/test_image.cpp
  ${ROOT}/tests/cpp/test_mesh_io.cpp
  ${ROOT}/tests/cpp/test_vdb_file.cpp
  ${ROOT}/tests/cpp/test_compositing.cpp
  ${ROOT}/tests/cpp/test_camera_exr.cpp
  ${ROOT}/tests/cpp/test_camera.cpp
  ${ROOT}/tests/cpp/test_noise.cpp
  ${ROOT}/tests/cpp/test_phase.cpp
  ${ROOT}/tests/cpp/test_render_kernels.cpp
  ${ROOT}/tests/cpp/test_march.cpp
  ${ROOT}/tests/cpp/test_multiple_scattering.cpp
  ${ROOT}/tests/cpp/test_grid_hash.cpp
  ${ROOT}/tests/cpp/test_memory.cpp
  ${ROOT}/tests/cpp/test_level_set.cpp
  ${ROOT}/tests/cpp/test_displace.cpp
  ${ROOT}/tests/cpp/test_advect.cpp
  ${ROOT}/tests/cpp/test_evolve.cpp
  ${ROOT}/tests/cpp/test_model.cpp
  ${ROOT}/src/cumulo/model/advect.cpp
  ${ROOT}/src/cumulo/model/displace.cpp
  ${ROOT}/src/cumulo/model/evolve.cpp
  ${ROOT}/src/cumulo/render/renderer.cpp
  ${ROOT}/src/cumulo/render/multiple_scattering.cpp
  ${ROOT}/src/cumulo/grid_hash.cpp
  ${ROOT}/src/cumulo/model/mesh.cpp
  ${ROOT}/src/cumulo/model/level_set.cpp
  ${ROOT}/src/cumulo/model/fast_sweep.cpp
  ${ROOT}/src/cumulo/model/primitives.cpp
  ${ROOT}/src/cumulo/noise/perlin.cpp
  ${ROOT}/src/cumulo/render/phase_function.cpp
  ${ROOT}/src/cumulo/render/camera.cpp
  ${ROOT}/src/cumulo/render/camera_exr.cpp
  ${ROOT}/src/cumulo/render/bricks.cpp
  ${ROOT}/src/cumulo/light/frustum.cpp
  ${ROOT}/src/cumulo/light/dsm.cpp
  ${ROOT}/src/cumulo/render/volume.cpp
)
target_compile_options(cumulo_asan_tests PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_options(cumulo_asan_tests PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_libraries(cumulo_asan_tests PRIVATE cumulo_fuzz GTest::gtest GTest::gtest_main)
target_compile_definitions(cumulo_asan_tests PRIVATE CUMULO_SHARED_DATA="${ROOT}/../shared/data" ${OCIO_CONFIG})

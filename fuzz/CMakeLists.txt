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

# Position-independent code: the same objects make the Python modules too
# (CUMULO_FUZZ_PYTHON, below). Costs nothing measurable on x86-64.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# The core's sources, compiled with ASan + UBSan once for every target, the
# unit tests and the modules. The same two libraries as the main build:
# cumulo_fuzz_core (the main build's cumulo_core, no OpenImageIO) and
# cumulo_fuzz (cumulo_imageio: image files and the compositing verbs). A
# fuzz target links only the archive members it calls.
add_library(cumulo_fuzz_core STATIC
  ${ROOT}/src/cumulo/error.cpp
  ${ROOT}/src/cumulo/memory.cpp
  ${ROOT}/src/cumulo/grid_hash.cpp
  ${ROOT}/src/cumulo/io/atomic_file.cpp
  ${ROOT}/src/cumulo/io/vdb_file.cpp
  ${ROOT}/src/cumulo/io/image.cpp
  ${ROOT}/src/cumulo/io/deep_exr.cpp
  ${ROOT}/src/cumulo/io/exr_attributes.cpp
  ${ROOT}/src/cumulo/model/primitives.cpp
  ${ROOT}/src/cumulo/model/level_set.cpp
  ${ROOT}/src/cumulo/model/fast_sweep.cpp
  ${ROOT}/src/cumulo/model/mesh.cpp
  ${ROOT}/src/cumulo/model/mesh_io.cpp
  ${ROOT}/src/cumulo/model/displace.cpp
  ${ROOT}/src/cumulo/model/advect.cpp
  ${ROOT}/src/cumulo/model/evolve.cpp
  ${ROOT}/src/cumulo/noise/perlin.cpp
  ${ROOT}/src/cumulo/light/frustum.cpp
  ${ROOT}/src/cumulo/light/dsm.cpp
  ${ROOT}/src/cumulo/render/camera.cpp
  ${ROOT}/src/cumulo/render/camera_exr.cpp
  ${ROOT}/src/cumulo/render/bricks.cpp
  ${ROOT}/src/cumulo/render/volume.cpp
  ${ROOT}/src/cumulo/render/multiple_scattering.cpp
  ${ROOT}/src/cumulo/render/phase_function.cpp
  ${ROOT}/src/cumulo/render/renderer.cpp
)
target_compile_options(cumulo_fuzz_core PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_include_directories(cumulo_fuzz_core PUBLIC ${ROOT}/include ${ROOT}/src)
target_link_libraries(cumulo_fuzz_core PUBLIC OpenVDB::openvdb OpenEXR::OpenEXR Threads::Threads)

add_library(cumulo_fuzz STATIC
  ${ROOT}/src/cumulo/io/image_io.cpp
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
target_link_libraries(cumulo_fuzz PUBLIC cumulo_fuzz_core OpenImageIO::OpenImageIO)

# The corrected OpenVDB chunk readers, as in the main build: an object in
# every target (libopenvdb calls them; no archive member would be linked).
add_library(cumulo_fuzz_openvdb_fixes OBJECT ${ROOT}/src/cumulo/io/openvdb_fixes.cpp)
target_compile_options(cumulo_fuzz_openvdb_fixes PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_libraries(cumulo_fuzz_openvdb_fixes PRIVATE OpenVDB::openvdb)
target_include_directories(cumulo_fuzz_openvdb_fixes PRIVATE ${BLOSC_INCLUDE_DIR})
target_sources(cumulo_fuzz_core INTERFACE $<TARGET_OBJECTS:cumulo_fuzz_openvdb_fixes>)
target_link_libraries(cumulo_fuzz_core PUBLIC ${BLOSC_LIBRARY} ZLIB::ZLIB)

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

# Unit tests (tests/cpp: all of them, ctest's suite, as the main build
# globs them) built from the same ASan + UBSan objects as the fuzz targets.
# `make test-asan` (scripts/test-asan.sh) runs them with the leak check, CI
# on every change (~4 min of build, ~2 min of tests here).
find_package(GTest REQUIRED)
file(GLOB CUMULO_CPP_TESTS CONFIGURE_DEPENDS ${ROOT}/tests/cpp/*.cpp)
add_executable(cumulo_asan_tests ${CUMULO_CPP_TESTS})
target_compile_options(cumulo_asan_tests PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_options(cumulo_asan_tests PRIVATE -fsanitize=fuzzer-no-link ${SANITIZERS})
target_link_libraries(cumulo_asan_tests PRIVATE cumulo_fuzz GTest::gtest GTest::gtest_main)
target_compile_definitions(cumulo_asan_tests PRIVATE CUMULO_SHARED_DATA="${ROOT}/../shared/data" ${OCIO_CONFIG})

# The Python modules, cumulo._core and cumulo._imageio, from the same
# objects (-DCUMULO_FUZZ_PYTHON=ON -DPython_EXECUTABLE=.venv/bin/python):
# scripts/test-asan.sh runs pytest against them with clang's ASan runtime
# preloaded into the interpreter, which is not built with it. Linked as the
# main build links them (CMakeLists.txt: NB_STATIC, one exported symbol per
# module and the OpenVDB fixes). The runtime is left out of the modules
# (clang links none into a shared library): the preloaded one serves them.
option(CUMULO_FUZZ_PYTHON "Build the Python modules with ASan + UBSan too" OFF)
if(CUMULO_FUZZ_PYTHON)
  find_package(Python 3.8 COMPONENTS Interpreter Development.Module REQUIRED)
  execute_process(COMMAND ${Python_EXECUTABLE} -m nanobind --cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  find_package(nanobind CONFIG REQUIRED)
  set(BINDINGS ${ROOT}/bindings/python)
  nanobind_add_module(_core NB_STATIC NOMINSIZE NOSTRIP
    ${BINDINGS}/module.cpp ${BINDINGS}/bind_io.cpp ${BINDINGS}/bind_model.cpp ${BINDINGS}/bind_render.cpp)
  target_link_libraries(_core PRIVATE cumulo_fuzz_core)
  target_link_options(_core PRIVATE -Wl,--version-script=${BINDINGS}/exports.map)
  nanobind_add_module(_imageio NB_STATIC NOMINSIZE NOSTRIP
    ${BINDINGS}/imageio_module.cpp ${BINDINGS}/bind_image_io.cpp ${BINDINGS}/bind_comp.cpp)
  target_link_libraries(_imageio PRIVATE cumulo_fuzz)
  target_link_options(_imageio PRIVATE -Wl,--as-needed -Wl,--version-script=${BINDINGS}/imageio_exports.map)
  foreach(module _core _imageio)
    target_compile_options(${module} PRIVATE ${SANITIZERS})
    target_link_options(${module} PRIVATE -fsanitize=address,undefined -shared-libasan)
  endforeach()
endif()

cmake_minimum_required(VERSION 3.18)
project(cumulo VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(CUMULO_BUILD_TESTS "Build the GoogleTest binary" OFF)
option(CUMULO_BUILD_PYTHON "Build the nanobind module cumulo._core" ON)
# The instruction set the core is built for. The default, x86-64-v3 (AVX2,
# FMA, BMI2: Intel Haswell and AMD Zen onwards), runs on every machine of a
# farm built since ~2015; "native" tunes for the build machine and may die
# with SIGILL on an older farm node; "" adds no flag (the compiler's
# default, x86-64: SSE2 only). docs/building.md has what each costs.
set(CUMULO_ARCH "x86-64-v3" CACHE STRING "-march= for the core: x86-64-v3 (default), x86-64-v2, native, or empty")

include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/CumuloDependencies.cmake)

# ASan + UBSan on everything this tree compiles (core, modules, tests), with
# GCC. `make test-asan` uses clang's build of the fuzz tree instead
# (fuzz/CMakeLists.txt: the fuzz targets' objects, and clang's UBSan checks
# more, alignment and null-pointer offsets); this option is for a GCC-built
# sanitized tree (docs/building.md). -O1 (what ASan's documentation
# recommends; -O3 with both sanitizers compiles the OpenVDB-heavy sources
# several times slower), frame pointers and line tables, so reports have
# stacks; UBSan findings are fatal.
option(CUMULO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(CUMULO_SANITIZE)
  add_compile_options(-O1 -fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- the C++ core -----------------------------------------------------------
add_library(cumulo_core STATIC
  src/cumulo/error.cpp
  src/cumulo/memory.cpp
  src/cumulo/grid_hash.cpp
  src/cumulo/io/atomic_file.cpp
  src/cumulo/io/vdb_file.cpp
  src/cumulo/io/image.cpp
  src/cumulo/io/deep_exr.cpp
  src/cumulo/io/exr_attributes.cpp
  src/cumulo/model/primitives.cpp
  src/cumulo/model/level_set.cpp
  src/cumulo/model/fast_sweep.cpp
  src/cumulo/model/mesh.cpp
  src/cumulo/model/mesh_io.cpp
  src/cumulo/model/displace.cpp
  src/cumulo/model/advect.cpp
  src/cumulo/model/evolve.cpp
  src/cumulo/noise/perlin.cpp
  src/cumulo/light/frustum.cpp
  src/cumulo/light/dsm.cpp
  src/cumulo/render/camera.cpp
  src/cumulo/render/camera_exr.cpp
  src/cumulo/render/bricks.cpp
  src/cumulo/render/volume.cpp
  src/cumulo/render/multiple_scattering.cpp
  src/cumulo/render/phase_function.cpp
  src/cumulo/render/renderer.cpp
)
target_include_directories(cumulo_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cumulo_core PUBLIC OpenVDB::openvdb OpenEXR::OpenEXR Threads::Threads)
target_compile_options(cumulo_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
if(CUMULO_ARCH AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  # -march changes float rounding (vector widths), so never compare bit-exact
  # values across builds of different CUMULO_ARCH. -ffp-contract=off: GCC's
  # default (fast) fuses a*b+c into an FMA wherever it likes, and with it the
  # advection's points came out 1-3 ulp apart in 2-5 of 30 two-thread runs
  # (the same inputs and ranges; test_build_is_deterministic_across_thread_counts
  # caught it in CI); with it off, 0 of 130, and the demo render and model
  # take the same time (BENCHMARKS.md). Results are bit-identical across
  # thread counts within one build.
  target_compile_options(cumulo_core PUBLIC -march=${CUMULO_ARCH} -ffp-contract=off)
endif()

# Corrected definitions of OpenVDB 10's chunk readers, which write past their
# buffer on a corrupt file (src/cumulo/io/openvdb_fixes.cpp). Nothing in
# cumulo calls them by name, libopenvdb does (through its PLT), so an archive
# member would never be linked: the object goes into every binary that links
# the core, and the modules export its two symbols (bindings/python/*.map).
add_library(cumulo_openvdb_fixes OBJECT src/cumulo/io/openvdb_fixes.cpp)
target_link_libraries(cumulo_openvdb_fixes PRIVATE OpenVDB::openvdb)
target_include_directories(cumulo_openvdb_fixes PRIVATE ${BLOSC_INCLUDE_DIR})
target_sources(cumulo_core INTERFACE $<TARGET_OBJECTS:cumulo_openvdb_fixes>)
target_link_libraries(cumulo_core PUBLIC ${BLOSC_LIBRARY} ZLIB::ZLIB)

# ---- what needs OpenImageIO -------------------------------------------------
# Apart from the core: OIIO brings ~260 shared libraries (0.2 s to load), and
# a render that writes only EXRs (OpenEXR, in the core) never needs them.
add_library(cumulo_imageio STATIC
  src/cumulo/io/image_io.cpp
  src/cumulo/io/color.cpp
  src/cumulo/comp/detail.cpp
  src/cumulo/comp/tidy.cpp
  src/cumulo/comp/flatten.cpp
  src/cumulo/comp/merge.cpp
  src/cumulo/comp/depth.cpp
  src/cumulo/comp/regrade.cpp
  src/cumulo/comp/files.cpp
)
target_link_libraries(cumulo_imageio PUBLIC cumulo_core OpenImageIO::OpenImageIO)
target_compile_options(cumulo_imageio PRIVATE -Wall -Wextra -Wno-unused-parameter)

# ---- Python module ----------------------------------------------------------
if(CUMULO_BUILD_PYTHON)
  find_package(Python 3.8 COMPONENTS Interpreter Development.Module REQUIRED)
  if(NOT SKBUILD)
    execute_process(COMMAND ${Python_EXECUTABLE} -m nanobind --cmake_dir
                    OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
  endif()
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_core NB_STATIC
    bindings/python/module.cpp
    bindings/python/bind_io.cpp
    bindings/python/bind_model.cpp
    bindings/python/bind_render.cpp
  )
  target_link_libraries(_core PRIVATE cumulo_core)
  # Export only the init symbol, or libopenvdb binds to the module's copies of
  # std:: template instances and crashes in openvdb::initialize() (docs/building.md, pitfall 1).
  target_link_options(_core PRIVATE
    -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/bindings/python/exports.map)
  # cumulo._imageio: image files and compositing; imported on first use.
  nanobind_add_module(_imageio NB_STATIC
    bindings/python/imageio_module.cpp
    bindings/python/bind_image_io.cpp
    bindings/python/bind_comp.cpp
  )
  target_link_libraries(_imageio PRIVATE cumulo_imageio)
  target_link_options(_imageio PRIVATE -Wl,--as-needed
    -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/bindings/python/imageio_exports.map)
  install(TARGETS _core _imageio LIBRARY DESTINATION cumulo)
endif()

# ---- tests ------------------------------------------------------------------
if(CUMULO_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  file(GLOB CUMULO_CPP_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/*.cpp)
  add_executable(cumulo_tests ${CUMULO_CPP_TESTS})
  target_link_libraries(cumulo_tests PRIVATE cumulo_imageio GTest::gtest GTest::gtest_main)
  target_compile_definitions(cumulo_tests PRIVATE
    CUMULO_SHARED_DATA="${CMAKE_CURRENT_SOURCE_DIR}/../shared/data"
    CUMULO_OCIO_CONFIG="${CMAKE_CURRENT_SOURCE_DIR}/python/cumulo/ocio/config.ocio")
  include(GoogleTest)
  gtest_discover_tests(cumulo_tests DISCOVERY_TIMEOUT 60)
endif()

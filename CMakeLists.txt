# Yafrid: a distributed render grid. Top-level build.
cmake_minimum_required(VERSION 3.25)
project(yafrid VERSION 0.3.1 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# -ffp-contract=off: no fused multiply-add contraction, so a pixel's arithmetic is the same
# whichever code path (tile or full frame) computes it. -fno-math-errno lets sqrt inline (it is
# exact in IEEE arithmetic, so pixels do not change).
add_compile_options(-Wall -Wextra -ffp-contract=off -fno-math-errno)
# CI builds treat warnings as errors.
option(YAFRID_WERROR "Treat compiler warnings as errors" OFF)
if(YAFRID_WERROR)
    add_compile_options(-Werror)
endif()
# Sanitizer builds (each in a build folder of its own): "address" (AddressSanitizer with
# UndefinedBehaviorSanitizer) or "thread" (ThreadSanitizer).
set(YAFRID_SANITIZE "" CACHE STRING "Sanitizers: address (ASan + UBSan), thread (TSan) or empty")
if(YAFRID_SANITIZE STREQUAL "address")
    # Without UBSan's vptr check: it tests that an object's memory is readable by writing it to a
    # pipe, and a process out of descriptors (a server at its limit, which grid_faults_test
    # makes) cannot open one, so the check reports a valid object as having an invalid vptr.
    add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr
                        -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
    add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
    # GCC's flow analysis under ASan reports Boost.Beast's optionals as maybe-uninitialized
    # (false positives in the library's headers, not in our code).
    add_compile_options(-Wno-maybe-uninitialized)
elseif(YAFRID_SANITIZE STREQUAL "thread")
    add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
    add_link_options(-fsanitize=thread)
    # Boost.Asio orders handler memory with std::atomic_thread_fence, which TSan does not model;
    # without the fences the io_context's queue is ordered by its mutex, which TSan sees.
    add_compile_definitions(BOOST_ASIO_DISABLE_FENCED_BLOCK)
elseif(YAFRID_SANITIZE STREQUAL "fuzzer")
    # libFuzzer targets (tests/fuzz, scripts/fuzz.sh): clang, with ASan and UBSan.
    if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
        message(FATAL_ERROR "YAFRID_SANITIZE=fuzzer needs clang (CXX=clang++)")
    endif()
    add_compile_options(-fsanitize=fuzzer-no-link,address,undefined
                        -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
    add_link_options(-fsanitize=address,undefined)
elseif(NOT YAFRID_SANITIZE STREQUAL "")
    message(FATAL_ERROR "YAFRID_SANITIZE must be address, thread, fuzzer or empty")
endif()

find_package(Threads REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(draco REQUIRED)  # KHR_draco_mesh_compression (Debian's libdraco-dev)
find_package(meshoptimizer REQUIRED)  # EXT_meshopt_compression (libmeshoptimizer-dev)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)
find_library(FUZZYLITE_LIBRARY NAMES fuzzylite REQUIRED)
find_package(SQLite3 REQUIRED)
pkg_check_modules(PQ REQUIRED IMPORTED_TARGET libpq)  # PostgreSQL's client (libpq-dev)
find_package(CURL REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(prometheus-cpp REQUIRED)  # GET /metrics (prometheus-cpp-dev: its core library)

# One library per folder; arrows only point down the list in shared/ARCHITECTURE.md.
function(yafrid_library name)
    file(GLOB_RECURSE _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${name}/*.cpp)
    add_library(yafrid_${name} STATIC ${_srcs})
    target_include_directories(yafrid_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
    target_link_libraries(yafrid_${name} ${ARGN})
endfunction()

yafrid_library(util PUBLIC fmt::fmt spdlog::spdlog Threads::Threads PRIVATE PkgConfig::SODIUM OpenSSL::Crypto)
yafrid_library(core PUBLIC yafrid_util PRIVATE OpenEXR::OpenEXR PNG::PNG)
# Draco's codec in a shared library of its own, its dependencies' symbols kept local: libdraco
# carries a private copy of tinygltf whose symbols would replace those of Debian's tinygltf (the
# importer's) in one link, and the importer would crash on its first file.
add_library(yafrid_draco SHARED src/draco_codec/codec.cpp)
target_include_directories(yafrid_draco PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(yafrid_draco PRIVATE draco::draco_static)
target_link_options(yafrid_draco PRIVATE -Wl,--exclude-libs,ALL)
set_target_properties(yafrid_draco PROPERTIES CXX_VISIBILITY_PRESET hidden
                                              VISIBILITY_INLINES_HIDDEN ON)
yafrid_library(scene PUBLIC yafrid_core PRIVATE TinyGLTF::TinyGLTF PkgConfig::STB nlohmann_json::nlohmann_json yafrid_draco meshoptimizer::meshoptimizer)
yafrid_library(render PUBLIC yafrid_scene PRIVATE embree TBB::tbb)
# MAgArRO's Analyst and expert knowledge: importance maps, partitioning, fuzzy rules.
yafrid_library(optimize PUBLIC yafrid_core PRIVATE ${FUZZYLITE_LIBRARY})
# The shipped rule bases travel with the programs: BUILD/share/yafrid/rules in the build tree,
# PREFIX/share/yafrid/rules when installed (FuzzyTuner::default_rules_path finds either).
file(GLOB _rule_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rules/*.fll)
foreach(_rules ${_rule_files})
    get_filename_component(_name ${_rules} NAME)
    configure_file(${_rules} ${CMAKE_BINARY_DIR}/share/yafrid/rules/${_name} COPYONLY)
endforeach()
install(FILES ${_rule_files} DESTINATION share/yafrid/rules)
# The web interface (plain files, no build step) travels the same way: share/yafrid/web.
file(GLOB _web_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/*)
foreach(_web ${_web_files})
    get_filename_component(_name ${_web} NAME)
    configure_file(${_web} ${CMAKE_BINARY_DIR}/share/yafrid/web/${_name} COPYONLY)
endforeach()
install(FILES ${_web_files} DESTINATION share/yafrid/web)
# The grid: wire types and the HTTP client (providers and CLI), the server (never links render),
# the provider agent (never links server).
yafrid_library(grid PUBLIC yafrid_core nlohmann_json::nlohmann_json PRIVATE CURL::libcurl)
# The HTTP server (Boost.Beast) and the web folder's files: the server's API and the provider's
# own page (`yafrid provider --ui`) both stand on it.
yafrid_library(net PUBLIC yafrid_util PRIVATE Boost::headers OpenSSL::SSL)
yafrid_library(server PUBLIC yafrid_grid yafrid_net yafrid_scene yafrid_optimize prometheus-cpp::core PRIVATE SQLite::SQLite3 PkgConfig::PQ Boost::headers OpenSSL::SSL)
yafrid_library(provider PUBLIC yafrid_grid yafrid_net yafrid_render yafrid_optimize)
target_compile_definitions(yafrid_provider PRIVATE YAFRID_VERSION_STRING="${PROJECT_VERSION}")
# `yafrid simulate`: discrete events on the server's real scheduler (never links render).
yafrid_library(sim PUBLIC yafrid_server)

add_executable(yafrid src/cli/main.cpp)
file(GLOB _cli_srcs CONFIGURE_DEPENDS src/cli/*.cpp)
target_sources(yafrid PRIVATE ${_cli_srcs})
target_link_libraries(yafrid PRIVATE yafrid_render yafrid_server yafrid_provider yafrid_optimize
                                     yafrid_sim CLI11::CLI11)
# The Draco codec library goes beside the binary's lib folder, which the installed binary's
# RUNPATH names relative to itself (the prefix can move).
include(GNUInstallDirs)
set_target_properties(yafrid PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
install(TARGETS yafrid RUNTIME DESTINATION bin)
install(TARGETS yafrid_draco LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# Example scenes are generated by the project itself (no downloaded assets).
add_executable(yafrid-make-examples tools/make_examples.cpp)
target_link_libraries(yafrid-make-examples PRIVATE yafrid_core nlohmann_json::nlohmann_json)
set(YAFRID_EXAMPLES_DIR ${CMAKE_BINARY_DIR}/examples)
add_custom_command(
    OUTPUT ${YAFRID_EXAMPLES_DIR}/cornell-box/cornell-box.gltf ${YAFRID_EXAMPLES_DIR}/mirror-glass/mirror-glass.glb
    COMMAND yafrid-make-examples ${YAFRID_EXAMPLES_DIR}
    DEPENDS yafrid-make-examples
    COMMENT "Generating example scenes")
add_custom_target(examples ALL DEPENDS ${YAFRID_EXAMPLES_DIR}/cornell-box/cornell-box.gltf)

# The libFuzzer targets, in a fuzzer build only (scripts/fuzz.sh builds and runs them).
if(YAFRID_SANITIZE STREQUAL "fuzzer")
    set(_fuzz ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz)
    foreach(format gltf obj ply)
        add_executable(fuzz_${format} ${_fuzz}/fuzz_scene.cpp)
        target_compile_definitions(fuzz_${format} PRIVATE FUZZ_FORMAT=${format})
        target_link_libraries(fuzz_${format} PRIVATE yafrid_scene)
    endforeach()
    add_executable(fuzz_texture ${_fuzz}/fuzz_texture.cpp)
    target_link_libraries(fuzz_texture PRIVATE yafrid_scene yafrid_grid PkgConfig::STB)
    add_executable(fuzz_http ${_fuzz}/fuzz_http.cpp)
    target_link_libraries(fuzz_http PRIVATE yafrid_server Boost::headers)
    add_executable(fuzz_requests ${_fuzz}/fuzz_requests.cpp)
    target_link_libraries(fuzz_requests PRIVATE yafrid_server)
    add_executable(fuzz_results ${_fuzz}/fuzz_results.cpp)
    target_link_libraries(fuzz_results PRIVATE yafrid_server)
    set(YAFRID_FUZZ_TARGETS fuzz_gltf fuzz_obj fuzz_ply fuzz_texture fuzz_http fuzz_requests
                            fuzz_results)
    foreach(t ${YAFRID_FUZZ_TARGETS})
        target_link_options(${t} PRIVATE -fsanitize=fuzzer)
    endforeach()
    add_custom_target(fuzz_targets DEPENDS ${YAFRID_FUZZ_TARGETS})
endif()

option(YAFRID_BUILD_TESTS "Build the tests" ON)
if(YAFRID_BUILD_TESTS)
    enable_testing()
    find_package(GTest REQUIRED)
    include(GoogleTest)
    # The test folders to build (a ThreadSanitizer build leaves out the renderer's, whose threads
    # are oneTBB's and Embree's, libraries TSan cannot see into).
    set(YAFRID_TEST_FOLDERS "util;core;scene;render;optimize;grid;net;server;provider;sim"
        CACHE STRING "Test folders to build")
    foreach(folder ${YAFRID_TEST_FOLDERS})
        file(GLOB _tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/${folder}/*_test.cpp)
        # Tests that compare measured CPU times run alone (RUN_SERIAL): a test beside them on
        # the other core moves their timings (the importance map's Spearman fell to 0.788 once).
        set(_timed ${_tests})
        list(FILTER _timed INCLUDE REGEX "/importance_test\\.cpp$")
        list(FILTER _tests EXCLUDE REGEX "/importance_test\\.cpp$")
        if(_timed)
            add_executable(${folder}_timed_test ${_timed})
            target_link_libraries(${folder}_timed_test PRIVATE yafrid_${folder} GTest::gtest
                                                              GTest::gtest_main)
            target_compile_definitions(${folder}_timed_test PRIVATE
                YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
            add_dependencies(${folder}_timed_test examples)
            gtest_discover_tests(${folder}_timed_test DISCOVERY_TIMEOUT 60
                                 PROPERTIES LABELS ${folder} RUN_SERIAL TRUE)
        endif()
        if(_tests)
            add_executable(${folder}_test ${_tests})
            target_link_libraries(${folder}_test PRIVATE yafrid_${folder} GTest::gtest GTest::gtest_main)
            target_compile_definitions(${folder}_test PRIVATE
                YAFRID_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/tests/data"
                YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}"
                YAFRID_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
            # The PostgreSQL instances of a suite run in one process, on one server of its own
            # (tests/server/test_postgres.h): a server per test would cost seconds each.
            gtest_discover_tests(${folder}_test DISCOVERY_TIMEOUT 60 TEST_FILTER "-Postgres/*"
                                 PROPERTIES LABELS ${folder})
            if(folder STREQUAL "server")
                add_test(NAME server_postgres_test
                         COMMAND server_test --gtest_filter=Postgres/* --gtest_brief=1)
                set_tests_properties(server_postgres_test PROPERTIES LABELS server TIMEOUT 600)
            endif()
        endif()
    endforeach()
    if(TARGET net_test)  # the HTTP server's tests call it with the grid's client
        target_link_libraries(net_test PRIVATE yafrid_grid)
    endif()
    if(TARGET scene_test)  # the Draco tests compress their meshes with Draco's own encoder
        target_link_libraries(scene_test PRIVATE yafrid_draco meshoptimizer::meshoptimizer)
    endif()
    if(TARGET core_test)  # exr_header_test writes tiled files with OpenEXR itself
        target_link_libraries(core_test PRIVATE OpenEXR::OpenEXR)
    endif()
    add_test(NAME cli_test
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/cli/cli_test.sh $<TARGET_FILE:yafrid>
                     ${YAFRID_EXAMPLES_DIR})
    add_test(NAME grid_faults_test
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/e2e/grid_faults_test.sh
                     $<TARGET_FILE:yafrid> ${YAFRID_EXAMPLES_DIR})
    set_tests_properties(grid_faults_test PROPERTIES TIMEOUT 900)
    # Two servers on one PostgreSQL (a server of the test's own) and one data folder.
    add_test(NAME multi_server_test
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/e2e/multi_server_test.sh
                     $<TARGET_FILE:yafrid> ${YAFRID_EXAMPLES_DIR})
    set_tests_properties(multi_server_test PROPERTIES TIMEOUT 300)
    # Yafrid-WEB in Debian's chromium, driven by playwright-core (scripts/test.sh installs both:
    # scripts/install-deps.sh and `npm ci` in tests/web). Screenshots land in BUILD/web-artifacts.
    add_test(NAME web_ui_test
             COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/tests/web/ui_test.mjs $<TARGET_FILE:yafrid>
                     ${YAFRID_EXAMPLES_DIR} ${CMAKE_BINARY_DIR}/web-artifacts)
    set_tests_properties(web_ui_test PROPERTIES TIMEOUT 900)
    # The same pages in Debian's firefox-esr, over WebDriver BiDi.
    add_test(NAME web_ui_firefox_test
             COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/tests/web/ui_test.mjs $<TARGET_FILE:yafrid>
                     ${YAFRID_EXAMPLES_DIR} ${CMAKE_BINARY_DIR}/web-artifacts-firefox firefox)
    set_tests_properties(web_ui_firefox_test PROPERTIES TIMEOUT 600)
    set_tests_properties(cli_test grid_faults_test multi_server_test web_ui_test
                         web_ui_firefox_test PROPERTIES LABELS e2e)
    if(TARGET render_test)
        add_dependencies(render_test examples)
    endif()
endif()

option(YAFRID_BUILD_BENCH "Build the benchmarks" ON)
if(YAFRID_BUILD_BENCH)
    add_executable(bench_render bench/render_bench.cpp)
    target_link_libraries(bench_render PRIVATE yafrid_render CLI11::CLI11)
    target_compile_definitions(bench_render PRIVATE YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    add_executable(bench_photon_cost bench/photon_cost_bench.cpp)
    target_link_libraries(bench_photon_cost PRIVATE yafrid_provider yafrid_server CLI11::CLI11)
    target_compile_definitions(bench_photon_cost PRIVATE YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    # Many provider machines against one server, over loopback (bench/load_bench.sh).
    add_executable(bench_load bench/load_bench.cpp)
    target_link_libraries(bench_load PRIVATE yafrid_grid Boost::headers CLI11::CLI11)
    # Composition of an 8K frame from 2,040 tiles, streamed or with every tile held.
    add_executable(bench_compose bench/compose_bench.cpp)
    target_link_libraries(bench_compose PRIVATE yafrid_server CLI11::CLI11)
    add_executable(bench_photons bench/photon_bench.cpp)
    target_link_libraries(bench_photons PRIVATE yafrid_render CLI11::CLI11)
    target_compile_definitions(bench_photons PRIVATE YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    add_executable(bench_instancing bench/instancing_bench.cpp)
    target_link_libraries(bench_instancing PRIVATE yafrid_render CLI11::CLI11
                                                   nlohmann_json::nlohmann_json)
    add_executable(bench_optimization bench/optimization_bench.cpp)
    target_link_libraries(bench_optimization PRIVATE yafrid_render yafrid_optimize yafrid_server
                                                     CLI11::CLI11)
    target_compile_definitions(bench_optimization PRIVATE
                               YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    add_dependencies(bench_optimization examples)
    add_executable(bench_knobs bench/knob_bench.cpp)
    target_link_libraries(bench_knobs PRIVATE yafrid_render CLI11::CLI11)
    target_compile_definitions(bench_knobs PRIVATE YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    add_dependencies(bench_knobs examples)
    add_executable(bench_analysis_tolerance bench/analysis_tolerance_bench.cpp)
    target_link_libraries(bench_analysis_tolerance PRIVATE yafrid_render yafrid_optimize
                                                           CLI11::CLI11)
    target_compile_definitions(bench_analysis_tolerance PRIVATE
                               YAFRID_EXAMPLES_DIR="${YAFRID_EXAMPLES_DIR}")
    add_dependencies(bench_analysis_tolerance examples)
    add_dependencies(bench_render examples)
endif()

# Vigil: the two commands (see README.md).
#   make demo   install what is missing, build, run the main job
#   make test   install what is missing, build, run all tests
#   make bench  run the benchmarks, JSON into build/bench/
#   make package  the .deb for the robot (docs/packaging.md)
.PHONY: all deps demo test test-dev test-release test-tsan test-fuzz test-kernel test-cross cross-aarch64 sysroot-aarch64 test-package package lint-package bench sim-eval anomaly-eval realtime-check release dev format tidy clean

JOBS ?= $(shell nproc)
CTEST_ARGS ?= --output-on-failure -j$(JOBS)

all: release

deps:
	@scripts/install-deps

build/release/build.ninja: CMakeLists.txt CMakePresets.json | deps
	cmake --preset release

build/dev/build.ninja: CMakeLists.txt CMakePresets.json | deps
	cmake --preset dev

release: deps build/release/build.ninja
	cmake --build --preset release -j$(JOBS)

dev: deps build/dev/build.ninja
	cmake --build --preset dev -j$(JOBS)

demo: release
	build/release/app/vigil demo --out build/demo

# Every test twice: under AddressSanitizer + UndefinedBehaviorSanitizer
# (debug) and optimised as shipped (release); the real-time primitives and
# the firmware on threads a third time under ThreadSanitizer; the parsers
# under libFuzzer. The release run includes the kernel tests (label kernel),
# each inside a qemu guest (tests/kernel/README.md; SKIPPED where qemu or the
# kernel packages cannot be had).
test: test-dev test-release test-tsan test-fuzz

test-dev: dev
	ctest --test-dir build/dev $(CTEST_ARGS)

# ctest prints no output for a skipped test: the kernel tests' reasons after it.
KERNEL_SKIP_REASONS = grep -h '^run-in-vm: SKIPPED' build/release/Testing/Temporary/LastTest.log 2>/dev/null | sort -u || true

test-release: release
	ctest --test-dir build/release $(CTEST_ARGS)
	@$(KERNEL_SKIP_REASONS)

# Only the kernel tests in the qemu guest (docs/kernel-tests.md).
test-kernel: deps build/release/build.ninja
	cmake --build --preset release -j$(JOBS) --target vigil_kernel_tests
	ctest --test-dir build/release -L kernel $(CTEST_ARGS)
	@$(KERNEL_SKIP_REASONS)

# The Debian package of each build in PACKAGE_PRESETS (each a target here
# and a CMake preset), made by cpack into build/<preset>/package/; the
# paths printed: the amd64 package and the arm64 one from the cross build
# (make cross-aarch64; PACKAGE_PRESETS=release for the amd64 one alone).
PACKAGE_PRESETS ?= release cross-aarch64
package: $(PACKAGE_PRESETS)
	@for p in $(PACKAGE_PRESETS); do \
	  (cd build/$$p && cpack -G DEB >cpack.log 2>&1) || { cat build/$$p/cpack.log; exit 1; }; \
	  sed -n 's/^CPack: - package: \(.*\.deb\) generated\.$$/\1/p' build/$$p/cpack.log; \
	done

# lintian on the packages (findings and the reasons for those left:
# docs/packaging.md).
lint-package: package
	lintian --info $(foreach p,$(PACKAGE_PRESETS),build/$(p)/package/vigil_*.deb)

# Only the package tests: the unit's exposure, the install into a throwaway root.
test-package: release
	ctest --test-dir build/release -L package $(CTEST_ARGS)

build/tsan/build.ninja: CMakeLists.txt CMakePresets.json | deps
	cmake --preset tsan

test-tsan: deps build/tsan/build.ninja
	cmake --build --preset tsan -j$(JOBS) --target vigil_thread_tests
	ctest --preset tsan -j$(JOBS)

# The libFuzzer targets (tests/fuzz): the committed seeds once (ctest), then
# each target for FUZZ_SECONDS on a scratch copy of its corpus.
FUZZ_SECONDS ?= 30
build/fuzz/build.ninja: CMakeLists.txt CMakePresets.json | deps
	cmake --preset fuzz

test-fuzz: deps build/fuzz/build.ninja
	cmake --build --preset fuzz -j$(JOBS)
	ctest --preset fuzz -j$(JOBS)
	VIGIL_FUZZ_SECONDS=$(FUZZ_SECONDS) scripts/run-fuzzers build/fuzz

# The arm64 build for the onboard computer (docs/cross-build.md): the
# sysroot of arm64 Debian packages (toolchain/make-sysroot, cached in
# ~/.cache/vigil-sysroot-aarch64), then every target with the cross g++.
sysroot-aarch64: deps
	toolchain/make-sysroot

build/cross-aarch64/build.ninja: CMakeLists.txt CMakePresets.json toolchain/aarch64-linux-gnu.cmake | sysroot-aarch64
	cmake --preset cross-aarch64

cross-aarch64: sysroot-aarch64 build/cross-aarch64/build.ninja
	cmake --build --preset cross-aarch64 -j$(JOBS)

# Only what runs under qemu-user: vigil --version and the pure-computation
# tests (labels dsp and rtos); the drivers need the real kernel.
test-cross: sysroot-aarch64 build/cross-aarch64/build.ninja
	cmake --build --preset cross-aarch64 -j$(JOBS) --target vigil vigil_cross_tests
	qemu-aarch64-static -L build/sysroot-aarch64 build/cross-aarch64/app/vigil --version
	ctest --preset cross-aarch64 -j$(JOBS)

# Both benchmarks write JSON; each binary measures ours against its baseline
# in the same run (docs/performance.md explains the figures).
BENCH_ARGS = --benchmark_repetitions=5 --benchmark_enable_random_interleaving=true \
  --benchmark_report_aggregates_only=true --benchmark_out_format=json
bench: release
	@mkdir -p build/bench
	build/release/tests/bench/bench_navigation $(BENCH_ARGS) --benchmark_out=build/bench/navigation.json
	build/release/tests/bench/bench_fft $(BENCH_ARGS) --benchmark_out=build/bench/fft.json
	build/release/tests/bench/bench_anomaly_sparse $(BENCH_ARGS) --benchmark_out=build/bench/anomaly_sparse.json
	build/release/tests/bench/bench_sim_render $(BENCH_ARGS) --benchmark_out=build/bench/sim_render.json
	build/release/tests/bench/bench_anomaly_dense $(BENCH_ARGS) --benchmark_out=build/bench/anomaly_dense.json
	build/release/tests/bench/bench_anomaly_robust $(BENCH_ARGS) --benchmark_out=build/bench/anomaly_robust.json

# The closed-loop acceptance table: 3 worlds x 10 seeds x 4 cases (~1 h on
# this machine). Markdown in build/sim-eval/sim-eval.md.
sim-eval: release
	build/release/app/vigil sim-eval --out build/sim-eval --seeds 10

# The anomaly evaluation (paper Fig. 10) on datasets exported from the three
# worlds: every method, normal lighting and the lighting changes.
# Markdown in build/anomaly-eval/anomaly-eval.md, the chart in fig10.png.
anomaly-eval: release
	build/release/app/vigil anomaly-eval --out build/anomaly-eval --seeds 3

# The firmware in real time for 120 s against the simulated world, with
# cyclictest beside it (per-task jitter, compute time, deadline misses).
realtime-check: release
	scripts/realtime-check 120

format:
	git ls-files '*.cpp' '*.hpp' | xargs clang-format -i

tidy: dev
	git ls-files 'dsp/*.cpp' 'rtos_shim/*.cpp' 'drivers/*.cpp' 'app/*.cpp' | xargs clang-tidy -p build/dev --quiet

clean:
	rm -rf build

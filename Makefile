# SPDX-License-Identifier: Apache-2.0
# The two commands of the README: `make bake` and `make test`. Each installs the Debian packages it
# needs when they are missing (as root), configures and builds. `make test-sanitize`: the whole
# suite under AddressSanitizer + UndefinedBehaviorSanitizer (+ LeakSanitizer) in its own build
# folder (docs/robustness.md).
BUILD ?= build
JOBS ?= $(shell nproc)
export POCL_CACHE_DIR ?= $(CURDIR)/$(BUILD)/pocl-cache

.PHONY: all deps build bake test test-sanitize fuzz fuzz-deps lint lint-deps bench bench-deps clean
all: build

deps:
	@scripts/install-deps.sh

build: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release
	cmake --build $(BUILD) -j $(JOBS)
	@mkdir -p $(POCL_CACHE_DIR)

bake: build
	@mkdir -p out
	$(BUILD)/sparkle bake -o out/sparkle_lut.exr

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

# ASan and LSan reports of every process (the test binaries and the CLI they run) go to files
# under $(SANITIZE_LOGS), so that one in a CLI run a test expected to fail still fails the target.
# LSan: tests/lsan.supp explains each suppression; it needs full stacks (fast_unwind_on_malloc=0).
# UBSan stops at its first finding with exit status 198 (it ignores log_path when linked with
# ASan and prints to stderr): not one the CLI tests accept (0, 2 or 1..127 for a refusal), so the
# test fails and shows it (docs/robustness.md says where that does not hold).
# The visible-fraction tables come from `make test`'s cache (build/sparkle-cache) where it has
# them: the simulation runs 5–10× slower under ASan, and its code still runs under ASan in the
# tests that simulate on purpose (test_visible_fraction, Model.VisibleFraction*, the
# per-pixel pools of test_distribution).
SANITIZE_BUILD ?= build-sanitize
SANITIZE_LOGS = $(CURDIR)/$(SANITIZE_BUILD)/sanitizer-logs
SANITIZE_FLAGS = -fsanitize=address,undefined -fno-omit-frame-pointer
test-sanitize: deps
	cmake -S . -B $(SANITIZE_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSPARKLE_BENCHMARKS=OFF \
	  "-DCMAKE_CXX_FLAGS=$(SANITIZE_FLAGS)" "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined"
	cmake --build $(SANITIZE_BUILD) -j $(JOBS)
	@rm -rf $(SANITIZE_LOGS) && mkdir -p $(SANITIZE_LOGS) $(SANITIZE_BUILD)/pocl-cache
	cd $(SANITIZE_BUILD) && status=0; \
	  POCL_CACHE_DIR=$(CURDIR)/$(SANITIZE_BUILD)/pocl-cache \
	  SPARKLE_CACHE_DIR=$(CURDIR)/$(BUILD)/sparkle-cache \
	  ASAN_OPTIONS=fast_unwind_on_malloc=0:log_path=$(SANITIZE_LOGS)/asan \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0 \
	  UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1:exitcode=198 \
	  ctest --output-on-failure -j $(JOBS) || status=$$?; \
	  if [ -n "$$(ls -A $(SANITIZE_LOGS))" ]; then \
	    echo "sanitizer reports ($(SANITIZE_LOGS)):"; cat $(SANITIZE_LOGS)/*; exit 1; fi; \
	  exit $$status

# libFuzzer (clang) on the configuration parser and the LUT reader, each for FUZZ_SECONDS, in
# build-fuzz/ with ASan + UBSan; the seed corpus of tests/fuzz/corpus is copied to
# build-fuzz/corpus so that what the fuzzers find stays out of the tree (crashes: build-fuzz/crash-*).
# Not part of `make test`. A longer run: docs/robustness.md. ASan's quarantine of freed memory is
# capped at 64 MiB for the reader's target: with ASan's default a 60 s run was stopped by
# libFuzzer's 2048 MiB RSS limit at 2175 MiB, 25 MiB of it live and 1.98 GB quarantined.
FUZZ_BUILD ?= build-fuzz
FUZZ_SECONDS ?= 60
# A fixed seed: a run is the same sequence of inputs on every machine (CI's run is reproducible);
# FUZZ_SEED=0 draws one.
FUZZ_SEED ?= 1
FUZZ_CXX ?= $(shell command -v clang++-14 || command -v clang++)
FUZZ_FLAGS = -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -g
fuzz-deps:
	@scripts/install-deps.sh fuzz
# FUZZ_CXX is looked up when this recipe is expanded, after fuzz-deps may have installed clang.
fuzz: fuzz-deps
	@test -n "$(FUZZ_CXX)" || { echo "make fuzz needs clang++ with libFuzzer (Debian: clang-14 libclang-rt-14-dev)"; exit 1; }
	cmake -S . -B $(FUZZ_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=$(FUZZ_CXX) \
	  -DSPARKLE_FUZZ=ON -DSPARKLE_BENCHMARKS=OFF "-DCMAKE_CXX_FLAGS=$(FUZZ_FLAGS)"
	cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzz_config fuzz_lut
	@for t in config lut; do mkdir -p $(FUZZ_BUILD)/corpus/$$t && cp -n tests/fuzz/corpus/$$t/* $(FUZZ_BUILD)/corpus/$$t/; done
	cd $(FUZZ_BUILD) && ./tests/fuzz/fuzz_config -seed=$(FUZZ_SEED) -max_total_time=$(FUZZ_SECONDS) -max_len=4096 \
	  -dict=../tests/fuzz/config.dict corpus/config
	cd $(FUZZ_BUILD) && ASAN_OPTIONS=quarantine_size_mb=64 ./tests/fuzz/fuzz_lut -seed=$(FUZZ_SEED) -max_total_time=$(FUZZ_SECONDS) \
	  -max_len=65536 -rss_limit_mb=2048 corpus/lut

# clang-format-14 and clang-tidy-14 (.clang-format, .clang-tidy) as CI runs them: the format of the
# tracked C++ sources and kernels, and clang-tidy over host/ with the build's compile_commands.json
# (scripts/lint.sh; `scripts/lint.sh format --fix` rewrites what differs).
lint-deps:
	@scripts/install-deps.sh lint

lint: lint-deps build
	scripts/lint.sh all $(BUILD)

# python3-matplotlib draws benchmarks/results/speed_accuracy.png.
bench-deps:
	@scripts/install-deps.sh bench

bench: bench-deps build
	BUILD=$(BUILD) benchmarks/run.sh

clean:
	rm -rf $(BUILD) $(SANITIZE_BUILD) $(FUZZ_BUILD) out

# The two commands of the README: `make bake` and `make test`. Each installs the Debian packages it
# needs when they are missing (as root), configures and builds. `make test-sanitize`: the whole
# suite under AddressSanitizer + UndefinedBehaviorSanitizer (+ LeakSanitizer) in its own build
# folder (docs/robustness.md).
BUILD ?= build
JOBS ?= $(shell nproc)
export POCL_CACHE_DIR ?= $(CURDIR)/$(BUILD)/pocl-cache

.PHONY: all deps build bake test test-sanitize bench clean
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
	  ASAN_OPTIONS=fast_unwind_on_malloc=0:log_path=$(SANITIZE_LOGS)/asan \
	  LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0 \
	  UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1:exitcode=198 \
	  ctest --output-on-failure -j $(JOBS) || status=$$?; \
	  if [ -n "$$(ls -A $(SANITIZE_LOGS))" ]; then \
	    echo "sanitizer reports ($(SANITIZE_LOGS)):"; cat $(SANITIZE_LOGS)/*; exit 1; fi; \
	  exit $$status

bench: build
	BUILD=$(BUILD) benchmarks/run.sh

clean:
	rm -rf $(BUILD) $(SANITIZE_BUILD) out

# The two commands of the README: `make bake` and `make test`. Each installs the Debian packages it
# needs when they are missing (as root), configures and builds.
BUILD ?= build
JOBS ?= $(shell nproc)
export POCL_CACHE_DIR ?= $(CURDIR)/$(BUILD)/pocl-cache

.PHONY: all deps build bake test bench clean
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

bench: build
	BUILD=$(BUILD) benchmarks/run.sh

clean:
	rm -rf $(BUILD) out

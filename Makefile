# Front door for the README's quick start. Every target installs missing
# Debian packages first (scripts/install-deps), so both quick-start
# commands work on a fresh Debian 12 machine as root.

BUILD_DIR ?= build
ASAN_BUILD_DIR ?= build-asan
TSAN_BUILD_DIR ?= build-tsan
FUZZ_BUILD_DIR ?= build-fuzz
FUZZ_SECONDS ?= 30
JOBS ?= $(shell nproc)

.PHONY: all deps build demo test check test-sanitize test-sanitize-layers test-tsan fuzz bench clean

all: build

deps:
	@scripts/install-deps

build: deps
	@scripts/build $(BUILD_DIR)

demo: build
	@scripts/demo $(BUILD_DIR)

test: build
	@scripts/test $(BUILD_DIR)

# What CI runs (.ci/run) and the README's test command: every test, then
# core's and io's tests under clang's ASan + UBSan, then every reader's fuzz
# target for FUZZ_SECONDS each; the last two share one build (build-fuzz).
# What fits beside the normal suite in CI's time: docs/testing.md.
check: test
	@scripts/test-sanitize-layers $(FUZZ_BUILD_DIR) core io
	@scripts/fuzz $(FUZZ_SECONDS) $(FUZZ_BUILD_DIR)

# The whole suite under AddressSanitizer + UndefinedBehaviorSanitizer.
test-sanitize: deps
	@scripts/build $(ASAN_BUILD_DIR) -DSEEREACH_SANITIZE=address -DSEEREACH_BUILD_BENCHMARKS=OFF
	@scripts/test $(ASAN_BUILD_DIR)

# The tests of every library below the libtorch half under clang's ASan +
# UBSan, in the fuzz targets' build (docs/testing.md).
test-sanitize-layers: deps
	@scripts/test-sanitize-layers $(FUZZ_BUILD_DIR)

# The tests of code that shares memory across threads, under ThreadSanitizer
# (docs/testing.md lists them).
test-tsan: deps
	@scripts/test-tsan $(TSAN_BUILD_DIR)

fuzz: deps
	@scripts/fuzz $(FUZZ_SECONDS) $(FUZZ_BUILD_DIR)

bench: build
	@scripts/bench $(BUILD_DIR)

clean:
	rm -rf $(BUILD_DIR) $(ASAN_BUILD_DIR) $(TSAN_BUILD_DIR) $(FUZZ_BUILD_DIR) out

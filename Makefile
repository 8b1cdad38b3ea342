# Front door for the README's quick start. Every target installs missing
# Debian packages first (scripts/install-deps), so both quick-start
# commands work on a fresh Debian 12 machine as root.

BUILD_DIR ?= build
ASAN_BUILD_DIR ?= build-asan
TSAN_BUILD_DIR ?= build-tsan
JOBS ?= $(shell nproc)

.PHONY: all deps build demo test test-sanitize test-sanitize-layers test-tsan fuzz bench clean

all: build

deps:
	@scripts/install-deps

build: deps
	@scripts/build $(BUILD_DIR)

demo: build
	@scripts/demo $(BUILD_DIR)

test: build
	@scripts/test $(BUILD_DIR)

# The whole suite under AddressSanitizer + UndefinedBehaviorSanitizer.
test-sanitize: deps
	@scripts/build $(ASAN_BUILD_DIR) -DSEEREACH_SANITIZE=address -DSEEREACH_BUILD_BENCHMARKS=OFF
	@scripts/test $(ASAN_BUILD_DIR)

# The tests of core, reconstruction, labeling, sim and pipeline under ASan +
# UBSan, without the training-heavy rest (docs/testing.md).
test-sanitize-layers: deps
	@scripts/test-sanitize-layers $(ASAN_BUILD_DIR)

# The tests of code that shares memory across threads, under ThreadSanitizer
# (docs/testing.md lists them).
test-tsan: deps
	@scripts/test-tsan $(TSAN_BUILD_DIR)

FUZZ_BUILD_DIR ?= build-fuzz
FUZZ_SECONDS ?= 30

fuzz: deps
	@scripts/fuzz $(FUZZ_SECONDS) $(FUZZ_BUILD_DIR)

bench: build
	@scripts/bench $(BUILD_DIR)

clean:
	rm -rf $(BUILD_DIR) $(ASAN_BUILD_DIR) $(TSAN_BUILD_DIR) $(FUZZ_BUILD_DIR) out

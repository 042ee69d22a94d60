# Builds the policy crate's static library (release) and the C example against it.
#   make            # then: ./policy_demo policy.safetensors obs.csv
# The same commands run in crates/aerodash/tests/cli_export.rs when `cc` exists.
CARGO ?= cargo
CC ?= cc
ROOT := $(abspath ../..)
TARGET_DIR ?= $(ROOT)/target
LIB := $(TARGET_DIR)/release/libaerodash_policy.a
CFLAGS ?= -O2 -Wall -Wextra -std=c99
# Rust's std (linked into the static library for its allocator and panic handler) needs these.
LDLIBS := -lpthread -ldl -lm

.PHONY: all lib clean
all: policy_demo

lib:
	cd $(ROOT) && $(CARGO) build --release -p policy --target-dir $(TARGET_DIR)

$(LIB): lib

policy_demo: policy_demo.c $(ROOT)/crates/policy/include/aerodash_policy.h lib
	$(CC) $(CFLAGS) -I$(ROOT)/crates/policy/include policy_demo.c $(LIB) $(LDLIBS) -o $@

clean:
	rm -f policy_demo

# softctl — the two commands of the README.
#   make run    the main job: a closed-loop run on the built-in default scenario
#   make test   every test: fmt, clippy, Rust tests, the no_std build, the Python wheel
.PHONY: run test rust-tests lint nostd python-tests bench

EMBEDDED_TARGET ?= thumbv7em-none-eabihf
NOSTD_CRATES := -p softctl-plant -p softctl-mpc -p softctl-adapt
VENV ?= .venv

run:
	cargo run --release

test: lint rust-tests nostd python-tests

lint:
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --all-features -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --all-features

rust-tests:
	cargo test --workspace --all-features

# plant, mpc and adapt must build without std and without alloc. Prove it on a
# microcontroller target; where that target cannot be installed, say so and build
# them for the host without default features instead.
nostd:
	@if rustup target list --installed 2>/dev/null | grep -qx '$(EMBEDDED_TARGET)' \
	    || rustup target add $(EMBEDDED_TARGET); then \
	  echo "no_std check: building for $(EMBEDDED_TARGET)"; \
	  cargo build $(NOSTD_CRATES) --no-default-features --target $(EMBEDDED_TARGET); \
	else \
	  echo "no_std check: target $(EMBEDDED_TARGET) cannot be installed here;"; \
	  echo "              building for the host with --no-default-features instead"; \
	  cargo build $(NOSTD_CRATES) --no-default-features; \
	fi

# Builds the softctl wheel into a local virtual environment and runs pytest.
python-tests:
	@if [ -f crates/py/pyproject.toml ]; then \
	  set -e; \
	  [ -x $(VENV)/bin/python ] || python3 -m venv $(VENV); \
	  $(VENV)/bin/python -m pip install --quiet --upgrade pip; \
	  $(VENV)/bin/python -m pip install --quiet maturin numpy pytest mcap; \
	  $(VENV)/bin/maturin build --release --manifest-path crates/py/Cargo.toml --out target/wheels --quiet; \
	  $(VENV)/bin/python -m pip install --quiet --force-reinstall --no-deps target/wheels/softctl-*.whl; \
	  $(VENV)/bin/python -m pytest -q tests/python; \
	else \
	  echo "python-tests: no crates/py yet"; \
	fi

bench:
	cargo bench --workspace --all-features

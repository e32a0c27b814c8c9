# The two commands of the README: `make demo` and `make test`.
PY      := .venv/bin/python
BUILD   := build/cmake

.PHONY: deps build demo test test-cpp test-python test-asan lint format check-kernels fuzz clean

deps:
	@bash scripts/install-deps.sh

# Builds the C++ core, the nanobind module and the GoogleTest binary in one
# CMake tree (build/cmake, kept between runs) and installs the package.
build: deps
	@$(PY) -m pip install -q --disable-pip-version-check --no-build-isolation \
	    -Cbuild-dir=$(BUILD) -Ccmake.define.CUMULO_BUILD_TESTS=ON .

demo: build
	@.venv/bin/cumulo demo --out out

# Both suites run and print their summaries; the target fails if either did.
test: build
	@cpp=0; py=0; \
	ctest --test-dir $(BUILD) --output-on-failure -j2 || cpp=$$?; \
	$(PY) -m pytest || py=$$?; \
	if [ $$cpp -ne 0 ] || [ $$py -ne 0 ]; then \
	  echo "make test: FAILED (ctest exit $$cpp, pytest exit $$py)"; exit 1; fi

test-cpp:
	@ctest --test-dir $(BUILD) --output-on-failure -j2

test-python:
	@$(PY) -m pytest

# The same tests against a clang build with ASan + UBSan (build/fuzz, the fuzz
# targets' objects; pytest with the sanitizer runtime preloaded):
# scripts/test-asan.sh. ASAN_PYTEST="files or -k ..." runs a part of pytest.
test-asan: deps
	@ASAN_PYTEST="$(ASAN_PYTEST)" bash scripts/test-asan.sh

# The tree's style: ruff (pyproject.toml) for the Python, .clang-format for
# the C++ (`make format` applies it), no trailing whitespace (.editorconfig).
CLANG_FORMAT ?= clang-format-19
lint: deps
	@$(PY) -m ruff check python tests bench examples fuzz
	@$(CLANG_FORMAT) --dry-run --Werror $$(git ls-files '*.cpp' '*.h')
	@if git grep -nI '[[:space:]]$$' -- ':!*.md'; then echo "make lint: trailing whitespace (above)"; exit 1; fi
	@echo "make lint: clean"

# The kernels (include/cumulo/render/kernels/) compiled as CUDA device code
# to build/kernels.ptx with clang-19 (no CUDA toolkit, no GPU needed).
check-kernels: deps
	@bash scripts/check-kernels.sh

# Coverage-guided fuzzing of every parser (fuzz/: libFuzzer targets built with
# clang-19, ASan and UBSan; atheris for the Python ones), FUZZ_SECONDS each.
FUZZ_SECONDS ?= 10
fuzz: build
	@FUZZ_SECONDS=$(FUZZ_SECONDS) FUZZ_SEED=$(FUZZ_SEED) FUZZ_TARGETS="$(FUZZ_TARGETS)" bash scripts/fuzz.sh

format:
	@$(CLANG_FORMAT) -i $$(git ls-files '*.cpp' '*.h')

clean:
	rm -rf build out

#!/usr/bin/env bash
# Installs the package with its test extras into .venv, then runs every test: pytest against the
# installed package, and the C++ GoogleTest suite twice (Release, and Debug under ASan + UBSan).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q ".[test,realsense]"
# Blender as a Python module, for the BVH tests that read our files with Blender's own
# importer (tests/test_bvh_blender.py); it pins its own NumPy, so it gets its own environment.
if [ ! -x .venv-blender/bin/python ] || ! .venv-blender/bin/python -c "import bpy" 2>/dev/null; then
  python3 -m venv .venv-blender
  .venv-blender/bin/python -m pip install -q --upgrade pip
  .venv-blender/bin/python -m pip install -q "bpy==5.0.1"
fi
export MUTUALMOCAP_BLENDER_PYTHON="$PWD/.venv-blender/bin/python"
# From outside the checkout, so `import mutualmocap` is the installed package, not src/.
(cd /tmp && python -m pytest "$OLDPWD/tests" -q)
for config in release sanitize; do
  if [ "$config" = sanitize ]; then flags="-DCMAKE_BUILD_TYPE=Debug -DMUTUALMOCAP_SANITIZE=ON"; else flags="-DCMAKE_BUILD_TYPE=Release"; fi
  cmake -S . -B "build/cpp-$config" -G Ninja -DMUTUALMOCAP_BUILD_TESTS=ON $flags >/dev/null
  cmake --build "build/cpp-$config"
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "build/cpp-$config/mutualmocap_tests" --gtest_brief=1
done

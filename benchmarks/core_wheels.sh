#!/usr/bin/env bash
# Does every package of the core install have a wheel for another CPython (default 3.12)?
# Resolves nothing new: it takes the exact versions installed in .venv-core (made by
# tests/test_core_install.py with python3.11) and asks pip, without installing, for a
# cp3XX manylinux x86_64 wheel of each. Packages with no wheel are listed and left out
# (pure-Python sdists such as bddl build on any CPython). For machines with no such
# interpreter; with one, run the real check: V2W_CORE_PYTHON=python3.12 pytest tests/test_core_install.py
#   bash benchmarks/core_wheels.sh [3.12|3.13]
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-3.12}
[ -x .venv-core/bin/pip ] || { echo "no .venv-core: run tests/test_core_install.py first" >&2; exit 2; }
pip=${PIP:-.venv/bin/pip}
[ -x "$pip" ] || pip=.venv-core/bin/pip
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
.venv-core/bin/pip freeze 2>/dev/null | grep -v '^vid2wam' > "$work/req.txt"
echo "core packages (exact versions from .venv-core): $(wc -l < "$work/req.txt")"
platforms=(manylinux_2_28_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64 manylinux_2_5_x86_64 manylinux1_x86_64 linux_x86_64 any)
no_wheel=()
for _ in $(seq 1 20); do
  if out=$("$pip" install --dry-run --ignore-installed --no-deps --target "$work/t" --only-binary=:all: \
      --python-version "$version" --implementation cp --abi "cp${version/./}" --abi abi3 --abi none \
      "${platforms[@]/#/--platform=}" -r "$work/req.txt" 2>&1); then
    echo "cp${version/./}: a wheel for every package but: ${no_wheel[*]:-none}"
    echo "$out" | grep '^Would install' | cut -c1-400
    exit 0
  fi
  bad=$(echo "$out" | grep -oP 'satisfies the requirement \K[^ ]+' | head -1)
  [ -n "$bad" ] || { echo "$out" | grep -v 'WARNING: Location' | tail -5; exit 1; }
  no_wheel+=("$bad")
  grep -vxF "$bad" "$work/req.txt" > "$work/r2" && mv "$work/r2" "$work/req.txt"
done
echo "gave up after 20 packages without wheels: ${no_wheel[*]}" >&2
exit 1

#!/usr/bin/env bash
# One-step set-up of a development environment for sphgrid:
#   1. BLAS/LAPACK headers from Debian (needed to build PETSc) when missing, and, as root,
#      slurm-wlm and munge (the single-node Slurm of tests/test_slurm_study.py);
#   2. a virtual environment in .venv;
#   3. PETSc and petsc4py built once into the wheel cache .cache/wheels;
#   4. `pip install -e .[test,bench,slurm]` from that cache.
# A second run finds everything in place and takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-python3}
WHEELS="$ROOT/.cache/wheels"
# A second, per-user copy of the built PETSc wheels lets fresh clones on the same machine
# skip the PETSc build; a fresh machine builds them.
USER_WHEELS=${SPHGRID_WHEEL_CACHE:-$HOME/.cache/sphgrid/wheels}
STAMP="$ROOT/.venv/.sphgrid-setup"
PETSC_VERSION=${PETSC_VERSION:-3.26.1}

need_pkgs=()
for p in liblapack-dev libblas-dev; do
    dpkg -s "$p" >/dev/null 2>&1 || need_pkgs+=("$p")
done
if [ ${#need_pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "setup: PETSc needs the Debian packages ${need_pkgs[*]}; run as root:" >&2
        echo "  apt-get install -y ${need_pkgs[*]}" >&2
        exit 1
    fi
    echo "setup: installing ${need_pkgs[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

# The Slurm test starts its own single-node cluster from these packages (skipped without).
slurm_pkgs=()
for p in slurm-wlm munge; do
    dpkg -s "$p" >/dev/null 2>&1 || slurm_pkgs+=("$p")
done
if [ ${#slurm_pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" -eq 0 ]; then
        echo "setup: installing ${slurm_pkgs[*]} (the test Slurm cluster)"
        [ ${#need_pkgs[@]} -gt 0 ] || apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${slurm_pkgs[@]}" >/dev/null
    else
        echo "setup: note: the Slurm test is skipped without ${slurm_pkgs[*]}" \
             "(as root: apt-get install -y ${slurm_pkgs[*]})" >&2
    fi
fi

if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    "$PY" -m venv .venv
fi
VPY="$ROOT/.venv/bin/python"

# Skip the rest when pyproject.toml has not changed since the last set-up.
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(cat pyproject.toml tools/setup.sh | sha256sum | cut -d' ' -f1)" ]; then
    exit 0
fi

mkdir -p "$WHEELS"
export PIP_FIND_LINKS="$WHEELS${PIP_FIND_LINKS:+ $PIP_FIND_LINKS}"
"$VPY" -m pip install -q --upgrade pip setuptools wheel

have_wheels() { ls "$1"/petsc-"$PETSC_VERSION"-*.whl "$1"/petsc4py-"$PETSC_VERSION"-*.whl >/dev/null 2>&1; }
if ! have_wheels "$WHEELS" && have_wheels "$USER_WHEELS"; then
    cp "$USER_WHEELS"/petsc-"$PETSC_VERSION"-*.whl "$USER_WHEELS"/petsc4py-"$PETSC_VERSION"-*.whl "$WHEELS"/
fi
if ! have_wheels "$WHEELS"; then
    echo "setup: building PETSc $PETSC_VERSION and petsc4py from source (5-15 minutes, once)"
    # Optimised, no MPI compiler needed (one rank), no Fortran, system BLAS/LAPACK.
    export PETSC_CONFIGURE_OPTIONS="--with-debugging=0 --with-mpi=0 --with-fc=0 \
        COPTFLAGS=-O3 CXXOPTFLAGS=-O3 --with-shared-libraries=1"
    "$VPY" -m pip install -q "numpy" "cython" "setuptools" "patchelf"
    export PATH="$ROOT/.venv/bin:$PATH"
    "$VPY" -m pip wheel --no-build-isolation -w "$WHEELS" "petsc==$PETSC_VERSION"
    "$VPY" -m pip install "$WHEELS"/petsc-"$PETSC_VERSION"-*.whl
    "$VPY" -m pip wheel --no-build-isolation --no-deps -w "$WHEELS" "petsc4py==$PETSC_VERSION"
    mkdir -p "$USER_WHEELS" && cp "$WHEELS"/petsc*-"$PETSC_VERSION"-*.whl "$USER_WHEELS"/ || true
fi

"$VPY" -m pip install -q "$WHEELS"/petsc-"$PETSC_VERSION"-*.whl "$WHEELS"/petsc4py-"$PETSC_VERSION"-*.whl
"$VPY" -m pip install -q -e ".[test,bench,slurm,yt]"
cat pyproject.toml tools/setup.sh | sha256sum | cut -d' ' -f1 > "$STAMP"
echo "setup: done ($("$VPY" -c 'import petsc4py, numba, numpy; print("petsc4py", petsc4py.__version__, "numba", numba.__version__, "numpy", numpy.__version__)'))"

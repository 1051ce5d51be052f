#!/usr/bin/env bash
# One-step set-up of a development environment for sphgrid:
#   1. from Debian when missing: BLAS/LAPACK headers and MPICH (libmpich-dev, mpich: the MPI
#      of PETSc, petsc4py and mpi4py, at the fixed path /usr/bin/mpicc), and, as root,
#      slurm-wlm and munge (the single-node Slurm of tests/test_slurm_study.py);
#   2. a virtual environment in .venv;
#   3. PETSc, petsc4py and mpi4py built once against that MPICH into the wheel cache
#      .cache/wheels-mpich (docs/scaling.md says why the system MPICH);
#   4. `pip install -e .[test,bench,slurm]` from that cache.
# A second run finds everything in place and takes seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-python3}
# The folder names say which MPI the wheels are built with: pip cannot tell a PETSc wheel
# built with MPI from one of the same version built without (the older one-rank wheels in
# .cache/wheels and ~/.cache/sphgrid/wheels are never looked at).
WHEELS="$ROOT/.cache/wheels-mpich"
# A second, per-user copy of the built wheels lets fresh clones on the same machine skip
# the PETSc build; a fresh machine builds them.
USER_WHEELS=${SPHGRID_WHEEL_CACHE:-$HOME/.cache/sphgrid/wheels-mpich}
STAMP="$ROOT/.venv/.sphgrid-setup"
PETSC_VERSION=${PETSC_VERSION:-3.26.1}
MPI4PY_VERSION=${MPI4PY_VERSION:-4.1.2}
MPICC=/usr/bin/mpicc

need_pkgs=()
for p in liblapack-dev libblas-dev libmpich-dev mpich; do
    dpkg -s "$p" >/dev/null 2>&1 || need_pkgs+=("$p")
done
if [ ${#need_pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "setup: PETSc (with MPI) needs the Debian packages ${need_pkgs[*]}; run as root:" >&2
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

# Patterns kept literal here (quoted) and matched inside the folder they are looked up in.
WHEEL_GLOBS=("petsc-$PETSC_VERSION-*.whl" "petsc4py-$PETSC_VERSION-*.whl" "mpi4py-$MPI4PY_VERSION-*.whl")
have_wheels() {
    local p
    for p in "${WHEEL_GLOBS[@]}"; do compgen -G "$1/$p" >/dev/null || return 1; done
}
copy_wheels() {
    local p
    for p in "${WHEEL_GLOBS[@]}"; do cp "$1"/$p "$2"/; done
}
if ! have_wheels "$WHEELS" && have_wheels "$USER_WHEELS"; then
    echo "setup: PETSc, petsc4py and mpi4py wheels from $USER_WHEELS"
    copy_wheels "$USER_WHEELS" "$WHEELS"
fi
if ! have_wheels "$WHEELS"; then
    echo "setup: building PETSc $PETSC_VERSION, petsc4py and mpi4py with MPICH (5-15 minutes, once)"
    # Optimised, MPI from the system MPICH wrappers (PETSc's setup.py takes them from
    # MPICC/MPICXX), no Fortran, system BLAS/LAPACK.
    export PETSC_CONFIGURE_OPTIONS="--with-debugging=0 --with-fc=0 \
        COPTFLAGS=-O3 CXXOPTFLAGS=-O3 --with-shared-libraries=1"
    export MPICC MPICXX=/usr/bin/mpicxx
    "$VPY" -m pip install -q "numpy" "cython" "setuptools" "patchelf"
    export PATH="$ROOT/.venv/bin:$PATH"
    # --no-cache-dir: pip's own wheel cache may hold a same-version PETSc built without MPI
    "$VPY" -m pip wheel --no-cache-dir --no-build-isolation --no-deps -w "$WHEELS" "petsc==$PETSC_VERSION"
    "$VPY" -m pip install --no-cache-dir --force-reinstall --no-deps "$WHEELS"/petsc-"$PETSC_VERSION"-*.whl
    "$VPY" -m pip wheel --no-cache-dir --no-build-isolation --no-deps -w "$WHEELS" "petsc4py==$PETSC_VERSION"
    "$VPY" -m pip wheel --no-cache-dir --no-binary mpi4py --no-deps -w "$WHEELS" "mpi4py==$MPI4PY_VERSION"
    mkdir -p "$USER_WHEELS" && copy_wheels "$WHEELS" "$USER_WHEELS" || true
fi

"$VPY" -m pip install -q --no-cache-dir --no-deps --force-reinstall \
    "$WHEELS"/petsc-"$PETSC_VERSION"-*.whl "$WHEELS"/petsc4py-"$PETSC_VERSION"-*.whl \
    "$WHEELS"/mpi4py-"$MPI4PY_VERSION"-*.whl
"$VPY" -m pip install -q -e ".[test,bench,slurm,yt]"
cat pyproject.toml tools/setup.sh | sha256sum | cut -d' ' -f1 > "$STAMP"
echo "setup: done ($("$VPY" -c 'import petsc4py, numba, numpy; print("petsc4py", petsc4py.__version__, "numba", numba.__version__, "numpy", numpy.__version__)'))"

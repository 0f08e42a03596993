#!/usr/bin/env bash
# Installs what runout needs on Debian 12: PETSc 3.18 (with hypre, MUMPS, OpenMPI),
# netCDF, GDAL (the gdal crate, and gdal-bin for the CI's gdalinfo checks), libclang for
# bindgen, pkg-config, and a font for `runout plot` labels.
# Idempotent and quick when already installed.
set -euo pipefail
PACKAGES=(libpetsc-real3.18-dev openmpi-bin libnetcdf-dev netcdf-bin libgdal-dev gdal-bin libclang-dev pkg-config fonts-dejavu-core)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "ci/setup.sh: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# OpenMPI refuses to start as root without these (PETSc initialises MPI as a singleton).
if [ "$(id -u)" -eq 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi

# Python for the output check (ci/check_output.py): xarray and netCDF4 from PyPI into a
# local virtual environment (.venv, git-ignored). Quick when already there.
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import xarray, netCDF4" 2>/dev/null; then
  echo "ci/setup.sh: creating .venv with xarray and netCDF4"
  python3 -m venv .venv
  .venv/bin/pip install -q --disable-pip-version-check xarray netCDF4
fi

#!/usr/bin/env bash
# The cost of a particle frame under mpirun, gathered on rank 0 into a classic file
# (what runout does) against written in parallel into NetCDF-4 through HDF5-MPI
# (bench/parallel_netcdf.c says how each is done). Needs Debian's libnetcdf-mpi-dev,
# installed here when missing; runout itself does not link it.
#
#   bash bench/parallel_netcdf.sh [--sizes 100000,1000000] [--ranks 1,2] [--frames 6] [--dir DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
sizes=100000,1000000
ranks=1,2
frames=6
dir=target/parallel_netcdf
while [ $# -gt 0 ]; do
    case "$1" in
        --sizes) sizes=$2; shift 2 ;;
        --ranks) ranks=$2; shift 2 ;;
        --frames) frames=$2; shift 2 ;;
        --dir) dir=$2; shift 2 ;;
        *) echo "unknown argument $1" >&2; exit 2 ;;
    esac
done
inc=/usr/lib/x86_64-linux-gnu/netcdf/mpi/include
if [ ! -f "$inc/netcdf_par.h" ]; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo=sudo
    $sudo apt-get install -y -q libnetcdf-mpi-dev >/dev/null
fi
mkdir -p "$dir"
mpicc -O2 -Wall -I"$inc" bench/parallel_netcdf.c -o "$dir/parallel_netcdf" -lnetcdf_mpi -lm
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
printf '%-17s %5s %10s %6s %10s %10s %8s\n' mode ranks particles frames s/frame MB/frame B/p-frame
for n in ${sizes//,/ }; do
    for r in ${ranks//,/ }; do
        for mode in gathered parallel parallel-deflate; do
            f="$dir/frames_${mode}_${n}_${r}.nc"
            mpirun -n "$r" --oversubscribe "$dir/parallel_netcdf" "$mode" "$n" "$frames" "$f"
            rm -f "$f"
        done
    done
done

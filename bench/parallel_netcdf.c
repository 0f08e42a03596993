/* The cost of writing runout's particle frames under mpirun, two ways:
 *
 *   gathered  every rank sends its owned particles' records (global id + values) to
 *             rank 0 (MPI_Gatherv), which places them in global order and writes the
 *             frame into a classic CDF-5 file, synced twice (values, then time): what
 *             `runout run` does under mpirun today.
 *   parallel  every rank sends each record to the rank whose block of global ids holds
 *             it (MPI_Alltoallv: rank r writes ids [r N / P, (r + 1) N / P)), and all
 *             ranks write their blocks into one NetCDF-4 file through HDF5-MPI
 *             (nc_create_par, collective nc_put_vara), then flush.
 *   parallel-deflate  the same with deflate 4 + shuffle, chunked one frame of a block
 *             per chunk (the finished file's compression, written directly).
 *
 * The particles are a 2D column of N = nx * nz laid out row by row (id = k nx + i, as
 * runout lays out a column), split into slabs along x as runout's decomposition splits
 * it: each rank owns nz runs of nx / P consecutive ids, not one block. Six variables a
 * particle (x, z, u, w, pressure, density: a Newtonian 2D frame).
 *
 * Usage: mpirun -n P parallel_netcdf MODE N FRAMES FILE
 * Prints one line: mode ranks particles frames seconds-per-frame (slowest rank)
 * MB-per-frame-written bytes-on-disk-per-particle-frame.
 */
#include <mpi.h>
#include <netcdf.h>
#include <netcdf_par.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define NVAR 6
static const char *NAMES[NVAR] = {"x", "z", "u", "w", "pressure", "density"};

#define CHECK(call)                                                                      \
    do {                                                                                 \
        int e_ = (call);                                                                 \
        if (e_ != NC_NOERR) {                                                            \
            fprintf(stderr, "%s:%d: %s: %s\n", __FILE__, __LINE__, #call, nc_strerror(e_)); \
            MPI_Abort(MPI_COMM_WORLD, 1);                                                \
        }                                                                                \
    } while (0)

/* The values of particle g at frame t (any smooth function: the bytes are what count). */
static double value(int var, long g, int t) {
    return sin(0.001 * (double)g + 0.1 * var) + 0.01 * t;
}

int main(int argc, char **argv) {
    MPI_Init(&argc, &argv);
    int rank, size;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    if (argc != 5) {
        if (rank == 0) fprintf(stderr, "usage: parallel_netcdf gathered|parallel|parallel-deflate N FRAMES FILE\n");
        MPI_Finalize();
        return 2;
    }
    const char *mode = argv[1];
    long n_req = atol(argv[2]);
    int frames = atoi(argv[3]);
    const char *path = argv[4];
    int gathered = strcmp(mode, "gathered") == 0;
    int deflate = strcmp(mode, "parallel-deflate") == 0;
    if (!gathered && !deflate && strcmp(mode, "parallel") != 0) {
        if (rank == 0) fprintf(stderr, "unknown mode %s\n", mode);
        MPI_Abort(MPI_COMM_WORLD, 2);
    }
    long nx = (long)floor(sqrt((double)n_req)), nz = nx, n = nx * nz;
    long i0 = rank * nx / size, i1 = (rank + 1) * nx / size;
    long owned = (i1 - i0) * nz;
    /* This rank's owned ids, in its local order (slab by slab row). */
    long *ids = malloc(sizeof(long) * owned);
    long m = 0;
    for (long k = 0; k < nz; k++)
        for (long i = i0; i < i1; i++) ids[m++] = k * nx + i;
    const int w = NVAR + 1;
    double *records = malloc(sizeof(double) * w * owned);
    /* The block of ids this rank writes (parallel modes). */
    long lo = rank * n / size, hi = (rank + 1) * n / size;

    int ncid, time_dim, part_dim, time_var, vars[NVAR];
    if (gathered) {
        if (rank == 0) {
            CHECK(nc_create(path, NC_CLOBBER | NC_64BIT_DATA, &ncid));
        }
    } else {
        CHECK(nc_create_par(path, NC_CLOBBER | NC_NETCDF4, MPI_COMM_WORLD, MPI_INFO_NULL, &ncid));
    }
    if (!gathered || rank == 0) {
        CHECK(nc_def_dim(ncid, "time", NC_UNLIMITED, &time_dim));
        CHECK(nc_def_dim(ncid, "particle", n, &part_dim));
        CHECK(nc_def_var(ncid, "time", NC_DOUBLE, 1, &time_dim, &time_var));
        int dims[2] = {time_dim, part_dim};
        for (int v = 0; v < NVAR; v++) {
            CHECK(nc_def_var(ncid, NAMES[v], NC_DOUBLE, 2, dims, &vars[v]));
            if (!gathered) {
                size_t chunk[2] = {1, (size_t)(n / size)};
                CHECK(nc_def_var_chunking(ncid, vars[v], NC_CHUNKED, chunk));
                if (deflate) CHECK(nc_def_var_deflate(ncid, vars[v], 1, 1, 4));
                CHECK(nc_var_par_access(ncid, vars[v], NC_COLLECTIVE));
            }
        }
        if (!gathered) CHECK(nc_var_par_access(ncid, time_var, NC_COLLECTIVE));
        CHECK(nc_enddef(ncid));
    }

    int *counts = malloc(sizeof(int) * size), *displs = malloc(sizeof(int) * size);
    int *rcounts = malloc(sizeof(int) * size), *rdispls = malloc(sizeof(int) * size);
    double *block = malloc(sizeof(double) * NVAR * (gathered ? (rank == 0 ? n : 1) : (hi - lo)));
    double *recv = NULL;
    double worst = 0.0, total = 0.0;
    for (int t = 0; t < frames; t++) {
        for (long j = 0; j < owned; j++) {
            records[j * w] = (double)ids[j];
            for (int v = 0; v < NVAR; v++) records[j * w + 1 + v] = value(v, ids[j], t);
        }
        MPI_Barrier(MPI_COMM_WORLD);
        double t0 = MPI_Wtime();
        if (gathered) {
            int mine = (int)(owned * w);
            MPI_Gather(&mine, 1, MPI_INT, rcounts, 1, MPI_INT, 0, MPI_COMM_WORLD);
            if (rank == 0) {
                long all = 0;
                for (int r = 0; r < size; r++) { rdispls[r] = (int)all; all += rcounts[r]; }
                if (!recv) recv = malloc(sizeof(double) * all);
            }
            MPI_Gatherv(records, mine, MPI_DOUBLE, recv, rcounts, rdispls, MPI_DOUBLE, 0, MPI_COMM_WORLD);
            if (rank == 0) {
                for (long j = 0; j < n; j++) {
                    long g = (long)recv[j * w];
                    for (int v = 0; v < NVAR; v++) block[v * n + g] = recv[j * w + 1 + v];
                }
                size_t start[2] = {(size_t)t, 0}, count[2] = {1, (size_t)n};
                for (int v = 0; v < NVAR; v++) CHECK(nc_put_vara_double(ncid, vars[v], start, count, block + v * n));
                CHECK(nc_sync(ncid));
                size_t ts = (size_t)t;
                double time = 0.01 * t;
                CHECK(nc_put_var1_double(ncid, time_var, &ts, &time));
                CHECK(nc_sync(ncid));
            }
        } else {
            /* Records to the rank whose id block holds them. */
            for (int r = 0; r < size; r++) counts[r] = 0;
            for (long j = 0; j < owned; j++) {
                int r = (int)((ids[j] * size) / n);
                while ((long)r * n / size > ids[j]) r--;
                while ((long)(r + 1) * n / size <= ids[j]) r++;
                counts[r] += w;
            }
            int off = 0;
            for (int r = 0; r < size; r++) { displs[r] = off; off += counts[r]; }
            double *send = malloc(sizeof(double) * (off > 0 ? off : 1));
            int *fill = calloc(size > 0 ? (size_t)size : 1, sizeof(int));
            for (long j = 0; j < owned; j++) {
                int r = (int)((ids[j] * size) / n);
                while ((long)r * n / size > ids[j]) r--;
                while ((long)(r + 1) * n / size <= ids[j]) r++;
                memcpy(send + displs[r] + fill[r], records + j * w, sizeof(double) * w);
                fill[r] += w;
            }
            MPI_Alltoall(counts, 1, MPI_INT, rcounts, 1, MPI_INT, MPI_COMM_WORLD);
            int all = 0;
            for (int r = 0; r < size; r++) { rdispls[r] = all; all += rcounts[r]; }
            double *got = malloc(sizeof(double) * (all > 0 ? all : 1));
            MPI_Alltoallv(send, counts, displs, MPI_DOUBLE, got, rcounts, rdispls, MPI_DOUBLE, MPI_COMM_WORLD);
            long len = hi - lo;
            for (long j = 0; j < all / w; j++) {
                long g = (long)got[j * w] - lo;
                for (int v = 0; v < NVAR; v++) block[v * len + g] = got[j * w + 1 + v];
            }
            size_t start[2] = {(size_t)t, (size_t)lo}, count[2] = {1, (size_t)len};
            for (int v = 0; v < NVAR; v++) CHECK(nc_put_vara_double(ncid, vars[v], start, count, block + v * len));
            size_t ts = (size_t)t, one = rank == 0 ? 1 : 0;
            double time = 0.01 * t;
            CHECK(nc_put_vara_double(ncid, time_var, &ts, &one, &time));
            CHECK(nc_sync(ncid));
            free(send);
            free(fill);
            free(got);
        }
        double dt = MPI_Wtime() - t0, slowest;
        MPI_Allreduce(&dt, &slowest, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
        /* The first frame pays the file's setup (HDF5's metadata, first allocation). */
        if (t > 0) { total += slowest; if (slowest > worst) worst = slowest; }
    }
    if (!gathered || rank == 0) CHECK(nc_close(ncid));
    MPI_Barrier(MPI_COMM_WORLD);
    if (rank == 0) {
        struct stat st;
        stat(path, &st);
        double per = frames > 1 ? total / (frames - 1) : 0.0;
        printf("%-17s %5d %10ld %6d %10.4f %10.1f %8.2f\n", mode, size, n, frames, per, 8.0 * NVAR * n * 1e-6,
               (double)st.st_size / ((double)n * frames));
    }
    free(ids); free(records); free(block); free(recv);
    free(counts); free(displs); free(rcounts); free(rdispls);
    MPI_Finalize();
    return 0;
}

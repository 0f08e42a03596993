//! MPI through PETSc's own MPI (Debian's PETSc is built on OpenMPI): the rank and size
//! of PETSC_COMM_WORLD and the few collectives the particle decomposition needs
//! (reductions, all-to-all exchanges, a gather to one rank). PETSc provides no particle
//! halo exchange (DMSwarm migrates particles between cells but keeps no ghost
//! particles), so the decomposition packs its own messages and sends them here.
//!
//! On one process every function returns at once without calling MPI, so a run without
//! mpirun takes exactly the path it took before MPI was used.

use super::ffi;
use std::ffi::{c_int, c_void};
use std::ptr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

static RANK: AtomicUsize = AtomicUsize::new(0);
/// Nanoseconds this rank spent in the collectives below (waiting for the others
/// included).
static WAIT_NS: AtomicU64 = AtomicU64::new(0);
/// Bytes this rank sent to other ranks in `alltoallv` (migration, ghosts, refreshes).
static EXCHANGED: AtomicU64 = AtomicU64::new(0);
/// Bytes this rank sent to rank 0 in `gather`.
static GATHERED: AtomicU64 = AtomicU64::new(0);
/// Collectives called (each costs at least one latency).
static CALLS: AtomicU64 = AtomicU64::new(0);
static SIZE: AtomicUsize = AtomicUsize::new(1);

/// Reads the rank and size of PETSC_COMM_WORLD (called by `petsc::initialize`).
pub(super) fn init() {
    let (mut rank, mut size): (c_int, c_int) = (0, 1);
    // SAFETY: PETSc is initialised, so MPI is; plain out-parameters.
    unsafe {
        ffi::MPI_Comm_rank(ffi::PETSC_COMM_WORLD, &mut rank);
        ffi::MPI_Comm_size(ffi::PETSC_COMM_WORLD, &mut size);
    }
    RANK.store(rank as usize, Ordering::SeqCst);
    SIZE.store(size.max(1) as usize, Ordering::SeqCst);
}

/// This process's rank in PETSC_COMM_WORLD (0 before PETSc is initialised).
pub fn rank() -> usize {
    RANK.load(Ordering::SeqCst)
}

/// The number of ranks (1 before PETSc is initialised or without mpirun).
pub fn size() -> usize {
    SIZE.load(Ordering::SeqCst)
}

/// Seconds this rank has spent in runout's own collectives (reductions, exchanges,
/// gathers: time waiting for slower ranks included; PETSc's own messages are not).
pub fn wait_seconds() -> f64 {
    WAIT_NS.load(Ordering::Relaxed) as f64 * 1e-9
}

/// (bytes sent to other ranks in exchanges, bytes sent to rank 0 in gathers,
/// collectives called) by this rank so far.
pub fn traffic() -> (u64, u64, u64) {
    (EXCHANGED.load(Ordering::Relaxed), GATHERED.load(Ordering::Relaxed), CALLS.load(Ordering::Relaxed))
}

fn timed<T>(f: impl FnOnce() -> T) -> T {
    CALLS.fetch_add(1, Ordering::Relaxed);
    let t = Instant::now();
    let out = f();
    WAIT_NS.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    out
}

/// The rank mpirun gave this process, from the environment (before MPI starts:
/// only rank 0 claims the output files). 0 without mpirun.
pub fn launch_rank() -> usize {
    ["OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK"].iter().find_map(|v| std::env::var(v).ok()?.parse().ok()).unwrap_or(0)
}

/// The number of ranks mpirun started, from the environment (1 without mpirun).
pub fn launch_size() -> usize {
    ["OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "PMI_SIZE"].iter().find_map(|v| std::env::var(v).ok()?.parse().ok()).unwrap_or(1).max(1)
}

/// Ranks mpirun started on this machine (1 without mpirun).
pub fn launch_local_size() -> usize {
    ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"].iter().find_map(|v| std::env::var(v).ok()?.parse().ok()).unwrap_or(1).max(1)
}

/// Whether this process is one of several ranks.
pub fn distributed() -> bool {
    size() > 1
}

/// The communicator distributed PETSc objects live on: PETSC_COMM_WORLD under mpirun
/// with more than one rank, PETSC_COMM_SELF otherwise.
pub(super) fn comm() -> ffi::MPI_Comm {
    if distributed() {
        // SAFETY: reading the communicator PETSc set at initialisation.
        unsafe { ffi::PETSC_COMM_WORLD }
    } else {
        super::comm_self()
    }
}

fn double() -> ffi::MPI_Datatype {
    ptr::addr_of_mut!(ffi::ompi_mpi_double) as ffi::MPI_Datatype
}

fn int() -> ffi::MPI_Datatype {
    ptr::addr_of_mut!(ffi::ompi_mpi_int) as ffi::MPI_Datatype
}

fn long_long() -> ffi::MPI_Datatype {
    ptr::addr_of_mut!(ffi::ompi_mpi_long_long_int) as ffi::MPI_Datatype
}

/// A reduction.
#[derive(Debug, Clone, Copy)]
pub enum Op {
    Sum,
    Max,
    Min,
}

impl Op {
    fn raw(self) -> ffi::MPI_Op {
        match self {
            Op::Sum => ptr::addr_of_mut!(ffi::ompi_mpi_op_sum) as ffi::MPI_Op,
            Op::Max => ptr::addr_of_mut!(ffi::ompi_mpi_op_max) as ffi::MPI_Op,
            Op::Min => ptr::addr_of_mut!(ffi::ompi_mpi_op_min) as ffi::MPI_Op,
        }
    }
}

/// Reduces `values` element-wise over the ranks, in place, on every rank.
pub fn allreduce(values: &mut [f64], op: Op) {
    if !distributed() || values.is_empty() {
        return;
    }
    let send = values.to_vec();
    // SAFETY: both buffers hold values.len() doubles; MPI_Allreduce is collective.
    timed(|| unsafe {
        ffi::MPI_Allreduce(
            send.as_ptr() as *const c_void,
            values.as_mut_ptr() as *mut c_void,
            values.len() as c_int,
            double(),
            op.raw(),
            ffi::PETSC_COMM_WORLD,
        );
    });
}

/// One value reduced over the ranks.
pub fn reduce(value: f64, op: Op) -> f64 {
    let mut v = [value];
    allreduce(&mut v, op);
    v[0]
}

/// A count summed over the ranks (exact: 64-bit integers).
pub fn sum_count(value: u64) -> u64 {
    if !distributed() {
        return value;
    }
    let send = value as i64;
    let mut out: i64 = 0;
    // SAFETY: one 64-bit integer each way; collective.
    timed(|| unsafe {
        ffi::MPI_Allreduce(
            &send as *const i64 as *const c_void,
            &mut out as *mut i64 as *mut c_void,
            1,
            long_long(),
            Op::Sum.raw(),
            ffi::PETSC_COMM_WORLD,
        );
    });
    out as u64
}

/// Whether any rank says true.
pub fn any(flag: bool) -> bool {
    reduce(if flag { 1.0 } else { 0.0 }, Op::Max) > 0.0
}

/// Every rank's `value`, in rank order.
pub fn allgather(value: f64) -> Vec<f64> {
    if !distributed() {
        return vec![value];
    }
    let mut out = vec![0.0; size()];
    // SAFETY: one double sent, size() received; collective.
    timed(|| unsafe {
        ffi::MPI_Allgather(
            &value as *const f64 as *const c_void,
            1,
            double(),
            out.as_mut_ptr() as *mut c_void,
            1,
            double(),
            ffi::PETSC_COMM_WORLD,
        );
    });
    out
}

fn displacements(counts: &[c_int]) -> Vec<c_int> {
    let mut d = Vec::with_capacity(counts.len());
    let mut at: c_int = 0;
    for &c in counts {
        d.push(at);
        at += c;
    }
    d
}

fn to_counts(counts: &[usize]) -> Vec<c_int> {
    counts.iter().map(|&c| c_int::try_from(c).expect("an MPI message of more than 2^31 values")).collect()
}

/// Sends `send[offsets]` to each rank: `counts[r]` doubles (consecutive in `send`, in
/// rank order) go to rank r. Returns what every rank sent here, in rank order, and how
/// many came from each.
pub fn alltoallv(send: &[f64], counts: &[usize]) -> (Vec<f64>, Vec<usize>) {
    assert_eq!(counts.len(), size(), "one count per rank");
    assert_eq!(counts.iter().sum::<usize>(), send.len(), "counts cover the buffer");
    if !distributed() {
        return (send.to_vec(), counts.to_vec());
    }
    let send_counts = to_counts(counts);
    EXCHANGED.fetch_add(8 * (send.len() - counts[rank()]) as u64, Ordering::Relaxed);
    let mut recv_counts = vec![0 as c_int; size()];
    // SAFETY: size() ints each way; collective.
    timed(|| unsafe {
        ffi::MPI_Alltoall(
            send_counts.as_ptr() as *const c_void,
            1,
            int(),
            recv_counts.as_mut_ptr() as *mut c_void,
            1,
            int(),
            ffi::PETSC_COMM_WORLD,
        );
    });
    let send_displs = displacements(&send_counts);
    let recv_displs = displacements(&recv_counts);
    let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
    let mut recv = vec![0.0; total];
    // SAFETY: the counts and displacements describe the two buffers exactly; collective.
    timed(|| unsafe {
        ffi::MPI_Alltoallv(
            send.as_ptr() as *const c_void,
            send_counts.as_ptr(),
            send_displs.as_ptr(),
            double(),
            recv.as_mut_ptr() as *mut c_void,
            recv_counts.as_ptr(),
            recv_displs.as_ptr(),
            double(),
            ffi::PETSC_COMM_WORLD,
        );
    });
    (recv, recv_counts.iter().map(|&c| c as usize).collect())
}

/// Gathers every rank's `send` on rank 0, in rank order (None on the other ranks).
pub fn gather(send: &[f64]) -> Option<Vec<f64>> {
    if !distributed() {
        return Some(send.to_vec());
    }
    let counts: Vec<usize> = allgather(send.len() as f64).iter().map(|&c| c as usize).collect();
    if rank() != 0 {
        GATHERED.fetch_add(8 * send.len() as u64, Ordering::Relaxed);
    }
    let recv_counts = to_counts(&counts);
    let displs = displacements(&recv_counts);
    let root = rank() == 0;
    let mut recv = if root { vec![0.0; counts.iter().sum()] } else { Vec::new() };
    // SAFETY: the root's buffer holds the sum of the counts; the others pass it unused.
    timed(|| unsafe {
        ffi::MPI_Gatherv(
            send.as_ptr() as *const c_void,
            send.len() as c_int,
            double(),
            recv.as_mut_ptr() as *mut c_void,
            recv_counts.as_ptr(),
            displs.as_ptr(),
            double(),
            0,
            ffi::PETSC_COMM_WORLD,
        );
    });
    root.then_some(recv)
}

/// The sum of `value` over the lower ranks.
pub fn exclusive_prefix_sum(value: usize) -> usize {
    if !distributed() {
        return 0;
    }
    allgather(value as f64)[..rank()].iter().sum::<f64>() as usize
}

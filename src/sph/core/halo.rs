//! The ghost pattern of a rank under mpirun, and the refresh of ghost values from their
//! owners.
//!
//! Each rank holds the particles it owns and, after them, ghost copies of the particles
//! other ranks own within the ghost width of its slab (`sph::parallel`). The numerics
//! compute every local particle alike; a ghost's result is wrong where its own support
//! reaches past the ghosts, so each field that neighbours read is refreshed from the
//! owners before it is read. On one process the pattern is empty and a refresh does
//! nothing.

use super::space::Vector;
use crate::petsc::mpi;

/// Which ghosts a refresh fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ghosts {
    Fluid,
    Walls,
}

/// Which local particles are ghosts, who owns them, and which owned ones other ranks
/// hold as ghosts.
#[derive(Debug, Clone, Default)]
pub struct Halo {
    /// Fluid particles 0..n_owned are this rank's own; n_owned..n_fluid are ghosts.
    pub n_owned: usize,
    /// For each rank: the local indices of owned particles it holds as ghosts, in the
    /// order it stores them, fluid first.
    pub send: Vec<Vec<u32>>,
    /// For each rank: how many of `send` are fluid particles.
    pub send_fluid: Vec<usize>,
    /// For each rank: the local indices of the ghosts it owns, in the order it sends.
    pub recv: Vec<Vec<u32>>,
    /// For each rank: how many of `recv` are fluid particles.
    pub recv_fluid: Vec<usize>,
    /// Global row of each local fluid particle in the distributed matrices (owned rows
    /// are consecutive on each rank, in rank order); empty on one process.
    pub row: Vec<i32>,
    /// This rank's first row.
    pub first_row: i32,
}

impl Halo {
    /// One process: every fluid particle owned, no ghost.
    pub fn serial(n_fluid: usize) -> Halo {
        Halo { n_owned: n_fluid, ..Halo::default() }
    }

    pub fn is_serial(&self) -> bool {
        self.send.is_empty()
    }

    /// The global row of local fluid particle i (its index on one process).
    #[inline]
    pub fn row_of(&self, i: usize) -> i32 {
        if self.row.is_empty() {
            i as i32
        } else {
            self.row[i]
        }
    }

    /// Copies `width` values per particle from the owners into the ghosts of `values`
    /// (laid out particle by particle, indexed like the particles).
    pub fn refresh_raw(&self, values: &mut [f64], width: usize, which: Ghosts) {
        if self.is_serial() {
            return;
        }
        let part = |list: &[u32], n_fluid: usize| -> std::ops::Range<usize> {
            match which {
                Ghosts::Fluid => 0..n_fluid,
                Ghosts::Walls => n_fluid..list.len(),
            }
        };
        let mut counts = Vec::with_capacity(self.send.len());
        let mut buf = Vec::new();
        for (list, &nf) in self.send.iter().zip(&self.send_fluid) {
            let range = part(list, nf);
            counts.push(range.len() * width);
            for &i in &list[range] {
                buf.extend_from_slice(&values[i as usize * width..(i as usize + 1) * width]);
            }
        }
        let (recv, _) = mpi::alltoallv(&buf, &counts);
        let mut at = 0;
        for (list, &nf) in self.recv.iter().zip(&self.recv_fluid) {
            for &g in &list[part(list, nf)] {
                values[g as usize * width..(g as usize + 1) * width].copy_from_slice(&recv[at..at + width]);
                at += width;
            }
        }
    }

    /// Refreshes the fluid ghosts (or the wall ghosts) of a per-particle scalar.
    pub fn refresh(&self, values: &mut [f64], which: Ghosts) {
        self.refresh_raw(values, 1, which);
    }

    /// Refreshes the fluid ghosts of a per-particle vector.
    pub fn refresh_vectors<const D: usize>(&self, values: &mut [Vector<D>]) {
        if self.is_serial() {
            return;
        }
        let mut flat: Vec<f64> = values.iter().flat_map(|v| v.iter().copied()).collect();
        self.refresh_raw(&mut flat, D, Ghosts::Fluid);
        for (v, c) in values.iter_mut().zip(flat.chunks_exact(D)) {
            v.copy_from_slice(c);
        }
    }

    /// Refreshes the fluid ghosts of a per-particle flag.
    pub fn refresh_flags(&self, flags: &mut [bool]) {
        if self.is_serial() {
            return;
        }
        let mut v: Vec<f64> = flags.iter().map(|&f| f as u8 as f64).collect();
        self.refresh(&mut v, Ghosts::Fluid);
        for (f, x) in flags.iter_mut().zip(v) {
            *f = x != 0.0;
        }
    }

    /// The largest of `values` over the owned fluid particles of every rank.
    pub fn max_owned(&self, values: impl Iterator<Item = f64>) -> f64 {
        mpi::reduce(values.take(self.n_owned).fold(0.0, f64::max), mpi::Op::Max)
    }
}

//! Particles decomposed in space across MPI ranks (`mpirun -n N runout run`).
//!
//! Each rank owns the particles in its slab along one horizontal axis (the first one
//! that is not periodic) and holds, after them, ghost copies of the particles within
//! the ghost width of its slab. Every step begins with `redistribute`: owned particles
//! that have crossed a cut migrate to their new owner, the cuts move when the owned
//! counts drift apart (a debris flow travels kilometres: fixed slabs would leave most
//! ranks idle), and the ghosts are gathered afresh. Within the step `Halo` refreshes
//! the ghost values each stage reads.
//!
//! Slabs rather than a graph partition: the ghost exchange of a slab is with its two
//! neighbours, the cuts are count quantiles computed from one reduced histogram
//! (exact balance to a bin), and a flow elongated along its path cuts into slabs
//! across the path. `MatPartitioning` would need ParMETIS, which Debian's PETSc 3.18 is
//! built without; DMSwarm migrates particles between the cells of a DMDA but keeps no
//! ghost particles, which every SPH sum needs.
//!
//! Every particle carries a global id: its index in the one-process layout (fluid
//! first, walls after), so outputs gathered on rank 0 are in the same order whatever N.

use crate::petsc::mpi;
use crate::sph::core::halo::{Ghosts, Halo};
use crate::sph::core::particles::{Particles, WallSurface};
use crate::sph::core::space::{separation, Vector};

/// How far owned counts may drift above their mean before the cuts move.
pub const REBALANCE_TOLERANCE: f64 = 0.05;

/// Histogram bins per rank for the cut quantiles.
const BINS_PER_RANK: usize = 512;

/// The per-particle state beside `Particles` that travels with a particle.
pub struct Carried<'a, const D: usize> {
    /// The rheology's eta' and shear rate of each fluid particle (when tracked).
    pub eta: Option<&'a mut Vec<f64>>,
    pub shear: Option<&'a mut Vec<f64>>,
    /// Where each lost fluid particle was frozen (with an outflow).
    pub frozen: Option<&'a mut Vec<Option<Vector<D>>>>,
}

/// What the decomposition did, summed over the run.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct DecompositionStats {
    pub ranks: usize,
    /// The slab axis (0: x, 1: y).
    pub axis: usize,
    pub rebalances: u32,
    /// Steps whose start gathered the ghosts afresh (migration, maybe a rebalance).
    pub gatherings: u32,
    /// Owned particles that changed rank.
    pub migrated: u64,
    /// Times every rank's particles were gathered on rank 0 (the output frames).
    pub frames_gathered: u32,
    /// Ghost fluid particles on this rank at the last step.
    pub ghosts: usize,
    /// Largest owned count over its mean at the last step.
    pub imbalance: f64,
}

/// This rank's share of the particles.
pub struct Decomposition<const D: usize> {
    axis: usize,
    /// Rank r owns the slab cuts[r] <= x[axis] < cuts[r + 1].
    cuts: Vec<f64>,
    /// Support radius 2h: the part of the ghost width every step needs.
    support: f64,
    /// The ghost width beyond the support (h).
    skin: f64,
    /// The farthest a particle has moved since the ghosts were gathered.
    moved: f64,
    pub halo: Halo,
    /// Global id of each local particle.
    pub gid: Vec<u64>,
    n_owned_walls: usize,
    n_fluid_global: u64,
    n_wall_global: u64,
    /// Positions of the owned fluid particles when the ghosts were last gathered.
    x_at_build: Vec<Vector<D>>,
    pub stats: DecompositionStats,
}

/// A particle's record in a message: gid, row, x, v, pressure, density, eta, shear,
/// frozen flag, frozen position, wall point, wall normal.
const fn record_width(d: usize) -> usize {
    7 + 5 * d
}

/// One particle's record as `pack` lays it out: global id, PPE row (-1 for a wall), x,
/// v, pressure, density, eta', shear rate, whether frozen and where, wall surface point
/// and normal. Every reader goes through these accessors.
#[derive(Clone, Copy)]
struct Record<'a, const D: usize>(&'a [f64]);

impl<const D: usize> Record<'_, D> {
    fn vector(&self, k: usize) -> Vector<D> {
        Vector::<D>::from_fn(|a, _| self.0[k + a])
    }
    fn gid(&self) -> u64 {
        self.0[0] as u64
    }
    fn row(&self) -> i32 {
        self.0[1] as i32
    }
    fn x(&self) -> Vector<D> {
        self.vector(2)
    }
    fn v(&self) -> Vector<D> {
        self.vector(2 + D)
    }
    fn pressure(&self) -> f64 {
        self.0[2 + 2 * D]
    }
    fn density(&self) -> f64 {
        self.0[3 + 2 * D]
    }
    fn eta(&self) -> f64 {
        self.0[4 + 2 * D]
    }
    fn shear(&self) -> f64 {
        self.0[5 + 2 * D]
    }
    fn frozen(&self) -> Option<Vector<D>> {
        (self.0[6 + 2 * D] != 0.0).then(|| self.vector(7 + 2 * D))
    }
    fn wall_surface(&self) -> WallSurface<D> {
        WallSurface { point: self.vector(7 + 3 * D), normal: self.vector(7 + 4 * D) }
    }
}

/// The records in a buffer of them.
fn records<const D: usize>(buf: &[f64]) -> Vec<Record<'_, D>> {
    buf.chunks_exact(record_width(D)).map(Record).collect()
}

/// The largest owned count over their mean (collective).
fn imbalance(n_owned: usize) -> f64 {
    let counts = mpi::allgather(n_owned as f64);
    let mean = counts.iter().sum::<f64>() / counts.len() as f64;
    counts.iter().cloned().fold(0.0, f64::max) / mean.max(1.0)
}

impl<const D: usize> Decomposition<D> {
    /// Splits the whole layout (the same on every rank) into this rank's share.
    /// `support` is 2h; `skin`, the ghost width beyond it (a Verlet list's skin: h).
    pub fn new(p: &mut Particles<D>, c: &mut Carried<D>, support: f64, skin: f64) -> Result<Decomposition<D>, String> {
        let axis = (0..D - 1).find(|&a| p.periods[a].is_none()).ok_or_else(|| {
            "mpirun with more than one rank needs a horizontal axis that is not periodic to cut the domain along".to_string()
        })?;
        let n = p.len();
        let mut d = Decomposition {
            axis,
            cuts: Vec::new(),
            support,
            skin,
            moved: 0.0,
            halo: Halo::serial(p.n_fluid),
            gid: (0..n as u64).collect(),
            n_owned_walls: p.n_wall(),
            n_fluid_global: p.n_fluid as u64,
            n_wall_global: p.n_wall() as u64,
            x_at_build: Vec::new(),
            stats: DecompositionStats { ranks: mpi::size(), axis, ..Default::default() },
        };
        // Every rank holds the whole layout: the cuts come out the same everywhere.
        d.cuts = d.cuts_at_quantiles(p, false);
        let me = mpi::rank();
        // The whole layout's order is the global ids': what this rank keeps stays in it.
        let mine: Vec<bool> = (0..n).map(|i| d.owner(p.x[i][axis]) == me).collect();
        d.edit(p, c, &mine, &[], &[]);
        d.own_local(p);
        d.gather_ghosts(p, c);
        d.stats.imbalance = imbalance(d.halo.n_owned);
        Ok(d)
    }

    /// The start of a step. While no particle can have come within the support of
    /// one it holds no copy of (twice the farthest move since the ghosts were gathered,
    /// plus the next step's, inside the skin), the ghosts' positions, velocities,
    /// pressures and densities are refreshed and the local order is kept (so is the
    /// neighbour list: returns false). Otherwise (true): migration to the owners of the
    /// slabs the particles are in now, new cuts when the counts have drifted apart,
    /// fresh ghosts. The skin is a Verlet list's: one gathering serves several steps.
    /// Err when a particle moved farther than the skin allowed within one step.
    pub fn redistribute(&mut self, p: &mut Particles<D>, c: &mut Carried<D>) -> Result<bool, String> {
        // The nearest periodic image: a particle that wrapped around moved by little.
        let moved = self.x_at_build.iter().zip(&p.x).map(|(a, b)| separation(a, b, &p.periods).norm()).fold(0.0, f64::max);
        let moved = mpi::reduce(moved, mpi::Op::Max);
        if 2.0 * moved > self.skin * (1.0 + 1e-9) {
            return Err(format!(
                "a particle moved {moved:.3e} m since the ghosts were gathered, more than half the ghost skin {:.3e} m: the step is too long for the decomposition (lower time.cfl)",
                self.skin
            ));
        }
        let step = (moved - self.moved).max(0.0);
        self.moved = moved;
        if 2.0 * (moved + 2.0 * step) < self.skin {
            let nf = p.n_fluid;
            self.halo.refresh_vectors(&mut p.x[..nf]);
            self.halo.refresh_vectors(&mut p.v[..nf]);
            self.halo.refresh(&mut p.pressure, Ghosts::Fluid);
            self.halo.refresh(&mut p.density, Ghosts::Fluid);
            return Ok(false);
        }
        self.moved = 0.0;
        self.stats.gatherings += 1;
        self.stats.imbalance = imbalance(self.halo.n_owned);
        if self.stats.imbalance > 1.0 + REBALANCE_TOLERANCE {
            self.cuts = self.cuts_at_quantiles(p, true);
            self.stats.rebalances += 1;
        }
        let size = mpi::size();
        let me = mpi::rank();
        // Owned particles that stay are kept in place; ghosts are dropped; those that
        // cross a cut are packed and sent to their new owners.
        let (nf, now, n_fluid) = (self.halo.n_owned, self.n_owned_walls, p.n_fluid);
        let mut keep = vec![false; p.len()];
        let mut by_rank: Vec<Vec<usize>> = vec![Vec::new(); size];
        for i in (0..nf).chain(n_fluid..n_fluid + now) {
            let r = self.owner(p.x[i][self.axis]);
            if r == me {
                keep[i] = true;
            } else {
                by_rank[r].push(i);
                self.stats.migrated += 1;
            }
        }
        let counts: Vec<usize> = by_rank.iter().map(|l| l.len() * record_width(D)).collect();
        let send: Vec<f64> = by_rank.iter().flat_map(|l| self.pack(p, c, l)).collect();
        let (arrived, _) = mpi::alltoallv(&send, &counts);
        let nfg = self.n_fluid_global;
        let (fluid, walls): (Vec<Record<D>>, Vec<Record<D>>) = records::<D>(&arrived).into_iter().partition(|r| r.gid() < nfg);
        self.edit(p, c, &keep, &fluid, &walls);
        self.own_local(p);
        // No particle lost or doubled on the way: the owned counts add up to the layout's.
        let mut owned = [self.halo.n_owned as f64, self.n_owned_walls as f64];
        mpi::allreduce(&mut owned, mpi::Op::Sum);
        if owned != [self.n_fluid_global as f64, self.n_wall_global as f64] {
            return Err(format!(
                "the migration left {} fluid and {} wall particles owned, not {} and {}",
                owned[0], owned[1], self.n_fluid_global, self.n_wall_global
            ));
        }
        self.gather_ghosts(p, c);
        Ok(true)
    }

    /// The slab a position along the axis falls in.
    fn owner(&self, x: f64) -> usize {
        // cuts has size + 1 entries, the first -inf and the last +inf.
        self.cuts.partition_point(|&c| c <= x).saturating_sub(1).min(mpi::size() - 1)
    }

    /// Cuts at the count quantiles of the fluid particles along the axis: of this
    /// rank's own ones reduced over the ranks (`reduced`), or of all local ones (the
    /// first split, when every rank holds the whole layout).
    fn cuts_at_quantiles(&self, p: &Particles<D>, reduced: bool) -> Vec<f64> {
        let size = mpi::size();
        let owned = if reduced { self.halo.n_owned } else { p.n_fluid };
        let a = self.axis;
        let mut lo = p.x[..owned].iter().map(|x| x[a]).fold(f64::INFINITY, f64::min);
        let mut hi = p.x[..owned].iter().map(|x| x[a]).fold(f64::NEG_INFINITY, f64::max);
        if reduced {
            lo = mpi::reduce(lo, mpi::Op::Min);
            hi = mpi::reduce(hi, mpi::Op::Max);
        }
        let bins = BINS_PER_RANK * size;
        let span = (hi - lo).max(1e-12);
        let mut hist = vec![0.0; bins];
        for x in &p.x[..owned] {
            let b = (((x[a] - lo) / span) * bins as f64) as usize;
            hist[b.min(bins - 1)] += 1.0;
        }
        if reduced {
            mpi::allreduce(&mut hist, mpi::Op::Sum);
        }
        let total: f64 = hist.iter().sum();
        let mut cuts = vec![f64::NEG_INFINITY];
        let (mut cum, mut b) = (0.0, 0);
        for r in 1..size {
            let target = total * r as f64 / size as f64;
            while b < bins && cum + hist[b] <= target {
                cum += hist[b];
                b += 1;
            }
            cuts.push(lo + span * b as f64 / bins as f64);
        }
        cuts.push(f64::INFINITY);
        cuts
    }

    /// Records of the local particles `which`.
    fn pack(&self, p: &Particles<D>, c: &Carried<D>, which: &[usize]) -> Vec<f64> {
        let mut out = Vec::with_capacity(which.len() * record_width(D));
        for &i in which {
            let fluid = i < p.n_fluid;
            out.push(self.gid[i] as f64);
            out.push(if fluid { self.halo.row_of(i) as f64 } else { -1.0 });
            out.extend(p.x[i].iter());
            out.extend(p.v[i].iter());
            out.push(p.pressure[i]);
            out.push(p.density[i]);
            let scalar = |v: &Option<&mut Vec<f64>>| if fluid { v.as_ref().map_or(0.0, |v| v[i]) } else { 0.0 };
            out.push(scalar(&c.eta));
            out.push(scalar(&c.shear));
            let frozen = if fluid { c.frozen.as_ref().and_then(|f| f[i]) } else { None };
            out.push(frozen.is_some() as u8 as f64);
            out.extend(frozen.unwrap_or_else(Vector::zeros).iter());
            let s = if fluid { WallSurface { point: Vector::zeros(), normal: Vector::zeros() } } else { p.wall_surface[i - p.n_fluid] };
            out.extend(s.point.iter());
            out.extend(s.normal.iter());
        }
        out
    }

    /// Every local particle is now owned (no ghost, after the split or a migration): the
    /// owned counts, the rows numbered after the lower ranks', and the positions the skin
    /// is measured from.
    fn own_local(&mut self, p: &Particles<D>) {
        self.halo.n_owned = p.n_fluid;
        self.n_owned_walls = p.n_wall();
        let first = mpi::exclusive_prefix_sum(p.n_fluid) as i32;
        self.halo.first_row = first;
        self.halo.row = (0..p.n_fluid as i32).map(|i| first + i).collect();
        self.x_at_build = p.x[..p.n_fluid].to_vec();
    }

    /// Sends each owned particle within the ghost width of another rank's slab to that
    /// rank, and places the ghosts received: fluid ghosts after the owned fluid, wall
    /// ghosts after the owned walls. Records the pattern in `halo`.
    fn gather_ghosts(&mut self, p: &mut Particles<D>, c: &mut Carried<D>) {
        let size = mpi::size();
        let me = mpi::rank();
        let width = self.support + self.skin;
        let (nf, now) = (self.halo.n_owned, self.n_owned_walls);
        let mut send: Vec<Vec<u32>> = vec![Vec::new(); size];
        let mut send_fluid = vec![0; size];
        let (cuts, axis) = (&self.cuts, self.axis);
        let ranks_near = |x: f64| (0..size).filter(move |&r| r != me && x >= cuts[r] - width && x < cuts[r + 1] + width);
        for i in 0..nf {
            ranks_near(p.x[i][axis]).for_each(|r| send[r].push(i as u32));
        }
        for (f, list) in send_fluid.iter_mut().zip(&send) {
            *f = list.len();
        }
        for i in nf..nf + now {
            ranks_near(p.x[i][axis]).for_each(|r| send[r].push(i as u32));
        }
        let w = record_width(D);
        let counts: Vec<usize> = send.iter().map(|l| l.len() * w).collect();
        let buf: Vec<f64> = send.iter().flat_map(|l| self.pack(p, c, &l.iter().map(|&i| i as usize).collect::<Vec<_>>())).collect();
        let (recv, recv_counts) = mpi::alltoallv(&buf, &counts);
        let records = records::<D>(&recv);
        let nfg = self.n_fluid_global;
        let is_fluid = |r: &Record<D>| r.gid() < nfg;
        // The new order: owned fluid, ghost fluid (by source rank), owned walls, ghost walls.
        let (ghost_fluid, ghost_walls): (Vec<Record<D>>, Vec<Record<D>>) = records.iter().partition(|r| is_fluid(r));
        let n_ghost_fluid = ghost_fluid.len();
        self.edit(p, c, &vec![true; p.len()], &ghost_fluid, &ghost_walls);
        let n_fluid = p.n_fluid;
        // Where each source's ghosts landed, in the order it sent them.
        let mut recv_lists = vec![Vec::new(); size];
        let mut recv_fluid = vec![0; size];
        let (mut fluid_at, mut wall_at, mut k) = (nf, n_fluid + now, 0);
        for (r, &cnt) in recv_counts.iter().enumerate() {
            for _ in 0..cnt / w {
                if is_fluid(&records[k]) {
                    recv_lists[r].push(fluid_at as u32);
                    fluid_at += 1;
                    recv_fluid[r] += 1;
                } else {
                    recv_lists[r].push(wall_at as u32);
                    wall_at += 1;
                }
                k += 1;
            }
        }
        // The owned walls now sit after the ghost fluid.
        for (list, &f) in send.iter_mut().zip(&send_fluid) {
            list[f..].iter_mut().for_each(|i| *i += n_ghost_fluid as u32);
        }
        self.halo.send = send;
        self.halo.send_fluid = send_fluid;
        self.halo.recv = recv_lists;
        self.halo.recv_fluid = recv_fluid;
        self.stats.ghosts = n_ghost_fluid;
    }

    /// Rebuilds the local arrays: the particles `keep` marks, in order, with the
    /// `fluid` records after the kept fluid and the `walls` records after the kept walls.
    fn edit(&mut self, p: &mut Particles<D>, c: &mut Carried<D>, keep: &[bool], fluid: &[Record<D>], walls: &[Record<D>]) {
        let nf = p.n_fluid;
        let (fluid_keep, wall_keep) = keep.split_at(nf);
        // A per-particle array: kept fluid, new fluid, kept walls, new walls.
        fn all<'r, T: Copy, const D: usize>(
            old: &[T],
            nf: usize,
            keep: &[bool],
            fluid: &[Record<'r, D>],
            walls: &[Record<'r, D>],
            f: impl Fn(&Record<'r, D>) -> T,
        ) -> Vec<T> {
            let kept = |range: std::ops::Range<usize>| range.filter(|&i| keep[i]).map(|i| old[i]);
            let mut out = Vec::with_capacity(old.len());
            out.extend(kept(0..nf));
            out.extend(fluid.iter().map(&f));
            out.extend(kept(nf..old.len()));
            out.extend(walls.iter().map(&f));
            out
        }
        // An array of one kind (fluid only, or walls only): kept, then new.
        fn one_kind<'r, T: Copy, const D: usize>(
            old: &[T],
            keep: &[bool],
            fluid: &[Record<'r, D>],
            f: impl Fn(&Record<'r, D>) -> T,
        ) -> Vec<T> {
            old.iter().zip(keep).filter(|(_, &k)| k).map(|(v, _)| *v).chain(fluid.iter().map(f)).collect()
        }

        p.x = all(&p.x, nf, keep, fluid, walls, Record::x);
        p.v = all(&p.v, nf, keep, fluid, walls, Record::v);
        p.pressure = all(&p.pressure, nf, keep, fluid, walls, Record::pressure);
        p.density = all(&p.density, nf, keep, fluid, walls, Record::density);
        self.gid = all(&self.gid, nf, keep, fluid, walls, Record::gid);
        p.wall_surface = one_kind(&p.wall_surface, wall_keep, walls, Record::wall_surface);
        self.halo.row = one_kind(&self.halo.row, fluid_keep, fluid, Record::row);
        if let Some(eta) = c.eta.as_deref_mut() {
            *eta = one_kind(eta, fluid_keep, fluid, Record::eta);
        }
        if let Some(shear) = c.shear.as_deref_mut() {
            *shear = one_kind(shear, fluid_keep, fluid, Record::shear);
        }
        if let Some(frozen) = c.frozen.as_deref_mut() {
            *frozen = one_kind(frozen, fluid_keep, fluid, Record::frozen);
        }
        p.n_fluid = fluid_keep.iter().filter(|&&k| k).count() + fluid.len();
    }

    /// The owned particles (fluid and walls) of every rank in global-id order, on rank
    /// 0: for each global id, its record (None on the other ranks).
    pub fn gather(&mut self, p: &Particles<D>, c: &Carried<D>) -> Option<Vec<f64>> {
        self.stats.frames_gathered += 1;
        let nf = self.halo.n_owned;
        let which: Vec<usize> = (0..nf).chain(p.n_fluid..p.n_fluid + self.n_owned_walls).collect();
        let all = mpi::gather(&self.pack(p, c, &which))?;
        let w = record_width(D);
        let n = (self.n_fluid_global + self.n_wall_global) as usize;
        // Each global id exactly once: a migration that lost or doubled a particle is a
        // bug that must not reach the output.
        assert_eq!(all.len(), n * w, "the ranks hold {} particles, not {n}", all.len() / w);
        let mut seen = vec![false; n];
        for r in records::<D>(&all) {
            let g = r.gid() as usize;
            assert!(g < n && !seen[g], "particle {g} is held by two ranks, or is no particle");
            seen[g] = true;
        }
        Some(all)
    }
}

/// Reads gathered records (see `Decomposition::gather`) into the particles of a whole
/// layout, each at its global id.
pub fn write_gathered<const D: usize>(p: &mut Particles<D>, c: &mut Carried<D>, buf: &[f64]) {
    for r in records::<D>(buf) {
        let g = r.gid() as usize;
        p.x[g] = r.x();
        p.v[g] = r.v();
        p.pressure[g] = r.pressure();
        p.density[g] = r.density();
        if g < p.n_fluid {
            if let Some(eta) = c.eta.as_deref_mut() {
                eta[g] = r.eta();
            }
            if let Some(shear) = c.shear.as_deref_mut() {
                shear[g] = r.shear();
            }
            if let Some(frozen) = c.frozen.as_deref_mut() {
                frozen[g] = r.frozen();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rank that holds no wall takes walls in (a rebalance moved a cut over them):
    /// the per-particle arrays and the wall surfaces grow alike.
    #[test]
    fn walls_arriving_at_a_rank_without_walls_are_kept() {
        let fluid: Vec<Vector<2>> = (0..4).map(|i| Vector::<2>::new(i as f64, 0.5)).collect();
        let mut p = Particles::for_test(&fluid, &[]);
        let mut c = Carried { eta: None, shear: None, frozen: None };
        let mut d = Decomposition::new(&mut p, &mut c, 2.0, 1.0).unwrap();
        let other = Particles::for_test(&[], &[Vector::<2>::new(9.0, -0.5)]);
        let buf = d.pack(&other, &c, &[0]);
        let wall = records::<2>(&buf);
        d.edit(&mut p, &mut c, &[true; 4], &[], &wall);
        assert_eq!((p.n_fluid, p.len(), p.wall_surface.len(), d.gid.len()), (4, 5, 1, 5));
        assert_eq!(p.x[4], Vector::<2>::new(9.0, -0.5));
        assert_eq!(p.pressure.len(), 5);
        assert_eq!(p.density.len(), 5);
    }
}

//! The messages of a distributed solve, over rsmpi: gathers to rank 0, reductions, and the
//! halo exchange of unknowns by global id.

use mpi::datatype::{Partition, PartitionMut};
use mpi::traits::*;

/// Counts and displacements of a variable-count collective.
fn layout(counts: &[i32]) -> Vec<i32> {
    counts
        .iter()
        .scan(0, |at, &c| {
            let d = *at;
            *at += c;
            Some(d)
        })
        .collect()
}

/// Every rank's `local`, concatenated in rank order on rank 0 (`None` elsewhere).
pub fn gather<C: Communicator, T: Equivalence + Clone + Default>(
    world: &C,
    local: &[T],
) -> Option<Vec<T>> {
    let root = world.process_at_rank(0);
    let n = local.len() as i32;
    if world.rank() == 0 {
        let mut counts = vec![0i32; world.size() as usize];
        root.gather_into_root(&n, &mut counts[..]);
        let displs = layout(&counts);
        let total = counts.iter().map(|&c| c as usize).sum();
        let mut all = vec![T::default(); total];
        let mut part = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
        root.gather_varcount_into_root(local, &mut part);
        Some(all)
    } else {
        root.gather_into(&n);
        root.gather_varcount_into(local);
        None
    }
}

/// The element-wise sum over ranks.
pub fn sum<C: Communicator, const N: usize>(world: &C, local: [f64; N]) -> [f64; N] {
    reduce(world, local, mpi::collective::SystemOperation::sum())
}

/// The element-wise maximum over ranks.
pub fn max<C: Communicator, const N: usize>(world: &C, local: [f64; N]) -> [f64; N] {
    reduce(world, local, mpi::collective::SystemOperation::max())
}

fn reduce<C: Communicator, const N: usize>(
    world: &C,
    local: [f64; N],
    op: mpi::collective::SystemOperation,
) -> [f64; N] {
    let mut out = [0.0; N];
    world.all_reduce_into(&local[..], &mut out[..], op);
    out
}

/// Every rank's `value`, in rank order, on every rank.
pub fn all_gather<C: Communicator, T: Equivalence + Clone + Default>(
    world: &C,
    value: T,
) -> Vec<T> {
    let mut all = vec![T::default(); world.size() as usize];
    world.all_gather_into(&value, &mut all[..]);
    all
}

/// What other ranks answer for the keys `wanted`: `owner(key)` is the rank that knows, and
/// `answer(key)` its answer there. Two all-to-all exchanges: the keys each rank wants from
/// each other, then the answers back, in `wanted`'s order.
pub fn fetch<C: Communicator, T: Equivalence + Clone + Default>(
    world: &C,
    wanted: &[u32],
    owner: impl Fn(u32) -> usize,
    answer: impl Fn(u32) -> T,
) -> Vec<T> {
    let ranks = world.size() as usize;
    // the requests grouped by owner, remembering where each answer goes
    let mut by_owner: Vec<Vec<(u32, usize)>> = vec![Vec::new(); ranks];
    for (k, &key) in wanted.iter().enumerate() {
        by_owner[owner(key)].push((key, k));
    }
    let send_counts: Vec<i32> = by_owner.iter().map(|v| v.len() as i32).collect();
    let keys: Vec<u32> = by_owner.iter().flatten().map(|e| e.0).collect();
    let mut recv_counts = vec![0i32; ranks];
    world.all_to_all_into(&send_counts[..], &mut recv_counts[..]);
    let (sd, rd) = (layout(&send_counts), layout(&recv_counts));
    let asked_total = recv_counts.iter().map(|&c| c as usize).sum();
    let mut asked = vec![0u32; asked_total];
    world.all_to_all_varcount_into(
        &Partition::new(&keys[..], &send_counts[..], &sd[..]),
        &mut PartitionMut::new(&mut asked[..], &recv_counts[..], &rd[..]),
    );
    let answers: Vec<T> = asked.iter().map(|&key| answer(key)).collect();
    let mut got = vec![T::default(); keys.len()];
    world.all_to_all_varcount_into(
        &Partition::new(&answers[..], &recv_counts[..], &rd[..]),
        &mut PartitionMut::new(&mut got[..], &send_counts[..], &sd[..]),
    );
    let mut out = vec![T::default(); wanted.len()];
    for (value, &(_, k)) in got.into_iter().zip(by_owner.iter().flatten()) {
        out[k] = value;
    }
    out
}

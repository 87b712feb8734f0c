//! The sparse pruned belief update (`PrunedUpdater`, eqs. 14–17) allocates nothing
//! once its buffers have grown: a counting global allocator checks a 200-step
//! belief-tracking loop on the 64-cell corridor after a warm-up pass over the same
//! steps. Its own test binary without libtest's harness (`harness = false`), so no
//! other thread allocates while it counts.

use roam_plan::pomdp::belief::{PrunedUpdater, SparseBelief, update_exact};
use roam_plan::pomdp::corridor::corridor;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    let p = corridor(64).flatten().unwrap();
    let mut start = vec![0.0; p.n_states];
    start[p.state_index(&[0, 0])] = 0.5;
    start[p.state_index(&[0, 1])] = 0.5;
    // A fixed walk to the right with the most likely reading each step (chosen with
    // the plain update), staying at the far wall once there.
    let mut steps = Vec::new();
    let mut dense = start.clone();
    for _ in 0..200 {
        let pz = |z| update_exact(&p, &dense, 1, z).map_or(0.0, |r| r.1);
        let z = (0..p.n_obs).max_by(|&x, &y| pz(x).total_cmp(&pz(y))).unwrap();
        dense = update_exact(&p, &dense, 1, z).unwrap().0;
        steps.push(z);
    }
    let mut updater = PrunedUpdater::new(&p);
    let (mut a, mut b) = (SparseBelief::default(), SparseBelief::default());
    let track = |updater: &mut PrunedUpdater, a: &mut SparseBelief, b: &mut SparseBelief| {
        *a = SparseBelief::from_dense(&start);
        for &z in &steps {
            updater.update(&p, a, 1, z, b).expect("the most likely reading has P > 0");
            std::mem::swap(a, b);
        }
    };
    track(&mut updater, &mut a, &mut b); // warm-up: the buffers grow to their size
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    track(&mut updater, &mut a, &mut b);
    let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
    // `from_dense` builds the start belief afresh (one allocation); the updates add none.
    assert!(during <= 1, "200 sparse pruned updates allocated {during} times (1 is the start belief)");
    let want = SparseBelief::from_dense(&dense);
    assert_eq!(a.entries.len(), want.entries.len());
    assert!(a.entries.iter().zip(&want.entries).all(|(x, y)| x.0 == y.0 && (x.1 - y.1).abs() < 1e-9));
    println!("belief_no_allocation: ok (200 updates, {during} allocation: the start belief)");
}

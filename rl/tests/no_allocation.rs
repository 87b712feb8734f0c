//! The learner's steady state allocates nothing: sampling a minibatch into a
//! preallocated [`Batch`] and one update of each algorithm, after warm-up, make no
//! heap allocation of roam's, nor does reducing an observation (min-pooling, NMF) (issue 3: "preallocated buffers, no allocation per
//! update in steady state"). A counting global allocator checks it. This file is
//! its own test binary without libtest's harness (`harness = false`), so no
//! thread but the agents' own is alive to allocate: the count covers the calling
//! thread and the two-thread agent's pool alike.
//!
//! What remains is the `gemm` crate's: on every matrix product gemm-common 0.19
//! allocates a `Vec<bool>` of packing flags (`mc / MR` bytes, alignment 1;
//! `gemm.rs`, `did_pack_lhs`) and, when it packs an operand, a cache-line-aligned
//! scratch buffer (`dyn_stack::MemBuffer`, alignment 128). Two small allocations
//! cost well under a microsecond against a product of tens of microseconds, so
//! they are counted apart — by their layouts, which roam's own buffers (`f32`,
//! `usize` vectors) never have — rather than patched out of the dependency. The
//! two-thread TD3 update hands itself to its rayon pool through rayon's injector
//! queue, which allocates one block per 63 hand-offs, and crossbeam's deque and epoch
//! bookkeeping allocates now and then: a few are allowed (see `main`).

use roam_rl::agent::Agent;
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::ddqn::{Ddqn, DdqnConfig};
use roam_rl::nmf::{EncodeParams, NmfBasis, NmfReducer};
use roam_rl::reducer::Reducer;
use roam_rl::reduction::{MinPool, StateReducer};
use roam_rl::replay::{Batch, Replay, Transition};
use roam_rl::td3::{Td3, Td3Config};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

/// Allocations that do not have the layout of gemm's per-product scratch.
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Byte-aligned allocations of at most 4 KiB (gemm's flag vector) and ones
/// aligned to 64 bytes or more (gemm's packing buffer).
static GEMM_SCRATCH: AtomicU64 = AtomicU64::new(0);

fn count(layout: Layout) {
    let gemm = (layout.align() == 1 && layout.size() <= 4096) || layout.align() >= 64;
    let counter = if gemm { &GEMM_SCRATCH } else { &ALLOCATIONS };
    counter.fetch_add(1, Ordering::Relaxed);
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(Layout::from_size_align(new_size, layout.align()).unwrap_or(layout));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const OBS: usize = 6;
const ACT: usize = 2;
const BATCH: usize = 32;

/// Allocations made by `f`: (roam's, gemm's scratch).
fn allocations(mut f: impl FnMut()) -> (u64, u64) {
    let before = (ALLOCATIONS.load(Ordering::SeqCst), GEMM_SCRATCH.load(Ordering::SeqCst));
    f();
    (ALLOCATIONS.load(Ordering::SeqCst) - before.0, GEMM_SCRATCH.load(Ordering::SeqCst) - before.1)
}

fn replay() -> Replay {
    let mut rb = Replay::new(1000, OBS, ACT, 7).unwrap();
    for i in 0..500 {
        let x = (i as f32 * 0.37).sin();
        let obs = [x; OBS];
        // On the DDQN grid of 5 bins per dimension, so every algorithm accepts it.
        let action = [[-1.0, -0.5, 0.0, 0.5, 1.0][i % 5]; ACT];
        rb.push(Transition {
            obs: &obs,
            action: &action,
            reward: x,
            next_obs: &obs,
            terminated: i % 50 == 49,
            steps: 1 + (i % 3) as u32,
        })
        .unwrap();
    }
    rb
}

/// Samples and updates `agent` 20 times to warm up, then counts 50 more rounds.
fn steady_state_allocations(agent: &mut dyn Agent) -> (u64, u64) {
    let mut rb = replay();
    let mut batch = Batch::new(BATCH, OBS, ACT);
    let mut round = || {
        rb.sample(&mut batch).unwrap();
        agent.update(&batch);
    };
    for _ in 0..20 {
        round();
    }
    allocations(|| {
        for _ in 0..50 {
            round();
        }
    })
}

fn main() {
    // The laser reducers run every env step: neither allocates (NMF's scratch is on the
    // stack). Measured first, while no agent's thread pool is alive: the counter counts
    // every thread, and a two-thread agent's pool may still allocate as it winds down.
    let basis = std::sync::Arc::new(
        NmfBasis::from_rows(12, 4, &(0..48).map(|i| (i % 7) as f32 + 0.5).collect::<Vec<_>>()).unwrap(),
    );
    let reducers = [
        Reducer::MinPool(MinPool::new(16, 12, 4).unwrap()),
        Reducer::Nmf(NmfReducer::new(16, basis, EncodeParams { iters: 20, tol: 1e-3 }).unwrap()),
    ];
    let obs: Vec<f32> = (0..16).map(|i| 0.1 + (i % 5) as f32 * 0.2).collect();
    let mut out = vec![0.0f32; 8];
    for r in &reducers {
        r.reduce(&obs, &mut out); // warm: the measured calls are the steady state
        let (roam, _) = allocations(|| {
            for _ in 0..50 {
                r.reduce(&obs, &mut out);
            }
        });
        assert_eq!(roam, 0, "{:?}: {roam} heap allocations in 50 reductions", r.kind());
    }
    let hidden = vec![16, 16];
    let td3 = Td3Config { hidden: hidden.clone(), batch_size: BATCH, ..Default::default() };
    let ddpg = DdpgConfig { hidden: hidden.clone(), batch_size: BATCH, ..Default::default() };
    let ddqn = DdqnConfig { hidden, batch_size: BATCH, bins: 5, ..Default::default() };
    let two_threads = Td3Config { threads: 2, ..td3.clone() };
    // (name, agent, allocations allowed in 50 rounds). The two-thread TD3 hands each
    // update to its rayon pool: rayon's injector allocates a block per 63 hand-offs,
    // and crossbeam's deque and epoch bookkeeping allocates now and then (a CI-like
    // run once saw 2 in 50 rounds, not 1): a small allowance, far below the 50 that
    // one allocation per update would make. Each agent is built just before it is
    // measured: a pool's threads allocate as they start.
    type Build = Box<dyn FnOnce() -> Box<dyn Agent>>;
    let agents: Vec<(&str, Build, u64)> = vec![
        ("td3", Box::new(|| Box::new(Td3::new(OBS, ACT, td3, 1))), 0),
        ("ddpg", Box::new(|| Box::new(Ddpg::new(OBS, ACT, ddpg, 1))), 0),
        ("ddqn", Box::new(|| Box::new(Ddqn::new(OBS, ACT, ddqn, 1))), 0),
        ("td3, two threads", Box::new(|| Box::new(Td3::new(OBS, ACT, two_threads, 1))), 5),
    ];
    for (name, build, allowed) in agents {
        let mut agent = build();
        let (roam, gemm) = steady_state_allocations(agent.as_mut());
        assert!(roam <= allowed, "{name}: {roam} heap allocations in 50 steady-state sample + update rounds");
        // At most two per matrix product (a TD3 update makes ~34 products).
        assert!(gemm <= 50 * 2 * 40, "{name}: {gemm} allocations of gemm's layouts in 50 rounds");
        println!(
            "{name}: {roam} allocations in 50 sample + update rounds (allowed {allowed}), {gemm} of gemm's scratch"
        );
    }
    println!("no_allocation: sampling, updates and the laser reductions allocate nothing in steady state");
}

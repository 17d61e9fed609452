//! A gradient step allocates nothing but the GEMM libraries' packing buffers. Alone in its
//! test binary: the count is the whole process's.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use indoor_core::agents::DqnParams;
use indoor_core::games::Dynamics;
use indoor_core::layout::{Layout, builtin};
use indoor_core::mdp::Mdp;
use indoor_core::seed;
use indoor_dqn::net::{Minibatch, Native, QNetwork};
use indoor_dqn::obs::Observations;
use rand::RngExt;

/// Counts the allocations of the whole test binary.
struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

#[allow(unsafe_code)]
// SAFETY: forwards to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Products per seed of a gradient step and an acting forward pass, by the library that
/// computes them (`net::gemm_crate_takes`). matrixmultiply: the dense layer's forward (two
/// passes), dW3, dW2, dp2, dW1; acting, the dense layer and the Q layer (one row). The
/// `gemm` crate: the two convolutions' and the Q layer's forward (two passes), dW4, da3,
/// da2; acting, the two convolutions.
const MATRIXMULTIPLY_PRODUCTS: usize = 2 + 4 + 2;
const GEMM_CRATE_PRODUCTS: usize = 2 * 3 + 3 + 2;

#[test]
fn a_gradient_step_allocates_only_the_products_packing_buffers() {
    let l = Layout::parse("v3", builtin("v3").unwrap()).unwrap();
    let mdp = Mdp::build(&l, Dynamics::Random).unwrap();
    let obs = Observations::new(&l, &mdp).unwrap();
    let (seeds, rows) = (3, 32);
    let mut rng = seed::rng(&[9]);
    let mut b = Minibatch::default();
    for _ in 0..seeds * rows {
        b.x.extend_from_slice(obs.get(rng.random_range(0..mdp.n_states())));
        b.x_next
            .extend_from_slice(obs.get(rng.random_range(0..mdp.n_states())));
        b.actions.push(rng.random_range(0..4));
        b.rewards.push(rng.random_range(-1.0..1.0));
        b.discount.push(0.95);
        b.legal_next.push([1.0; 4]);
    }
    let params = DqnParams {
        batch_size: rows,
        ..DqnParams::default()
    };
    let mut init: Vec<_> = (0..seeds as u64).map(|k| seed::rng(&[k])).collect();
    let mut net = Native::new(obs.grid, &params, &mut init);
    let acting = &b.x[..seeds * obs.grid.len()];
    let mut q = vec![0.0; seeds * 4];
    // Warm up rayon's pool and the allocator.
    for _ in 0..3 {
        net.learn(&b).unwrap();
        net.q_values(acting, 1, &mut q).unwrap();
    }
    let mut per_step = Vec::new();
    for _ in 0..5 {
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        net.learn(&b).unwrap();
        net.q_values(acting, 1, &mut q).unwrap();
        net.sync_target().unwrap();
        per_step.push(ALLOCATIONS.load(Ordering::Relaxed) - before);
    }
    // The same every step: nothing grows or is allocated once in a while.
    assert!(per_step.iter().all(|&n| n == per_step[0]), "{per_step:?}");
    // matrixmultiply allocates one packing buffer per product; the gemm crate at most two
    // (its left and right operands', by its choice of blocking for this CPU's caches).
    let at_least = seeds * MATRIXMULTIPLY_PRODUCTS;
    let at_most = at_least + 2 * seeds * GEMM_CRATE_PRODUCTS;
    assert!(
        (at_least..=at_most).contains(&per_step[0]),
        "{} allocations a step, expected {at_least} to {at_most}",
        per_step[0]
    );
}

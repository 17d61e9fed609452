//! A gradient step allocates nothing but matrixmultiply's packing buffers (one per
//! product). Alone in its test binary: the count is the whole process's.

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

/// Products per seed: a gradient step runs two forward passes of 4 and a backward pass
/// of 7 (dW4, da3, dW3, da2, dW2, dp2, dW1), acting one forward pass.
const PRODUCTS_PER_LEARN: usize = 2 * 4 + 7;
const PRODUCTS_PER_ACT: usize = 4;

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
    let steps = 5;
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..steps {
        net.learn(&b).unwrap();
        net.q_values(acting, 1, &mut q).unwrap();
        net.sync_target().unwrap();
    }
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(
        allocations,
        steps * seeds * (PRODUCTS_PER_LEARN + PRODUCTS_PER_ACT)
    );
}

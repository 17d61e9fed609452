//! Tabular Q-learning (Watkins): off-policy, bootstraps on the best next action.
//!
//!   Q(s,a) ← Q(s,a) + α [ r + γ max_a' Q(s',a') − Q(s,a) ],   max_a' Q(s',·) = 0 if s' is terminal.

use crate::agents::{Episode, EpisodeOutcome, Streams, Trace, max_q};

/// Runs one training episode from the start state, updating `q` in place.
pub fn train_episode(
    q: &mut [f64],
    ep: &Episode,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    let mdp = ep.world.mdp;
    let (alpha, gamma) = (ep.agent.alpha, ep.agent.gamma);
    let mut s = 0;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    for step in 1..=ep.max_steps {
        let rows = mdp.rows(s);
        let a = rows.start
            + ep.agent
                .exploration
                .choose(&q[rows], ep.index, &mut rng.agent);
        let (s_next, r) = ep.world.step(s, a, &mut rng.env);
        trace.taken_rows.insert(a);
        trace.visited_states.insert(s_next);

        q[a] += alpha * (r + gamma * max_q(q, mdp.rows(s_next)) - q[a]);

        ret += r;
        s = s_next;
        if mdp.kind[s].is_terminal() {
            return EpisodeOutcome {
                ret,
                steps: step,
                truncated: false,
            };
        }
    }
    EpisodeOutcome {
        ret,
        steps: ep.max_steps,
        truncated: true,
    }
}

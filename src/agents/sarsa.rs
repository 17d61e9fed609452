//! Tabular SARSA: on-policy, bootstraps on the action actually taken next.
//!
//!   Q(s,a) ← Q(s,a) + α [ r + γ Q(s',a') − Q(s,a) ],   a' chosen in s' by the same rule,
//!   and Q(s',a') = 0 if s' is terminal.
//!
//! a' is chosen before the update and then taken, so the update uses the real next action.
//! When the step cap cuts the episode, the last update still bootstraps on the chosen a'.

use crate::agents::{Episode, EpisodeOutcome, Streams, Trace};

/// Runs one training episode from the start state, updating `q` in place.
pub fn train_episode(
    q: &mut [f64],
    ep: &Episode,
    rng: &mut Streams,
    trace: &mut Trace,
) -> EpisodeOutcome {
    let mdp = ep.world.mdp;
    let explore = &ep.agent.exploration;
    let (alpha, gamma) = (ep.agent.alpha, ep.agent.gamma);
    let mut s = 0;
    let mut ret = 0.0;
    trace.visited_states.insert(s);
    let rows = mdp.rows(s);
    let mut a = rows.start + explore.choose(&q[rows], ep.index, &mut rng.agent);
    for step in 1..=ep.max_steps {
        let (s_next, r) = ep.world.step(s, a, &mut rng.env);
        trace.taken_rows.insert(a);
        trace.visited_states.insert(s_next);
        ret += r;

        if mdp.kind[s_next].is_terminal() {
            q[a] += alpha * (r - q[a]);
            return EpisodeOutcome {
                ret,
                steps: step,
                truncated: false,
            };
        }
        let rows = mdp.rows(s_next);
        let a_next = rows.start + explore.choose(&q[rows], ep.index, &mut rng.agent);

        q[a] += alpha * (r + gamma * q[a_next] - q[a]);

        s = s_next;
        a = a_next;
    }
    EpisodeOutcome {
        ret,
        steps: ep.max_steps,
        truncated: true,
    }
}

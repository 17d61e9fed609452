//! The MDPs of a sweep's worlds under a variant set, and the matchings between them, built
//! once for the whole analysis.

use std::collections::HashMap;

use super::effective;

use crate::fidelity::Fidelity;
use crate::games::GameError;
use crate::mdp::Mdp;
use crate::plan::Sweep;
use crate::world::{MdpKey, WorldSpec};

/// For each state and each row of a target MDP, the matching state / row of a training MDP.
pub(super) struct Matching {
    pub(super) states: Vec<Option<u32>>,
    pub(super) rows: Vec<Option<u32>>,
    /// Every state and row matches itself (L trains on the target's own model; so does G
    /// when only σ differs): the training run's sets are already the target's.
    pub(super) identity: bool,
}

impl Matching {
    pub(super) fn new(target: &Mdp, train: &Mdp) -> Matching {
        let (states, rows) = (target.match_states(train), target.match_rows(train));
        let same = |m: &[Option<u32>], n: usize| {
            m.len() == n && m.iter().enumerate().all(|(i, &t)| t == Some(i as u32))
        };
        let identity = same(&states, train.n_states()) && same(&rows, train.n_rows());
        Matching {
            states,
            rows,
            identity,
        }
    }
}

/// MDPs by world (as a variant set builds them: `physics`, `teleport-noop`), and identity
/// matchings between them, built once.
pub(super) struct Models {
    pub(super) mdps: HashMap<MdpKey, Mdp>,
    /// (target, training) → the matching.
    pub(super) matches: HashMap<(MdpKey, MdpKey), Matching>,
}

impl Models {
    /// Builds the MDPs of every world of the sweep under every effective set of `fidelity`
    /// (one per agent type), and the matchings its comparisons need.
    pub(super) fn new(sweep: &Sweep, fidelity: Fidelity) -> Result<Models, GameError> {
        let mut models = Models {
            mdps: HashMap::new(),
            matches: HashMap::new(),
        };
        for c in &sweep.comparisons {
            for agent in &sweep.agents {
                let eff = effective(fidelity, c, agent);
                for w in [&c.target, &c.l_train, &c.g_train] {
                    if let std::collections::hash_map::Entry::Vacant(slot) =
                        models.mdps.entry(w.mdp_key(eff))
                    {
                        slot.insert(w.build_mdp(eff)?);
                    }
                }
                for train in [&c.l_train, &c.g_train] {
                    let pair = (c.target.mdp_key(eff), train.mdp_key(eff));
                    if !models.matches.contains_key(&pair) {
                        let (target, train) = (&models.mdps[&pair.0], &models.mdps[&pair.1]);
                        models.matches.insert(pair, Matching::new(target, train));
                    }
                }
            }
        }
        Ok(models)
    }

    pub(super) fn get(&self, w: &WorldSpec, eff: Fidelity) -> &Mdp {
        &self.mdps[&w.mdp_key(eff)]
    }
}

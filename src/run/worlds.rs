//! The models a set of runs needs, each built once: MDPs, δ-environments, row matchings.

use std::collections::HashMap;
use std::sync::Arc;

use crate::fidelity::{Fidelity, Variant};
use crate::games::StateCode;
use crate::games::pong::picture;
use crate::jump::PacmanJump;
use crate::mdp::Mdp;
use crate::noise::{DeltaEnv, Draw, EpisodeNoise, Generator, Noise, Sign, UnitNoise, World};
use crate::world::{MdpKey, WorldSpec};

use super::{RunError, RunSpec, validate};

/// A unit draw: (MDP, noise seed, sign rule, generator).
type UnitKey = (MdpKey, u64, Sign, Generator);

/// A row matching: (training MDP, target MDP, matched by picture for an aliased learner).
type RowMapKey = (MdpKey, MdpKey, bool);

/// The models a set of runs needs, each built once: MDPs, δ-environments, and the row
/// matching between a training MDP and a target MDP (and, under the variants, the PacMan
/// jump rules and the aliased Q keys).
#[derive(Default)]
pub struct Worlds {
    mdps: HashMap<MdpKey, Arc<Mdp>>,
    /// One unit draw per (MDP, noise seed, sign, generator), shared by every σ.
    units: HashMap<UnitKey, Arc<UnitNoise>>,
    /// The δ-environments: a unit draw at one σ (`Sigma::key`).
    noise: HashMap<(UnitKey, u64), Arc<DeltaEnv>>,
    /// Target rows → training Q entries, per (training MDP, target MDP, aliased).
    pub(super) row_maps: HashMap<RowMapKey, Arc<Vec<Option<u32>>>>,
    jumps: HashMap<MdpKey, Arc<PacmanJump>>,
    /// Per state of a Pong MDP, the first row of the first state with the same picture.
    pub(super) aliases: HashMap<MdpKey, Arc<Vec<u32>>>,
}

impl Worlds {
    pub fn new() -> Worlds {
        Worlds::default()
    }

    /// Builds whatever `spec` needs that is not built yet, its δ draws by the generator of
    /// the engine that runs it.
    pub fn prepare(&mut self, spec: &RunSpec) -> Result<(), RunError> {
        self.prepare_with(spec, spec.noise_generator())
    }

    /// [`Worlds::prepare`] with the δ draws by `generator`.
    pub fn prepare_with(&mut self, spec: &RunSpec, generator: Generator) -> Result<(), RunError> {
        let fidelity = spec.effective_fidelity();
        validate(spec, fidelity)?;
        let sign = noise_sign(fidelity);
        for w in std::iter::once(&spec.train).chain(&spec.targets) {
            let key = w.mdp_key(fidelity);
            if !self.mdps.contains_key(&key) {
                let mdp = w.build_mdp(fidelity)?;
                self.mdps.insert(key.clone(), Arc::new(mdp));
            }
            if w.sigma().is_zero() {
                continue;
            }
            if fidelity.contains(Variant::Jump)
                && !self.jumps.contains_key(&key)
                && let Some(jump) = PacmanJump::new(&self.mdps[&key])
            {
                self.jumps.insert(key.clone(), Arc::new(jump));
            }
            // Per-episode noise is drawn by the run itself, episode by episode.
            if fidelity.contains(Variant::NoisePerEpisode) {
                continue;
            }
            let ukey = (key.clone(), spec.noise_seed(), sign, generator);
            let nkey = (ukey.clone(), w.sigma().key());
            if !self.noise.contains_key(&nkey) {
                let unit = self.units.entry(ukey).or_insert_with(|| {
                    Arc::new(UnitNoise::with_sign(
                        &self.mdps[&key],
                        spec.noise_seed(),
                        sign,
                        generator,
                    ))
                });
                self.noise
                    .insert(nkey, Arc::new(DeltaEnv::scaled(unit.clone(), w.sigma())));
            }
        }
        let aliased = fidelity.contains(Variant::AliasedBall);
        let train_key = spec.train.mdp_key(fidelity);
        if aliased && !self.aliases.contains_key(&train_key) {
            let starts = alias_starts(&self.mdps[&train_key]);
            self.aliases.insert(train_key.clone(), Arc::new(starts));
        }
        for t in &spec.targets {
            let pair = (train_key.clone(), t.mdp_key(fidelity), aliased);
            if (aliased || pair.0 != pair.1) && !self.row_maps.contains_key(&pair) {
                let (train, target) = (&self.mdps[&pair.0], &self.mdps[&pair.1]);
                let map = if aliased {
                    match_rows_by(target, train, picture)
                } else {
                    target.match_rows(train)
                };
                self.row_maps.insert(pair, Arc::new(map));
            }
        }
        Ok(())
    }

    /// The exact MDP of a world (prepared before).
    pub fn mdp(&self, w: &WorldSpec) -> Result<&Arc<Mdp>, RunError> {
        self.mdp_with(w, Fidelity::EXACT)
    }

    /// The MDP of a world under an effective fidelity (prepared before).
    pub fn mdp_with(&self, w: &WorldSpec, fidelity: Fidelity) -> Result<&Arc<Mdp>, RunError> {
        self.mdps
            .get(&w.mdp_key(fidelity))
            .ok_or_else(|| RunError::NotPrepared(w.name()))
    }

    /// The per-episode noise of a noisy world under `noise-per-episode`, drawn by
    /// `generator`, else `None`. A run makes its own (the draw changes every episode); L and
    /// G of seed k make equal ones for the same target, since (generator, MDP identity,
    /// noise seed) is all it depends on.
    pub fn episode_noise(
        &self,
        w: &WorldSpec,
        noise_seed: u64,
        fidelity: Fidelity,
        generator: Generator,
    ) -> Result<Option<EpisodeNoise>, RunError> {
        if w.sigma().is_zero() || !fidelity.contains(Variant::NoisePerEpisode) {
            return Ok(None);
        }
        let mdp = self.mdp_with(w, fidelity)?;
        Ok(Some(EpisodeNoise::new(
            mdp,
            w.sigma(),
            noise_sign(fidelity),
            noise_seed,
            generator,
        )))
    }

    /// The world `w` of the exact model as seed `noise_seed` meets it: its MDP and, if noisy,
    /// that seed's δ draw by the block generator (prepared before). For learners outside
    /// this crate (`indoor-dqn`).
    pub fn exact_world<'a>(
        &'a self,
        w: &WorldSpec,
        noise_seed: u64,
    ) -> Result<World<'a>, RunError> {
        self.world(w, noise_seed, Fidelity::EXACT, Generator::Blocks, None)
    }

    /// The world to play in, its δ drawn by `generator`; `per_episode` is its
    /// [`Worlds::episode_noise`].
    pub(super) fn world<'a>(
        &'a self,
        w: &WorldSpec,
        noise_seed: u64,
        fidelity: Fidelity,
        generator: Generator,
        per_episode: Option<&'a EpisodeNoise>,
    ) -> Result<World<'a>, RunError> {
        let key = w.mdp_key(fidelity);
        let mdp = self.mdp_with(w, fidelity)?;
        if w.sigma().is_zero() {
            return Ok(World { mdp, noise: None });
        }
        let draw = match per_episode {
            Some(env) => Draw::PerEpisode(env),
            None => {
                let ukey = (key.clone(), noise_seed, noise_sign(fidelity), generator);
                let nkey = (ukey, w.sigma().key());
                Draw::Fixed(
                    self.noise
                        .get(&nkey)
                        .ok_or_else(|| RunError::NotPrepared(w.name()))?
                        .as_ref(),
                )
            }
        };
        let jump = if fidelity.contains(Variant::Jump) {
            self.jumps.get(&key).map(Arc::as_ref)
        } else {
            None
        };
        Ok(World {
            mdp,
            noise: Some(Noise { draw, jump }),
        })
    }

    /// Drops the δ-environments (they are per seed; MDPs are kept).
    pub fn clear_noise(&mut self) {
        self.units.clear();
        self.noise.clear();
    }
}

/// The sign rule of the δ values under a fidelity (`signed-noise`: clipped at 0).
pub fn noise_sign(fidelity: Fidelity) -> Sign {
    if fidelity.contains(Variant::SignedNoise) {
        Sign::Clipped
    } else {
        Sign::Abs
    }
}

/// For each state of a Pong MDP, the first row of the first state with the same picture
/// (`aliased-ball`, SPEC 8.6): the Q entries it shares. States of one picture have the same
/// paddle, so the same legal actions in the same order.
pub fn alias_starts(mdp: &Mdp) -> Vec<u32> {
    let mut first: HashMap<StateCode, usize> = HashMap::new();
    (0..mdp.n_states())
        .map(|s| {
            let c = *first.entry(picture(mdp.code[s])).or_insert(s);
            debug_assert_eq!(
                mdp.rows(c).map(|r| mdp.row_action[r]).collect::<Vec<_>>(),
                mdp.rows(s).map(|r| mdp.row_action[r]).collect::<Vec<_>>()
            );
            mdp.row_start[c]
        })
        .collect()
}

/// For each row of `target`, the row of `train` whose state has the same `key` (the first
/// such state) and the same action: how an aliased learner finds a target state's Q values.
pub fn match_rows_by(
    target: &Mdp,
    train: &Mdp,
    key: impl Fn(StateCode) -> StateCode,
) -> Vec<Option<u32>> {
    let mut first: HashMap<StateCode, usize> = HashMap::new();
    for (s, &c) in train.code.iter().enumerate() {
        first.entry(key(c)).or_insert(s);
    }
    let mut out = Vec::with_capacity(target.n_rows());
    for (s, &c) in target.code.iter().enumerate() {
        let t = first.get(&key(c)).copied();
        for r in target.rows(s) {
            let a = target.row_action[r];
            out.push(t.and_then(|t| {
                train
                    .rows(t)
                    .find(|&r2| train.row_action[r2] == a)
                    .map(|r2| r2 as u32)
            }));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::super::tests::{spec, world};
    use super::*;
    use crate::sigma::Sigma;

    #[test]
    fn each_model_is_built_once_and_shared_by_the_runs_that_need_it() {
        let clean = world("v2", "random", 0.0);
        let noisy = clean.at_sigma(Sigma::new(0.5).unwrap());
        let mut worlds = Worlds::new();
        worlds
            .prepare(&spec(noisy.clone(), vec![noisy.clone()], 0))
            .unwrap();
        let first = worlds.mdp(&clean).unwrap().clone();
        worlds
            .prepare(&spec(clean.clone(), vec![noisy.clone()], 0))
            .unwrap();
        // σ does not change the MDP: one build for both worlds.
        assert!(Arc::ptr_eq(&first, worlds.mdp(&noisy).unwrap()));
        assert_eq!(worlds.mdps.len(), 1);
        // One δ draw for the seed, shared by L (trained on it) and G (tested on it).
        assert_eq!(worlds.noise.len(), 1);
        assert!(
            worlds
                .exact_world(&noisy, spec(clean.clone(), vec![], 0).noise_seed())
                .is_ok()
        );
        // Another seed's draw was not made.
        let other = spec(clean.clone(), vec![], 1).noise_seed();
        assert!(matches!(
            worlds.exact_world(&noisy, other),
            Err(RunError::NotPrepared(_))
        ));
        worlds.clear_noise();
        assert!(worlds.noise.is_empty() && worlds.units.is_empty());
        assert_eq!(worlds.mdps.len(), 1);
    }

    /// A lockstep run's δ draw is the hashed generator's, a sequential run's the block
    /// generator's: both are kept, each found by the generator asked for, and they differ.
    #[test]
    fn each_engine_plays_the_draws_of_its_own_generator() {
        use crate::run::Engine;
        let noisy = world("v2", "random", 0.5);
        let sequential = spec(noisy.clone(), vec![noisy.clone()], 0);
        let mut lockstep = sequential.clone();
        lockstep.engine = Engine::Lockstep;
        assert_eq!(sequential.noise_generator(), Generator::Blocks);
        assert_eq!(lockstep.noise_generator(), Generator::Hashed);
        let mut worlds = Worlds::new();
        worlds.prepare(&sequential).unwrap();
        worlds.prepare(&lockstep).unwrap();
        assert_eq!(worlds.units.len(), 2);
        let f = Fidelity::EXACT;
        let seed = sequential.noise_seed();
        let row_of = |generator| {
            let w = worlds.world(&noisy, seed, f, generator, None).unwrap();
            let Some(Noise {
                draw: Draw::Fixed(env),
                ..
            }) = w.noise
            else {
                panic!("a fixed draw");
            };
            assert_eq!(env.generator(), generator);
            let mut row = Vec::new();
            env.abs_delta_row(3, &mut row);
            row
        };
        let (blocks, hashed) = (row_of(Generator::Blocks), row_of(Generator::Hashed));
        assert_eq!(blocks.len(), hashed.len());
        assert!(blocks.iter().zip(&hashed).all(|(a, b)| a != b));
        // The engines outside this crate play the block generator's draw.
        assert!(worlds.exact_world(&noisy, seed).is_ok());
    }
}

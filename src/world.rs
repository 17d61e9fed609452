//! A world to train or test in: a parsed layout, the game's dynamics and a noise level σ,
//! made by one function ([`WorldSpec::build`]) for the sweep file, the command line and any
//! other front end, and carried parsed from there on: to the plan, the workers and the
//! analysis. Only serialization sees the layout as text: a spec is written as it always was
//! (layout name, layout text, dynamics, σ) and reading one parses its layout once, there.

use std::hash::{Hash, Hasher};
use std::sync::Arc;

use crate::fidelity::{Fidelity, Variant};
use crate::games::{Dynamics, Game, GameError, Physics};
use crate::layout::{GameKind, Layout};
use crate::mdp::Mdp;
use crate::sigma::Sigma;

/// A world: a layout, a dynamics that fits its game, and σ (0 = the noise-free MDP).
#[derive(Debug, Clone)]
pub struct WorldSpec {
    layout: Arc<Layout>,
    dynamics: Dynamics,
    sigma: Sigma,
}

impl WorldSpec {
    /// The world of `layout` under `dynamics` (as written; absent, empty or `default`: the
    /// game's default) at `sigma`, checked: the dynamics parses and fits the game.
    pub fn build(
        layout: &Arc<Layout>,
        dynamics: Option<&str>,
        sigma: Sigma,
    ) -> Result<WorldSpec, GameError> {
        let dynamics = match dynamics.map(str::trim) {
            None | Some("") | Some("default") => Dynamics::default_for(layout.game),
            Some(d) => d.parse::<Dynamics>()?,
        };
        WorldSpec::new(layout.clone(), dynamics, sigma)
    }

    /// The world of a parsed layout under `dynamics` at `sigma`; the dynamics must fit the game.
    pub fn new(
        layout: Arc<Layout>,
        dynamics: Dynamics,
        sigma: Sigma,
    ) -> Result<WorldSpec, GameError> {
        Game::new(&layout, dynamics)?;
        Ok(WorldSpec {
            layout,
            dynamics,
            sigma,
        })
    }

    /// The same layout and dynamics at another σ.
    pub fn at_sigma(&self, sigma: Sigma) -> WorldSpec {
        WorldSpec {
            sigma,
            ..self.clone()
        }
    }

    pub fn layout(&self) -> &Arc<Layout> {
        &self.layout
    }

    /// The layout's name (for humans); its text is what counts.
    pub fn layout_name(&self) -> &str {
        &self.layout.name
    }

    /// The layout's text as written: what identifies the world's layout.
    pub fn layout_text(&self) -> &str {
        self.layout.source()
    }

    pub fn game(&self) -> GameKind {
        self.layout.game
    }

    pub fn dynamics(&self) -> Dynamics {
        self.dynamics
    }

    pub fn sigma(&self) -> Sigma {
        self.sigma
    }

    /// `layout/dynamics/σ`, e.g. `v2/directional:0.3/0.5`.
    pub fn name(&self) -> String {
        format!("{}/{}/{}", self.layout.name, self.dynamics, self.sigma)
    }

    /// The world's MDP, without the noise, as the fidelity builds it: the cells, the
    /// dynamics the MDP is built with (`teleport-noop` builds `random` for `teleporting:P`)
    /// and whether the authors' physics is used.
    pub fn mdp_key(&self, fidelity: Fidelity) -> MdpKey {
        (
            self.layout_text().to_string(),
            model_dynamics(self.dynamics, fidelity).to_string(),
            fidelity.contains(Variant::Physics),
        )
    }

    /// The world's MDP under `fidelity` (no noise).
    pub fn build_mdp(&self, fidelity: Fidelity) -> Result<Mdp, GameError> {
        build_mdp(&self.layout, self.dynamics, fidelity)
    }

    /// The variants of `fidelity` that act on this world's explicit MDP and its δ draw (for
    /// a model on its own, with no agent: [`Variant::acts_on_model`]).
    pub fn model_fidelity(&self, fidelity: Fidelity) -> Fidelity {
        fidelity
            .variants()
            .filter(|&v| v.acts_on_model(self.game(), self.dynamics, self.sigma))
            .fold(Fidelity::EXACT, Fidelity::with)
    }
}

/// Worlds are equal when what they are written as is: layout name and text, dynamics, σ.
impl PartialEq for WorldSpec {
    fn eq(&self, other: &WorldSpec) -> bool {
        self.dynamics == other.dynamics
            && self.sigma == other.sigma
            && (Arc::ptr_eq(&self.layout, &other.layout)
                || (self.layout.name == other.layout.name
                    && self.layout_text() == other.layout_text()))
    }
}

// Dynamics probabilities are checked numbers in [0, 1], σ is never NaN.
impl Eq for WorldSpec {}

/// Hashes what tells worlds apart cheaply (the layout's name and text length, not its text):
/// a sweep's many worlds share a few layouts.
impl Hash for WorldSpec {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.layout.name.hash(state);
        self.layout_text().len().hash(state);
        self.dynamics.to_string().hash(state);
        self.sigma.hash(state);
    }
}

/// The serialized form of a world: its fields as they have always been written.
#[derive(serde::Serialize)]
struct WorldRef<'a> {
    layout: &'a str,
    layout_text: &'a str,
    dynamics: Dynamics,
    sigma: Sigma,
}

#[derive(serde::Deserialize)]
struct WorldOwned {
    layout: String,
    layout_text: String,
    dynamics: Dynamics,
    sigma: Sigma,
}

impl serde::Serialize for WorldSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        WorldRef {
            layout: &self.layout.name,
            layout_text: self.layout_text(),
            dynamics: self.dynamics,
            sigma: self.sigma,
        }
        .serialize(s)
    }
}

/// The edge: a spec read from the wire or a store parses its layout here, once.
impl<'de> serde::Deserialize<'de> for WorldSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<WorldSpec, D::Error> {
        use serde::de::Error;
        let w = WorldOwned::deserialize(d)?;
        let layout = Layout::parse(&w.layout, &w.layout_text)
            .map_err(|e| D::Error::custom(format!("world {}: {e}", w.layout)))?;
        WorldSpec::new(Arc::new(layout), w.dynamics, w.sigma)
            .map_err(|e| D::Error::custom(format!("world {}: {e}", w.layout)))
    }
}

/// What identifies a built MDP: (layout text, dynamics built, authors' physics).
pub type MdpKey = (String, String, bool);

/// The dynamics an MDP is built with: the world's, except that under `teleport-noop` the
/// teleporting ghost is the random one (SPEC 8.4: the authors' teleport option is a no-op).
/// The world keeps its own name, so the run identity and the curve names stay distinct.
fn model_dynamics(dynamics: Dynamics, fidelity: Fidelity) -> Dynamics {
    match dynamics {
        Dynamics::Teleporting(_) if fidelity.contains(Variant::TeleportNoop) => Dynamics::Random,
        d => d,
    }
}

/// The one place where an MDP is built from a world under a fidelity.
pub fn build_mdp(
    layout: &Layout,
    dynamics: Dynamics,
    fidelity: Fidelity,
) -> Result<Mdp, GameError> {
    let physics = if fidelity.contains(Variant::Physics) {
        Physics::Authors
    } else {
        Physics::Exact
    };
    Mdp::build_with_physics(layout, model_dynamics(dynamics, fidelity), physics)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v2() -> Arc<Layout> {
        Arc::new(Layout::parse("v2", crate::layout::builtin("v2").unwrap()).unwrap())
    }

    #[test]
    fn a_world_is_written_as_its_four_fields_and_read_back_parsed() {
        let w = WorldSpec::build(&v2(), Some("directional:0.3"), Sigma::new(0.5).unwrap()).unwrap();
        #[derive(serde::Serialize)]
        struct Legacy {
            layout: String,
            layout_text: String,
            dynamics: Dynamics,
            sigma: f64,
        }
        let legacy = Legacy {
            layout: "v2".into(),
            layout_text: crate::layout::builtin("v2").unwrap().into(),
            dynamics: Dynamics::Directional(0.3),
            sigma: 0.5,
        };
        let config = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&w, config).unwrap();
        assert_eq!(
            bytes,
            bincode::serde::encode_to_vec(&legacy, config).unwrap()
        );
        assert_eq!(
            serde_json::to_string(&w).unwrap(),
            serde_json::to_string(&legacy).unwrap()
        );
        let (back, _): (WorldSpec, usize) =
            bincode::serde::decode_from_slice(&bytes, config).unwrap();
        assert_eq!(back, w);
        assert_eq!(back.game(), GameKind::Pacman);
        assert_eq!(back.name(), "v2/directional:0.3/0.5");
    }

    #[test]
    fn reading_a_bad_world_names_it() {
        let text =
            r#"{"layout":"mine","layout_text":"%%%\n%P%\n","dynamics":"Random","sigma":0.0}"#;
        let e = serde_json::from_str::<WorldSpec>(text)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("world mine: mine:"), "{e}");
        let good =
            serde_json::to_string(&WorldSpec::build(&v2(), None, Sigma::ZERO).unwrap()).unwrap();
        let e = serde_json::from_str::<WorldSpec>(&good.replace("Random", "Deterministic"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not fit pacman"), "{e}");
        let e = serde_json::from_str::<WorldSpec>(&good.replace("\"sigma\":0.0", "\"sigma\":-1.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sigma must be a finite number >= 0"), "{e}");
    }

    #[test]
    fn build_takes_the_default_dynamics_and_refuses_one_of_another_game() {
        let w = WorldSpec::build(&v2(), Some("default"), Sigma::ZERO).unwrap();
        assert_eq!(w.dynamics(), Dynamics::Random);
        assert_eq!(w, WorldSpec::build(&v2(), None, Sigma::ZERO).unwrap());
        let e = WorldSpec::build(&v2(), Some("following:0.3"), Sigma::ZERO).unwrap_err();
        assert!(e.to_string().contains("does not fit pacman"), "{e}");
        assert!(WorldSpec::build(&v2(), Some("ghostly"), Sigma::ZERO).is_err());
    }

    #[test]
    fn only_the_variants_that_act_on_a_model_are_kept() {
        let all = Fidelity::AUTHORS.with(Variant::SignedNoise);
        let clean = WorldSpec::build(&v2(), None, Sigma::ZERO).unwrap();
        assert_eq!(clean.model_fidelity(all), Fidelity::EXACT);
        let noisy = clean.at_sigma(Sigma::new(0.5).unwrap());
        assert_eq!(
            noisy.model_fidelity(all),
            Fidelity::of(&[Variant::SignedNoise])
        );
        let teleporting = WorldSpec::build(&v2(), Some("teleporting:0.2"), Sigma::ZERO).unwrap();
        assert_eq!(
            teleporting.model_fidelity(all),
            Fidelity::of(&[Variant::TeleportNoop])
        );
    }
}

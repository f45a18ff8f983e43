//! The experiment configuration: every key of docs/science.md, in TOML, with the
//! presets `paper`, `quick` and `smoke`. A TOML file is laid over a preset (keys it does not
//! name keep the preset's value); an unknown key or a value out of range is an error naming the
//! key.

use crate::toml_error;
use coevo_common::config::{ControlConfig, EvalConfig, PhysicsConfig, TaskConfig};
use coevo_common::develop::{DevelopConfig, QueryMechanism};
use coevo_common::evolve::{BodyMode, Survivors, System, VariationConfig};
use coevo_common::learn::RevDeConfig;
use serde::{Deserialize, Serialize};

/// One evolutionary run's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentConfig {
    /// The run seed: every random draw derives from it.
    pub seed: u64,
    /// The query mechanism.
    pub query: QueryMechanism,
    /// Lamarckian or Darwinian.
    pub system: System,
    /// Evolving bodies, or the frozen-body control.
    pub body: BodyMode,
    /// Population size mu.
    pub population: usize,
    /// Offspring per generation lambda.
    pub offspring: usize,
    /// Generations, generation 0 included.
    pub generations: usize,
    /// Tournament size for parent selection.
    pub tournament_size: usize,
    /// Survivor selection.
    pub survivors: Survivors,
    /// Crossover and mutation.
    pub variation: VariationConfig,
    /// Development.
    pub develop: DevelopConfig,
    /// Physics.
    pub physics: PhysicsConfig,
    /// Controller.
    pub control: ControlConfig,
    /// Task.
    pub task: TaskConfig,
    /// Lifetime learning.
    pub learning: RevDeConfig,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        Preset::Paper.config()
    }
}

/// A named starting configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Exactly the paper's numbers.
    Paper,
    /// The same algorithms, sized to finish in about 13 minutes on 2 cores (science version 5).
    Quick,
    /// A few seconds on 2 cores, for tests and CI.
    Smoke,
}

coevo_common::named_enum!(Preset, "preset", { Paper => "paper", Quick => "quick", Smoke => "smoke" });

impl Preset {
    /// The preset's configuration.
    pub fn config(self) -> ExperimentConfig {
        let paper = ExperimentConfig {
            seed: 1,
            query: QueryMechanism::Bfs,
            system: System::Lamarckian,
            body: BodyMode::Evolving,
            population: 50,
            offspring: 25,
            generations: 30,
            tournament_size: 2,
            survivors: Survivors::ElitistHalf,
            variation: VariationConfig::default(),
            develop: DevelopConfig::default(),
            physics: PhysicsConfig::default(),
            control: ControlConfig::default(),
            task: TaskConfig::default(),
            learning: RevDeConfig::default(),
        };
        match self {
            Preset::Paper => paper,
            Preset::Quick => {
                let mut c = paper;
                c.population = 20;
                c.offspring = 10;
                c.generations = 10;
                c.learning.iterations = 3;
                c.task.sim_seconds = 20.0;
                c
            }
            Preset::Smoke => {
                let mut c = paper;
                c.population = 6;
                c.offspring = 3;
                c.generations = 3;
                c.learning.population = 4;
                c.learning.iterations = 1;
                c.task.sim_seconds = 5.0;
                c
            }
        }
    }
}

/// The experiment keys of a `--config` file: the parsed table and the text it came from
/// (where an error finds its line).
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigKeys {
    /// The keys.
    pub table: toml::Table,
    /// The file's text.
    pub text: String,
}

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Not valid TOML, or a key or value the configuration does not have.
    #[error("invalid configuration: {0}")]
    Parse(String),
    /// A value out of range.
    #[error("invalid configuration: {0}")]
    Range(String),
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

impl ExperimentConfig {
    /// `text` (TOML) laid over `preset`, validated.
    pub fn from_toml(preset: Preset, text: &str) -> Result<ExperimentConfig, ConfigError> {
        let table: toml::Table = toml::from_str(text)
            .map_err(|e| ConfigError::Parse(toml_error::syntax(&e, text).to_string()))?;
        ExperimentConfig::from_keys(
            preset,
            &ConfigKeys {
                table,
                text: text.to_string(),
            },
        )
    }

    /// The keys of a file laid over `preset`, validated; an error names the key and its
    /// line.
    pub fn from_keys(preset: Preset, keys: &ConfigKeys) -> Result<ExperimentConfig, ConfigError> {
        ExperimentConfig::laid_over(preset, keys.table.clone(), Some(&keys.text))
    }

    /// The keys of `over` (a parsed TOML table) laid over `preset`, validated.
    pub fn from_table(preset: Preset, over: toml::Table) -> Result<ExperimentConfig, ConfigError> {
        ExperimentConfig::laid_over(preset, over, None)
    }

    fn laid_over(
        preset: Preset,
        over: toml::Table,
        text: Option<&str>,
    ) -> Result<ExperimentConfig, ConfigError> {
        let over = toml::Value::Table(over);
        let mut base = toml::Value::try_from(preset.config())
            .map_err(|e| ConfigError::Parse(e.to_string()))?;
        merge(&mut base, over);
        let config: ExperimentConfig = base.try_into().map_err(|e: toml::de::Error| {
            ConfigError::Parse(toml_error::value(&e, text).to_string())
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The evaluation parameters of every job of this run.
    pub fn eval(&self) -> EvalConfig {
        EvalConfig {
            develop: self.develop.clone(),
            physics: self.physics.clone(),
            control: self.control.clone(),
            task: self.task.clone(),
            learning: self.learning.clone(),
        }
    }

    /// Checks every range, naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let range = |ok: bool, msg: String| {
            if ok {
                Ok(())
            } else {
                Err(ConfigError::Range(msg))
            }
        };
        range(
            (2..=100_000).contains(&self.population),
            format!("population = {}: must be from 2 to 100000", self.population),
        )?;
        range(
            (1..=self.population).contains(&self.offspring),
            format!(
                "offspring = {}: must be from 1 to population ({})",
                self.offspring, self.population
            ),
        )?;
        range(
            (1..=100_000).contains(&self.generations),
            format!(
                "generations = {}: must be from 1 to 100000",
                self.generations
            ),
        )?;
        range(
            (1..=self.population).contains(&self.tournament_size),
            format!(
                "tournament_size = {}: must be from 1 to population ({})",
                self.tournament_size, self.population
            ),
        )?;
        self.variation
            .cppn
            .validate()
            .map_err(|e| ConfigError::Range(format!("variation.cppn.{e}")))?;
        let b = &self.variation.brain;
        range(
            (0.0..=1.0).contains(&b.rate),
            format!("variation.brain.rate = {}: must be from 0 to 1", b.rate),
        )?;
        range(
            b.sigma.is_finite() && b.sigma >= 0.0,
            format!("variation.brain.sigma = {}: must be 0 or more", b.sigma),
        )?;
        self.eval().validate().map_err(ConfigError::Range)
    }

    /// Evaluations (simulations) one run makes at most.
    pub fn simulations(&self) -> u64 {
        let individuals = self.population + self.offspring * (self.generations - 1);
        (individuals * self.learning.budget()) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_the_paper_is_the_papers() {
        for p in Preset::ALL {
            p.config().validate().unwrap();
        }
        let paper = Preset::Paper.config();
        assert_eq!(
            (paper.population, paper.offspring, paper.generations),
            (50, 25, 30)
        );
        assert_eq!(paper.learning.budget(), 280);
        assert_eq!(paper.task.sim_seconds, 40.0);
        assert_eq!(paper.tournament_size, 2);
    }

    #[test]
    fn toml_is_laid_over_the_preset() {
        let c = ExperimentConfig::from_toml(
            Preset::Smoke,
            "population = 8\nsystem = \"darwinian\"\n[physics]\ncollision_shapes = \"full\"\n",
        )
        .unwrap();
        assert_eq!(c.population, 8);
        assert_eq!(c.system, System::Darwinian);
        assert_eq!(c.generations, 3, "the preset's value stays");
        assert_eq!(
            c.physics.collision_shapes,
            coevo_common::scene::CollisionShapes::Full
        );
        // Round trip.
        assert_eq!(
            ExperimentConfig::from_toml(Preset::Paper, &c.to_toml()).unwrap(),
            c
        );
    }

    #[test]
    fn errors_name_the_key() {
        let e = ExperimentConfig::from_toml(Preset::Smoke, "populaton = 3").unwrap_err();
        assert!(e.to_string().contains("populaton"), "{e}");
        let e =
            ExperimentConfig::from_toml(Preset::Smoke, "[physics]\nphysics_hz = 0").unwrap_err();
        assert!(e.to_string().contains("physics.physics_hz"), "{e}");
        let e = ExperimentConfig::from_toml(Preset::Smoke, "offspring = 100").unwrap_err();
        assert!(e.to_string().contains("offspring = 100"), "{e}");
        let e = ExperimentConfig::from_toml(Preset::Smoke, "[task]\nsim_seconds = \"long\"")
            .unwrap_err();
        assert!(e.to_string().contains("sim_seconds"), "{e}");
        let e = ExperimentConfig::from_toml(Preset::Smoke, "query = \"dfs\"").unwrap_err();
        assert!(e.to_string().contains("dfs"), "{e}");
        let e = ExperimentConfig::from_toml(Preset::Smoke, "[learning]\ncr = 2.0").unwrap_err();
        assert!(e.to_string().contains("cr = 2"), "{e}");
        assert!(ExperimentConfig::from_toml(Preset::Smoke, "not toml ===").is_err());
    }
}

//! Flags several commands share, each defined once and flattened into
//! their arguments.

use bevy_fauna::skin::RelaxSettings;

/// How the skin relaxes each frame (`animate`, `compare`, `export`).
#[derive(clap::Args, Clone, Debug)]
pub struct Relax {
    /// Relaxation iterations per frame (default 3).
    #[arg(long, value_name = "K")]
    pub iterations: Option<u32>,
    /// Crease contact: skin at bent joints kept out of its own crease.
    #[arg(long)]
    pub contact: bool,
    /// The tissue floor on a model's own mesh (no point nearer a bone of
    /// its segments than its floor; off by default).
    #[arg(long)]
    pub tissue_floor: bool,
    /// Delta Mush passes on a model's own mesh (0: off).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub mush: u32,
}

impl Relax {
    /// The settings these flags give, the rest default.
    pub fn settings(&self) -> RelaxSettings {
        let default = RelaxSettings::default();
        RelaxSettings {
            iterations: self.iterations.unwrap_or(default.iterations),
            contact: self.contact,
            tissue_floor: self.tissue_floor,
            mush: self.mush,
            ..default
        }
    }
}

/// How a glTF model is read (`compare` on a model, `import`).
#[derive(clap::Args, Clone, Debug)]
pub struct Model {
    /// The model's scale to metres (0.01 for a model in centimetres).
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub scale: f32,
    /// Levels of smooth subdivision of the model's own mesh (0–3; a spec
    /// says its own).
    #[arg(long, value_name = "N", default_value_t = bevy_fauna::parts::DEFAULT_SUBDIVISION)]
    pub subdivision: u32,
}

impl Model {
    /// The scale and subdivision checked as a spec's are, the error naming
    /// the flag.
    pub fn check(&self) -> crate::Result<()> {
        bevy_fauna::parts::check_model_numbers(self.scale, self.subdivision).map_err(
            |(field, problem)| {
                crate::CliError::Usage(format!("--{}: {problem}", field.trim_end_matches(':')))
            },
        )
    }
}

//! # beltsim-scene
//!
//! Scene files: TOML with the units in the key names (`frequency_hz`, `width_d`, where `_d` means
//! "in units of the mean diameter `<d>`" and `_g` "in units of g"). Every key has the paper's value
//! as its default (see `configs/paper/scenes/default.toml`), unknown keys are rejected, and every
//! physically invalid value is refused with the file, the key and the reason.
//!
//! `--set key=value` overrides are applied to the parsed TOML tree before it is checked, so
//! they are validated exactly like the file.
//!
//! Inside: `schema` (the serde structs, with their defaults), `load` (text to a [`Scene`], with
//! error locations), `overrides` (`--set`), `validate` (values, placement, stability) and
//! `convert` (scene units to the kernel's SI model and protocol), `ranges` (the valid range of
//! every number, and the resource limits); everything public is
//! re-exported here.
#![forbid(unsafe_code)]

mod convert;
mod error;
mod load;
mod overrides;
pub mod ranges;
mod schema;
mod validate;

pub use error::SceneError;
pub use load::{error_location, FileKind, LoadedScene, SCENE_TABLES};
pub use overrides::apply_override;
pub use schema::{
    BeltSpec, BoxSpec, ContactSpec, DampingUnits, DtName, DtSpec, GuardSpec, IntegratorSpec,
    LimitSpec, Meta, ObstacleMass, ObstacleSpec, OutputSpec, Particles, ProtocolSpec, Scene,
    SchemeSpec, SettleDtName, SettleDtSpec, SizeDraw, WallMass,
};
pub use validate::{check_name, MAX_NAME_BYTES};

//! The C ABI: a thin layer over the safe core. Conventions (see README):
//! `citra_` prefix; opaque handles made by `_new`/`_load_*` and released by
//! `_free` (NULL is a no-op); every fallible call returns `citra_status` and
//! writes its out-params only on success; details of a failure come from
//! `citra_last_error`; no panic crosses the boundary; pointers, lengths, ids
//! and floats are checked (NaN and infinity are refused).
#![allow(non_camel_case_types)]
#![deny(missing_docs)]

// First: the c_enum! macro the modules below use.
#[macro_use]
mod enums;

pub mod agents;
pub mod conditions;
pub mod events;
pub mod ffi;
pub mod lanes;
pub mod light_programs;
pub mod lights;
pub mod map;
pub mod map_views;
pub mod model;
pub mod model_options;
pub mod render;
pub mod reports;
pub mod runtime;
pub mod scene;
pub mod sized;
pub mod status;
pub mod step_many;
pub mod step_profile;
pub mod traffic;

//! The appliance: `hrc-guard run`, the daemon that lives on the box. Threads, one concern each:
//!
//! - one capture thread per camera ([`capture`]): V4L2 frames into a shared latest frame, their
//!   timestamps to the pipeline, reopen on unplug;
//! - the pipeline ([`pipeline`]): frame sets ([`frameset`]) -> 2D stage ([`stage`], every person
//!   per camera) -> tracker (one fusion and activity window per person, [`person`]) -> safety
//!   engine -> the published decision;
//! - the output thread ([`outputs`]), which is also the supervisor: it drives GPIO and CAN every
//!   cycle from the published decision, and forces STOP on every output when a thread misses its
//!   deadline, dies, or an output fails;
//! - incident records ([`incident`]): the last seconds before every STOP, written by their own
//!   thread in the recording format ([`recording`], also `hrc-guard record`'s);
//! - metrics ([`metrics`], Prometheus text on localhost) and systemd notification ([`notify`]).
//!
//! Shared state is atomics ([`shared`]), so no thread can block another's safety path.

pub mod blazepose;
pub mod capture;
pub mod config;
pub mod frameset;
pub mod incident;
pub mod memory;
pub mod metrics;
pub mod notify;
pub mod outputs;
pub mod person;
pub mod pipeline;
pub mod pixels;
pub mod realtime;
pub mod recording;
pub mod shared;
pub mod stage;
pub mod wire;

pub use config::ApplianceConfig;
